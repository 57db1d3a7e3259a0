"""Atomic file output: write beside the target, then rename, so nothing is half-written."""

from __future__ import annotations

import json
import os
import tempfile
from typing import Any, Callable, IO


def _umask() -> int:
    """Return the process umask (mkstemp creates 0600 files; outputs get the usual mode)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: str, write: Callable[[IO], None], *, binary: bool = False) -> str:
    """Call ``write(file)`` on a temporary file next to ``path``, then rename it to ``path``.

    The directory is created if needed; on any error the temporary file is removed and the
    exception propagates, leaving ``path`` untouched.
    """
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{os.path.basename(path)}.', dir=directory)
    try:
        mode = {'mode': 'wb'} if binary else {'mode': 'w', 'encoding': 'utf-8'}
        with os.fdopen(fd, **mode) as f:
            write(f)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_json_atomic(path: str, data: Any) -> str:
    """Write ``data`` as indented JSON (no NaN/inf allowed) to ``path``, atomically."""
    def _dump(f: IO) -> None:
        json.dump(data, f, indent=2, allow_nan=False)
        f.write('\n')
    return write_atomic(path, _dump)
