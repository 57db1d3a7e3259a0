"""
Writing rosbag2 directories (MCAP storage, ROS 2 Jazzy typestore) that appear only when complete.

``BagWriter`` writes into a temporary sibling directory and renames it into place only when it
is closed without error, so a failed run never leaves a half-written bag behind.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import tempfile
from types import TracebackType
from typing import Any, Dict, Optional, Type

from deepc_avoidance.bag.errors import BagWriteError
from deepc_avoidance.bag.messages import jazzy_typestore
from rosbags.rosbag2 import StoragePlugin, Writer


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
