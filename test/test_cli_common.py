"""What the commands share (cli/common.py): one-line usage errors, argument types, exit mapping."""

import argparse

from deepc_avoidance.cli import common
import pytest


def test_usage_errors_are_one_line_with_the_given_format_and_status(capsys):
    p = common.OneLineParser(prog='tool', error_format='{prog}: error: {message} (see --help)')
    p.add_argument('--n', type=common.count)
    with pytest.raises(SystemExit) as done:
        p.parse_args(['--n', '0'])
    assert done.value.code == 2
    err = capsys.readouterr().err
    assert err == "tool: error: argument --n: must be >= 1, got '0' (see --help)\n"
    args, code = common.parse_or_exit_code(p, ['--n', '3'])
    assert args.n == 3 and code == 0
    args, code = common.parse_or_exit_code(p, ['--bogus'])
    assert args is None and code == 2 and len(capsys.readouterr().err.splitlines()) == 1


@pytest.mark.parametrize('kind, text, value', [
    (common.positive_float, '2.5', 2.5), (common.count, '7', 7),
    (common.non_negative_int, '0', 0), (common.float_within(0.01, 1000.0), '0.01', 0.01),
])
def test_argument_types_accept(kind, text, value):
    assert kind(text) == value


@pytest.mark.parametrize('kind, text, message', [
    (common.positive_float, 'x', "not a number: 'x'"),
    (common.positive_float, 'inf', "must be a finite number > 0, got 'inf'"),
    (common.count, '1.5', "not an integer: '1.5'"),
    (common.non_negative_int, '-1', "must be >= 0, got '-1'"),
    (common.float_within(0.01, 1000.0), '0', "must be within 0.01 .. 1000, got '0'"),
])
def test_argument_types_refuse_with_a_reason(kind, text, message):
    with pytest.raises(argparse.ArgumentTypeError, match=message.replace('.', r'\.')):
        kind(text)


def test_run_command_maps_exceptions_to_one_line_and_a_status(capsys):
    failures = ((ValueError, 2, common.error_line()),
                (OSError, 3, common.error_line(common.os_error_text)))
    assert common.run_command('tool', lambda: 0, failures) == 0

    def bad():
        raise ValueError('two\nlines')
    assert common.run_command('tool', bad, failures) == 2
    assert capsys.readouterr().err == 'tool: error: two lines\n'

    def missing():
        raise FileNotFoundError(2, 'No such file or directory', '/x')
    assert common.run_command('tool', missing, failures) == 3
    assert capsys.readouterr().err == 'tool: error: /x: No such file or directory\n'

    def interrupted():
        raise KeyboardInterrupt
    assert common.run_command('tool', interrupted, failures) == common.EXIT_INTERRUPTED
    assert capsys.readouterr().err == 'tool: interrupted\n'
    with pytest.raises(KeyError):
        common.run_command('tool', lambda: {}['k'], failures)   # not listed: propagates
