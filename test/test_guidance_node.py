"""
Integration tests of the INSTALLED guidance_node over real DDS.

The node runs as a separate process (a ROS domain of its own per test class, claimed with
``dds_domain.claim_domain`` so two runs at once do not meet; localhost discovery; parameters via
``--ros-args -p``); a test node in a fresh rclpy Context publishes odom/obstacles/current/goal and
listens to every output. One node process serves all checks of a class, to keep the run short.
"""

import math
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import time

from builtin_interfaces.msg import Time
from dds_domain import claim_domain, release_domain
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from ros_helpers import current_msg, goal_msg, marker, marker_array, odom_msg
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from visualization_msgs.msg import Marker, MarkerArray

R_ZONE_M = 10.0 + 2.0 * 5.8     # rock radius 10 m + n * L (geometric_2005 keeps it exact)
ODOM_TIMEOUT_S = 0.5
PARAMS_FILE = Path(__file__).resolve().parents[1] / 'config' / 'guidance.yaml'
MAX_MARKERS = 400               # markers used per message (the node's max_markers)


def find_executable() -> Path:
    """Return the installed guidance_node (AMENT_PREFIX_PATH first, then ./install)."""
    candidates = [Path(prefix) / 'lib' / 'deepc_avoidance' / 'guidance_node'
                  for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                  if prefix]
    root = Path(__file__).resolve().parents[1]
    candidates.append(root / 'install' / 'deepc_avoidance' / 'lib' / 'deepc_avoidance' /
                      'guidance_node')
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    pytest.fail('installed guidance_node not found: run `make build` first')


