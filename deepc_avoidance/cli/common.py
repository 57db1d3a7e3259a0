"""What every command line shares: the parser, argument types, the progress bar, exit mapping.

A command parses its arguments (``OneLineParser`` and the types below), fills the options of a
library call, calls it, prints, and maps the library's exceptions to one line on stderr and an
exit status (``run_command``).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any, Callable, Optional, Sequence, Tuple, Type

from deepc_avoidance.text import one_line

EXIT_OK = 0
EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT)."""


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr (no usage dump).

    ``error_format`` is the printed line, with ``{prog}`` and ``{message}`` (the argparse
    message, on one line of at most ``max_chars`` unless ``collapse`` is False);
    ``error_status`` the exit status.
    """

    def __init__(self, *args: Any, error_format: str = '{prog}: error: {message}',
                 error_status: int = 2, collapse: bool = True,
                 max_chars: Optional[int] = None, **kwargs: Any) -> None:
        """Create the parser; see the class docstring for the error options."""
        super().__init__(*args, **kwargs)
        self.error_format = error_format
        self.error_status = error_status
        self.collapse = collapse
        self.max_chars = max_chars

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print one line naming the problem and exit with ``error_status``."""
        text = one_line(message, max_chars=self.max_chars) if self.collapse else message
        self.exit(self.error_status,
                  self.error_format.format(prog=self.prog, message=text) + '\n')


def parse_or_exit_code(parser: argparse.ArgumentParser, argv: Optional[Sequence[str]]
                       ) -> Tuple[Optional[argparse.Namespace], int]:
    """Parse ``argv``; return (arguments, 0), or (None, status) after --help or a usage error."""
    try:
        return parser.parse_args(None if argv is None else list(argv)), EXIT_OK
    except SystemExit as done:  # --help (0) or a usage error (message already printed)
        return None, int(done.code or 0)


# -- argument types -----------------------------------------------------------------------------

def _number(text: str, kind: type) -> Any:
    """Parse ``text`` as ``kind`` (float or int) or raise the argparse type error."""
    try:
        return kind(text)
    except ValueError:
        what = 'a number' if kind is float else 'an integer'
        raise argparse.ArgumentTypeError(f'not {what}: {text!r}') from None


def positive_float(text: str) -> float:
    """Argument type: a finite number > 0."""
    value = _number(text, float)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'must be a finite number > 0, got {text!r}')
    return value


def float_within(low: float, high: float) -> Callable[[str], float]:
    """Return the argument type of a finite number within ``low .. high``."""
    def parse(text: str) -> float:
        value = _number(text, float)
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f'must be within {low:g} .. {high:g}, got {text!r}')
        return value
    return parse


def int_at_least(low: int) -> Callable[[str], int]:
    """Return the argument type of an integer >= ``low``."""
    def parse(text: str) -> int:
        value = _number(text, int)
        if value < low:
            raise argparse.ArgumentTypeError(f'must be >= {low}, got {text!r}')
        return value
    return parse


count = int_at_least(1)
"""Argument type: an integer >= 1."""

non_negative_int = int_at_least(0)
"""Argument type: an integer >= 0."""


# -- progress -----------------------------------------------------------------------------------

def progress_bar(total: int, *, enabled: bool = True, **options: Any) -> Any:
    """Return a tqdm progress bar on stderr (``options`` go to tqdm: unit, desc, delay, ...)."""
    from tqdm import tqdm
    return tqdm(total=total, file=sys.stderr, disable=not enabled, **options)


# -- exceptions -> one line and an exit status --------------------------------------------------

def os_error_text(err: OSError) -> str:
    """Return ``file: reason`` of an OSError."""
    return f'{err.filename or ""}: {err.strerror or err}'


Failure = Tuple[Type[BaseException], int, Callable[[BaseException], str]]
"""(exception class, exit status, message of the printed line)."""


def run_command(prog: str, body: Callable[[], int], failures: Sequence[Failure]) -> int:
    """
    Run ``body`` and return its exit status; map a failure to one line on stderr.

    ``failures`` are tried in order: the first class that matches prints
    ``<prog>: <message>`` and gives its status. Ctrl-C prints ``<prog>: interrupted`` (130).
    Anything else propagates.
    """
    try:
        return body()
    except KeyboardInterrupt:
        print(f'{prog}: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED
    except BaseException as err:  # noqa: B902 - matched against ``failures`` below
        for kind, status, text in failures:
            if isinstance(err, kind):
                print(f'{prog}: {text(err)}', file=sys.stderr)
                return status
        raise


def error_line(text: Callable[[BaseException], str] = str,
               **options: Any) -> Callable[[BaseException], str]:
    """Return a failure message ``error: <text>`` collapsed by ``one_line(**options)``."""
    return lambda err: 'error: ' + one_line(text(err), **options)
