"""One-line messages (text.py) and the library's progress bars (progress.py)."""

from deepc_avoidance import progress
from deepc_avoidance.text import one_line


def test_one_line_collapses_cuts_and_names_the_empty():
    assert one_line('a\n  b\tc') == 'a b c'
    assert one_line('x' * 300) == 'x' * 237 + '...'
    assert one_line('x' * 300, max_chars=None) == 'x' * 300
    assert one_line('  ', empty='unknown error') == 'unknown error'


def test_no_factory_gives_a_silent_bar_and_a_factory_is_called():
    with progress.bar(None, 10, 'x') as shown:
        shown.update(3)
    calls = []
    assert progress.bar(lambda total, desc: calls.append((total, desc)) or 'bar', 5,
                        'replay') == 'bar'
    assert calls == [(5, 'replay')]
