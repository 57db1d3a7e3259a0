"""
replay: offline, deterministic replay of a recorded bag through the guidance (no DDS).

The library is ``deepc_avoidance.replay`` (fixed-rate replay, ``--compare`` against the
recorded ``guidance/*`` topics, summary, plot, parameters files); this command parses the
arguments, calls it, writes the outputs atomically and prints the verdict.

Exit status: 0 success, 1 ``--compare`` beyond tolerance, 2 bad input (one line on stderr),
3 recovered: the bag was damaged (truncated, torn, no ``metadata.yaml``), every complete message
before the damage was replayed (and ``--compare`` passed on them); one warning line on stderr
says how many messages, which log-time span and what was lost.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Any, Dict, Iterable, List, Optional

from deepc_avoidance.bag import BagError, BagReader, BagWriter, INPUT_ROLES, ROLE_SUFFIX_TYPE
from deepc_avoidance.cli.common import (error_line, OneLineParser, os_error_text,
                                        parse_or_exit_code, progress_bar, run_command)
from deepc_avoidance.params import SessionParams
from deepc_avoidance.replay import (compare, CompareResult, DEFAULT_TOLERANCE,
                                    parameters_from_yaml, plot, replay, ReplayError,
                                    ReplayResult, session_params, summary)
from deepc_avoidance.types import METHODS

EXIT_OK = 0
EXIT_COMPARE_FAILED = 1
EXIT_ERROR = 2
EXIT_RECOVERED = 3


def _progress_bar(total: int, desc: str) -> Any:
    """Return a bar on stderr that shows itself only after 2 s of work."""
    return progress_bar(total, unit='msg', desc=desc, delay=2.0, leave=False, mininterval=0.5)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``replay``."""
    p = OneLineParser(
        prog='replay', error_format='{prog}: error: {message} (see --help)', max_chars=240,
        description='Replay a recorded bag offline (no DDS) through the guidance, '
                    'deterministically, on bag time at rate_hz.',
        epilog='Exit status: 0 success, 1 --compare beyond tolerance, 2 bad input '
               '(one line on stderr), 3 recovered: the bag is damaged (cut by a power loss, '
               'torn, no metadata.yaml) and everything before the damage was replayed '
               '(--compare on that part passed); a warning line on stderr says how many '
               'messages and which time span were recovered and what was lost. Outputs are '
               'written to temporary files and moved into '
               'place only when everything succeeded.')
    p.add_argument('bag', metavar='BAG',
                   help='rosbag2 directory (mcap or sqlite3 storage) or a bare .mcap file')
    p.add_argument('--method', choices=METHODS,
                   help='guidance method (overrides --params; default: the node default, '
                        'geometric)')
    p.add_argument('--params', metavar='FILE.yaml',
                   help='guidance_node parameters file ("guidance_node: ros__parameters:" '
                        'or "/**:")')
    p.add_argument('--out', metavar='DIR',
                   help='write the replayed guidance/* topics as a rosbag2 (mcap) directory; '
                        'DIR must not exist')
    p.add_argument('--with-inputs', action='store_true',
                   help='with --out: copy the input topics too (one file for Foxglove)')
    p.add_argument('--summary', metavar='FILE.json', help='write a JSON summary')
    p.add_argument('--plot', metavar='FILE.png', help='draw path, zones and turn rate')
    p.add_argument('--compare', action='store_true',
                   help='compare with the guidance/* topics recorded in BAG; exit 1 beyond '
                        'tolerance')
    p.add_argument('--tolerance', type=float, default=DEFAULT_TOLERANCE,
                   help='largest accepted --compare deviation: rad for course and gradient '
                        'direction, rad/s for turn_rate and cmd_vel (default %(default)g)')
    p.add_argument('--window', type=float, metavar='S',
                   help='--compare: inputs stamped up to this many seconds after the '
                        'odometry sample of a recorded output may have reached the node before '
                        'its tick (default: one guidance period)')
    for role, flag in (('odom', 'odom'), ('obstacles', 'obstacles'), ('current', 'current'),
                       ('goal', 'goal')):
        p.add_argument(f'--{flag}-topic', metavar='TOPIC', dest=f'{role}_topic',
                       help=f'{ROLE_SUFFIX_TYPE[role][1]} topic (default: the topic named '
                            f'".../{ROLE_SUFFIX_TYPE[role][0]}")')
    p.add_argument('--no-progress', action='store_true', help='never show a progress bar')
    return p


def _temp_beside(path: str, suffix: str, flag: str) -> str:
    """Create an empty temporary file in the directory of ``path``; return its name."""
    parent = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(parent, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f'.{os.path.basename(path)}.', suffix=suffix,
                                    dir=parent)
    except OSError as err:
        raise ReplayError(f'{flag} {path}: cannot write: {err.strerror or err}') from None
    os.close(fd)
    return name


def _check_output(path: Optional[str], flag: str) -> None:
    """Refuse, before any work, an output file that cannot be written where it is asked for."""
    if path is None:
        return
    if os.path.isdir(path):
        raise ReplayError(f'{flag} {path} is a directory')
    parent = os.path.dirname(os.path.abspath(path))
    while not os.path.isdir(parent):  # created at the end: check the nearest existing ancestor
        if os.path.lexists(parent) or os.path.dirname(parent) == parent:
            raise ReplayError(f'{flag} {path}: cannot write: {parent} is not a directory')
        parent = os.path.dirname(parent)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ReplayError(f'{flag} {path}: cannot write in {parent}')


