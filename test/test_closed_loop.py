"""
Closed loop over DDS: guidance_node and sim_vehicle as two processes (closed_loop command).

Each run gets its own ROS_DOMAIN_ID (30-49) and localhost-only discovery, runs at a high
real-time factor and must reach the goal without collision, with every published turn-rate
setpoint within the vehicle's limit; the recorded bag must be readable by rosbags and mcap.
"""

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip('rclpy')

from deepc_avoidance.sim.scenario import load_scenario  # noqa: E402, I100

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SCENARIOS = os.path.join(ROOT, 'config', 'scenarios')
RTF = 25.0


def _env(domain_id):
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return env


def _closed_loop(args, domain_id, timeout_s=120.0):
    return subprocess.run([sys.executable, '-m', 'deepc_avoidance.cli.closed_loop'] + args,
                          cwd=ROOT, env=_env(domain_id), capture_output=True, text=True,
                          timeout=timeout_s)


def _bag_turn_rates(bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    from pathlib import Path
    values, topics = [], set()
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        topics = {c.topic for c in reader.connections}
        conns = [c for c in reader.connections if c.topic == '/guidance/turn_rate']
        for conn, _, raw in reader.messages(connections=conns):
            values.append(reader.deserialize(raw, conn.msgtype).data)
    return values, topics


def _mcap_count(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    (name,) = [n for n in os.listdir(bag) if n.endswith('.mcap')]
    with open(os.path.join(bag, name), 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return sum(1 for _ in reader.iter_decoded_messages(topics=['/odom']))


@pytest.mark.parametrize('name, domain_id', [
    ('single_circle', 41), ('crossing_mover', 42), ('two_overlapping', 43),
    ('strong_cross_current', 44)])
def test_closed_loop_over_dds_reaches_goal_without_collision(tmp_path, name, domain_id):
    scenario = load_scenario(os.path.join(SCENARIOS, name + '.yaml'))
    bag = tmp_path / 'bag'
    summary = tmp_path / 'summary.json'
    proc = _closed_loop(['--scenario', os.path.join(SCENARIOS, name + '.yaml'),
                         '--record', str(bag), '--summary', str(summary),
                         '--real-time-factor', str(RTF)], domain_id)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert name in proc.stdout and 'reached=True' in proc.stdout
    row = json.loads(summary.read_text())
    for key in ('scenario', 'method', 'reached', 'collision', 'min_clearance', 'path_length',
                'max_abs_turn_rate', 'mean_abs_turn_rate', 'time_to_goal', 'steps',
                'mean_step_us', 'p99_step_us'):
        assert key in row
    assert row['scenario'] == name and row['method'] == 'geometric'
    assert row['reached'] and not row['collision']
    assert row['min_clearance'] > scenario.vehicle.length / 2.0
    assert row['time_to_goal'] <= scenario.max_time
    limit = scenario.vehicle.max_turn_rate
    assert 0.0 <= row['max_abs_turn_rate'] <= limit + 1e-12
    # the bag: every contract topic, every published turn rate within the limit
    rates, topics = _bag_turn_rates(str(bag))
    assert len(rates) > 50
    assert max(abs(r) for r in rates) <= limit + 1e-12
    assert {'/odom', '/obstacles', '/current', '/goal_pose', '/clock', '/sim/truth',
            '/guidance/course', '/guidance/turn_rate', '/guidance/gradient',
            '/guidance/cmd_vel', '/diagnostics'} <= topics
    assert _mcap_count(str(bag)) > 100
    for suffix in ('_paths.png', '_turn_rate.png'):
        png = tmp_path / ('summary' + suffix)
        assert png.read_bytes()[:4] == b'\x89PNG'


def test_closed_loop_argument_errors_are_one_line(tmp_path):
    proc = _closed_loop(['--scenario', str(tmp_path / 'missing.yaml')], 45, timeout_s=30.0)
    assert proc.returncode == 2
    assert proc.stderr.strip().count('\n') == 0 and 'missing.yaml' in proc.stderr
    existing = tmp_path / 'bag'
    existing.mkdir()
    proc = _closed_loop(['--scenario', os.path.join(SCENARIOS, 'single_circle.yaml'),
                         '--record', str(existing)], 45, timeout_s=30.0)
    assert proc.returncode == 2 and 'exists' in proc.stderr
    proc = _closed_loop(['--scenario', os.path.join(SCENARIOS, 'single_circle.yaml'),
                         '--real-time-factor', 'fast'], 45, timeout_s=30.0)
    assert proc.returncode == 2 and 'real-time-factor' in proc.stderr
    proc = _closed_loop(['--help'], 45, timeout_s=30.0)
    assert proc.returncode == 0 and '--scenario' in proc.stdout


def test_sim_vehicle_refuses_a_bad_scenario_with_one_line(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('vehicle: {x: 0.0, speed: 2.0}\ngoal: {x: 1.0, y: 0.0}\n')
    proc = subprocess.run([sys.executable, '-m', 'deepc_avoidance.ros.sim_vehicle_node',
                           '--ros-args', '-p', f'scenario:={bad}'], cwd=ROOT, env=_env(46),
                          capture_output=True, text=True, timeout=30.0)
    assert proc.returncode == 2
    assert 'vehicle.speed' in proc.stderr
