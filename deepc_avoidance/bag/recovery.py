"""
Recovering what a damaged bag still holds: a truncated or torn MCAP, a torn sqlite3 bag.

A recorder killed by a power loss leaves an MCAP file without its summary and footer (rosbags and
the indexed ``mcap`` reader refuse it: "File end magic is invalid"), often cut inside a chunk,
and a rosbag2 directory without ``metadata.yaml`` (written only when the recorder closes). A
sqlite3 bag torn in its last transaction has pages that sqlite reports as malformed.

``recover(path)`` reads such a bag front to back and keeps every complete message before the
damage:

- MCAP: the records are read in file order with the ``mcap`` library's record parsers
  (``mcap.records``, ``mcap.stream_reader.breakup_chunk``); every complete chunk is checked against
  its CRC; the chunk the cut falls into is decompressed as far as its bytes go (zstd and lz4 are
  streaming formats) and its complete records are kept, each of its messages only if it still
  deserialises (nothing vouches for a torn chunk but the CDR itself);
- sqlite3: the rows of ``messages`` in insertion (``id``) order, until sqlite reports damage.

The recovered messages are held in memory (the file has no index left to seek by), sorted by log
time. ``Recovery`` says how many messages, which log-time span, and what was lost.
"""

from __future__ import annotations

from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
import re
import shutil
import sqlite3
import struct
import tempfile
from typing import Any, Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.bag.errors import BagCorruptError
from deepc_avoidance.bag.messages import jazzy_typestore
from deepc_avoidance.text import one_line

MCAP_MAGIC = b'\x89MCAP0\r\n'
_RECORD_HEAD = 9  # opcode (1 byte) + record length (8 bytes)


@dataclass(frozen=True)
class RecoveredMessage:
    """One message read back from a damaged bag (``data``: its CDR bytes)."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass(frozen=True)
class Recovery:
    """
    What was recovered from a damaged bag, and what was lost.

    :ivar messages: messages recovered (all topics).
    :ivar start_ns, end_ns: log time of the first and last recovered message [ns].
    :ivar damage: what is damaged, e.g. ``'cut at byte 555656 of 694571 (inside a chunk)'``.
    :ivar lost_bytes: bytes of the storage after the last recovered record (0: none).
    :ivar expected_messages: message count ``metadata.yaml`` lists (None: no metadata).
    :ivar expected_end_ns: end of the recording per ``metadata.yaml`` [ns] (None: no metadata).
    :ivar lost_note: what else was lost (e.g. an uncommitted sqlite3 transaction).
    """

    messages: int
    start_ns: int
    end_ns: int
    damage: str
    lost_bytes: int = 0
    expected_messages: Optional[int] = None
    expected_end_ns: Optional[int] = None
    lost_note: str = ''

    @property
    def lost_messages(self) -> Optional[int]:
        """Return the number of messages lost (None when no metadata says how many there were)."""
        if self.expected_messages is None:
            return None
        return max(0, self.expected_messages - self.messages)

    def describe(self) -> str:
        """Return the one-line warning: what was recovered, which span, what was lost."""
        text = (f'damaged bag ({self.damage}): recovered {self.messages} messages, log time '
                f'{self.start_ns * 1e-9:.3f} .. {self.end_ns * 1e-9:.3f} s')
        lost = []
        if self.lost_messages is not None:
            lost.append(f'{self.lost_messages} of the {self.expected_messages} messages '
                        'metadata.yaml lists')
        if self.expected_end_ns is not None and self.expected_end_ns > self.end_ns:
            lost.append(f'log time {self.end_ns * 1e-9:.3f} .. '
                        f'{self.expected_end_ns * 1e-9:.3f} s')
        if self.lost_bytes:
            lost.append(f'the last {self.lost_bytes} bytes')
        if self.lost_note:
            lost.append(self.lost_note)
        return text + ('; lost: ' + ', '.join(lost) if lost else '; nothing lost')

    def as_dict(self) -> Dict[str, Any]:
        """Return the recovery as a JSON-able dict (``replay --summary``)."""
        return {'damage': self.damage, 'messages': self.messages,
                'start_s': self.start_ns * 1e-9, 'end_s': self.end_ns * 1e-9,
                'lost_bytes': self.lost_bytes, 'expected_messages': self.expected_messages,
                'lost_messages': self.lost_messages,
                'expected_end_s': (None if self.expected_end_ns is None
                                   else self.expected_end_ns * 1e-9)}


@dataclass
class RecoveredBag:
    """The recovered messages (log-time order), topics -> types, typestore and ``Recovery``."""

    messages: List[RecoveredMessage]
    topics: Dict[str, str]
    typestore: Any
    recovery: Recovery


# -- MCAP ---------------------------------------------------------------------------------------

def _typestore(schemas: Dict[int, Tuple[str, str, bytes]]) -> Any:
    """Return a Jazzy typestore extended with the bag's own ``ros2msg`` definitions."""
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    types: Dict[str, Any] = {}
    for name, encoding, data in schemas.values():
        if encoding != 'ros2msg':
            continue
        try:
            types.update(get_types_from_msg(data.decode('utf-8'), name))
        except Exception:  # noqa: B902 - an unreadable definition: the Jazzy one is used
            continue
    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        store.register(types)
    except Exception:  # noqa: B902 - definitions in conflict with Jazzy's: Jazzy's are used
        return jazzy_typestore()
    return store