def _checked(args: argparse.Namespace) -> SessionParams:
    """Refuse bad arguments before any work; return the session parameters to replay with."""
    if not math.isfinite(args.tolerance) or args.tolerance < 0.0:
        raise ReplayError(f'--tolerance must be a finite number >= 0 (got {args.tolerance})')
    if args.window is not None and not (math.isfinite(args.window) and args.window >= 0.0):
        raise ReplayError(f'--window must be a finite number >= 0 (got {args.window})')
    if args.with_inputs and not args.out:
        raise ReplayError('--with-inputs needs --out DIR')
    values = parameters_from_yaml(args.params) if args.params else {}
    if args.method:
        values['method'] = args.method
    params = session_params(values)
    if args.out and os.path.lexists(args.out):
        raise ReplayError(f'--out {args.out} exists already, not overwriting')
    _check_output(args.summary, '--summary')
    _check_output(args.plot, '--plot')
    return params


def _stage_outputs(args: argparse.Namespace, info: Dict[str, Any], result: ReplayResult,
                   params: SessionParams, temps: List[str]) -> Dict[str, str]:
    """Write the summary and the plot to temporary files; return final name -> temporary."""
    staged: Dict[str, str] = {}
    if args.summary:
        summary_tmp = _temp_beside(args.summary, '.json', '--summary')
        temps.append(summary_tmp)
        with open(summary_tmp, 'w', encoding='utf-8') as stream:
            json.dump(info, stream, indent=2, allow_nan=False)
            stream.write('\n')
        staged[args.summary] = summary_tmp
    if args.plot:
        plot_tmp = _temp_beside(args.plot, '.png', '--plot')
        temps.append(plot_tmp)
        plot(result, params, plot_tmp,
             f'replay of {Path(args.bag).name} ({params.guidance.method})')
        staged[args.plot] = plot_tmp
    return staged


def _report(info: Dict[str, Any], params: SessionParams, wall_s: float,
            cmp_result: Optional[CompareResult], recovered: bool) -> int:
    """Print the one-line result (and the comparison); return the exit status."""
    speed = info.get('speed_x')
    print(f'replay: {info["setpoints"]} setpoints in {info["ticks"]} ticks from '
          f'{info["duration_s"]:.1f} s of bag ({params.guidance.method}, '
          f'{params.rate_hz:g} Hz) in {wall_s:.2f} s'
          + (f' ({speed:.0f}x real time)' if speed else '')
          + ''.join(f'; {n} ticks {state}' for state, n in info['states'].items()
                    if state != 'ok'))
    if cmp_result is not None:
        print(cmp_result.describe())
        if not cmp_result.passed:
            return EXIT_COMPARE_FAILED
    return EXIT_RECOVERED if recovered else EXIT_OK


def run(args: argparse.Namespace) -> int:
    """Run ``replay`` on parsed arguments; return the exit status."""
    params = _checked(args)
    overrides = {role: getattr(args, f'{role}_topic') for role in INPUT_ROLES
                 if getattr(args, f'{role}_topic')}
    progress = None if args.no_progress else _progress_bar
    temps: List[str] = []
    writer: Optional[BagWriter] = None
    try:
        with BagReader(args.bag, topics=overrides) as reader:
            recovery = reader.recovery
            if recovery is not None:
                print(f'replay: warning: {recovery.describe()}', file=sys.stderr)
            wall0 = time.perf_counter()
            writer = BagWriter(args.out) if args.out else None
            result = replay(reader, params, writer=writer, with_inputs=args.with_inputs,
                            progress=progress)
            wall_s = time.perf_counter() - wall0
            cmp_result = (compare(reader, params, tolerance=args.tolerance,
                                  window_s=args.window, progress=progress)
                          if args.compare else None)
        info = summary(result, params, str(args.bag), wall_s)
        if cmp_result is not None:
            info['compare'] = cmp_result.as_dict()
        if recovery is not None:
            info['recovered'] = recovery.as_dict()
        staged = _stage_outputs(args, info, result, params, temps)
        if writer is not None:
            writer.close()
            writer = None
        for final, tmp in staged.items():
            os.replace(tmp, final)
            temps.remove(tmp)
    finally:
        if writer is not None:
            writer.abort()
        for name in temps:
            try:
                os.unlink(name)
            except OSError:
                pass
    return _report(info, params, wall_s, cmp_result, recovery is not None)


FAILURES = (
    ((BagError, ReplayError), EXIT_ERROR, error_line()),
    (OSError, EXIT_ERROR, error_line(os_error_text)),
    (Exception, EXIT_ERROR, error_line(lambda err: f'{type(err).__name__}: {err}')),
)
"""Exceptions -> exit status and the one line printed (the last one: never a traceback)."""


def main(argv: Optional[Iterable[str]] = None) -> int:
    """Entry point of ``replay``."""
    args, code = parse_or_exit_code(build_parser(), None if argv is None else list(argv))
    if args is None:
        return code
    return run_command('replay', lambda: run(args), FAILURES)


if __name__ == '__main__':
    sys.exit(main())
