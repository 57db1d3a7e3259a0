"""
node_load: the load, the /proc arithmetic and a brief run of the command over DDS.

The load layouts must be what they claim (zones that stand alone / zones that overlap and
merge), the CPU share must be CPU seconds over wall seconds of the right process, and a short
run must report finite figures for both nodes, with setpoints flowing from each. No timing is
asserted: the machine is shared.
"""

import json
import math
import os
import subprocess
import sys
import time

from dds_domain import claim_domain
from deepc_avoidance.evaluation import node_load as L
from deepc_avoidance.geometry.zones import ZoneBuilder
from deepc_avoidance.params import GUIDANCE_NODE, session_params
from deepc_avoidance.types import Obstacle
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DOMAIN_ID = claim_domain()      # held for the life of the test process (dds_domain)


def _zones(layout):
    params = session_params({p.name: p.default for p in GUIDANCE_NODE}).guidance
    r = 0.5 * L.OBSTACLE_DIAMETER_M
    obstacles = tuple(Obstacle(f'load/{i}', x, y, r, r) for i, (x, y)
                      in enumerate(L.obstacle_positions(layout)))
    return ZoneBuilder().build(obstacles, L.CURRENT_XY_MPS, params)


def test_layouts_place_50_obstacles_beside_the_track():
    for layout in L.LAYOUTS:
        pts = L.obstacle_positions(layout)
        assert len(pts) == L.OBSTACLE_COUNT == len(set(pts))
        assert min(y for _, y in pts) - 0.5 * L.OBSTACLE_DIAMETER_M > 0.0   # track y = 0 free
    with pytest.raises(ValueError, match='unknown layout'):
        L.obstacle_positions('scattered')


def test_apart_zones_stand_alone_and_touching_zones_merge():
    apart = _zones('apart')
    assert len(apart) == L.OBSTACLE_COUNT and not any(z.merged for z in apart)
    touching = _zones('touching')
    merged = [z for z in touching if z.merged]
    assert merged, 'touching layout: neighbouring safety zones must overlap and merge (§2.6)'
    assert sum(len(z.member_zones) for z in merged) == L.OBSTACLE_COUNT


def test_vehicle_runs_east_at_cruise_speed_and_laps():
    lap = L.lap_length_m('touching')
    x0, _, yaw = L.vehicle_pose(10.0, 'touching')
    x1, _, _ = L.vehicle_pose(11.0, 'touching')
    assert yaw == 0.0 and x1 - x0 == pytest.approx(L.SPEED_MPS)
    assert L.vehicle_pose(lap / L.SPEED_MPS + 1.0, 'touching')[0] == pytest.approx(L.SPEED_MPS)


def test_stat_parsing_counts_fields_after_the_command_name():
    # a command name with spaces and parentheses must not shift the fields
    fields = ['S'] + [str(k) for k in range(4, 53)]
    text = '1234 (a (b) c) ' + ' '.join(fields)
    assert L.cpu_ticks_from_stat(text) == 14 + 15
    with pytest.raises(ValueError):
        L.cpu_ticks_from_stat('garbage')
    with pytest.raises(ValueError):
        L.cpu_ticks_from_stat('1 (x) S 1 2')
    assert L.rss_pages_from_statm('100 25 3 1 0 5 0\n') == 25


def test_cpu_share_is_cpu_seconds_over_wall_seconds():
    a = L.ProcSample(wall_s=10.0, cpu_s=1.0, rss_bytes=100 * 2 ** 20)
    b = L.ProcSample(wall_s=30.0, cpu_s=2.0, rss_bytes=101 * 2 ** 20)
    assert L.cpu_percent(a, b) == pytest.approx(5.0)
    f = L.process_figures([a, b])
    assert f['rss_growth_mib'] == pytest.approx(1.0) and f['rss_max_mib'] == pytest.approx(101)
    with pytest.raises(ValueError):
        L.cpu_percent(b, a)
    with pytest.raises(ValueError):
        L.process_figures([a])
    assert L.ratio(5.0, 4.0) == pytest.approx(1.25) and L.ratio(1.0, 0.0) is None


