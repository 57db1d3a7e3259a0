"""
Reading and writing rosbag2 recordings of the contract topics (no rclpy).

Reading: a rosbag2 directory (``metadata.yaml`` + MCAP or sqlite3 storage) or a bare ``.mcap``
file, opened with ``rosbags.highlevel.AnyReader``; a bare ``.mcap`` file that rosbags cannot read
(another profile than ``ros2``, written by another tool) is read with ``mcap`` + the
``mcap_ros2`` decoder instead. The contract topics (``odom``, ``obstacles``, ``current``,
``goal_pose``, ``guidance/course``, ``guidance/turn_rate``, ``guidance/gradient``,
``guidance/cmd_vel``) are found by suffix whatever their namespace, or named explicitly; each
must have its contract message type. Messages come out in log-time order as deserialised
objects whose field names are those of the rclpy messages (``header.stamp.sec``, ...).

Writing: ``BagWriter`` writes a rosbag2 directory with MCAP storage (ROS 2 Jazzy typestore) into
a temporary sibling directory and renames it into place only when it is closed without error,
so a failed run never leaves a half-written bag behind.

Every failure raises a ``BagError`` subclass with a one-line message.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
import shutil
import tempfile
from types import TracebackType
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Type

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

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

_MAX_MESSAGE_CHARS = 240

_TYPESTORE = None


def jazzy_typestore() -> Any:
    """Return the (cached) rosbags typestore of ROS 2 Jazzy."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def one_line(text: object) -> str:
    """Collapse any text (an exception message, a path) into one short line."""
    line = ' '.join(str(text).split())
    if len(line) > _MAX_MESSAGE_CHARS:
        line = line[:_MAX_MESSAGE_CHARS - 3] + '...'
    return line


class BagError(Exception):
    """Base class of every bag problem; ``str(err)`` is one line naming the problem."""

    def __init__(self, message: str) -> None:
        """Create the error with its message collapsed onto one line."""
        super().__init__(one_line(message))


class BagNotFoundError(BagError):
    """The bag path does not exist (or is not a bag directory / bag file)."""


class BagCorruptError(BagError):
    """The bag is truncated, corrupt or otherwise unreadable."""


class NoOdometryError(BagError):
    """The bag has no odometry topic or no odometry message."""


class UnknownMessageTypeError(BagError):
    """A contract topic has a message type that neither the bag nor ROS 2 Jazzy defines."""


class WrongTopicTypeError(BagError):
    """A contract topic has another message type than the contract's."""


class TopicError(BagError):
    """A topic named explicitly is not in the bag, or a role is ambiguous."""


class BagWriteError(BagError):
    """The output bag cannot be written (exists already, disk, unknown type)."""


