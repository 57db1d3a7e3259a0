"""Tests of deepc_avoidance.replay.compare: node-like recordings pass, perturbed ones fail."""

from types import SimpleNamespace as NS

from deepc_avoidance import bag as B
from deepc_avoidance import replay as R
from deepc_avoidance.cli import replay as C
from deepc_avoidance.replay.compare import _recorded_on_the_stamps_clock
from deepc_avoidance.replay.inputs import stamp_of
from deepc_avoidance.session import SessionParams
from deepc_avoidance.types import GuidanceParams
from replay_helpers import node_like_recording, params_file, run_cli, straight_run, write_bag


def test_compare_passes_on_a_node_like_recording_and_a_perturbed_parameter_fails(
        tmp_path, capsys):
    params = SessionParams(guidance=GuidanceParams(method='geometric_2005', vehicle_length_m=4.0,
                                                   max_turn_rate_radps=0.15))
    bag = write_bag(tmp_path / 'rec', node_like_recording(params))
    good = params_file(tmp_path / 'good.yaml', '/**', method='geometric_2005',
                       vehicle_length=4.0, max_turn_rate=0.15)
    rc, out, err = run_cli(capsys, bag, '--params', good, '--compare', '--tolerance', '1e-12')
    assert rc == C.EXIT_OK, out + err
    assert 'compare PASSED' in out and 'NO replayed setpoint' not in out
    assert 'skipped' not in out and 'FEWER THAN HALF' not in out
    assert 'BEYOND' not in out
    # The replay is the node's step for the same odometry sample: equal to the last bit.
    with B.BagReader(bag) as reader:
        cmp_params = R.session_params(R.parameters_from_yaml(str(good)))
        cmp = R.compare(reader, cmp_params)
    assert cmp.recorded == cmp.matched > 250 and cmp.unmatched == 0 and not cmp.missing
    assert cmp.reordered > 0  # scans stamped after the sample the node used were needed
    with B.BagReader(bag) as reader:  # without that window the same bag does not compare
        assert not R.compare(reader, cmp_params, window_s=0.0).passed
    assert all(d.value == 0.0 for d in cmp.worst.values())
    assert set(cmp.worst) == {'course', 'turn_rate', 'gradient', 'cmd_vel'}

    bad = params_file(tmp_path / 'bad.yaml', 'guidance_node', method='geometric_2005',
                      vehicle_length=4.0, max_turn_rate=0.15, safety_factor=3.0)
    rc, out, err = run_cli(capsys, bag, '--params', bad, '--compare')
    assert rc == C.EXIT_COMPARE_FAILED
    assert 'compare FAILED' in out and 'BEYOND TOLERANCE' in out
    # --method overrides the file: a different method fails too.
    rc, out, _ = run_cli(capsys, bag, '--params', good, '--method', 'geometric', '--compare')
    assert rc == C.EXIT_COMPARE_FAILED


def test_compare_on_wall_clock_stamps_of_a_vehicle(tmp_path):
    """Epoch stamps (~1.7e9 s): float seconds in the node lose nanoseconds, alignment holds."""
    params = SessionParams()
    bag = write_bag(tmp_path / 'rec', node_like_recording(params, duration_s=8.0,
                                                          t0_ns=1_765_432_101_234_567_891))
    with B.BagReader(bag) as reader:
        cmp = R.compare(reader, params)
        result = R.replay(reader, params)
    assert cmp.passed and cmp.matched == cmp.recorded > 70 and cmp.unmatched == 0
    assert len(result.steps) > 70 and result.states == {'ok': result.ticks}


def test_compare_without_recorded_outputs_is_an_error(tmp_path, capsys):
    bag = write_bag(tmp_path / 'in', straight_run(n=10))
    rc, out, err = run_cli(capsys, bag, '--compare')
    assert rc == C.EXIT_ERROR and 'no recorded guidance/gradient' in err
    assert len(err.strip().splitlines()) == 1


def test_an_obstacle_list_is_placed_at_its_newest_marker():
    # sonar_obstacles re-sends a track out of view with the stamp of its latest hit (40 s)
    # next to this scan's track (100 s): the list is news of 100 s, not of 40 s
    def marker(sec):
        return NS(header=NS(stamp=NS(sec=sec, nanosec=0)))

    def message(*secs):
        return B.BagMessage('obstacles', '/obstacles', 'visualization_msgs/msg/MarkerArray',
                            123, b'', NS(markers=[marker(s) for s in secs]))

    assert stamp_of(message(40, 100)) == 100 * 10**9
    assert stamp_of(message(100, 40)) == 100 * 10**9
    assert stamp_of(message()) == 123           # no marker: its log time
    assert stamp_of(message(0)) == 123          # unstamped: its log time


def test_log_times_count_for_obstacle_lists_only_on_the_stamps_clock():
    def odom(stamp_ns, log_ns):
        return (stamp_ns, 0, B.BagMessage('odom', '/odom', 'nav_msgs/msg/Odometry', log_ns,
                                          b'', None))

    sim = [odom(k * 50_000_000, k * 50_000_000) for k in range(20)]          # closed_loop
    wall = [odom(k * 50_000_000, 1_700_000_000 * 10**9 + k * 50_000_000) for k in range(20)]
    assert _recorded_on_the_stamps_clock(sim)
    assert not _recorded_on_the_stamps_clock(wall)      # a recorder on another clock
    assert not _recorded_on_the_stamps_clock([])
