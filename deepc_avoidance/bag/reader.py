"""
Reading rosbag2 recordings of the contract topics (no rclpy).

Reading: a rosbag2 directory (``metadata.yaml`` + MCAP or sqlite3 storage) or a bare ``.mcap``
file, opened with ``rosbags.highlevel.AnyReader``; a bare ``.mcap`` file that rosbags cannot read
(another profile than ``ros2``, written by another tool) is read with ``mcap`` + the
``mcap_ros2`` decoder instead. A damaged bag (an MCAP file cut by a power loss, a rosbag2
directory whose ``metadata.yaml`` was never written, a sqlite3 bag torn in its last transaction)
is recovered as ``bag/recovery.py`` says: every complete message before the damage is read, and
``BagReader.recovery`` says what was recovered and lost. The contract topics are found as
``bag/topics.py`` says.
Messages come out in log-time order as deserialised
objects whose field names are those of the rclpy messages (``header.stamp.sec``, ...).

Every failure raises a ``BagError`` subclass with a one-line message.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
from types import TracebackType
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Type

from deepc_avoidance.bag.errors import (BagCorruptError, BagError, BagNotFoundError,
                                        NoOdometryError)
from deepc_avoidance.bag.messages import jazzy_typestore
from deepc_avoidance.bag.recovery import recover, RecoveredBag, Recovery, sqlite3_mismatch
from deepc_avoidance.bag.topics import resolve_topics
from rosbags.highlevel import AnyReader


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


class _RecoveredSource:
    """The messages ``bag/recovery.py`` read back from a damaged bag (held in memory)."""

    def __init__(self, bag: RecoveredBag) -> None:
        self.bag = bag
        self.topics = dict(bag.topics)
        self.counts: Dict[str, int] = {}
        for m in bag.messages:
            self.counts[m.topic] = self.counts.get(m.topic, 0) + 1
        self.start_ns = bag.recovery.start_ns
        self.end_ns = bag.recovery.end_ns + 1

    def known_types(self) -> List[str]:
        """Return the message types this source can deserialise."""
        return sorted(set(self.bag.typestore.fielddefs) | set(jazzy_typestore().fielddefs))

    def typestore_for(self, msgtype: str) -> Any:
        """Return the typestore defining ``msgtype`` as the bag does."""
        own = self.bag.typestore
        return own if msgtype in own.fielddefs else jazzy_typestore()

    def iterate(self, topics: Sequence[str]) -> Iterator[Tuple[str, str, int, bytes, Any]]:
        """Yield (topic, msgtype, log_time_ns, data, msg) of ``topics`` in log-time order."""
        wanted = set(topics)
        for m in self.bag.messages:
            if m.topic not in wanted:
                continue
            try:
                msg = self.typestore_for(m.msgtype).deserialize_cdr(m.data, m.msgtype)
            except Exception as err:  # noqa: B902 - rosbags raises several kinds on garbage
                raise BagCorruptError(
                    f'message on {m.topic} at log time {m.log_time_ns} ns cannot be decoded: '
                    f'{err}') from None
            yield m.topic, m.msgtype, m.log_time_ns, m.data, msg

    def close(self) -> None:
        """Release nothing: the recovered messages are in memory."""


def _storage_kind(path: Path) -> str:
    """Return ``'mcap'``, ``'sqlite3'`` or ``''`` for the storage files at ``path``."""
    if path.is_file():
        return {'.mcap': 'mcap', '.db3': 'sqlite3'}.get(path.suffix, '')
    if any(path.glob('*.mcap')):
        return 'mcap'
    return 'sqlite3' if any(path.glob('*.db3')) else ''


def _recovered(path: Path, why: str, need_damage: bool, first: Exception) -> '_RecoveredSource':
    """Recover a damaged bag; with ``need_damage``, an intact storage raises ``first``."""
    bag = recover(path, why)
    if need_damage and bag.recovery.damage == why:  # storage intact: not a damage we recover
        raise BagCorruptError(f'{path}: cannot read bag: {first}') from None
    return _RecoveredSource(bag)


def _open_source(path: Path, recover_damage: bool = True) -> Any:
    """
    Open ``path`` with rosbags, or with mcap for a bare ``.mcap`` rosbags cannot read.

    A damaged bag is recovered (``recover_damage``) or refused.
    """
    if not path.exists():
        raise BagNotFoundError(f'{path}: no such file or directory')
    kind = _storage_kind(path)
    if path.is_dir() and not (path / 'metadata.yaml').is_file():
        if not kind or not recover_damage:
            raise BagNotFoundError(f'{path}: not a rosbag2 directory (no metadata.yaml)')
        return _RecoveredSource(recover(path, 'metadata.yaml missing (the recorder never '
                                              'finished)'))
    if path.is_file() and path.suffix == '.bag':
        raise BagError(f'{path}: ROS 1 bags are not supported (convert with rosbags-convert)')
    if path.is_file() and path.suffix not in ('.mcap', '.db3'):
        raise BagNotFoundError(f'{path}: not a bag (expected a rosbag2 directory or a .mcap)')
    try:
        source = _RosbagsSource(path)
    except Exception as err:  # rosbags raises AnyReaderError, KeyError, ValueError, ...
        first = err
    else:
        mismatch = sqlite3_mismatch(path, source.counts) if kind == 'sqlite3' else None
        if mismatch is None or not recover_damage:
            return source
        source.close()
        return _RecoveredSource(recover(path, mismatch))
    if path.is_file() and path.suffix == '.mcap':
        try:
            return _McapSource(path)
        except Exception:  # noqa: B902 - the rosbags error below is the more useful one
            pass
    if recover_damage and kind:
        return _recovered(path, str(first), True, first)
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
    :param recover_damage: read what a damaged bag still holds (``recovery`` then says what);
        False: refuse it with ``BagCorruptError``.
    :ivar recovery: None for an intact bag; what was recovered and lost of a damaged one.
    :raises BagError: ``BagNotFoundError``, ``BagCorruptError``, ``NoOdometryError``,
        ``WrongTopicTypeError``, ``UnknownMessageTypeError`` or ``TopicError``.
    """

    def __init__(self, path: os.PathLike | str, *,
                 topics: Optional[Mapping[str, str]] = None,
                 recover_damage: bool = True) -> None:
        """Open the bag and resolve the contract topics."""
        self.path = Path(path)
        self._source = _open_source(self.path, recover_damage)
        self.recovery: Optional[Recovery] = (self._source.bag.recovery if isinstance(
            self._source, _RecoveredSource) else None)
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