@dataclass(frozen=True)
class BagMessage:
    """
    One message of a contract topic.

    :ivar role: contract role (``'odom'``, ``'obstacles'``, ..., ``'cmd_vel'``).
    :ivar topic: topic name as recorded.
    :ivar msgtype: message type, e.g. ``'nav_msgs/msg/Odometry'``.
    :ivar log_time_ns: log (receive) time [ns].
    :ivar data: serialised CDR bytes as stored in the bag.
    :ivar msg: the deserialised message (rclpy field names).
    """

    role: str
    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    msg: Any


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
    order = ['odom'] + [r for r in ROLE_SUFFIX_TYPE if r != 'odom']
    odom_ns: Optional[str] = None
    for role in order:
        suffix, msgtype = ROLE_SUFFIX_TYPE[role]
        if overrides.get(role):
            topic = overrides[role]
            if topic not in available:
                slashed = '/' + topic.lstrip('/')
                if slashed in available:
                    topic = slashed
                else:
                    raise TopicError(
                        f'topic {overrides[role]!r} given for {role} is not in the bag '
                        f'(topics: {", ".join(sorted(available)) or "none"})')
            candidates = [topic]
        else:
            candidates = sorted(t for t in available if _topic_matches(t, suffix))
            if len(candidates) > 1:
                typed = [t for t in candidates if available[t] == msgtype]
                candidates = typed or candidates
            if len(candidates) > 1 and odom_ns is not None:
                same_ns = [t for t in candidates if namespace_of(t, suffix) == odom_ns]
                candidates = same_ns or candidates
            if role in OPTIONAL_ROLES and (len(candidates) > 1 or (
                    candidates and available[candidates[0]] != msgtype)):
                continue  # not part of the contract: ignored when unclear
            if len(candidates) > 1:
                raise TopicError(
                    f'several {role} topics ({", ".join(candidates)}): name one with '
                    f'--{role.replace("_", "-")}-topic')
        if not candidates:
            continue
        topic = candidates[0]
        have = available[topic]
        if have != msgtype:
            if have in ('', '__schemaless__'):
                raise UnknownMessageTypeError(
                    f'topic {topic} has no message type definition (schemaless channel; '
                    f'expected {msgtype})')
            if known is not None and have not in known:
                raise UnknownMessageTypeError(
                    f'topic {topic} has message type {have!r}, defined neither in the bag nor '
                    f'in ROS 2 Jazzy (expected {msgtype})')
            raise WrongTopicTypeError(f'topic {topic} is {have}, expected {msgtype} for {role}')
        chosen[role] = topic
        if role == 'odom':
            odom_ns = namespace_of(topic, suffix)
    if 'odom' not in chosen:
        raise NoOdometryError(
            f'no odometry topic (nav_msgs/msg/Odometry named ".../odom") in the bag '
            f'(topics: {", ".join(sorted(available)) or "none"}); name one with --odom-topic')
    return chosen


class _RosbagsSource:
    """Messages through ``rosbags.highlevel.AnyReader`` (rosbag2 directories, ros2 MCAP)."""

    def __init__(self, path: Path) -> None:
        self.reader = AnyReader([path], default_typestore=jazzy_typestore())
        self.reader.open()
        try:
            self.topics = {name: info.msgtype for name, info in self.reader.topics.items()
                           if info.msgtype}
            self.counts = {name: info.msgcount for name, info in self.reader.topics.items()}
        except Exception:
            self.reader.close()
            raise
        self.start_ns = self.reader.start_time if self.reader.message_count else 0
        self.end_ns = self.reader.end_time if self.reader.message_count else 0

    def known_types(self) -> List[str]:
        """Return the message types this source can deserialise."""
        return sorted(set(self.reader.typestore.fielddefs) | set(jazzy_typestore().fielddefs))

    def typestore_for(self, msgtype: str) -> Any:
        """Return the typestore defining ``msgtype`` as the bag does (its own definitions)."""
        own = self.reader.typestore
        return own if msgtype in own.fielddefs else jazzy_typestore()

    def iterate(self, topics: Sequence[str]) -> Iterator[Tuple[str, str, int, bytes, Any]]:
        """Yield (topic, msgtype, log_time_ns, data, msg) of ``topics`` in log-time order."""
        conns = [c for c in self.reader.connections if c.topic in topics]
        own = self.reader.typestore
        fallback = jazzy_typestore()
        for conn, log_time_ns, data in self.reader.messages(connections=conns):
            store = own if conn.msgtype in own.fielddefs else fallback
            try:
                msg = store.deserialize_cdr(data, conn.msgtype)
            except Exception as err:  # rosbags raises several kinds on garbage bytes
                raise BagCorruptError(
                    f'message on {conn.topic} at log time {log_time_ns} ns cannot be decoded: '
                    f'{err}') from None
            yield conn.topic, conn.msgtype, log_time_ns, bytes(data), msg

    def close(self) -> None:
        """Close the reader."""
        self.reader.close()


