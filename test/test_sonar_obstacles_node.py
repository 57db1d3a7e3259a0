"""
sonar_obstacles: message builders, --help, and the INSTALLED node over real DDS.

The integration tests start the node as a separate process (own ROS_DOMAIN_ID per test class)
and talk to it from a test node in a fresh rclpy Context: a best-effort LaserScan publisher and
odometry in, the obstacle list and diagnostics out; lifecycle transitions through the
lifecycle_msgs services.
"""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from dds_domain import claim_domain, release_domain
from deepc_avoidance.perception.pipeline import PerceptionParams, SonarPerception
from deepc_avoidance.perception.returns import Mount, Scan
from deepc_avoidance.ros import sonar_obstacles_node
from deepc_avoidance.sim.beams import ray_ranges
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Odometry
import numpy as np
from perception_helpers import circle
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from ros_helpers import odom_msg, stamp
from sensor_msgs.msg import LaserScan, PointCloud2, PointField
from visualization_msgs.msg import Marker, MarkerArray

ROCK = circle(1, 60.0, 5.0, 6.0)          # world frame; the vehicle sits at the origin
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')   # this machine only
MOUNT_X = 2.5


def test_help_lists_every_parameter(capsys):
    assert sonar_obstacles_node.main(['sonar_obstacles', '--help']) == 0
    out = capsys.readouterr().out
    for param in sonar_obstacles_node.PARAMETERS:
        assert f'  {param.name} (default' in out


def test_obstacle_list_follows_the_contract_and_deletes_dropped_tracks():
    perception = SonarPerception(PerceptionParams(mount=Mount(), confirm_hits=2,
                                                  confirm_window=3, track_memory_s=5.0))
    perception.poses.push(-10.0, 0.0, 0.0, 0.0)
    perception.poses.push(10.0, 0.0, 0.0, 0.0)
    angles = np.linspace(-1.0, 1.0, 200)
    ranges = ray_ranges(np.zeros(200), np.zeros(200), angles, [ROCK], 150.0)
    for k in range(3):
        perception.process_scan(Scan(0.5 * k, 'sonar', -1.0, angles[1] - angles[0], 0.0, 0.5,
                                     150.0, ranges.copy()))
    msg = sonar_obstacles_node.obstacle_markers(perception, 'map')
    (m,) = msg.markers
    assert (m.ns, m.id, m.type, m.action, m.header.frame_id) == ('sonar', 1, Marker.CYLINDER,
                                                                 Marker.ADD, 'map')
    assert (m.pose.position.x, m.pose.position.y) == (pytest.approx(60.0, abs=0.1),
                                                      pytest.approx(5.0, abs=0.1))
    assert m.scale.x == pytest.approx(2.0 * 6.0, abs=0.2) and m.scale.x == m.scale.y
    assert (m.lifetime.sec, m.lifetime.nanosec) == (0, 0)
    assert sonar_obstacles_node.obstacle_markers(perception, 'map').markers[0].id == 1
    perception.expire(10.0)
    (gone,) = sonar_obstacles_node.obstacle_markers(perception, 'map').markers
    assert (gone.id, gone.action) == (1, Marker.DELETE)
    assert sonar_obstacles_node.obstacle_markers(perception, 'map').markers == []
    debug = sonar_obstacles_node.debug_markers(perception, perception.last, 'map', stamp(1.0))
    assert debug.markers[0].action == Marker.DELETEALL
    assert {m.ns for m in debug.markers[1:]} == {'sonar_returns', 'sonar_clusters'}


# -- over DDS ------------------------------------------------------------------------------

def find_executable() -> Path:
    """Return the installed sonar_obstacles (AMENT_PREFIX_PATH first, then ./install)."""
    candidates = [Path(prefix) / 'lib' / 'deepc_avoidance' / 'sonar_obstacles'
                  for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                  if prefix]
    root = Path(__file__).resolve().parents[1]
    candidates.append(root / 'install' / 'deepc_avoidance' / 'lib' / 'deepc_avoidance' /
                      'sonar_obstacles')
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    pytest.fail('installed sonar_obstacles not found: run `make build` first')


