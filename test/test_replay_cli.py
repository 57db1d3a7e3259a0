"""Tests of the replay command (cli/replay.py): errors, exit statuses, the shipped bags."""

import math

from deepc_avoidance import bag as B
from deepc_avoidance import replay as R
from deepc_avoidance.cli import replay as C
from deepc_avoidance.types import wrap_angle
import pytest
from replay_helpers import (error_cases, params_file, run_cli, shipped_bags, straight_run,
                            write_bag)


def test_bad_bags_give_one_clear_line_and_leave_no_output(tmp_path, capsys):
    work = tmp_path / 'bags'
    work.mkdir()
    outdir = tmp_path / 'results'
    outdir.mkdir()
    for bag, reason in error_cases(work):
        rc, out, err = run_cli(capsys, bag, '--out', outdir / 'bag', '--summary',
                               outdir / 's.json', '--plot', outdir / 'p.png', '--compare')
        assert rc == C.EXIT_ERROR, (bag, out, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('replay: error: ') and reason in lines[0]
        assert list(outdir.iterdir()) == [], bag  # nothing half-written, no temporary files


def test_existing_out_dir_and_bad_flags_are_refused(tmp_path, capsys):
    bag = write_bag(tmp_path / 'in', straight_run(n=10))
    (tmp_path / 'taken').mkdir()
    rc, _, err = run_cli(capsys, bag, '--out', tmp_path / 'taken')
    assert rc == C.EXIT_ERROR and 'exists already' in err
    rc, _, err = run_cli(capsys, bag, '--tolerance', 'nan')
    assert rc == C.EXIT_ERROR and '--tolerance' in err
    rc, _, err = run_cli(capsys, bag, '--with-inputs')
    assert rc == C.EXIT_ERROR and 'needs --out' in err
    rc, _, err = run_cli(capsys, bag, '--method', 'magic')
    assert rc == C.EXIT_ERROR and len(err.strip().splitlines()) == 1
    rc, out, _ = run_cli(capsys, '--help')
    assert rc == 0 and '--compare' in out and '--odom-topic' in out


def test_at_least_three_bags_are_shipped_and_small():
    bags = shipped_bags()
    assert len(bags) >= 3, f'bags/ holds {len(bags)} bags'
    size = sum(f.stat().st_size for b in bags for f in b.rglob('*') if f.is_file())
    assert size < 10 * 1024 * 1024


@pytest.mark.parametrize('bag', shipped_bags(), ids=lambda p: p.name)
def test_shipped_bag_replays_within_tolerance_with_compare(bag, capsys):
    params = bag.parent / f'{bag.name}.params.yaml'
    argv = [bag, '--compare', '--no-progress'] + (['--params', params] if params.is_file()
                                                  else [])
    rc, out, err = run_cli(capsys, *argv)
    assert rc == C.EXIT_OK, out + err
    assert 'compare PASSED' in out


@pytest.mark.parametrize('bag', shipped_bags(), ids=lambda p: p.name)
def test_shipped_bag_reproduces_every_recorded_setpoint(bag):
    # every recorded guidance tick is replayed on its own odometry sample (none skipped, none
    # missing) and gives the recorded setpoint to within 1e-6 rad, rad/s on every channel
    params = R.session_params(R.parameters_from_yaml(str(bag.parent / f'{bag.name}.params.yaml')))
    with B.BagReader(bag) as reader:
        result = R.compare(reader, params)
    assert result.recorded > 1000
    assert result.matched == result.recorded, result.describe()
    assert not result.unmatched and not result.before_inputs and not result.missing
    assert set(result.worst) == {'course', 'turn_rate', 'gradient', 'cmd_vel'}
    for name, worst in result.worst.items():
        assert worst.count == result.recorded and worst.value <= 1e-6, (name, worst)


def test_a_shipped_bag_was_recorded_with_raw_scans():
    # closed_loop --sensor scan: the raw sonar/scan is in the bag and the obstacle list the
    # guidance consumed is the tracks of sonar_obstacles (ns 'sonar'), which the replay feeds
    scanned = [bag for bag in shipped_bags()
               if '/sonar/scan' in (bag / 'metadata.yaml').read_text(encoding='utf-8')]
    # a forward-looking multibeam (one 256-beam scan per ping) and a mechanically scanning
    # sonar (one beam at a time, 4 s per sweep: its lists are stamped seconds before they
    # are sent)
    assert [bag.name for bag in scanned] == ['scan_crossing_mover', 'scan_scanning_sonar']
    for bag in scanned:
        with B.BagReader(bag) as reader:
            namespaces = {m.ns for message in reader.messages(['obstacles'])
                          for m in message.msg.markers}
        assert namespaces == {'sonar'}


@pytest.mark.parametrize('bag', shipped_bags()[:1], ids=lambda p: p.name)
def test_shipped_bag_fails_compare_with_a_perturbed_safety_factor(bag, tmp_path, capsys):
    params = bag.parent / f'{bag.name}.params.yaml'
    values = R.parameters_from_yaml(str(params)) if params.is_file() else {}
    values['safety_factor'] = float(values.get('safety_factor', 2.0)) + 1.0
    perturbed = params_file(tmp_path / 'p.yaml', 'guidance_node', **values)
    rc, out, err = run_cli(capsys, bag, '--params', perturbed, '--compare', '--no-progress')
    assert rc == C.EXIT_COMPARE_FAILED, out + err
    assert 'BEYOND TOLERANCE' in out


def test_angle_helpers_are_wrapped():
    assert wrap_angle(3.0 * math.pi) == pytest.approx(math.pi)