class _McapSource:
    """Messages of a bare ``.mcap`` file through ``mcap`` and the ``mcap_ros2`` decoder."""

    def __init__(self, path: Path) -> None:
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory
        self.file = path.open('rb')
        try:
            self.reader = make_reader(self.file, validate_crcs=True,
                                      decoder_factories=[DecoderFactory()])
            summary = self.reader.get_summary()
            if summary is None:
                raise BagCorruptError(f'{path}: MCAP file has no summary (truncated?)')
            self.topics: Dict[str, str] = {}
            self.counts: Dict[str, int] = {}
            self._channel_topic: Dict[int, str] = {}
            stats = summary.statistics
            for channel in summary.channels.values():
                schema = summary.schemas.get(channel.schema_id)
                if schema is None or channel.message_encoding != 'cdr':
                    continue
                self.topics[channel.topic] = schema.name
                self._channel_topic[channel.id] = channel.topic
                if stats is not None:
                    self.counts[channel.topic] = (self.counts.get(channel.topic, 0)
                                                  + stats.channel_message_counts.get(
                                                      channel.id, 0))
            self.start_ns = stats.message_start_time if stats and stats.message_count else 0
            self.end_ns = stats.message_end_time + 1 if stats and stats.message_count else 0
            if stats is None:
                self.counts = {}
        except Exception:
            self.file.close()
            raise

    def known_types(self) -> List[str]:
        """Return the message types this source can deserialise (those with a schema)."""
        return sorted(set(self.topics.values()))

    def typestore_for(self, msgtype: str) -> Any:
        """Return the ROS 2 Jazzy typestore (the schemas are not turned into a typestore)."""
        return jazzy_typestore()

    def iterate(self, topics: Sequence[str]) -> Iterator[Tuple[str, str, int, bytes, Any]]:
        """Yield (topic, msgtype, log_time_ns, data, msg) of ``topics`` in log-time order."""
        for schema, channel, message, msg in self.reader.iter_decoded_messages(
                topics=list(topics), log_time_order=True):
            yield channel.topic, schema.name, message.log_time, bytes(message.data), msg

    def close(self) -> None:
        """Close the file."""
        self.file.close()


def _open_source(path: Path) -> Any:
    """Open ``path`` with rosbags, or with mcap for a bare ``.mcap`` rosbags cannot read."""
    if not path.exists():
        raise BagNotFoundError(f'{path}: no such file or directory')
    if path.is_dir() and not (path / 'metadata.yaml').is_file():
        raise BagNotFoundError(f'{path}: not a rosbag2 directory (no metadata.yaml)')
    if path.is_file() and path.suffix == '.bag':
        raise BagError(f'{path}: ROS 1 bags are not supported (convert with rosbags-convert)')
    if path.is_file() and path.suffix not in ('.mcap', '.db3'):
        raise BagNotFoundError(f'{path}: not a bag (expected a rosbag2 directory or a .mcap)')
    try:
        return _RosbagsSource(path)
    except Exception as err:  # rosbags raises AnyReaderError, KeyError, ValueError, ...
        first = err
    if path.is_file() and path.suffix == '.mcap':
        try:
            return _McapSource(path)
        except Exception:  # noqa: B902 - the rosbags error below is the more useful one
            pass
    raise BagCorruptError(f'{path}: cannot read bag: {first}') from None