def laser_scan(t_s: float, **overrides) -> LaserScan:
    """Return a 120 deg, 241-beam scan of ROCK in sonar_link (2.5 m ahead of base_link)."""
    angles = np.radians(np.linspace(-60.0, 60.0, 241))
    ranges = ray_ranges(np.full(241, MOUNT_X), np.zeros(241), angles, [ROCK], 150.0)
    msg = LaserScan()
    msg.header.stamp = stamp(t_s)
    msg.header.frame_id = 'sonar_link'
    msg.angle_min, msg.angle_max = float(angles[0]), float(angles[-1])
    msg.angle_increment = float(angles[1] - angles[0])
    msg.range_min, msg.range_max = 0.5, 150.0
    msg.ranges = [float(r) for r in ranges]
    for name, value in overrides.items():
        setattr(msg, name, value)
    return msg


def bad_cloud(t_s: float) -> PointCloud2:
    """Return a PointCloud2 whose data is shorter than row_step says."""
    msg = PointCloud2()
    msg.header.stamp = stamp(t_s)
    msg.header.frame_id = 'sonar_link'
    msg.height, msg.width, msg.point_step, msg.row_step = 1, 10, 8, 80
    msg.fields = [PointField(name='x', offset=0, datatype=PointField.FLOAT32, count=1),
                  PointField(name='y', offset=4, datatype=PointField.FLOAT32, count=1)]
    msg.data = bytes(40)
    return msg


class Harness:
    """A sonar_obstacles process and a test node talking to it."""

    def __init__(self, params: dict) -> None:
        """Start the node process and the test node (a domain of their own); wait for a match."""
        exe = find_executable()
        self.domain_id = domain_id = claim_domain()
        args = [str(exe), '--ros-args', '--log-level', 'warn']
        for name, value in params.items():
            args += ['-p', f'{name}:={value}']
        env = dict(os.environ)
        env['ROS_DOMAIN_ID'] = str(domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env['PYTHONUNBUFFERED'] = '1'
        version = f'python{sys.version_info.major}.{sys.version_info.minor}'
        site = exe.parents[2] / 'lib' / version / 'site-packages'
        env['PYTHONPATH'] = os.pathsep.join(p for p in (str(site), env.get('PYTHONPATH', ''))
                                            if p)
        self.proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f'sonar_test_{domain_id}', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_odom = self.node.create_publisher(Odometry, 'odom', reliable)
        self.odom_publisher = self.pub_odom       # the one spin() publishes on
        self.pub_scan = self.node.create_publisher(LaserScan, 'sonar/scan',
                                                   qos_profile_sensor_data)   # best effort
        self.pub_cloud = self.node.create_publisher(PointCloud2, 'sonar/points',
                                                    qos_profile_sensor_data)
        self.obstacles, self.diagnostics, self.markers = [], [], []
        self.node.create_subscription(MarkerArray, 'obstacles', self.obstacles.append, reliable)
        self.node.create_subscription(MarkerArray, 'sonar/markers', self.markers.append,
                                      reliable)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append,
                                      reliable)
        self.spin(15.0, until=lambda: self.diagnostics and self.pub_odom.get_subscription_count()
                  and self.pub_scan.get_subscription_count())
        if not self.diagnostics:
            self.close()
            pytest.fail('sonar_obstacles did not come up: ' + self.output())

    def spin(self, duration_s: float, until=None, scans: bool = False, **scan_fields) -> None:
        """Spin; with ``scans`` publish odometry at 20 Hz and a scan at 2 Hz."""
        end = time.monotonic() + duration_s
        next_odom = next_scan = 0.0
        while time.monotonic() < end:
            now = time.monotonic()
            if scans and now >= next_odom:
                next_odom = now + 0.05
                self.odom_publisher.publish(odom_msg(time.time()))
            if scans and now >= next_scan:
                next_scan = now + 0.5
                self.pub_scan.publish(laser_scan(time.time(), **scan_fields))
            self.executor.spin_once(timeout_sec=0.01)
            if until is not None and until():
                return

    def status(self):
        """Wait for the next diagnostics; return (level, message, values)."""
        self.diagnostics.clear()
        self.spin(3.0, until=lambda: self.diagnostics)
        status = self.diagnostics[-1].status[0]
        return status.level[0], status.message, {kv.key: kv.value for kv in status.values}

    def lifecycle(self, transition: int) -> bool:
        """Request a lifecycle transition; return its success."""
        client = self.node.create_client(ChangeState, '/sonar_obstacles/change_state')
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(ChangeState.Request(transition=Transition(id=transition)))
        self.executor.spin_until_future_complete(future, timeout_sec=5.0)
        self.node.destroy_client(client)
        return future.result().success

    def state(self) -> int:
        """Return the lifecycle state id."""
        client = self.node.create_client(GetState, '/sonar_obstacles/get_state')
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(GetState.Request())
        self.executor.spin_until_future_complete(future, timeout_sec=5.0)
        self.node.destroy_client(client)
        return future.result().current_state.id

    def set_parameter(self, name: str, value: int):
        """Set an integer parameter; return the SetParametersResult."""
        client = self.node.create_client(SetParameters, '/sonar_obstacles/set_parameters')
        assert client.wait_for_service(timeout_sec=5.0)
        pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=int(value))
        future = client.call_async(SetParameters.Request(
            parameters=[ParameterMsg(name=name, value=pv)]))
        self.executor.spin_until_future_complete(future, timeout_sec=5.0)
        self.node.destroy_client(client)
        return future.result().results[0]

    def confirmed(self):
        """Return the ADD markers of the latest obstacle list."""
        return [m for m in self.obstacles[-1].markers if m.action == Marker.ADD] \
            if self.obstacles else []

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


