"""
The package through the real ROS 2 command line (run, launch, param, lifecycle).

``ros2 run``, ``ros2 launch``, ``ros2 param`` and ``ros2 lifecycle`` are the Jazzy tools;
``make test`` installs them from ``../shared/ros2-tools``.

Skipped, with the reason, where the tools are not installed. Each test runs on its own
``ROS_DOMAIN_ID`` with discovery on localhost, without the ``ros2`` daemon; ``ros2 launch`` is
stopped with SIGINT and waited for, as a user's Ctrl-C does. Every ``ros2`` command of the
README is in ``README_COMMANDS`` and run here (``test_every_ros2_command_of_the_readme_is_run``
keeps the two in step).
"""

import json
import os
from pathlib import Path
import re
import shlex
import shutil
import signal
import subprocess
import time

from dds_domain import claim_domain
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import pytest
from ros_helpers import goal_msg, odom_msg

ROOT = Path(__file__).resolve().parents[1]
ROS2 = shutil.which('ros2')
REASON = ('the ROS 2 command line (ros2, launch, launch_ros) is not installed: `make test` '
          'installs it from ../shared/ros2-tools when that folder exists')
try:
    import launch_ros  # noqa: F401
    HAVE_LAUNCH = True
except ImportError:
    HAVE_LAUNCH = False

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(ROS2 is None or not HAVE_LAUNCH, reason=REASON)]

SPIN = ['--no-daemon', '--spin-time']
"""Options of the ``ros2 lifecycle``/``ros2 param`` calls: no daemon, time to discover (the
value is added per try: ``SPIN_TIMES``)."""

SPIN_TIMES = ('2', '3', '3')
"""Discovery time of each try [s]: short first, longer while the node is "not found"."""

README_COMMANDS = {
    'run': 'ros2 run deepc_avoidance guidance_node',
    'run_params': 'ros2 run deepc_avoidance guidance_node --ros-args --params-file '
                  '$(ros2 pkg prefix deepc_avoidance)/share/deepc_avoidance/config/'
                  'guidance.yaml',
    'prefix': 'ros2 pkg prefix deepc_avoidance',
    'param_set': 'ros2 param set /guidance_node rate_hz 1000.0',
    'param_get': 'ros2 param get /guidance_node rate_hz',
    'run_managed': 'ros2 run deepc_avoidance guidance_node --ros-args -p autostart:=false',
    'lc_get': 'ros2 lifecycle get /guidance_node',
    'lc_configure': 'ros2 lifecycle set /guidance_node configure',
    'lc_activate': 'ros2 lifecycle set /guidance_node activate',
    'lc_deactivate': 'ros2 lifecycle set /guidance_node deactivate',
    'lc_cleanup': 'ros2 lifecycle set /guidance_node cleanup',
    'lc_shutdown': 'ros2 lifecycle set /guidance_node shutdown',
    'sim_run': 'ros2 run deepc_avoidance sim_vehicle --ros-args -p scenario:=$(ros2 pkg prefix '
               'deepc_avoidance)/share/deepc_avoidance/config/scenarios/single_circle.yaml',
    'launch_guidance': 'ros2 launch deepc_avoidance guidance.launch.py namespace:=auv1 '
                       'use_sim_time:=false',
    'launch_sim': 'ros2 launch deepc_avoidance sim.launch.py scenario:=single_circle '
                  'namespace:=auv2 real_time_factor:=20.0',
    'launch_respawn': 'ros2 launch deepc_avoidance sim.launch.py scenario:=single_circle '
                      'namespace:=auv3 real_time_factor:=5.0 respawn:=true',
}
"""The ``ros2`` commands of the README, exactly as written there."""