class BagReader:
    """
    A recorded bag opened for the contract topics (a context manager).

    Usage::

        with BagReader('bags/moving_obstacle') as bag:
            for m in bag.messages():
                print(m.role, m.log_time_ns, m.msg)

    :param path: rosbag2 directory or bare ``.mcap`` file.
    :param topics: role -> topic overrides (roles of ``ROLE_SUFFIX_TYPE``).
    :raises BagError: ``BagNotFoundError``, ``BagCorruptError``, ``NoOdometryError``,
        ``WrongTopicTypeError``, ``UnknownMessageTypeError`` or ``TopicError``.
    """

    def __init__(self, path: os.PathLike | str, *,
                 topics: Optional[Mapping[str, str]] = None) -> None:
        """Open the bag and resolve the contract topics."""
        self.path = Path(path)
        self._source = _open_source(self.path)
        try:
            self.topics: Dict[str, str] = resolve_topics(
                self._source.topics, topics, self._source.known_types())
            if self._source.counts.get(self.topics['odom'], 1) == 0:
                raise NoOdometryError(f'{self.path}: topic {self.topics["odom"]} has no messages')
        except BaseException:
            self._source.close()
            raise
        self._closed = False

    @property
    def all_topics(self) -> Dict[str, str]:
        """Return every topic of the bag -> message type."""
        return dict(self._source.topics)

    @property
    def start_ns(self) -> int:
        """Return the log time of the earliest message [ns] (0 for an empty bag)."""
        return int(self._source.start_ns)

    @property
    def end_ns(self) -> int:
        """Return the log time just after the latest message [ns]."""
        return int(self._source.end_ns)

    def typestore_for(self, msgtype: str) -> Any:
        """
        Return a rosbags typestore with the bag's own definition of ``msgtype``.

        Copying raw messages into another bag must keep the definition they were serialised
        with (a Galactic bag's Marker has fewer fields than Jazzy's).
        """
        return self._source.typestore_for(msgtype)

    def message_count(self, roles: Optional[Sequence[str]] = None) -> int:
        """Return the number of messages of ``roles`` (default: all found roles) per the index."""
        roles = list(self.topics) if roles is None else [r for r in roles if r in self.topics]
        return sum(self._source.counts.get(self.topics[r], 0) for r in roles)

    def messages(self, roles: Optional[Sequence[str]] = None) -> Iterator[BagMessage]:
        """
        Yield the messages of ``roles`` (default: all found roles) in log-time order.

        After the last message the number read per topic is checked against the bag's index:
        a bag that silently loses messages (corrupt chunk) raises ``BagCorruptError``.

        :raises BagCorruptError: undecodable message, log time going backwards or messages
            missing.
        """
        roles = list(self.topics) if roles is None else [r for r in roles if r in self.topics]
        role_of = {self.topics[r]: r for r in roles}
        seen: Dict[str, int] = dict.fromkeys(role_of, 0)
        last_ns = -(2 ** 63)
        try:
            for topic, msgtype, log_ns, data, msg in self._source.iterate(list(role_of)):
                if log_ns < last_ns:
                    raise BagCorruptError(
                        f'{self.path}: log time goes backwards on {topic} ({log_ns} ns after '
                        f'{last_ns} ns): corrupt index')
                last_ns = log_ns
                seen[topic] += 1
                yield BagMessage(role_of[topic], topic, msgtype, int(log_ns), data, msg)
        except BagError:
            raise
        except Exception as err:  # reader errors while streaming (truncated chunk, ...)
            raise BagCorruptError(f'{self.path}: cannot read bag: {err}') from None
        for topic, count in seen.items():
            expected = self._source.counts.get(topic)
            if expected is not None and expected != count:
                raise BagCorruptError(
                    f'{self.path}: corrupt bag: read {count} messages on {topic}, '
                    f'its index says {expected}')

    def close(self) -> None:
        """Close the bag (idempotent)."""
        if not self._closed:
            self._closed = True
            self._source.close()

    def __enter__(self) -> 'BagReader':
        """Return the open reader."""
        return self

    def __exit__(self, exc_type: Optional[Type[BaseException]],
                 exc: Optional[BaseException], tb: Optional[TracebackType]) -> None:
        """Close the reader."""
        self.close()


def stamp_ns(stamp: Any) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _compress_mcap(path: Path) -> None:
    """
    Rewrite an MCAP file with zstd-compressed chunks and chunk CRCs, in place.

    rosbags writes uncompressed chunks without CRCs: bags are several times larger than they
    need be, and a damaged payload byte would go unnoticed. Schemas, channels (with their QoS
    metadata), messages and metadata records are copied unchanged, in log-time order.
    """
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer as McapFileWriter
    tmp = path.with_name(path.name + '.zstd')
    with path.open('rb') as src, tmp.open('wb') as dst:
        reader = make_reader(src)
        header = reader.get_header()
        summary = reader.get_summary()
        writer = McapFileWriter(dst, compression=CompressionType.ZSTD, enable_crcs=True)
        writer.start(profile=header.profile, library='deepc_avoidance (rosbags + mcap)')
        schema_ids: Dict[int, int] = {}
        channel_ids: Dict[int, int] = {}
        if summary is not None:
            for sid, schema in sorted(summary.schemas.items()):
                schema_ids[sid] = writer.register_schema(schema.name, schema.encoding,
                                                         schema.data)
            for cid, channel in sorted(summary.channels.items()):
                channel_ids[cid] = writer.register_channel(
                    channel.topic, channel.message_encoding,
                    schema_ids.get(channel.schema_id, 0), dict(channel.metadata))
        for _, channel, message in reader.iter_messages(log_time_order=True):
            writer.add_message(channel_ids[channel.id], message.log_time, message.data,
                               message.publish_time, message.sequence)
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, dict(record.metadata))
        writer.finish()
    os.replace(tmp, path)


