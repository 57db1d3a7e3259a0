"""The soak (issue 13): its figures from samples (pure) and the command's argument errors."""

import os
import subprocess
import sys

from dds_domain import claim_domain
from deepc_avoidance.cli import soak as soak_cli
from deepc_avoidance.evaluation import soak
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_rss_growth_is_measured_after_the_warm_up_and_a_leak_shows_as_a_slope():
    hours = [0.1 * k for k in range(41)]                       # 0 .. 4 h
    # 30 MiB of start-up growth in the first half hour, then flat with 0.1 MiB of noise
    flat = [100.0 + (30.0 * min(t, 0.5) / 0.5) + (0.1 if k % 2 else 0.0)
            for k, t in enumerate(hours)]
    fig = soak.memory_figures(hours, [m * 1024.0 for m in flat], warmup_h=0.5)
    assert fig['start_mib'] == pytest.approx(100.0)
    assert fig['after_warmup_mib'] == pytest.approx(130.1)     # first sample at 0.5 h
    assert abs(fig['growth_after_warmup_mib']) <= 0.1
    assert abs(fig['slope_mib_per_h']) < 0.05
    leak = [m + 3.0 * t for m, t in zip(flat, hours)]          # + 3 MiB per hour
    fig = soak.memory_figures(hours, [m * 1024.0 for m in leak], warmup_h=0.5)
    assert fig['slope_mib_per_h'] == pytest.approx(3.0, abs=0.05)
    assert fig['growth_after_warmup_mib'] == pytest.approx(3.0 * 3.5, abs=0.2)
    assert soak.memory_figures([0.1], [1024.0], warmup_h=1.0)['growth_after_warmup_mib'] is None


def test_p99_drift_compares_the_first_and_the_last_window():
    hours = [k / 360.0 for k in range(360 * 4)]                # one sample per 10 s, 4 h
    steady = [50.0 + (k % 100) for k in range(len(hours))]     # 50 .. 149 us
    fig = soak.drift_figures(hours, steady, window_h=1.0)
    assert fig['window_h'] == 1.0
    assert fig['first']['samples'] == fig['last']['samples'] == 361
    assert abs(fig['p99_drift']) < 0.02
    slower = [us * (1.0 + 0.2 * t / 4.0) for us, t in zip(steady, hours)]
    fig = soak.drift_figures(hours, slower, window_h=1.0)
    assert 0.12 < fig['p99_drift'] < 0.2                       # last hour ~17 % slower
    short = soak.drift_figures(hours[:360], steady[:360], window_h=1.0)
    assert short['window_h'] == pytest.approx((hours[359] - hours[0]) / 3.0)
    assert soak.drift_figures([], [], 1.0)['p99_drift'] is None


def test_cycle_drift_compares_the_same_scenarios_first_and_last():
    # 3 scenarios per cycle, 4 complete cycles and a part of a fifth; scenario k takes
    # (1 + k) * 100 us, so any window of simulated time mixes them differently
    runs, us = [], []
    for r in range(14):
        runs += [r] * 50
        us += [100.0 * (1 + r % 3) + (k % 10) for k in range(50)]
    fig = soak.cycle_drift_figures(runs, us, cycle=3, runs=13)
    assert fig['cycles'] == 4
    assert fig['first']['runs'] == [0, 3] and fig['last']['runs'] == [9, 12]
    assert fig['first']['samples'] == fig['last']['samples'] == 150
    assert fig['p99_drift'] == pytest.approx(0.0)
    assert [c['runs'] for c in fig['per_cycle']] == [[0, 3], [3, 6], [6, 9], [9, 12]]
    slower = [u * (1.25 if r >= 9 else 1.0) for r, u in zip(runs, us)]
    assert soak.cycle_drift_figures(runs, slower, 3, 13)['p99_drift'] == pytest.approx(0.25)
    assert soak.cycle_drift_figures(runs, us, 3, 5)['p99_drift'] is None   # one cycle only


def test_cycle_trend_separates_a_drift_from_the_scatter_of_single_cycles():
    flat = [{'p99_us': 1000.0 + (60.0 if k % 2 else -60.0)} for k in range(24)]   # +-6 %
    fig = soak.cycle_trend(flat)
    assert fig['cycles'] == 24 and abs(fig['fitted_drift']) < 0.02
    assert fig['scatter'] == pytest.approx(0.06, rel=0.05)
    growing = [{'p99_us': 1000.0 * (1.0 + 0.2 * k / 23)} for k in range(24)]     # +20 %
    assert soak.cycle_trend(growing)['fitted_drift'] == pytest.approx(0.2)
    assert soak.cycle_trend(growing[:2])['fitted_drift'] is None