def env_for(domain_id: int) -> dict:
    """Return the environment of the tools: own domain, localhost discovery, unbuffered."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    return env


def argv(key: str, *extra: str, env: dict = None) -> list:
    """Return the README command ``key`` as an argument list (``$(...)`` evaluated)."""
    text = README_COMMANDS[key]
    for inner in re.findall(r'\$\(([^)]*)\)', text):
        out = subprocess.run(shlex.split(inner), env=env, capture_output=True, text=True,
                             timeout=30, check=True).stdout.strip()
        text = text.replace(f'$({inner})', out)
    return shlex.split(text) + list(extra)


def ros2(key: str, env: dict, *extra: str, options=SPIN) -> str:
    """Run a short ``ros2`` command (tried again while discovery has not found the node)."""
    words = argv(key, env=env)
    tries = SPIN_TIMES if options is SPIN else (None,)
    for spin_time in tries:
        opts = list(options) + ([spin_time] if spin_time is not None else [])
        command = words[:3] + opts + words[3:] + list(extra)
        done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=60)
        out = done.stdout + done.stderr
        if 'Node not found' not in out:
            break
    return out


class Listener:
    """A test node in its own rclpy Context: publishes inputs, records what arrives."""

    def __init__(self, domain_id: int, namespace: str = '') -> None:
        """Create the node (topics under ``namespace``)."""
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f'tools_test_{domain_id}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        prefix = f'/{namespace}/' if namespace else '/'
        self.prefix = prefix
        self.pub_odom = self.node.create_publisher(Odometry, prefix + 'odom', reliable)
        self.pub_goal = self.node.create_publisher(PoseStamped, prefix + 'goal_pose', reliable)
        self.course = []
        self.odom = []
        self.node.create_subscription(Float64, prefix + 'guidance/course',
                                      lambda m: self.course.append(m.data), reliable)
        self.node.create_subscription(Odometry, prefix + 'odom',
                                      lambda m: self.odom.append(m), reliable)

    def spin(self, duration_s: float, until=None, drive: bool = False) -> bool:
        """Spin (publishing odom and a goal at 10 Hz with ``drive``); True once ``until``."""
        end = time.monotonic() + duration_s
        next_pub = 0.0
        while time.monotonic() < end:
            if drive and time.monotonic() >= next_pub:
                next_pub = time.monotonic() + 0.1
                self.pub_odom.publish(odom_msg(time.time(), 0.0, 0.0, 0.0, 2.0))
                self.pub_goal.publish(goal_msg(time.time(), 300.0, 400.0))
            self.executor.spin_once(timeout_sec=0.02)
            if until is not None and until():
                return True
        return until is None

    def nodes(self) -> set:
        """Return the (namespace, name) pairs of the nodes seen on the domain."""
        return {(ns, name) for name, ns in self.node.get_node_names_and_namespaces()}

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def start(key: str, env: dict, *extra: str) -> subprocess.Popen:
    """Start a long-running README command (its own process group, output captured)."""
    return subprocess.Popen(argv(key, *extra, env=env), env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def stop(proc: subprocess.Popen, timeout_s: float = 20.0):
    """SIGINT (Ctrl-C) to the process group, wait; return (exit code, output)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        return None, out
    return proc.returncode, out


def test_ros2_run_gives_a_working_node_and_ros2_param_set_refuses_out_of_range():
    domain_id = claim_domain()
    env = env_for(domain_id)
    assert Path(ros2('prefix', env, options=()).strip(), 'share', 'deepc_avoidance').is_dir()
    proc = start('run_params', env)
    listener = Listener(domain_id)
    try:
        assert listener.spin(30.0, until=lambda: listener.course, drive=True), 'no setpoint'
        out = ros2('param_set', env)
        assert 'Setting parameter failed' in out and 'out of range' in out, out
        out = ros2('param_get', env)
        assert '10.0' in out, out
        assert 'active [3]' in ros2('lc_get', env)           # autostart: configured, active
    finally:
        listener.close()
        code, out = stop(proc)
    assert code == 0, out


def test_ros2_lifecycle_set_and_get_through_every_transition():
    domain_id = claim_domain()
    env = env_for(domain_id)
    proc = start('run_managed', env)
    try:
        assert 'unconfigured [1]' in ros2('lc_get', env)
        for key, state in (('lc_configure', None), ('lc_activate', 'active [3]'),
                           ('lc_deactivate', None), ('lc_cleanup', 'unconfigured [1]')):
            out = ros2(key, env)
            assert 'Transitioning successful' in out, (key, out)
            if state is not None:                # (every get costs seconds of discovery)
                assert state in ros2('lc_get', env), key
        out = ros2('lc_shutdown', env)
        assert 'Transitioning successful' in out, out
        proc.wait(timeout=20.0)                  # finalized: guidance_node exits by itself
    finally:
        code, out = stop(proc)
    assert code == 0, out
    for state in ('inactive', 'active', 'unconfigured', 'shut down'):
        assert f'lifecycle: {state}' in out, out


def test_ros2_run_sim_vehicle_starts_once_a_plain_ros2_run_guidance_node_is_up():
    domain_id = claim_domain()
    env = env_for(domain_id)
    guidance = start('run', env)             # autostart: configured and active by itself
    # (wall-clock guidance: no /clock subscriber to wait for, wait_for_subscribers 0)
    sim = start('sim_run', env, '-p', 'wait_for_guidance:=60.0', '-p', 'wait_for_subscribers:=0')
    listener = Listener(domain_id)
    try:
        # sim_vehicle runs (odometry flows) only once guidance_node subscribes goal_pose and
        # publishes guidance/turn_rate, i.e. once it is configured
        assert listener.spin(45.0, until=lambda: len(listener.odom) >= 5), 'no odom'
        assert listener.odom[-1].header.frame_id == 'map'
        # node names come through the graph (ros_discovery_info), which can lag the data the
        # listener already takes (CI once saw 5 odometry messages and only its own name)
        assert listener.spin(20.0, until=lambda: ('/', 'guidance_node') in listener.nodes()), \
            listener.nodes()
    finally:
        listener.close()
        sim_code, sim_out = stop(sim)
        code, out = stop(guidance)
    assert sim_code is not None and 'scenario single_circle' in sim_out, sim_out
    assert 'no guidance found' not in sim_out, sim_out
    assert code == 0 and 'lifecycle: active' in out, out