class BagWriter:
    """
    Write a rosbag2 directory with MCAP storage, atomically (a context manager).

    The bag is written into a hidden temporary directory next to ``path`` and renamed to
    ``path`` by ``close()``; when the ``with`` block raises, the temporary directory is removed
    and ``path`` is never created.

    :param path: the rosbag2 directory to create; it must not exist.
    :raises BagWriteError: ``path`` exists, or its parent cannot be written.
    """

    def __init__(self, path: os.PathLike | str) -> None:
        """Prepare the temporary directory and open the rosbags writer."""
        self.path = Path(path)
        if self.path.exists():
            raise BagWriteError(f'{self.path} exists already, not overwriting')
        parent = self.path.parent if str(self.path.parent) else Path('.')
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self._tmp = Path(tempfile.mkdtemp(prefix=f'.{self.path.name}.', dir=parent))
        except OSError as err:
            raise BagWriteError(f'cannot write {self.path}: {err.strerror or err}') from None
        self.typestore = jazzy_typestore()
        self._writer = Writer(self._tmp / self.path.name, version=9,
                              storage_plugin=StoragePlugin.MCAP)
        self._connections: Dict[str, Any] = {}
        self._done = False
        try:
            self._writer.open()
        except Exception as err:
            self.abort()
            raise BagWriteError(f'cannot write {self.path}: {err}') from None

    def _connection(self, topic: str, msgtype: str, typestore: Any = None) -> Any:
        conn = self._connections.get(topic)
        if conn is None:
            store = typestore if typestore is not None else self.typestore
            if msgtype not in store.fielddefs:
                raise BagWriteError(f'cannot write {topic}: unknown message type {msgtype!r}')
            try:
                conn = self._writer.add_connection(topic, msgtype, typestore=store)
            except Exception as err:  # rosbags WriterError, a definition it cannot render
                raise BagWriteError(f'cannot write {topic}: {err}') from None
            self._connections[topic] = conn
        elif conn.msgtype != msgtype:
            raise BagWriteError(f'cannot write {msgtype} on {topic}: it carries {conn.msgtype}')
        return conn

    def write(self, topic: str, msg: Any, log_time_ns: int) -> None:
        """Serialise a typestore message object (``msg.__msgtype__``) onto ``topic``."""
        msgtype = msg.__msgtype__
        conn = self._connection(topic, msgtype)
        self._writer.write(conn, int(log_time_ns), self.typestore.serialize_cdr(msg, msgtype))

    def write_raw(self, topic: str, msgtype: str, data: bytes, log_time_ns: int, *,
                  typestore: Any = None) -> None:
        """
        Write already serialised CDR bytes onto ``topic``.

        :param typestore: where the definition of ``msgtype`` comes from (default ROS 2 Jazzy;
            ``BagReader.typestore_for`` when copying from another bag).
        """
        self._writer.write(self._connection(topic, msgtype, typestore), int(log_time_ns), data)

    def close(self) -> None:
        """Finish the bag and rename it into place."""
        if self._done:
            return
        self._done = True
        try:
            self._writer.close()
            (data_file,) = list((self._tmp / self.path.name).glob('*.mcap'))
            _compress_mcap(data_file)
            os.rename(self._tmp / self.path.name, self.path)
        except OSError as err:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise BagWriteError(f'cannot write {self.path}: {err.strerror or err}') from None
        except Exception as err:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise BagWriteError(f'cannot write {self.path}: {err}') from None
        shutil.rmtree(self._tmp, ignore_errors=True)

    def abort(self) -> None:
        """Drop everything written so far; ``path`` is not created."""
        self._done = True
        try:
            self._writer.abort()
        except Exception:  # noqa: B902 - the bag is being thrown away
            pass
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> 'BagWriter':
        """Return the open writer."""
        return self

    def __exit__(self, exc_type: Optional[Type[BaseException]],
                 exc: Optional[BaseException], tb: Optional[TracebackType]) -> None:
        """Close on success, abort on an exception."""
        if exc_type is None:
            self.close()
        else:
            self.abort()