def _decompressed_prefix(compression: str, data: bytes) -> bytes:
    """Return as much of a torn chunk's records as its compressed bytes give."""
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompressobj().decompress(data)
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.LZ4FrameDecompressor().decompress(data)
    raise ValueError(f'unknown chunk compression {compression!r}')


def _torn_chunk_records(body: bytes) -> bytes:
    """Return the records of a chunk record cut inside (its decompressed prefix)."""
    # message_start_time, message_end_time, uncompressed_size (u64), uncompressed_crc (u32)
    if len(body) < 8 * 3 + 4 + 4:
        return b''
    (name_len,) = struct.unpack_from('<I', body, 28)
    start = 32 + name_len + 8
    if name_len > 64 or len(body) <= start:
        return b''
    compression = body[32:32 + name_len].decode('ascii', 'replace')
    return _decompressed_prefix(compression, body[start:])


class _McapScan:
    """The records of MCAP files read in file order, up to the first damage."""

    def __init__(self) -> None:
        self.schemas: Dict[int, Tuple[str, str, bytes]] = {}
        self.channels: Dict[int, Tuple[str, int]] = {}
        self.trusted: List[Tuple[int, int, bytes]] = []  # (channel id, log time, data)
        self.untrusted: List[Tuple[int, int, bytes]] = []  # from a torn chunk
        self.complete = False
        self.summary_cut = False

    def _take(self, records: Sequence[Any], trusted: bool) -> None:
        """Keep the schemas, channels and messages of parsed records."""
        from mcap.records import Channel, Message, Schema
        for record in records:
            if isinstance(record, Schema):
                self.schemas[record.id] = (record.name, record.encoding, record.data)
            elif isinstance(record, Channel):
                self.channels[record.id] = (record.topic, record.schema_id)
            elif isinstance(record, Message):
                (self.trusted if trusted else self.untrusted).append(
                    (record.channel_id, record.log_time, bytes(record.data)))

    def _parse_loose(self, data: bytes) -> None:
        """Keep the complete records at the start of ``data`` (a torn chunk's records)."""
        from mcap.data_stream import ReadDataStream
        from mcap.opcode import Opcode
        from mcap.records import Channel, Message, Schema
        pos = 0
        parsed = []
        while pos + _RECORD_HEAD <= len(data):
            opcode, length = struct.unpack_from('<BQ', data, pos)
            end = pos + _RECORD_HEAD + length
            if end > len(data):
                break
            stream = ReadDataStream(BytesIO(data[pos + _RECORD_HEAD:end]))
            try:
                if opcode == Opcode.SCHEMA:
                    parsed.append(Schema.read(stream))
                elif opcode == Opcode.CHANNEL:
                    parsed.append(Channel.read(stream))
                elif opcode == Opcode.MESSAGE:
                    parsed.append(Message.read(stream, length))
            except Exception:  # noqa: B902 - garbage inside a torn chunk ends it
                break
            pos = end
        self._take(parsed, trusted=False)

    def read(self, data: bytes) -> int:
        """Read one MCAP file's bytes; return the offset where the damage starts (len: none)."""
        from mcap.data_stream import ReadDataStream
        from mcap.opcode import Opcode
        from mcap.records import Channel, Chunk, DataEnd, Message, Schema
        from mcap.stream_reader import breakup_chunk
        if not data.startswith(MCAP_MAGIC):
            return 0
        pos = len(MCAP_MAGIC)
        while pos + _RECORD_HEAD <= len(data):
            opcode, length = struct.unpack_from('<BQ', data, pos)
            body_at = pos + _RECORD_HEAD
            if body_at + length > len(data):
                if opcode == Opcode.CHUNK:
                    try:
                        self._parse_loose(_torn_chunk_records(data[body_at:]))
                    except Exception:  # noqa: B902 - a torn chunk that does not decompress
                        pass
                return pos
            stream = ReadDataStream(BytesIO(data[body_at:body_at + length]))
            try:
                if opcode == Opcode.CHUNK:
                    self._take(breakup_chunk(Chunk.read(stream), validate_crc=True), True)
                elif opcode == Opcode.SCHEMA:
                    self._take([Schema.read(stream)], True)
                elif opcode == Opcode.CHANNEL:
                    self._take([Channel.read(stream)], True)
                elif opcode == Opcode.MESSAGE:
                    self._take([Message.read(stream, length)], True)
                elif opcode == Opcode.DATA_END:
                    DataEnd.read(stream)
                    # every message is in; only the summary (index) may be cut
                    self.complete = data.endswith(MCAP_MAGIC)
                    self.summary_cut = not self.complete
                    return len(data)
            except Exception:  # noqa: B902 - CRC mismatch, garbage: the damage starts here
                return pos
            pos = body_at + length
        return pos