def test_proc_samples_of_this_process_and_of_a_fake_one(tmp_path):
    rss_kib, cpu_s = soak.read_proc(os.getpid())
    assert rss_kib > 1000.0 and cpu_s > 0.0
    fake = tmp_path / '4242'
    fake.mkdir()
    (fake / 'status').write_text('Name:\tx\nVmRSS:\t  2048 kB\n')
    ticks = os.sysconf('SC_CLK_TCK')
    fields = ['S'] + ['0'] * 10 + [str(3 * ticks), str(ticks)] + ['0'] * 30
    (fake / 'stat').write_text('4242 (a name) with spaces) ' + ' '.join(fields))
    assert soak.read_proc(4242, str(tmp_path)) == (2048.0, 4.0)
    assert soak.read_proc(4243, str(tmp_path)) is None


def test_cpu_and_error_figures():
    fig = soak.cpu_figures([0.0, 100.0], [10.0, 60.0], [0.0, 0.5])
    assert fig == {'cpu_percent': 50.0, 'cpu_s_per_sim_h': 100.0}
    groups = soak.error_summary([(0.1, 0.0, 'no odometry received'),
                                 (0.5, 120.0, 'odometry stale (1.20 s old)'),
                                 (0.7, 0.3, 'no odometry received')])
    assert groups[0] == {'message': 'no odometry received', 'count': 2, 'at_run_start': 2,
                         'first_h': 0.1, 'last_h': 0.7}
    assert groups[1]['at_run_start'] == 0


@pytest.mark.parametrize('args, words', [
    ([], '--hours'),
    (['--hours', '0'], '--hours'),
    (['--hours', '1', '--faults', 'drop=2'], 'faults.odom.drop'),
    (['--hours', '1', '--real-time-factor', 'fast'], '--real-time-factor'),
])
def test_bad_arguments_exit_2_with_one_line(args, words):
    proc = subprocess.run([sys.executable, '-m', 'deepc_avoidance.cli.soak'] + args, cwd=ROOT,
                          capture_output=True, text=True, timeout=60.0)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and words in proc.stderr


def test_help_and_report_lines():
    proc = subprocess.run([sys.executable, '-m', 'deepc_avoidance.cli.soak', '--help'],
                          cwd=ROOT, capture_output=True, text=True, timeout=60.0)
    assert proc.returncode == 0 and '--hours' in proc.stdout
    empty = soak.memory_figures([], [], 0.25)
    rep = {'simulated_h': 0.0, 'wall_h': 0.0, 'real_time_factor_overall': None,
           'real_time_factor_set': 40.0, 'runs': 0, 'seeds': [], 'method': 'geometric',
           'faults': None, 'reached': 0, 'collisions': 0, 'as_expected': 0, 'sync_waits': 0,
           'warmup_h': 0.25, 'nodes': {'guidance_node': dict(empty, cpu_percent=None,
                                                             cpu_s_per_sim_h=None)},
           'step_time': soak.drift_figures([], [], 1.0), 'error_diagnostics': [],
           'not_as_expected': [], 'failure': 'guidance_node exited with status 1: boom'}
    lines = soak_cli.report_lines(rep)
    assert lines[-1] == 'failure: guidance_node exited with status 1: boom'
    # a cycled soak prints the first / last cycle and the trend through every cycle
    runs = [r for r in range(12) for _ in range(50)]
    us = [100.0 * (1.0 + 0.1 * r // 3) + (k % 10) for k, r in enumerate(runs)]
    rep['step_time_by_cycle'] = soak.cycle_drift_figures(runs, us, cycle=3, runs=12)
    text = '\n'.join(soak_cli.report_lines(rep))
    assert 'guidance step time, the same 3 scenarios: first cycle p50' in text
    assert 'p99 trend over the 4 cycles (least squares)' in text, text


@pytest.mark.integration
def test_two_scenarios_back_to_back_through_one_guidance_node(tmp_path):
    """The guidance process lives through both runs; the lifecycle reset lets it fly the second."""
    pytest.importorskip('rclpy')
    import json
    report = tmp_path / 'soak.json'
    env = dict(os.environ, ROS_DOMAIN_ID=str(claim_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    proc = subprocess.run([sys.executable, '-m', 'deepc_avoidance.cli.soak', '--hours', '0.1',
                           '--warmup-hours', '0.02', '--sample-period', '0.5',
                           '--json', str(report)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300.0)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rep = json.loads(report.read_text())
    assert rep['runs'] >= 2 and rep['reached'] == rep['runs'] and rep['collisions'] == 0
    assert rep['simulated_h'] >= 0.1 and rep['failure'] is None
    guidance = rep['nodes']['guidance_node']
    assert guidance['samples'] > 5 and guidance['after_warmup_mib'] is not None
    assert rep['step_samples'] > 200 and rep['step_time']['first']['p99_us'] > 0.0
    # the second run starts at the first one's end of simulated time
    assert rep['run_rows'][1]['start_h'] == pytest.approx(rep['run_rows'][0]['duration'] / 3600)
    # the guidance is activated on the run's odometry, so a faultless soak has no ERROR at all:
    # 'no odometry received' would mean an activation before the navigation was up
    assert rep['error_diagnostics'] == [], rep['error_diagnostics']