# -- message builders (rosbags typestore objects, ROS 2 Jazzy) -----------------------------------

_NUMPY_DTYPES = {
    'bool': 'bool', 'byte': 'uint8', 'char': 'uint8', 'int8': 'int8', 'uint8': 'uint8',
    'int16': 'int16', 'uint16': 'uint16', 'int32': 'int32', 'uint32': 'uint32',
    'int64': 'int64', 'uint64': 'uint64', 'float32': 'float32', 'float64': 'float64',
}


def _default_value(node: Tuple[Any, Any]) -> Any:
    """Return the zero value of a rosbags field description (nodetype, details)."""
    kind, detail = int(node[0]), node[1]
    if kind == 1:  # BASE
        name = detail[0]
        if name == 'string' or name == 'wstring':
            return ''
        if name == 'bool':
            return False
        return 0.0 if name.startswith('float') else 0
    if kind == 2:  # NAME
        return new_message(detail)
    inner, length = detail
    if int(inner[0]) == 1 and inner[1][0] in _NUMPY_DTYPES:
        return np.zeros(length if kind == 3 else 0, dtype=_NUMPY_DTYPES[inner[1][0]])
    return [_default_value(inner) for _ in range(length)] if kind == 3 else []


def new_message(msgtype: str, **fields: Any) -> Any:
    """
    Build a ROS 2 Jazzy message object of ``msgtype`` with zero defaults and ``fields`` set.

    :param msgtype: e.g. ``'std_msgs/msg/Float64'``.
    :raises BagWriteError: unknown message type or field.
    """
    store = jazzy_typestore()
    if msgtype not in store.fielddefs:
        raise BagWriteError(f'unknown message type {msgtype!r}')
    _, defs = store.fielddefs[msgtype]
    names = [name for name, _ in defs]
    for name in fields:
        if name not in names:
            raise BagWriteError(f'{msgtype} has no field {name!r}')
    values = {name: fields[name] if name in fields else _default_value(node)
              for name, node in defs}
    return store.types[msgtype](**values)


