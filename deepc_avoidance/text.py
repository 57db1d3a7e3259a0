"""One-line messages: every error a command or a library prints is one line."""

from __future__ import annotations

from typing import Optional

MAX_MESSAGE_CHARS = 240
"""Default length limit of ``one_line`` [characters]."""


def one_line(text: object, *, max_chars: Optional[int] = MAX_MESSAGE_CHARS,
             empty: str = '') -> str:
    """
    Collapse any text (an exception message, a path) into one line.

    Args:
        text: the text (``str()`` is applied).
        max_chars: longer lines are cut to this many characters, ending in ``...``
            (None: never cut).
        empty: returned when the text is blank.
    """
    line = ' '.join(str(text).split())
    if max_chars is not None and len(line) > max_chars:
        line = line[:max_chars - 3] + '...'
    return line or empty
