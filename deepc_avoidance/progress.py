"""Progress reporting of the library: a bar factory given by the caller, or none.

Long library calls (``replay``, ``compare``, the benchmark suite) take ``progress``: a callable
``progress(total, desc)`` returning a bar with ``update(n)`` that is also a context manager (a
tqdm bar: the commands make it with ``cli.common.progress_bar``); None shows nothing.
"""

from __future__ import annotations

from types import TracebackType
from typing import Any, Callable, Optional, Type

ProgressFactory = Callable[[int, str], Any]
"""``progress(total, desc)`` -> bar with ``update(n)``, ``close()`` and ``with`` support."""


class NullBar:
    """A progress bar that shows nothing."""

    def update(self, n: int = 1) -> None:
        """Count ``n`` more items (ignored)."""

    def close(self) -> None:
        """End the bar (nothing to do)."""

    def __enter__(self) -> 'NullBar':
        """Return the bar."""
        return self

    def __exit__(self, kind: Optional[Type[BaseException]], value: Optional[BaseException],
                 trace: Optional[TracebackType]) -> None:
        """End the bar."""


def bar(progress: Optional[ProgressFactory], total: int, desc: str) -> Any:
    """Return ``progress(total, desc)``, or a ``NullBar`` when ``progress`` is None."""
    return NullBar() if progress is None else progress(total, desc)
