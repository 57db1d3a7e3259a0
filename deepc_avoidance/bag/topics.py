"""
The contract topics of a bag: roles, their topic suffixes and message types, and finding them.

The contract topics (``odom``, ``obstacles``, ``current``, ``goal_pose``, ``guidance/course``,
``guidance/turn_rate``, ``guidance/gradient``, ``guidance/cmd_vel``) are found by suffix
whatever their namespace, or named explicitly; each must have its contract message type.
"""

from __future__ import annotations

from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from deepc_avoidance.bag.errors import (NoOdometryError, TopicError, UnknownMessageTypeError,
                                        WrongTopicTypeError)

ROLE_SUFFIX_TYPE: Dict[str, Tuple[str, str]] = {
    'odom': ('odom', 'nav_msgs/msg/Odometry'),
    'obstacles': ('obstacles', 'visualization_msgs/msg/MarkerArray'),
    'current': ('current', 'geometry_msgs/msg/TwistStamped'),
    'goal': ('goal_pose', 'geometry_msgs/msg/PoseStamped'),
    'course': ('guidance/course', 'std_msgs/msg/Float64'),
    'turn_rate': ('guidance/turn_rate', 'std_msgs/msg/Float64'),
    'gradient': ('guidance/gradient', 'geometry_msgs/msg/Vector3Stamped'),
    'cmd_vel': ('guidance/cmd_vel', 'geometry_msgs/msg/TwistStamped'),
    'truth': ('sim/truth', 'visualization_msgs/msg/MarkerArray'),
}
"""Role -> (topic suffix, message type): the contract topics of INTERFACE.md, and sim_vehicle's
ground truth ``sim/truth`` (the true obstacles, in bags recorded by closed_loop)."""

OPTIONAL_ROLES = ('truth',)
"""Roles outside the contract: used when found unambiguously with the right type, else ignored."""

INPUT_ROLES = ('odom', 'obstacles', 'current', 'goal')
"""Roles of the guidance inputs."""

OUTPUT_ROLES = ('course', 'turn_rate', 'gradient', 'cmd_vel')
"""Roles of the replayable guidance outputs (``guidance/markers`` is not compared)."""


def _topic_matches(topic: str, suffix: str) -> bool:
    """Return whether ``topic`` is ``suffix`` in some namespace (whole name components)."""
    parts = [p for p in topic.split('/') if p]
    want = suffix.split('/')
    return len(parts) >= len(want) and parts[-len(want):] == want


def namespace_of(topic: str, suffix: str) -> str:
    """
    Return the namespace of ``topic`` that carries role ``suffix`` ('' for the root).

    For instance ``namespace_of('/auv1/odom', 'odom') == '/auv1'``.
    """
    parts = [p for p in topic.split('/') if p]
    n = len(suffix.split('/'))
    return ('/' + '/'.join(parts[:-n])) if len(parts) > n else ''


def _named_topic(role: str, topic: str, available: Mapping[str, str]) -> str:
    """Return the bag's topic a user named for ``role`` (with or without the leading slash)."""
    if topic in available:
        return topic
    slashed = '/' + topic.lstrip('/')
    if slashed in available:
        return slashed
    raise TopicError(f'topic {topic!r} given for {role} is not in the bag '
                     f'(topics: {", ".join(sorted(available)) or "none"})')


def _candidates(role: str, available: Mapping[str, str], odom_ns: Optional[str]) -> List[str]:
    """
    Return the topics that may carry ``role``: by suffix, then type, then namespace.

    An optional role (``OPTIONAL_ROLES``) that stays unclear gives no candidate.

    :raises TopicError: several candidates are left for a contract role.
    """
    suffix, msgtype = ROLE_SUFFIX_TYPE[role]
    candidates = sorted(t for t in available if _topic_matches(t, suffix))
    if len(candidates) > 1:
        typed = [t for t in candidates if available[t] == msgtype]
        candidates = typed or candidates
    if len(candidates) > 1 and odom_ns is not None:
        same_ns = [t for t in candidates if namespace_of(t, suffix) == odom_ns]
        candidates = same_ns or candidates
    if role in OPTIONAL_ROLES and (len(candidates) > 1 or (
            candidates and available[candidates[0]] != msgtype)):
        return []  # not part of the contract: ignored when unclear
    if len(candidates) > 1:
        raise TopicError(
            f'several {role} topics ({", ".join(candidates)}): name one with '
            f'--{role.replace("_", "-")}-topic')
    return candidates


def _check_type(role: str, topic: str, have: str, known: Optional[set]) -> None:
    """Raise when the topic chosen for ``role`` has another message type than the contract's."""
    msgtype = ROLE_SUFFIX_TYPE[role][1]
    if have == msgtype:
        return
    if have in ('', '__schemaless__'):
        raise UnknownMessageTypeError(
            f'topic {topic} has no message type definition (schemaless channel; '
            f'expected {msgtype})')
    if known is not None and have not in known:
        raise UnknownMessageTypeError(
            f'topic {topic} has message type {have!r}, defined neither in the bag nor '
            f'in ROS 2 Jazzy (expected {msgtype})')
    raise WrongTopicTypeError(f'topic {topic} is {have}, expected {msgtype} for {role}')


def resolve_topics(available: Mapping[str, str], overrides: Optional[Mapping[str, str]] = None,
                   known_types: Optional[Sequence[str]] = None) -> Dict[str, str]:
    """
    Map contract roles to the bag's topic names.

    A role named in ``overrides`` must be a topic of the bag. Otherwise the candidates are the
    topics whose name ends with the role's suffix (``/auv1/odom`` for ``odom``); several
    candidates are narrowed to those of the contract type, then to those in the odometry's
    namespace; more than one left is ambiguous.

    :param available: topic name -> message type, as in the bag.
    :param overrides: role -> topic name given by the user (e.g. ``--odom-topic``).
    :param known_types: message types the reader can deserialise; a chosen topic of another
        type that is also not the contract's raises ``UnknownMessageTypeError``.
    :returns: role -> topic for every role found (roles without a topic are absent).
    :raises TopicError: an override names a topic not in the bag, or a role is ambiguous.
    :raises WrongTopicTypeError: the topic of a role has another (known) type.
    :raises UnknownMessageTypeError: the topic of a role has a type nobody defines.
    :raises NoOdometryError: no odometry topic.
    """
    overrides = dict(overrides or {})
    for role in overrides:
        if role not in ROLE_SUFFIX_TYPE:
            raise TopicError(f'unknown topic role {role!r}')
    known = set(known_types) if known_types is not None else None
    chosen: Dict[str, str] = {}
    odom_ns: Optional[str] = None
    for role in ['odom'] + [r for r in ROLE_SUFFIX_TYPE if r != 'odom']:
        if overrides.get(role):
            candidates = [_named_topic(role, overrides[role], available)]
        else:
            candidates = _candidates(role, available, odom_ns)
        if not candidates:
            continue
        topic = candidates[0]
        _check_type(role, topic, available[topic], known)
        chosen[role] = topic
        if role == 'odom':
            odom_ns = namespace_of(topic, ROLE_SUFFIX_TYPE[role][0])
    if 'odom' not in chosen:
        raise NoOdometryError(
            f'no odometry topic (nav_msgs/msg/Odometry named ".../odom") in the bag '
            f'(topics: {", ".join(sorted(available)) or "none"}); name one with --odom-topic')
    return chosen