def test_ros2_launch_guidance_in_a_namespace():
    domain_id = claim_domain()
    env = env_for(domain_id)
    proc = start('launch_guidance', env)
    listener = Listener(domain_id, namespace='auv1')
    try:
        assert listener.spin(40.0, until=lambda: listener.course, drive=True), 'no setpoint'
        assert ('/auv1', 'guidance_node') in listener.nodes()
    finally:
        listener.close()
        code, out = stop(proc)
    assert code == 0, out


def test_ros2_launch_sim_reaches_the_goal_on_sim_time(tmp_path):
    domain_id = claim_domain()
    env = env_for(domain_id)
    summary = tmp_path / 'summary.json'
    listener = Listener(domain_id, namespace='auv2')
    proc = start('launch_sim', env, f'summary:={summary}')
    try:
        ended = listener.spin(90.0, until=lambda: proc.poll() is not None)
        code, out = stop(proc)
    finally:
        listener.close()
    assert ended and code == 0, out
    row = json.loads(summary.read_text())
    assert row['reached'] is True and row['collision'] is False, row
    assert row['scenario'] == 'single_circle' and row['time_to_goal'] <= 260.0
    assert len(listener.course) > 100                      # setpoints under /auv2/guidance
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in listener.odom]
    assert stamps and max(stamps) < 300.0                  # simulated time, not wall time
    assert 'sim_vehicle finished: shutting down' in out


def _guidance_pids(group: int) -> list:
    """Return the pids of the guidance_node processes in process group ``group``."""
    pids = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if os.getpgid(int(entry.name)) != group:
                continue
            cmdline = (entry / 'cmdline').read_bytes().split(b'\0')
        except (OSError, ProcessLookupError):
            continue
        if any(part.endswith(b'/guidance_node') for part in cmdline[:2]):
            pids.append(int(entry.name))
    return pids


def test_sigkilled_guidance_node_is_respawned_and_steers_to_the_goal(tmp_path):
    domain_id = claim_domain()
    env = env_for(domain_id)
    summary = tmp_path / 'summary.json'
    listener = Listener(domain_id, namespace='auv3')
    proc = start('launch_respawn', env, f'summary:={summary}')
    stamps = []
    listener.node.create_subscription(
        __import__('std_msgs.msg', fromlist=['Float64']).Float64, '/auv3/guidance/turn_rate',
        lambda m: stamps.append(time.monotonic()), 10)
    try:
        assert listener.spin(60.0, until=lambda: len(stamps) >= 50), 'no setpoints'
        (old,) = _guidance_pids(proc.pid)
        os.kill(old, signal.SIGKILL)                           # mid-run, no goodbye
        killed = time.monotonic()
        restarted = None
        while time.monotonic() < killed + 20.0 and restarted is None:
            listener.spin(0.05)
            if [p for p in _guidance_pids(proc.pid) if p != old]:
                restarted = time.monotonic()
        assert restarted is not None, 'guidance_node was not respawned'
        assert listener.spin(20.0, until=lambda: stamps[-1] > restarted), 'no setpoint after'
        first_after = min(t for t in stamps if t > restarted)
        ended = listener.spin(120.0, until=lambda: proc.poll() is not None)
        code, out = stop(proc)
    finally:
        listener.close()
    assert ended and code == 0, out
    assert 'process has died' in out, out
    # setpoints again within a few seconds of the restart (the target is 2 s; a loaded
    # machine needs seconds to import rclpy and discover)
    assert first_after - restarted < 6.0, (first_after - restarted)
    print(f'respawn: restarted {restarted - killed:.2f} s after SIGKILL, first setpoint '
          f'{first_after - restarted:.2f} s after the restart')
    row = json.loads(summary.read_text())
    assert row['reached'] is True and row['collision'] is False, row


def test_every_ros2_command_of_the_readme_is_run():
    text = (ROOT / 'README.md').read_text(encoding='utf-8').replace('\\\n', ' ')
    written = set()
    for line in text.splitlines():
        line = ' '.join(line.split())
        if line.startswith('ros2 '):
            written.add(line)
    assert written <= set(README_COMMANDS.values()), written - set(README_COMMANDS.values())
    flat = ' '.join(text.split())
    for command in README_COMMANDS.values():
        assert command in flat, command           # the list names only what the README says