def _mcap_files(path: Path) -> List[Path]:
    """Return the MCAP files of ``path`` in recording order (rosbag2 splits: ``name_K.mcap``)."""
    if path.is_file():
        return [path]

    def split_index(p: Path) -> Tuple[int, str]:
        found = re.search(r'_(\d+)$', p.stem)
        return (int(found.group(1)) if found else 0, p.name)
    return sorted(path.glob('*.mcap'), key=split_index)


def _metadata(path: Path) -> Tuple[Optional[int], Optional[int]]:
    """Return (message count, end log time [ns]) of a rosbag2 ``metadata.yaml`` (None: none)."""
    meta = path / 'metadata.yaml' if path.is_dir() else path.parent / 'metadata.yaml'
    if not meta.is_file():
        return None, None
    try:
        import yaml
        info = yaml.safe_load(meta.read_text(encoding='utf-8'))['rosbag2_bagfile_information']
        start = int(info['starting_time']['nanoseconds_since_epoch'])
        return int(info['message_count']), start + int(info['duration']['nanoseconds'])
    except Exception:  # noqa: B902 - an unreadable metadata.yaml only loses the 'lost' figures
        return None, None


def recover_mcap(path: Path, why: str) -> RecoveredBag:
    """
    Read every complete message of the MCAP file(s) at ``path`` up to the first damage.

    :param path: a ``.mcap`` file or a rosbag2 directory of them.
    :param why: what made the normal readers refuse it (for the damage text when intact).
    :raises BagCorruptError: nothing at all can be read.
    """
    files = _mcap_files(path)
    if not files:
        raise BagCorruptError(f'{path}: no .mcap file to recover')
    scan = _McapScan()
    damage = ''
    lost_bytes = 0
    for k, name in enumerate(files):
        data = name.read_bytes()
        at = scan.read(data)
        if at < len(data) or not scan.complete:
            where = 'inside a chunk' if scan.untrusted else 'at a record boundary'
            if at == 0:
                damage = f'{name.name} is not an MCAP file'
            elif scan.summary_cut:
                damage = f'{name.name} cut in its summary section (every message is in)'
            elif at >= len(data):
                damage = f'{name.name} cut at byte {len(data)} (no summary)'
            else:
                damage = f'{name.name} damaged at byte {at} of {len(data)} ({where})'
            lost_bytes = len(data) - at + sum(f.stat().st_size for f in files[k + 1:])
            break
        scan.complete = scan.summary_cut = False
    if not damage:
        damage = why
    store = _typestore(scan.schemas)
    messages: List[RecoveredMessage] = []
    for source, trusted in ((scan.trusted, True), (scan.untrusted, False)):
        for channel_id, log_ns, data in source:
            topic, schema_id = scan.channels.get(channel_id, ('', 0))
            schema = scan.schemas.get(schema_id)
            if not topic or schema is None:
                continue
            msgtype = schema[0]
            if not trusted:
                try:
                    store.deserialize_cdr(data, msgtype)
                except Exception:  # noqa: B902 - the torn chunk's damage starts here
                    break
            messages.append(RecoveredMessage(topic, msgtype, log_ns, data))
    return _finish(path, messages, store, damage, lost_bytes)


# -- sqlite3 ------------------------------------------------------------------------------------

def _sqlite3_rows(name: Path, store: Any, messages: List[RecoveredMessage]) -> str:
    """Append the decodable rows of one database in ``id`` order; return the damage ('')."""
    try:
        conn = sqlite3.connect(f'file:{name}?immutable=1', uri=True)
    except sqlite3.Error as err:
        raise BagCorruptError(f'{name}: cannot read bag: {err}') from None
    try:
        try:
            topics = {int(i): (str(n), str(t)) for i, n, t in conn.execute(
                'SELECT id, name, type FROM topics')}
        except sqlite3.Error as err:
            raise BagCorruptError(f'{name}: cannot read bag: cannot read its topics table: '
                                  f'{err}') from None
        before = len(messages)
        try:
            for topic_id, log_ns, data in conn.execute(
                    'SELECT topic_id, timestamp, data FROM messages ORDER BY id'):
                if int(topic_id) not in topics:
                    continue
                topic, msgtype = topics[int(topic_id)]
                store.deserialize_cdr(bytes(data), msgtype)  # nothing else vouches for a row
                messages.append(RecoveredMessage(topic, msgtype, int(log_ns), bytes(data)))
        except Exception as err:  # noqa: B902 - sqlite3.DatabaseError, undecodable row
            return (f'{name.name}: {one_line(str(err))} after {len(messages) - before} '
                    'messages')
    finally:
        conn.close()
    return ''