def node_env(exe: Path, domain_id: int) -> dict:
    """Environment of the node process: own domain, the install's site-packages importable."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    version = f'python{sys.version_info.major}.{sys.version_info.minor}'
    site = exe.parents[2] / 'lib' / version / 'site-packages'
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(site), env.get('PYTHONPATH', '')) if p)
    return env


def yaw_of(odom_stamp) -> float:
    """Return seconds of a builtin_interfaces/Time."""
    return odom_stamp.sec + odom_stamp.nanosec * 1e-9


class Harness:
    """A guidance_node process and a test node talking to it."""

    def __init__(self, params: dict, sim_time: bool = False,
                 params_file: Path = None, configured: bool = True) -> None:
        """
        Start the node process and the test node; wait for the node's first diagnostics.

        ``configured`` False: the node starts unconfigured (``autostart:=false``), so its
        subscriptions are not waited for.
        """
        exe = find_executable()
        self.domain_id = domain_id = claim_domain()
        level = os.environ.get('GUIDANCE_TEST_LOG_LEVEL', 'warn')     # (debugging: info)
        args = [str(exe), '--ros-args', '--log-level', level]
        if params_file is not None:
            args += ['--params-file', str(params_file)]
        for name, value in params.items():
            args += ['-p', f'{name}:={value}']
        if sim_time:
            args += ['-p', 'use_sim_time:=true']
        self.proc = subprocess.Popen(args, env=node_env(exe, domain_id), stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.sim_time = sim_time
        self.sim_t = 1000.0
        self.clock_paused = sim_time       # a sim-time node starts before its /clock runs
        self.sent_stamps = set()
        self.pose = None
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f'guidance_test_{domain_id}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        # A RELIABLE odom publisher must reach the best-effort (SensorDataQoS) subscription.
        self.pub_odom = self.node.create_publisher(Odometry, 'odom', reliable)
        self.odom_publisher = self.pub_odom      # the one spin() publishes on
        self.pub_obstacles = self.node.create_publisher(MarkerArray, 'obstacles',
                                                        qos_profile_sensor_data)
        self.pub_current = self.node.create_publisher(TwistStamped, 'current',
                                                      qos_profile_sensor_data)
        self.pub_goal = self.node.create_publisher(PoseStamped, 'goal_pose', reliable)
        self.pub_clock = self.node.create_publisher(Clock, '/clock', reliable)
        self.got = {name: [] for name in ('course', 'turn_rate', 'gradient', 'cmd_vel',
                                          'markers', 'diagnostics')}
        for name, msg_type, topic in (
                ('course', Float64, 'guidance/course'),
                ('turn_rate', Float64, 'guidance/turn_rate'),
                ('gradient', Vector3Stamped, 'guidance/gradient'),
                ('cmd_vel', TwistStamped, 'guidance/cmd_vel'),
                ('markers', MarkerArray, 'guidance/markers'),
                ('diagnostics', DiagnosticArray, '/diagnostics')):
            self.node.create_subscription(
                msg_type, topic, lambda msg, n=name: self.got[n].append((time.monotonic(), msg)),
                reliable)
        publishers = (self.pub_odom, self.pub_obstacles, self.pub_current,
                      self.pub_goal) if configured else ()
        subscriptions = list(self.node.subscriptions)
        # Messages published before discovery matched are lost (volatile): wait for all.
        self.spin(15.0, until=lambda: (self.got['diagnostics'] or sim_time) and all(
            p.get_subscription_count() > 0 for p in publishers) and all(
            s.get_publisher_count() > 0 for s in subscriptions))
        if not (self.got['diagnostics'] or sim_time):
            self.close()
            pytest.fail('guidance_node did not come up: ' + self.output())

    def now_s(self) -> float:
        """Return the time the node's clock shows (sim time or wall time) [s]."""
        return self.sim_t if self.sim_time else time.time()

    def spin(self, duration_s: float, odom=None, until=None) -> None:
        """Spin for ``duration_s``, publishing odom (x, y, yaw, u) at 20 Hz if given."""
        end = time.monotonic() + duration_s
        next_pub = 0.0
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= next_pub:
                next_pub = now + 0.05
                if self.sim_time and not self.clock_paused:
                    self.sim_t += 0.05
                    self.pub_clock.publish(Clock(clock=stamp_of(self.sim_t)))
                if odom is not None:
                    msg = odom_msg(self.now_s(), *odom)
                    self.sent_stamps.add((msg.header.stamp.sec, msg.header.stamp.nanosec))
                    self.odom_publisher.publish(msg)
            self.executor.spin_once(timeout_sec=0.01)
            if until is not None and until():
                return

    def clear(self) -> None:
        """Forget the received messages."""
        for received in self.got.values():
            received.clear()

    def settle(self, odom, duration_s: float = 0.3, count: int = 4, timeout_s: float = 4.0):
        """
        Publish steady odometry; return the last (course, turn_rate, gradient, cmd_vel).

        Messages of the first ``duration_s`` (in flight, or computed before the new inputs
        arrived) are dropped; then it waits for ``count`` fresh sets (at most ``timeout_s``, so a
        loaded machine only makes it slower). Missing outputs are None.
        """
        keys = ('course', 'turn_rate', 'gradient', 'cmd_vel')
        self.pose = odom
        self.spin(duration_s, odom=odom)
        self.clear()
        self.spin(timeout_s, odom=odom,
                  until=lambda: all(len(self.got[k]) >= count for k in keys))
        return tuple(self.got[k][-1][1] if self.got[k] else None for k in keys)

    def diagnostics(self, keep_odom: bool = True):
        """Wait for the next /diagnostics status; return its level, message and values."""
        self.got['diagnostics'].clear()
        self.spin(2.0, odom=self.pose if keep_odom else None,
                  until=lambda: self.got['diagnostics'])
        status = self.got['diagnostics'][-1][1].status[0]
        return status.level[0], status.message, {kv.key: kv.value for kv in status.values}

    def set_parameters(self, **values):
        """Call /guidance_node/set_parameters; return the SetParametersResult list."""
        client = self.node.create_client(SetParameters, '/guidance_node/set_parameters')
        assert client.wait_for_service(timeout_sec=5.0)
        request = SetParameters.Request()
        for name, value in values.items():
            pv = ParameterValue()
            if isinstance(value, str):
                pv.type, pv.string_value = ParameterType.PARAMETER_STRING, value
            else:
                pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, float(value)
            request.parameters.append(ParameterMsg(name=name, value=pv))
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=5.0)
        self.node.destroy_client(client)
        return future.result().results

    def get_parameters(self, *names):
        """Call /guidance_node/get_parameters; return {name: value} (string or double)."""
        client = self.node.create_client(GetParameters, '/guidance_node/get_parameters')
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(GetParameters.Request(names=list(names)))
        self.executor.spin_until_future_complete(future, timeout_sec=5.0)
        self.node.destroy_client(client)
        values = {}
        for name, v in zip(names, future.result().values):
            values[name] = (v.string_value if v.type == ParameterType.PARAMETER_STRING
                            else v.double_value)
        return values

    def output(self) -> str:
        """Return what the node process printed (after it stopped)."""
        try:
            out, _ = self.proc.communicate(timeout=5.0)
        except subprocess.TimeoutExpired:
            return '(still running)'
        return (out or '').strip()[-2000:]

    def close(self) -> int:
        """Stop the test node and the node process (SIGINT); return its exit code."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        release_domain(self.domain_id)
        return self.proc.returncode


def _first_gap_at(received, min_gap_s: float):
    """Return the index of the first message that came at least min_gap_s after the last."""
    times = [t for t, _ in received]
    if min_gap_s <= 0.0:
        return 0 if times else None
    for k in range(1, len(times)):
        if times[k] - times[k - 1] >= min_gap_s:
            return k
    return None


def _latest(h, ns):
    """Return the latest ADD marker of namespace ``ns`` received on guidance/markers."""
    for _, msg in reversed(h.got['markers']):
        for m in msg.markers:
            if m.ns == ns and m.action == Marker.ADD:
                return m
    return None


def _offline_course(method, rock, current, pose):
    """Return the course of the pure guidance core for one rock (x, y, r) and a current."""
    from deepc_avoidance.guidance import Guidance
    from deepc_avoidance.types import GuidanceParams, Obstacle, VehicleState
    g = Guidance(GuidanceParams(method=method))
    g.set_world([Obstacle.circle('1', *rock)], current)
    x, y, yaw, u = pose
    return g.step(VehicleState(x, y, yaw, u * math.cos(yaw), u * math.sin(yaw)),
                  (300.0, 0.0)).course_rad


def stamp_of(t_s: float) -> Time:
    """Build a builtin_interfaces/Time."""
    sec = int(math.floor(t_s))
    return Time(sec=sec, nanosec=min(999_999_999, int((t_s - sec) * 1e9)))


def all_finite(*messages) -> bool:
    """Return True if every float in the setpoint messages is finite."""
    values = []
    for m in messages:
        if isinstance(m, Float64):
            values.append(m.data)
        elif isinstance(m, Vector3Stamped):
            values += [m.vector.x, m.vector.y, m.vector.z]
        elif isinstance(m, TwistStamped):
            values += [m.twist.linear.x, m.twist.angular.z]
    return all(math.isfinite(v) for v in values)


def tangent_course(vehicle_xy, centre_xy, radius_m, side=+1.0) -> float:
    """Course of the tangent from the vehicle to a circle, on the given side (+1 left)."""
    dx, dy = centre_xy[0] - vehicle_xy[0], centre_xy[1] - vehicle_xy[1]
    return math.atan2(dy, dx) + side * math.asin(radius_m / math.hypot(dx, dy))


@pytest.mark.integration
def test_help_lists_the_parameters_and_exits_zero():
    exe = find_executable()
    done = subprocess.run([str(exe), '--help'], env=node_env(exe, claim_domain()),
                          capture_output=True,
                          text=True, timeout=30)
    assert done.returncode == 0
    assert 'odom_timeout' in done.stdout and 'usage: guidance_node' in done.stdout


@pytest.mark.integration
def test_invalid_start_parameters_exit_non_zero_with_one_line():
    exe = find_executable()
    done = subprocess.run([str(exe), '--ros-args', '-p', 'base_frame:=map'],
                          env=node_env(exe, claim_domain()), capture_output=True, text=True,
                          timeout=30)
    assert done.returncode == 2
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and 'must differ' in lines[0], done.stderr


@pytest.mark.integration
class TestGuidanceNode:
    """One wall-clock guidance_node process (method geometric_2005) serving every check."""

    @classmethod
    def setup_class(cls):
        """Start the node and the test node (a domain of their own)."""
        cls.h = Harness({'method': 'geometric_2005', 'odom_timeout': ODOM_TIMEOUT_S,
                         'rate_hz': 10.0, 'markers_rate_hz': 5.0, 'max_markers': MAX_MARKERS,
                         'diagnostics_period': 0.5})

    @classmethod
    def teardown_class(cls):
        """Stop both; the node must exit cleanly on SIGINT."""
        code = cls.h.close()
        assert code in (0, -signal.SIGINT), cls.h.output()

    def world(self, *markers_, goal=(300.0, 0.0)):
        """Replace all obstacles (DELETEALL first) and set the goal."""
        h = self.h
        t = h.now_s()
        h.pub_obstacles.publish(marker_array(marker(t, action=Marker.DELETEALL), *markers_))
        h.pub_goal.publish(goal_msg(t, *goal))
        h.spin(0.1)

    def test_01_free_space_course_gradient_and_cmd_vel(self):
        self.world(goal=(300.0, 400.0))
        course, turn_rate, gradient, cmd_vel = self.h.settle((0.0, 0.0, 0.0, 2.0))
        assert course is not None, self.h.output()
        assert course.data == pytest.approx(math.atan2(400.0, 300.0), abs=1e-9)
        assert (gradient.vector.x, gradient.vector.y) == (pytest.approx(0.6), pytest.approx(0.8))
        assert gradient.header.frame_id == 'map'
        assert turn_rate.data == pytest.approx(0.0, abs=1e-9)    # straight line: no turning
        assert cmd_vel.header.frame_id == 'base_link'
        assert cmd_vel.twist.linear.x == pytest.approx(2.0)
        # clamp(0.5 * wrap(0.927 - 0) + 0, +-0.1) = 0.1
        assert cmd_vel.twist.angular.z == pytest.approx(0.1)
        # The gradient carries the stamp of the odometry it was computed for.
        for _, g in self.h.got['gradient']:
            assert (g.header.stamp.sec, g.header.stamp.nanosec) in self.h.sent_stamps
        for _, c in self.h.got['cmd_vel']:
            assert (c.header.stamp.sec, c.header.stamp.nanosec) in self.h.sent_stamps

    def test_02_tangent_to_a_blocking_circle(self):
        self.world(marker(self.h.now_s(), 'sonar', 1, 100.0, 0.0, 20.0))
        course, turn_rate, gradient, _ = self.h.settle((0.0, 3.0, 0.0, 2.0))
        expected = tangent_course((0.0, 3.0), (100.0, 0.0), R_ZONE_M, side=+1.0)
        assert course.data == pytest.approx(expected, abs=1e-6)
        assert math.atan2(gradient.vector.y, gradient.vector.x) == pytest.approx(expected)
        # Along a tangent line the course does not change: r = 0 (not merely <= the clamp).
        assert turn_rate.data == pytest.approx(0.0, abs=1e-9)
        _, _, values = self.h.diagnostics()
        assert values['active sector'] == '1'
        assert values['obstacles tracked'] == '1' and values['zones'] == '1'

    def test_03_radial_escape_inside_the_zone(self):
        self.world(marker(self.h.now_s(), 'sonar', 1, 100.0, 0.0, 20.0))
        _, turn_rate, gradient, _ = self.h.settle((92.0, 6.0, 0.0, 2.0))
        assert gradient.vector.x == pytest.approx(-0.8, abs=1e-6)   # (92, 6) - (100, 0) = 10 m
        assert gradient.vector.y == pytest.approx(0.6, abs=1e-6)
        assert turn_rate.data == pytest.approx(0.0, abs=1e-9)      # along a radial line: r = 0
        level, message, values = self.h.diagnostics()
        assert level == 1 and 'inside' in message
        assert values['inside safety zone'] == 'true' and values['active sector'] == '3'

    def test_04_body_frame_obstacle_equals_its_world_twin(self):
        pose = (97.0, -100.0, math.pi / 2, 2.0)      # heading north, goal due north
        goal = (100.0, 300.0)
        self.world(marker(self.h.now_s(), 'sonar', 1, 100.0, 0.0, 20.0), goal=goal)
        world_course = self.h.settle(pose)[0].data
        # (100, 0) in the world is 100 m ahead and 3 m to starboard of the vehicle.
        self.h.spin(0.2, odom=pose)
        self.world(marker(self.h.now_s(), 'sonar', 1, 100.0, -3.0, 20.0, frame='base_link'),
                   goal=goal)
        body_course = self.h.settle(pose)[0].data
        assert body_course == pytest.approx(world_course, abs=1e-6)
        assert world_course == pytest.approx(
            tangent_course((97.0, -100.0), (100.0, 0.0), R_ZONE_M, side=+1.0), abs=1e-6)
        _, _, values = self.h.diagnostics()
        assert values['obstacles tracked'] == '1'

    def gaps(self, n: int, odom, min_first_gap_s: float = 0.0):
        """Return the gaps [s] between ``n`` consecutive course messages (no time window).

        Collection starts with the first gap of at least ``min_first_gap_s`` (after a rate
        change: the first tick of the new timer), so a loaded machine only makes it slower.
        """
        self.h.clear()
        self.h.spin(10.0, odom=odom, until=lambda: _first_gap_at(self.h.got['course'],
                                                                 min_first_gap_s) is not None)
        k = _first_gap_at(self.h.got['course'], min_first_gap_s)
        assert k is not None, 'no course messages'
        self.h.spin(15.0, odom=odom, until=lambda: len(self.h.got['course']) >= k + n + 1)
        times = [t for t, _ in self.h.got['course'][k:k + n + 1]]
        assert len(times) == n + 1, len(times)
        return [b - a for a, b in zip(times, times[1:])]

    def test_05_fixed_rate(self):
        self.world()
        pose = (0.0, 0.0, 0.0, 2.0)
        self.h.settle(pose)
        gaps = sorted(self.gaps(20, pose))
        # 10 Hz: the median gap is the timer period; 0.04 s allows the receive-side jitter
        # of a loaded 2-core machine (the median of 20 is robust to a few late deliveries).
        assert gaps[len(gaps) // 2] == pytest.approx(0.1, abs=0.04)
        (result,) = self.h.set_parameters(rate_hz=4.0)                 # live rate change
        assert result.successful, result.reason
        slow = sorted(self.gaps(8, pose, min_first_gap_s=0.18))
        (result,) = self.h.set_parameters(rate_hz=10.0)
        assert result.successful
        assert slow[len(slow) // 2] == pytest.approx(0.25, abs=0.06)   # 4 Hz

    def test_06_stale_odometry_stops_and_resumes_setpoints(self):
        self.world()
        assert self.h.settle((0.0, 0.0, 0.0, 2.0))[0] is not None
        self.h.pose = None                                     # odometry stops
        # Settle on what the node says (not on a sleep): wait for the stale diagnostics...
        self.h.spin(10.0, until=lambda: any(
            m.status[0].level[0] == 2 and 'stale' in m.status[0].message
            for _, m in self.h.got['diagnostics']))
        level, message, _ = self.h.diagnostics(keep_odom=False)
        assert level == 2 and 'stale' in message
        self.h.clear()                                         # ...then nothing may come
        self.h.spin(1.0)
        assert self.h.got['course'] == []                      # no setpoints
        assert self.h.settle((0.0, 0.0, 0.0, 2.0))[0] is not None   # automatic recovery
        assert self.h.diagnostics()[0] == 0

    def test_07_bad_inputs_are_rejected_and_good_ones_still_answered(self):
        h = self.h
        pose = (0.0, 3.0, 0.0, 2.0)
        expected = tangent_course((0.0, 3.0), (100.0, 0.0), R_ZONE_M)
        rock = marker(h.now_s(), 'sonar', 1, 100.0, 0.0, 20.0)
        self.world(rock)
        h.settle(pose)
        t = h.now_s
        bad_odom_nan = odom_msg(t(), *pose)
        bad_odom_nan.pose.pose.position.x = math.nan
        zero_q = odom_msg(t(), *pose)
        zero_q.pose.pose.orientation.z = zero_q.pose.pose.orientation.w = 0.0
        inf_twist = odom_msg(t(), *pose)
        inf_twist.twist.twist.linear.x = math.inf
        bad_quaternion_marker = marker(t(), 'bad', 5, 50.0, 50.0, 10.0)
        bad_quaternion_marker.pose.orientation.w = 0.0
        nan_marker = marker(t(), 'bad', 6, math.nan, 0.0, 10.0)
        tilted = marker(t(), 'far', 9, 100.0, 300.0, 10.0)        # non-unit quaternion: used
        tilted.pose.orientation.w = 5.0
        bad_inputs = [
            ('odom', bad_odom_nan, 'nan'),
            ('odom', inf_twist, 'nan'),
            ('odom', zero_q, 'bad_quaternion'),
            ('odom', odom_msg(t(), *pose, frame='odom'), 'unknown_frame'),
            ('odom', odom_msg(t() + 100.0, *pose), 'stamp_in_future'),
            ('odom', odom_msg(t() - 1000.0, *pose), 'stamp_too_old'),
            ('obstacles', marker_array(marker(t(), 'bad', 1, 50.0, 50.0, 0.0)), 'bad_size'),
            ('obstacles', marker_array(marker(t(), 'bad', 2, 50.0, 50.0, -4.0)), 'bad_size'),
            ('obstacles', marker_array(marker(t(), 'bad', 3, 50.0, 50.0, 1e6)), 'bad_size'),
            ('obstacles', marker_array(nan_marker), 'nan'),
            ('obstacles', marker_array(bad_quaternion_marker), 'bad_quaternion'),
            ('obstacles', marker_array(marker(t(), 'bad', 7, frame='sonar')), 'unknown_frame'),
            ('obstacles', marker_array(marker(t(), 'bad', 8, marker_type=Marker.CUBE)),
             'unsupported_type'),
            ('obstacles', marker_array(marker(t() + 100.0, 'bad', 10, 50.0, 50.0, 5.0)),
             'stamp_in_future'),
            ('obstacles', marker_array(marker(t() - 1000.0, 'bad', 11, 50.0, 50.0, 5.0)),
             'stamp_too_old'),
            ('obstacles', marker_array(rock, marker(t(), 'sonar', 1, 100.0, 0.0, 20.0), tilted),
             None),                                           # duplicate id + non-unit quat
            ('obstacles', marker_array(*[marker(t(), 'many', i, 1000.0 + 30.0 * i, -2000.0, 5.0)
                                         for i in range(MAX_MARKERS + 100)]),
             'too_many_markers'),
            # Bytes that are no CDR of the type (a publisher of another type, a corrupt
            # sample): neither the node's CDR views nor rclpy's decoder read them.
            ('obstacles', b'\x00\x01\x00\x00' + struct.pack('<I', 2**32 - 1), 'malformed'),
            ('obstacles', b'\x00\x01\x00\x00' + struct.pack('<I', 3) + bytes(40), 'malformed'),
            ('odom', b'\x00\x01\x00\x00garbage', 'malformed'),
            ('current', current_msg(t(), math.nan, 0.0), 'nan'),
            ('current', current_msg(t(), 0.0, 0.0, 'utm'), 'unknown_frame'),
            ('goal', goal_msg(t(), math.inf, 0.0), 'nan'),
            ('goal', goal_msg(t(), 300.0, 0.0, 'earth'), 'unknown_frame'),
        ]
        publishers = {'odom': h.pub_odom, 'obstacles': h.pub_obstacles,
                      'current': h.pub_current, 'goal': h.pub_goal}
        for topic, msg, reason in bad_inputs:
            publishers[topic].publish(msg)
            # Each bad input is followed by a correct answer to the good odometry: the
            # tangent to the good rock, finite everywhere.
            course, turn_rate, gradient, cmd_vel = h.settle(pose, duration_s=0.15, count=2)
            assert h.proc.poll() is None, h.output()
            assert course is not None, (reason, h.diagnostics())
            assert all_finite(course, turn_rate, gradient, cmd_vel), reason
            assert course.data == pytest.approx(expected, abs=1e-6), reason
        _, _, values = h.diagnostics()
        for _, _, reason in bad_inputs:
            if reason is not None:
                assert int(values.get(f'rejected: {reason}', '0')) >= 1, (reason, values)
        assert values['rejected: too_many_markers'] == '100'
        assert int(values['rejected: malformed']) >= 3
        assert int(values['inputs decoded by rclpy']) >= 3      # the three byte strings
        assert int(values['duplicate ids']) >= 1
        # The first MAX_MARKERS of the big message plus the rock and the tilted one are tracked.
        assert values['obstacles tracked'] == str(MAX_MARKERS + 2)
        self.world(rock)                                      # DELETEALL: back to one rock
        course = h.settle(pose)[0]
        assert course is not None, h.diagnostics()
        assert course.data == pytest.approx(expected, abs=1e-6)

    def test_08_goal_reached_stops_and_a_new_goal_restarts(self):
        self.world(goal=(10.0, 0.0))
        self.h.pose = (7.0, 0.0, 0.0, 2.0)                     # 3 m from the goal < 5 m
        # Settle on the node's own word that the new pose arrived, then count.
        self.h.got['diagnostics'].clear()
        self.h.spin(10.0, odom=self.h.pose, until=lambda: any(
            m.status[0].message.startswith('goal reached')
            for _, m in self.h.got['diagnostics']))
        assert self.h.diagnostics()[1].startswith('goal reached')
        self.h.clear()
        self.h.spin(1.0, odom=self.h.pose)
        assert self.h.got['course'] == []
        self.world(goal=(200.0, 0.0))
        course = self.h.settle((7.0, 0.0, 0.0, 2.0))[0]
        assert course is not None and course.data == pytest.approx(0.0, abs=1e-9)

    def test_09_goal_inside_a_zone_is_reported_and_guidance_stays_bounded(self):
        self.world(marker(self.h.now_s(), 'sonar', 1, 100.0, 0.0, 20.0), goal=(100.0, 5.0))
        self.h.clear()
        self.h.spin(1.0, odom=(0.0, 1.0, 0.0, 2.0))
        courses = [m.data for _, m in self.h.got['course']]
        rates = [m.data for _, m in self.h.got['turn_rate']]
        assert courses and all(math.isfinite(c) for c in courses)
        # Far from the zone the line is a straight tangent to it: r = 0 (not only clamped).
        assert rates and all(abs(r) <= 1e-9 for r in rates)
        assert max(courses) - min(courses) < 1e-6               # steady: no oscillation
        level, _, values = self.h.diagnostics()
        assert values['goal in zone'] == 'true' and level == 1

    def test_10_markers_show_zones_rings_gradient_and_goal(self):
        self.h.clear()
        self.world(marker(self.h.now_s(), 'sonar', 1, 100.0, 0.0, 20.0),
                   marker(self.h.now_s(), 'sonar', 2, 100.0, 25.0, 20.0))   # overlapping
        self.h.spin(4.0, odom=(0.0, 1.0, 0.0, 2.0), until=lambda: len(self.h.got['markers']) >= 5)
        # Zones are (re)drawn, after a DELETEALL, whenever they change; in between only the
        # arrow and the goal are replaced.
        full = [m for _, m in self.h.got['markers'] if m.markers[0].action == Marker.DELETEALL]
        partial = [m for _, m in self.h.got['markers'] if m.markers[0].action != Marker.DELETEALL]
        assert full and partial
        assert {m.ns for m in partial[-1].markers} == {'gradient', 'goal'}
        markers_ = full[-1].markers
        by_ns = {}
        for m in markers_[1:]:
            by_ns.setdefault(m.ns, []).append(m)
            for p in m.points:
                assert math.isfinite(p.x) and math.isfinite(p.y)
        assert {'merged_zones', 'member_zones', 'blending_rings', 'gradient', 'goal'} <= set(by_ns)
        merged = by_ns['merged_zones'][0]
        assert merged.type == Marker.LINE_STRIP and merged.header.frame_id == 'map'
        # The common zone contains both member zones: every member vertex inside its outline
        # (a polygon test, not a bounding box: 1e-6 m for the float32-free Point fields).
        from matplotlib.path import Path as Polygon
        outline = Polygon([(p.x, p.y) for p in merged.points])
        assert len(by_ns['member_zones']) == 2
        for member in by_ns['member_zones']:
            vertices = [(p.x, p.y) for p in member.points]
            assert len(vertices) > 8
            assert outline.contains_points(vertices, radius=1e-6).all() or \
                outline.contains_points(vertices, radius=-1e-6).all()
        assert by_ns['gradient'][0].type == Marker.ARROW

    def test_10b_a_new_marker_listener_gets_the_zones_drawn_at_once(self):
        # Markers are built only for listeners; one that joins (its own participant, as RViz
        # would be) while the zones stay unchanged gets them drawn from scratch (DELETEALL
        # first) at the first markers publication after the node sees it matched (one may
        # pass between the match and the count), not ZONES_REDRAW_S later.
        h = self.h
        h.spin(1.0, odom=(0.0, 1.0, 0.0, 2.0))
        context = Context()
        rclpy.init(context=context, domain_id=h.domain_id)
        node = rclpy.create_node('late_marker_listener', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        late = []
        node.create_subscription(MarkerArray, 'guidance/markers', late.append,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        try:
            end = time.monotonic() + 10.0
            while len(late) < 2 and time.monotonic() < end:
                h.spin(0.1, odom=(0.0, 1.0, 0.0, 2.0))
                executor.spin_once(timeout_sec=0.05)
            assert len(late) >= 2, h.output()
            full = [m for m in late[:2] if m.markers[0].action == Marker.DELETEALL]
            assert full, [m.markers[0].ns for m in late[:2]]
            assert {'merged_zones', 'member_zones'} <= {m.ns for m in full[0].markers}
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=context)

    def test_11_refused_parameters_keep_the_old_value_and_good_ones_apply(self):
        self.world(marker(self.h.now_s(), 'sonar', 1, 100.0, 0.0, 20.0))
        pose = (0.0, 3.0, 0.0, 2.0)
        (result,) = self.h.set_parameters(base_frame='map')            # cross-parameter rule
        assert not result.successful and 'differ' in result.reason
        (result,) = self.h.set_parameters(method='potential')
        assert not result.successful and 'method' in result.reason
        (result,) = self.h.set_parameters(rate_hz=1000.0)              # descriptor range
        assert not result.successful
        (result,) = self.h.set_parameters(safety_factor=-1.0)
        assert not result.successful
        # Every refused update kept the old value: read back, and in use.
        assert self.h.get_parameters('base_frame', 'method', 'rate_hz', 'safety_factor') == {
            'base_frame': 'base_link', 'method': 'geometric_2005', 'rate_hz': 10.0,
            'safety_factor': 2.0}
        _, _, _, cmd_vel = self.h.settle(pose)
        assert cmd_vel.header.frame_id == 'base_link'                  # old value kept
        assert self.h.diagnostics()[2]['method'] == 'geometric_2005'
        assert self.h.settle(pose)[0].data == pytest.approx(
            tangent_course((0.0, 3.0), (100.0, 0.0), R_ZONE_M), abs=1e-6)  # n = 2 still
        (result,) = self.h.set_parameters(safety_factor=4.0)           # live update
        assert result.successful, result.reason
        course = self.h.settle(pose)[0]
        assert course.data == pytest.approx(
            tangent_course((0.0, 3.0), (100.0, 0.0), 10.0 + 4.0 * 5.8), abs=1e-6)
        (result,) = self.h.set_parameters(safety_factor=2.0)
        assert result.successful

    def test_12_best_effort_odometry_is_heard(self):
        """Odometry from a best-effort publisher reaches the SensorDataQoS subscription."""
        h = self.h
        best_effort = h.node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        try:
            h.spin(10.0, until=lambda: best_effort.get_subscription_count() > 0)
            assert best_effort.get_subscription_count() > 0
            self.world(goal=(300.0, 400.0))
            h.pose = None
            h.spin(10.0, until=lambda: any(                  # the reliable odometry goes stale
                m.status[0].level[0] == 2 for _, m in h.got['diagnostics']))
            h.odom_publisher = best_effort
            course = h.settle((0.0, 0.0, 0.0, 2.0))[0]
            assert course is not None, h.diagnostics()
            assert course.data == pytest.approx(math.atan2(400.0, 300.0), abs=1e-9)
            for _, g in h.got['gradient']:
                assert (g.header.stamp.sec, g.header.stamp.nanosec) in h.sent_stamps
        finally:
            h.odom_publisher = h.pub_odom
            h.node.destroy_publisher(best_effort)

    def test_13_marker_stamp_zero_means_now(self):
        h = self.h
        pose = (0.0, 3.0, 0.0, 2.0)
        h.settle(pose)
        before = h.diagnostics()[2]
        self.world(marker(0.0, 'sonar', 1, 100.0, 0.0, 20.0))    # header.stamp = 0
        course = h.settle(pose)[0]
        assert course.data == pytest.approx(
            tangent_course((0.0, 3.0), (100.0, 0.0), R_ZONE_M), abs=1e-6)   # used, as now
        after = h.diagnostics()[2]
        assert after['obstacles tracked'] == '1'
        for reason in ('stamp_too_old', 'stamp_in_future'):
            key = f'rejected: {reason}'
            assert after.get(key, '0') == before.get(key, '0'), (key, before, after)


@pytest.mark.integration
class TestGuidanceNodeSimTime:
    """A guidance_node on /clock (use_sim_time): setpoints on sim time, time jumping back."""

    @classmethod
    def setup_class(cls):
        """Start the node and the test node (a domain of their own)."""
        cls.h = Harness({'odom_timeout': ODOM_TIMEOUT_S, 'diagnostics_period': 0.5},
                        sim_time=True, params_file=PARAMS_FILE)

    @classmethod
    def teardown_class(cls):
        """Stop both."""
        cls.h.close()

    def test_time_jump_backwards_clears_memory_and_guidance_carries_on(self):
        h = self.h
        pose = (0.0, 3.0, 0.0, 2.0)
        # Before /clock runs: goal and current are kept for later, odometry and obstacles are
        # dropped (no_clock). A rock at (60, -10) sent now must never be tracked.
        h.pub_goal.publish(goal_msg(h.now_s(), 300.0, 0.0))
        # Long enough for a loaded machine to run the node's odometry callbacks before the
        # clock starts (they are counted as no_clock only then). The current and the rock go
        # out at 4 Hz, as a current estimator and a sonar would: the first best-effort sample
        # after discovery can be lost while the node's reader is still matching our writer.
        for _ in range(6):
            h.pub_current.publish(current_msg(h.now_s(), 1.0, 0.0))
            h.pub_obstacles.publish(marker_array(marker(h.now_s(), 'sonar', 7, 60.0, -10.0,
                                                        8.0)))
            h.spin(0.25, odom=pose)
        assert h.got['course'] == [] and h.got['diagnostics'] == []
        h.clock_paused = False
        h.spin(0.3, odom=pose)
        h.pub_obstacles.publish(marker_array(marker(h.now_s(), 'sonar', 1, 100.0, 0.0, 20.0)))
        course, _, gradient, _ = h.settle(pose)
        assert course is not None, h.output()
        assert yaw_of(gradient.header.stamp) > 999.0           # stamped with sim time
        # The current kept from before /clock deforms the zone (v_res = -v_current, eq. 6):
        # the course is the one of the deformed zone, not of the circle.
        with_current = _offline_course('geometric', (100.0, 0.0, 10.0), (1.0, 0.0), pose)
        circle = tangent_course((0.0, 3.0), (100.0, 0.0), 10.0 + 2.0 * 5.8)
        assert abs(with_current - circle) > 0.01
        assert course.data == pytest.approx(with_current, abs=1e-6)
        _, _, values = h.diagnostics()
        assert values['obstacles tracked'] == '1' and values['time jumps'] == '0'
        assert values['method'] == 'geometric'                 # from the parameters file
        assert int(values['rejected: no_clock']) >= 2          # odometry and the early rock
        # guidance/markers draws the zone after deformation and shaping. Eqs. (7)-(9) for a
        # circle: v_rel = |v_res| / v_cruise = 0.5, a = R (1 + v_rel) = 32.4 m along x,
        # b = R sqrt(1 + v_rel) = 26.45 m, centre 100 - R v_rel = 89.2 m; already flyable:
        # b^2 / a = R = 21.6 m >= rho_min = 20 m (METHOD, zones.shape_flyable).
        # (zones are redrawn when they change and every 5 s of sim time, which a loaded
        # machine makes longer in wall time: wait up to 30 s)
        h.spin(30.0, odom=pose, until=lambda: _latest(h, 'safety_zones') is not None)
        zone = _latest(h, 'safety_zones')
        assert zone is not None, 'no safety_zones marker'
        xs, ys = [p.x for p in zone.points], [p.y for p in zone.points]
        radius = 10.0 + 2.0 * 5.8
        centre_x, a, b = 100.0 - radius * 0.5, radius * 1.5, radius * math.sqrt(1.5)
        assert (min(xs), max(xs)) == (pytest.approx(centre_x - a, abs=1e-3),
                                      pytest.approx(centre_x + a, abs=1e-3))
        assert (min(ys), max(ys)) == (pytest.approx(-b, abs=1e-3), pytest.approx(b, abs=1e-3))
        # A goal inside that zone: the loiter circle is drawn (ns goal_loiter), radius
        # cruise_speed / design_turn_rate = 20 m, and named in the diagnostics.
        h.got['markers'].clear()
        h.pub_goal.publish(goal_msg(h.now_s(), 100.0, 5.0))
        h.spin(30.0, odom=pose, until=lambda: _latest(h, 'goal_loiter') is not None)
        loiter = _latest(h, 'goal_loiter')
        assert loiter is not None, 'no goal_loiter marker'
        ring = [(p.x, p.y) for p in loiter.points[:-1]]
        cx, cy = sum(x for x, _ in ring) / len(ring), sum(y for _, y in ring) / len(ring)
        assert all(math.hypot(x - cx, y - cy) == pytest.approx(20.0, abs=1e-6) for x, y in ring)
        assert h.diagnostics()[2]['goal loiter circle'] != 'none'
        h.pub_goal.publish(goal_msg(h.now_s(), 300.0, 0.0))
        h.pub_current.publish(current_msg(h.now_s(), 0.0, 0.0))
        course = h.settle(pose)[0]
        # geometric outside a zone of R = 21.6 m >= rho_min = 20 m: the exact tangent
        assert course.data == pytest.approx(circle, abs=1e-6)
        h.sim_t = 5.0                                          # simulator restart
        course, _, gradient, _ = h.settle(pose, duration_s=0.6)
        assert course is not None
        assert yaw_of(gradient.header.stamp) < 10.0
        assert course.data == pytest.approx(math.atan2(-3.0, 300.0))   # the rock is forgotten
        _, _, values = h.diagnostics()
        assert values['time jumps'] == '1' and values['obstacles tracked'] == '0'
        assert h.proc.poll() is None
