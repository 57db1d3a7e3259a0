"""Tests of the replay command (cli/replay.py): errors, exit statuses, the shipped bags."""

import json
import math

from deepc_avoidance import bag as B
from deepc_avoidance import replay as R
from deepc_avoidance.cli import replay as C
from deepc_avoidance.types import wrap_angle
import pytest
from replay_helpers import (bag_messages, error_cases, params_file, run_cli, shipped_bags,
                            straight_run, write_bag)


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


def _bag_cases():
    # (strong_cross_current: its courses are drift-corrected, up to asin(0.9) off the gradient
    # direction, and are paired and compared like the others since pairing allows for it.)
    for bag in shipped_bags():
        yield pytest.param(bag, id=bag.name)


@pytest.mark.parametrize('bag', list(_bag_cases()))
def test_shipped_bag_reproduces_every_recorded_setpoint_exactly(bag, tmp_path, capsys):
    """bags/README.md: every recorded setpoint compared, reproduced to the last bits."""
    params = bag.parent / f'{bag.name}.params.yaml'
    summary = tmp_path / 'summary.json'
    argv = [bag, '--compare', '--no-progress', '--summary', summary] + (
        ['--params', params] if params.is_file() else [])
    rc, out, err = run_cli(capsys, *argv)
    assert rc == C.EXIT_OK, out + err
    assert 'compare PASSED' in out
    gradients = sum(1 for topic, _, _ in bag_messages(bag)
                    if topic.endswith('guidance/gradient'))
    assert gradients > 1000                     # a real flight, not a stub
    cmp = json.loads(summary.read_text())['compare']
    # Every recorded setpoint compared (the pass rule itself accepts half), none skipped.
    assert (cmp['recorded'], cmp['matched']) == (gradients, gradients)
    assert (cmp['unmatched'], cmp['before_inputs'], cmp['missing']) == (0, 0, {})
    for channel in ('course', 'turn_rate', 'gradient', 'cmd_vel'):
        worst = cmp['worst'][channel]
        assert worst['count'] == gradients, channel
        # The same inputs in the same order: course and gradient bit-identical; the rates
        # of code revised since the bags were recorded differ in the last bits (measured
        # 6.7e-16 rad/s): 1e-15, nine orders below the verdict's default tolerance 1e-6.
        assert worst['deviation'] <= 1e-15, (channel, worst)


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


def test_input_topic_flags_pick_inputs_the_suffix_rule_cannot_find(tmp_path, capsys):
    """--obstacles-topic, --current-topic, --goal-topic: inputs under other names are used."""
    from deepc_avoidance import bag as B
    renamed = {'/goal_pose': '/mission/target', '/obstacles': '/sonar/list',
               '/current': '/ocean/flow'}
    records = [(renamed.get(t, t), m, log) for t, m, log in straight_run(
        goal=(300.0, 0.0), obstacles=[{'id': 1, 'x': 100.0, 'y': 0.0, 'radius': 10.0}], n=1200)]
    records.append(('/ocean/flow', B.twist_stamped_msg(0, 'map', 1.0, 0.0), 20))
    bag = write_bag(tmp_path / 'in', records)
    flags = ['--goal-topic', '/mission/target', '--obstacles-topic', '/sonar/list']
    docs = {}
    for name, extra in (('without', []), ('goal_obstacles', flags),
                        ('all', flags + ['--current-topic', '/ocean/flow'])):
        summary = tmp_path / f'{name}.json'
        rc, out, err = run_cli(capsys, bag, '--summary', summary, '--no-progress', *extra)
        assert rc == C.EXIT_OK, (name, out, err)
        docs[name] = json.loads(summary.read_text())
    # Without the flags the bag has no goal (nothing ends in goal_pose): no setpoint at all.
    assert docs['without']['setpoints'] == 0
    # With them: the goal 300 m east and the rock on the track are used ...
    with_inputs = docs['goal_obstacles']
    assert with_inputs['setpoints'] > 50
    assert with_inputs['distance_to_goal_end_m'] == pytest.approx(300.0 - 2.0 * 1199 * 0.05,
                                                                  abs=1.0)
    assert with_inputs['min_clearance'] == pytest.approx(-10.0, abs=0.2)   # runs through it
    assert with_inputs['sector_occupancy']['1'] > 0.0
    # ... and the current, 1 m/s east (v_res = -v_current: the zone stretches west, toward
    # the vehicle), reaches the zone sooner: more time inside it than without the current.
    assert docs['all']['time_inside_safety_zone_s'] > with_inputs['time_inside_safety_zone_s']


def test_window_flag_sets_the_arrival_order_window_of_compare(tmp_path, capsys):
    from deepc_avoidance.session import SessionParams
    from deepc_avoidance.types import GuidanceParams
    from replay_helpers import node_like_recording
    params = SessionParams(guidance=GuidanceParams(method='geometric_2005'))
    bag = write_bag(tmp_path / 'rec', node_like_recording(params))
    good = params_file(tmp_path / 'good.yaml', '/**', method='geometric_2005')
    for window_s, code in (('0.1', C.EXIT_OK), ('0', C.EXIT_COMPARE_FAILED)):
        summary = tmp_path / f'w{window_s}.json'
        rc, out, err = run_cli(capsys, bag, '--params', good, '--compare', '--window',
                               window_s, '--summary', summary, '--no-progress')
        assert rc == code, (window_s, out, err)
        cmp = json.loads(summary.read_text())['compare']
        assert cmp['window_s'] == float(window_s)
        # the node received scans stamped after the odometry sample it used: with no window
        # those setpoints are not reproduced
        assert (cmp['reordered'] > 0) == (window_s != '0')