def test_read_proc_sees_this_process_burn_cpu():
    first = L.read_proc(os.getpid(), time.monotonic())
    end = time.process_time() + 0.3
    while time.process_time() < end:
        pass
    last = L.read_proc(os.getpid(), time.monotonic())
    assert last.cpu_s - first.cpu_s >= 0.2           # clock ticks: 10 ms resolution
    assert 0.0 < L.cpu_percent(first, last) <= 100.0 * os.cpu_count() + 1.0
    assert last.rss_bytes > 1 << 20
    with pytest.raises(OSError):
        L.read_proc(2 ** 22 + 1, 0.0)


def _row(layout, run, g, b):
    proc = {'cpu_percent': g, 'rss_mib': 100.0, 'rss_growth_mib': 0.1, 'setpoint_hz': 10.0}
    bare = dict(proc, cpu_percent=b)
    return {'layout': layout, 'run': run, 'guidance': proc, 'bare': bare,
            'load': {'cpu_percent': 3.0}, 'ratio': L.ratio(g, b)}


def test_summary_and_table():
    runs = [_row('touching', 1, 4.0, 4.0), _row('touching', 2, 5.0, 4.0),
            _row('touching', 3, 6.0, 4.0), _row('apart', 1, 4.0, 0.0)]
    s = L.summary(runs)
    assert s['touching']['ratio_median'] == pytest.approx(1.25)
    assert s['touching']['ratio_max'] == pytest.approx(1.5)
    assert s['apart']['ratios'] == [] and s['apart']['ratio_median'] is None
    lines = L.format_table(runs).splitlines()
    assert len(lines) == 5 and lines[0].startswith('layout') and 'n/a' in lines[4]


def _node_load(args, timeout_s=120.0):
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return subprocess.run([sys.executable, '-m', 'deepc_avoidance.cli.node_load'] + args,
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout_s)


def test_help_and_bad_arguments():
    done = _node_load(['--help'])
    assert done.returncode == 0 and '--window' in done.stdout and '--json' in done.stdout
    assert '--executor' in done.stdout and '--bare-raw' in done.stdout
    for bad in (['--window', '0'], ['--layout', 'scattered'], ['--repeat', 'x'],
                ['--executor', 'multi_threaded']):
        done = _node_load(bad)
        assert done.returncode == 2, bad
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('node_load: '), done.stderr


def test_directory_as_json_is_refused(tmp_path):
    pytest.importorskip('rclpy')
    done = _node_load(['--json', str(tmp_path), '--window', '1'])
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [f'node_load: --json {tmp_path} is a directory']


@pytest.mark.parametrize('executor, bare_raw', [('single_threaded', False), ('events', True)])
def test_brief_run_reports_finite_figures_of_both_nodes(tmp_path, executor, bare_raw):
    pytest.importorskip('rclpy')
    out = tmp_path / 'load.json'
    done = _node_load(['--layout', 'touching', '--window', '3', '--warmup', '1', '--json',
                       str(out), '--executor', executor] + ['--bare-raw'] * bare_raw)
    assert done.returncode == 0, done.stderr
    table = done.stdout.strip().splitlines()
    assert table[0].startswith('layout') and table[1].startswith('touching')
    result = json.loads(out.read_text())
    assert result['executor'] == executor               # both nodes spun in it
    assert result['bare_raw'] is bare_raw
    (row,) = result['runs']
    assert row['window_s'] >= 3.0
    for name in ('guidance', 'bare', 'load'):
        f = row[name]
        assert all(math.isfinite(f[k]) for k in ('cpu_percent', 'rss_mib', 'rss_growth_mib'))
        assert 0.0 <= f['cpu_percent'] < 100.0 * os.cpu_count()
        assert f['rss_mib'] > 10.0
    for name in ('guidance', 'bare'):          # both nodes published setpoints in the window
        assert row[name]['setpoint_hz'] > 0.0
    assert row['ratio'] is None or math.isfinite(row['ratio'])
    assert result['summary']['touching']['ratios'] == ([row['ratio']] if row['ratio'] else [])
