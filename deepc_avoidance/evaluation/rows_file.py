"""
The streamed rows of a campaign (``benchmark --rows FILE.jsonl``, ``--resume``).

JSON Lines: one finished row per line, appended as it arrives, each line written with ONE
``os.write`` on a file opened with ``O_APPEND`` (then flushed to the OS), so a killed run
leaves whole lines and at most a torn last line. Each line is the row plus ``task``: what
identifies the task (``tasks.task_id``). ``resume`` reads the file back (a torn last line is
cut off, any other bad line is an error) and tells which tasks are done.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, List, Optional, Tuple

TASK_FIELD = 'task'
"""Field of a line that identifies its task (``tasks.task_id``); not part of the row."""


class RowsFileError(ValueError):
    """A rows file that cannot be resumed; the message is one line naming the problem."""


def key_of(task_id: Dict[str, Any]) -> str:
    """Return the canonical text of a task identity (equal identities, equal keys)."""
    return json.dumps(task_id, sort_keys=True, separators=(',', ':'))


def read_rows(path: str) -> Tuple[Dict[str, Dict[str, Any]], int]:
    """
    Return (task key -> row, bytes of whole lines) of a rows file.

    A last line without its newline (a write cut by a kill) is ignored; a later row of the same
    task replaces an earlier one.

    :raises RowsFileError: a complete line that is not a row with its ``task``.
    :raises OSError: the file cannot be read.
    """
    with open(path, 'rb') as f:
        data = f.read()
    end = data.rfind(b'\n') + 1          # whole lines end here; the rest is a torn last line
    rows: Dict[str, Dict[str, Any]] = {}
    for number, line in enumerate(data[:end].splitlines(), 1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except (ValueError, UnicodeDecodeError):
            raise RowsFileError(f'{path} line {number} is not JSON') from None
        if not isinstance(obj, dict) or not isinstance(obj.get(TASK_FIELD), dict):
            raise RowsFileError(f'{path} line {number} is not a benchmark row with its '
                                f'"{TASK_FIELD}"')
        task = obj.pop(TASK_FIELD)
        rows[key_of(task)] = obj
    return rows, end


class RowsFile:
    """
    A rows file being appended to.

    :param path: the JSON Lines file.
    :param resume: continue the file (its rows are ``done``); else the file must not exist or
        be empty (a campaign is not overwritten by mistake).
    :raises RowsFileError: an existing campaign without ``resume``, or a bad line.
    :raises OSError: the file cannot be read or written.
    """

    def __init__(self, path: str, resume: bool) -> None:
        """Open (and with ``resume`` read back) the rows file."""
        self.path = path
        self.done: Dict[str, Dict[str, Any]] = {}
        exists = os.path.exists(path) and os.path.getsize(path) > 0
        if exists and not resume:
            raise RowsFileError(f'rows file {path} exists: --resume continues it (or remove '
                                'it to start again)')
        parent = os.path.dirname(os.path.abspath(path))
        os.makedirs(parent, exist_ok=True)
        if exists:
            self.done, whole = read_rows(path)
            if whole < os.path.getsize(path):
                os.truncate(path, whole)         # drop the torn last line of a killed run
        self._fd: Optional[int] = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def append(self, task_id: Dict[str, Any], row: Dict[str, Any]) -> None:
        """Append one row (with its task identity) as one line, written in one call."""
        if self._fd is None:
            raise ValueError(f'rows file {self.path} is closed')
        line = json.dumps({**row, TASK_FIELD: task_id}, allow_nan=True) + '\n'
        data = line.encode('utf-8')
        written = os.write(self._fd, data)
        if written != len(data):       # a regular file takes all at once; never leave half
            os.ftruncate(self._fd, os.fstat(self._fd).st_size - written)
            raise OSError(f'{self.path}: short write ({written} of {len(data)} bytes)')
        self.done[key_of(task_id)] = row

    def close(self) -> None:
        """Close the file."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> 'RowsFile':
        """Return the rows file."""
        return self

    def __exit__(self, *exc: Any) -> None:
        """Close the file."""
        self.close()


def rows_of(path: str) -> List[Dict[str, Any]]:
    """Return the rows of a rows file (without their ``task``), in file order."""
    return list(read_rows(path)[0].values())