def recover_sqlite3(path: Path, why: str) -> RecoveredBag:
    """
    Read the rows of a sqlite3 bag's ``messages`` table in insertion order up to the damage.

    A database left with a hot journal (``.db3-journal``: a transaction the recorder never
    committed) is copied with its journal to a temporary directory and opened there, so that
    sqlite itself rolls the torn transaction back (the bag is never written to).

    :raises BagCorruptError: the topics table cannot be read, or no message can.
    """
    files = [path] if path.is_file() else sorted(path.glob('*.db3'))
    if not files:
        raise BagCorruptError(f'{path}: no .db3 file to recover')
    messages: List[RecoveredMessage] = []
    damage = ''
    store = jazzy_typestore()
    lost = ''
    for name in files:
        journal = name.with_name(name.name + '-journal')
        if journal.is_file() and journal.stat().st_size > 0:
            with tempfile.TemporaryDirectory(prefix='deepc_bag_') as tmp:
                copy = Path(tmp) / name.name
                shutil.copyfile(name, copy)
                shutil.copyfile(journal, Path(tmp) / journal.name)
                try:
                    sqlite3.connect(copy).execute('SELECT COUNT(*) FROM topics').close()
                except sqlite3.Error as err:
                    raise BagCorruptError(f'{name}: cannot read bag: the rollback of its torn '
                                          f'transaction failed: {err}') from None
                torn = _sqlite3_rows(copy, store, messages)
            damage = damage or torn or (f'{name.name}: last transaction torn, rolled back '
                                        'from its journal')
            lost = 'the rows of the uncommitted last transaction'
        else:
            torn = _sqlite3_rows(name, store, messages)
            damage = damage or torn
        if torn:
            break
    return _finish(path, messages, store, damage or why, 0, lost)


def _finish(path: Path, messages: List[RecoveredMessage], store: Any, damage: str,
            lost_bytes: int, lost_note: str = '') -> RecoveredBag:
    """Sort the recovered messages by log time and describe the recovery."""
    if not messages:
        raise BagCorruptError(f'{path}: cannot read bag: {damage}; no complete message to '
                              'recover')
    messages.sort(key=lambda m: m.log_time_ns)
    expected, expected_end = _metadata(path)
    topics: Dict[str, str] = {}
    for m in messages:
        topics.setdefault(m.topic, m.msgtype)
    return RecoveredBag(messages, topics, store, Recovery(
        len(messages), messages[0].log_time_ns, messages[-1].log_time_ns, damage, lost_bytes,
        expected, expected_end, lost_note))


def recover(path: Path, why: str) -> RecoveredBag:
    """Recover a damaged bag (MCAP or sqlite3 storage); see the module docstring."""
    if path.is_file():
        return recover_sqlite3(path, why) if path.suffix == '.db3' else recover_mcap(path, why)
    if any(path.glob('*.mcap')):
        return recover_mcap(path, why)
    if any(path.glob('*.db3')):
        return recover_sqlite3(path, why)
    raise BagCorruptError(f'{path}: cannot read bag: {why}')


def sqlite3_mismatch(path: Path, counts: Dict[str, int]) -> Optional[str]:
    """
    Return what differs between a sqlite3 bag's rows and ``counts`` (its metadata), or None.

    A recorder that lost its last transaction leaves a ``metadata.yaml`` (or none) that lists
    messages the database never got, or pages sqlite reports as malformed.
    """
    files = [path] if path.is_file() else sorted(path.glob('*.db3'))
    if not files:
        return None
    held: Dict[str, int] = {}
    for name in files:
        journal = name.with_name(name.name + '-journal')
        if journal.is_file() and journal.stat().st_size > 0:
            return f'{name.name}: last transaction torn (hot journal {journal.name})'
        try:
            conn = sqlite3.connect(f'file:{name}?immutable=1', uri=True)
            try:
                for topic, n in conn.execute(
                        'SELECT topics.name, COUNT(*) FROM messages JOIN topics '
                        'ON messages.topic_id = topics.id GROUP BY topics.name'):
                    held[str(topic)] = held.get(str(topic), 0) + int(n)
            finally:
                conn.close()
        except sqlite3.Error as err:
            return f'{name.name}: {one_line(str(err))}'
    for topic, n in counts.items():
        if held.get(topic, 0) != n:
            return (f'metadata.yaml lists {n} messages on {topic}, the database holds '
                    f'{held.get(topic, 0)} (last transaction lost)')
    return None