@pytest.mark.integration
class TestSonarObstaclesOverDds:
    """autostart (default): scans in, the obstacle list out; bad input counted, no crash."""

    @classmethod
    def setup_class(cls):
        """Start the node and the test node."""
        cls.h = Harness({'confirm_hits': 3, 'confirm_window': 5})

    @classmethod
    def teardown_class(cls):
        """Stop both."""
        code = cls.h.close()
        assert code in (0, -signal.SIGINT), cls.h.output()

    def test_a_best_effort_scan_publisher_gets_a_confirmed_obstacle(self):
        h = self.h
        h.spin(10.0, scans=True, until=lambda: h.confirmed())
        (m,) = h.confirmed()
        assert (m.ns, m.type, m.header.frame_id) == ('sonar', Marker.CYLINDER, 'map')
        assert math.hypot(m.pose.position.x - ROCK.x, m.pose.position.y - ROCK.y) < 0.5
        assert min(m.scale.x, m.scale.y) >= 2.0 * ROCK.a
        assert (m.lifetime.sec, m.lifetime.nanosec) == (0, 0)
        first_id = m.id
        h.spin(2.0, scans=True)
        assert [x.id for x in h.confirmed()] == [first_id]          # a stable id
        assert any(x.ns == 'sonar_returns' for msg in h.markers for x in msg.markers)
        level, message, values = h.status()
        assert values['state'] == 'active' and values['confirmed tracks'] == '1'
        assert float(values['extraction mean us']) > 0.0

    def test_every_bad_input_is_rejected_counted_and_the_node_keeps_working(self):
        h = self.h
        bad = [{'angle_increment': 0.0}, {'angle_increment': math.nan},
               {'range_max': 0.0}, {'intensities': [1.0, 2.0]},
               {'header': laser_scan(time.time()).header}]
        bad[-1]['header'].frame_id = 'camera'
        for fields in bad:
            h.pub_scan.publish(laser_scan(time.time(), **fields))
            h.spin(0.1)
        h.pub_scan.publish(laser_scan(time.time(), ranges=[10.0] * 30000))
        h.pub_cloud.publish(bad_cloud(time.time()))
        h.spin(1.0, scans=True)
        level, message, values = h.status()
        for reason in ('bad_angle_increment', 'bad_range_limits', 'bad_lengths',
                       'unknown_frame', 'too_many_beams', 'bad_data_size'):
            assert int(values.get(f'rejected {reason}', 0)) >= 1, (reason, values)
        assert h.proc.poll() is None
        h.obstacles.clear()
        h.spin(3.0, scans=True, until=lambda: h.confirmed())
        assert len(h.confirmed()) == 1

    def test_a_best_effort_odometry_publisher_places_the_scans(self):
        """Odometry from a best-effort publisher alone places every scan (SensorDataQoS)."""
        h = self.h
        best_effort = h.node.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        try:
            h.spin(10.0, until=lambda: best_effort.get_subscription_count() > 0)
            assert best_effort.get_subscription_count() > 0
            h.odom_publisher = best_effort
            # past odom_timeout (1 s): scans can only be placed with the best-effort samples
            h.spin(2.0, scans=True)
            before = h.status()[2]
            h.obstacles.clear()
            h.spin(3.0, scans=True)
            after = h.status()[2]
            # 'scans' counts the placed scans only (a scan without a pose at its stamp is
            # counted no_odom_at_stamp instead, as every one would be here without the
            # best-effort samples: the reliable ones are older than odom_timeout). 3 s at 2 Hz
            # is 6 scans; at least 4 placed (a loaded machine may stamp a scan before the
            # odometry that brackets it arrives).
            new_scans = int(after['scans']) - int(before['scans'])
            assert new_scans >= 4, (before, after)
            h.spin(5.0, scans=True, until=lambda: h.confirmed())
            (m,) = h.confirmed()
            assert math.hypot(m.pose.position.x - ROCK.x, m.pose.position.y - ROCK.y) < 0.5
        finally:
            h.odom_publisher = h.pub_odom
            h.node.destroy_publisher(best_effort)

    def test_a_parameter_that_breaks_a_rule_is_refused(self):
        result = self.h.set_parameter('confirm_hits', 9)          # > confirm_window 5
        assert not result.successful and 'confirm_hits' in result.reason
        assert self.h.set_parameter('confirm_hits', 2).successful