def time_msg(t_ns: int) -> Any:
    """Return a ``builtin_interfaces/msg/Time`` for integer nanoseconds (>= 0)."""
    sec, nanosec = divmod(max(0, int(t_ns)), 1_000_000_000)
    return new_message('builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec)


def header_msg(stamp_ns: int, frame_id: str) -> Any:
    """Return a ``std_msgs/msg/Header``."""
    return new_message('std_msgs/msg/Header', stamp=time_msg(stamp_ns), frame_id=frame_id)


def _quaternion_yaw(yaw_rad: float) -> Any:
    return new_message('geometry_msgs/msg/Quaternion', x=0.0, y=0.0,
                       z=math.sin(0.5 * yaw_rad), w=math.cos(0.5 * yaw_rad))


def float64_msg(value: float) -> Any:
    """Return a ``std_msgs/msg/Float64``."""
    return new_message('std_msgs/msg/Float64', data=float(value))


def vector3_stamped_msg(stamp_ns: int, frame_id: str, x: float, y: float,
                        z: float = 0.0) -> Any:
    """Return a ``geometry_msgs/msg/Vector3Stamped``."""
    vector = new_message('geometry_msgs/msg/Vector3', x=float(x), y=float(y), z=float(z))
    return new_message('geometry_msgs/msg/Vector3Stamped', header=header_msg(stamp_ns, frame_id),
                       vector=vector)


def twist_stamped_msg(stamp_ns: int, frame_id: str, vx_mps: float = 0.0, vy_mps: float = 0.0,
                      wz_radps: float = 0.0) -> Any:
    """Return a ``geometry_msgs/msg/TwistStamped`` (linear x/y [m/s], angular z [rad/s])."""
    twist = new_message(
        'geometry_msgs/msg/Twist',
        linear=new_message('geometry_msgs/msg/Vector3', x=float(vx_mps), y=float(vy_mps), z=0.0),
        angular=new_message('geometry_msgs/msg/Vector3', x=0.0, y=0.0, z=float(wz_radps)))
    return new_message('geometry_msgs/msg/TwistStamped', header=header_msg(stamp_ns, frame_id),
                       twist=twist)


def pose_stamped_msg(stamp_ns: int, frame_id: str, x_m: float, y_m: float,
                     yaw_rad: float = 0.0) -> Any:
    """Return a ``geometry_msgs/msg/PoseStamped``."""
    pose = new_message('geometry_msgs/msg/Pose',
                       position=new_message('geometry_msgs/msg/Point', x=float(x_m),
                                            y=float(y_m), z=0.0),
                       orientation=_quaternion_yaw(yaw_rad))
    return new_message('geometry_msgs/msg/PoseStamped', header=header_msg(stamp_ns, frame_id),
                       pose=pose)


def odometry_msg(stamp_ns: int, x_m: float, y_m: float, yaw_rad: float,
                 vx_mps: float = 0.0, vy_mps: float = 0.0, world_frame: str = 'map',
                 base_frame: str = 'base_link') -> Any:
    """
    Return a ``nav_msgs/msg/Odometry``; the velocity is given over ground in the WORLD frame.

    The twist is stored in the body frame (``child_frame_id``, REP-105): the world velocity is
    rotated by ``-yaw``.
    """
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    pose = new_message('geometry_msgs/msg/PoseWithCovariance', pose=new_message(
        'geometry_msgs/msg/Pose',
        position=new_message('geometry_msgs/msg/Point', x=float(x_m), y=float(y_m), z=0.0),
        orientation=_quaternion_yaw(yaw_rad)))
    twist = new_message('geometry_msgs/msg/TwistWithCovariance', twist=new_message(
        'geometry_msgs/msg/Twist',
        linear=new_message('geometry_msgs/msg/Vector3', x=c * vx_mps + s * vy_mps,
                           y=-s * vx_mps + c * vy_mps, z=0.0),
        angular=new_message('geometry_msgs/msg/Vector3', x=0.0, y=0.0, z=0.0)))
    return new_message('nav_msgs/msg/Odometry', header=header_msg(stamp_ns, world_frame),
                       child_frame_id=base_frame, pose=pose, twist=twist)


def marker_array_msg(stamp_ns: int, frame_id: str, obstacles: Sequence[Mapping[str, Any]],
                     ns: str = 'sonar') -> Any:
    """
    Return a ``visualization_msgs/msg/MarkerArray`` of CYLINDER obstacles (INTERFACE.md).

    :param obstacles: dicts with ``id``, ``x``, ``y`` and ``radius`` or ``a``/``b`` (semi-axes
        [m]) and optional ``yaw`` [rad], ``action`` (0 add, 2 delete, 3 delete all),
        ``lifetime_s``.
    """
    markers = []
    for ob in obstacles:
        a_m = float(ob.get('a', ob.get('radius', 0.0)))
        b_m = float(ob.get('b', ob.get('radius', a_m)))
        lifetime_ns = int(round(float(ob.get('lifetime_s', 0.0)) * 1e9))
        pose = new_message('geometry_msgs/msg/Pose',
                           position=new_message('geometry_msgs/msg/Point', x=float(ob['x']),
                                                y=float(ob['y']), z=0.0),
                           orientation=_quaternion_yaw(float(ob.get('yaw', 0.0))))
        dur = divmod(lifetime_ns, 1_000_000_000)
        markers.append(new_message(
            'visualization_msgs/msg/Marker', header=header_msg(stamp_ns, frame_id),
            ns=str(ob.get('ns', ns)), id=int(ob['id']), type=3, action=int(ob.get('action', 0)),
            pose=pose,
            scale=new_message('geometry_msgs/msg/Vector3', x=2.0 * a_m, y=2.0 * b_m, z=1.0),
            color=new_message('std_msgs/msg/ColorRGBA', r=1.0, g=0.5, b=0.0, a=0.8),
            lifetime=new_message('builtin_interfaces/msg/Duration', sec=dur[0],
                                 nanosec=dur[1])))
    return new_message('visualization_msgs/msg/MarkerArray', markers=markers)