@pytest.mark.integration
class TestSonarObstaclesLifecycle:
    """autostart:=false: waits unconfigured; configure/activate through the services."""

    @classmethod
    def setup_class(cls):
        """Start the node and the test node."""
        cls.h = Harness({'autostart': 'false'})

    @classmethod
    def teardown_class(cls):
        """Stop both."""
        cls.h.close()

    def test_lifecycle_services_configure_and_activate_the_node(self):
        h = self.h
        assert h.state() == State.PRIMARY_STATE_UNCONFIGURED
        assert h.status()[2]['state'] == 'unconfigured'
        h.spin(2.0, scans=True)
        assert h.obstacles == []
        assert h.lifecycle(Transition.TRANSITION_CONFIGURE)
        assert h.state() == State.PRIMARY_STATE_INACTIVE
        h.spin(3.0, scans=True)                     # inactive: inputs taken, nothing out
        assert h.obstacles == []
        level, message, values = h.status()
        assert values['state'] == 'inactive' and message == 'inactive'
        assert int(values['scans']) >= 3            # ... the scans were taken
        assert h.lifecycle(Transition.TRANSITION_ACTIVATE)
        assert h.state() == State.PRIMARY_STATE_ACTIVE
        h.spin(5.0, scans=True, until=lambda: h.confirmed())
        assert len(h.confirmed()) == 1
        # deactivate, cleanup: tracks forgotten; configure + activate starts afresh
        assert h.lifecycle(Transition.TRANSITION_DEACTIVATE)
        assert h.lifecycle(Transition.TRANSITION_CLEANUP)
        assert h.state() == State.PRIMARY_STATE_UNCONFIGURED
        assert h.lifecycle(Transition.TRANSITION_CONFIGURE)
        assert h.status()[2]['confirmed tracks'] == '0'


def test_parameter_file_lists_every_parameter_with_its_default():
    import yaml
    path = Path(__file__).resolve().parents[1] / 'config' / 'sonar_obstacles.yaml'
    values = yaml.safe_load(path.read_text())['/**']['ros__parameters']
    table = {p.name: p for p in sonar_obstacles_node.PARAMETERS}
    assert set(values) == set(table)
    for name, value in values.items():
        default = table[name].default
        assert value == default and type(value) is type(default), name
