"""
guidance_node: the reactive obstacle avoidance of the paper as a ROS 2 managed node.

A thin lifecycle shell around ``GuidanceSession``: subscriptions feed messages into the session,
a timer at ``rate_hz`` runs ``session.tick`` on the node clock (sim time with ``use_sim_time``)
and publishes the setpoints, the markers and the diagnostics. Topics, QoS and parameters are
those of INTERFACE.md; names are relative (namespaces and remapping work) except
``/diagnostics``. ``odom`` and ``obstacles`` are taken as serialized bytes and read by
``deepc_avoidance.wire`` (rclpy's decoder only for bytes it cannot read): under the issue-11 load
rclpy's decoding of every marker field was the largest single cost of the node.

Lifecycle (rclpy ``LifecycleNode``, ``ros2 lifecycle set|get``):

- ``autostart`` (default true) configures and activates the node at start; with
  ``autostart:=false`` it waits in ``unconfigured`` for a lifecycle manager.
- unconfigured: no session, no subscriptions; only ``/diagnostics`` (``unconfigured``).
- configure: a fresh session (empty obstacle memory, no goal) and the subscriptions: from now on
  inputs are taken.
- inactive: inputs are taken (obstacle memory and odometry buffer stay current), nothing is
  published but ``/diagnostics``, which says ``inactive``.
- activate: the passing-side and turn memories of the core are reset and a step runs at once,
  so the first setpoint follows within one guidance period and reflects the current inputs.
- deactivate: setpoints and markers stop immediately (the timer's next callback publishes
  nothing).
- cleanup: subscriptions, timers and the session go: obstacles and goal are forgotten.
- a transition that fails logs its reason and returns FAILURE (the node stays in its state);
  an unexpected error returns ERROR, ``on_error`` releases everything and the node goes back to
  ``unconfigured``, ready to be configured again.
"""

from __future__ import annotations

import gc
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

from . import messages, node_params
from .executors import make_executor
from .. import diagnostics as D, wire
from ..params import choice_problems, GUIDANCE_NODE, session_params
from ..session import GuidanceSession
from ..text import one_line
from ..types import GuidanceParams, METHODS

PARAMETERS = GUIDANCE_NODE
"""The node's parameters (``deepc_avoidance.params.GUIDANCE_NODE``)."""

NAMES = tuple(p.name for p in PARAMETERS)

ConfigError = node_params.ConfigError
"""A parameter set the node cannot start with (one-line message)."""


def goal_qos(durability: str) -> List[QoSProfile]:
    """
    Return the QoS of the goal_pose subscriptions: reliable, durability as the parameter says.

    ``volatile``: one volatile subscription (every publisher matches, nothing old is replayed).
    ``transient_local``: a transient_local subscription, which gets the last goal a
    transient_local publisher kept from before this node (re)started, and a volatile one
    beside it, because DDS does not match a transient_local subscription with a volatile
    publisher at all (a goal from one arrives once per subscription it matches: the same goal
    twice changes nothing).
    """
    reliable = ReliabilityPolicy.RELIABLE
    profiles = [QoSProfile(depth=10, reliability=reliable, durability=DurabilityPolicy.VOLATILE)]
    if durability == 'transient_local':
        profiles.append(QoSProfile(depth=1, reliability=reliable,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    return profiles


ZONES_REDRAW_S = 5.0
"""Unchanged zones are redrawn this often, for RViz/Foxglove instances that join late [s]."""


class GuidanceNode(LifecycleNode):
    """The guidance node: subscriptions -> GuidanceSession -> fixed-rate setpoints (managed)."""

    def __init__(self, **kwargs: Any) -> None:
        """
        Declare the parameters and the diagnostics; configure and activate when ``autostart``.

        :raises ConfigError: when the start parameters are invalid.
        """
        super().__init__('guidance_node', **kwargs)
        values = node_params.declare(self, PARAMETERS, errors=(
            InvalidParameterTypeException, InvalidParameterValueException, ParameterException))
        params = session_params(values)
        problems = params.problems(METHODS) + choice_problems(PARAMETERS, values)
        if problems:
            raise ConfigError('invalid parameters: ' + '; '.join(problems))
        self.session: Optional[GuidanceSession] = None
        self._active = False
        self._lifecycle = 'unconfigured'
        self._input_subscriptions: List[Any] = []
        self._timer: Any = None
        self._reset_outputs()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_course = self.create_publisher(Float64, 'guidance/course', reliable)
        self.pub_turn_rate = self.create_publisher(Float64, 'guidance/turn_rate', reliable)
        self.pub_gradient = self.create_publisher(Vector3Stamped, 'guidance/gradient', reliable)
        self.pub_cmd_vel = self.create_publisher(TwistStamped, 'guidance/cmd_vel', reliable)
        self.pub_markers = self.create_publisher(MarkerArray, 'guidance/markers', reliable)
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', reliable)
        self._setpoints = messages.Setpoints()
        self._diag_timer = self.create_timer(float(values['diagnostics_period']),
                                             self._publish_diagnostics)
        self.get_logger().info(
            f'guidance_node: method {params.guidance.method}, {params.rate_hz:g} Hz, frames '
            f'{params.world_frame}/{params.base_frame}')
        self._guard_change_state()
        if bool(values['autostart']):
            if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                self.trigger_activate()
        else:
            self.get_logger().info('autostart false: unconfigured, waiting for a lifecycle '
                                   'manager (ros2 lifecycle set <node> configure)')

    @property
    def finalized(self) -> bool:
        """Tell whether the node went through the shutdown transition."""
        return self._lifecycle == 'finalized'

    def _guard_change_state(self) -> None:
        """
        Answer a ``change_state`` request for a transition the state machine refuses.

        rclpy's service callback raises for a transition id that is not valid in the current
        state (a label is checked, an id is not): the exception would end the spin and the
        process, and the caller would never get an answer. Here it is answered
        ``success: false`` with a logged reason, and the node carries on in its state.
        """
        service = getattr(self, '_service_change_state', None)
        original = getattr(service, 'callback', None)
        if original is None:
            return

        def change_state(request: Any, response: Any) -> Any:
            try:
                return original(request, response)
            except Exception as exc:  # noqa: B902 - refused, reported, the node stays up
                label = self._state_machine.current_state[1]
                self.get_logger().error(
                    f'lifecycle: transition {request.transition.id} '
                    f'{request.transition.label!r} refused in state {label}: {_one_line(exc)}')
                response.success = False
                return response

        service.callback = change_state

    def _reset_outputs(self) -> None:
        """Forget what was published (the next markers are drawn from scratch)."""
        self._logged_goal = None
        self._last_state = ''
        self._pending: Dict[str, Any] = {}
        self._last_markers_s: Optional[float] = None
        self._zones_drawn_s: Optional[float] = None
        self._drawn_zones: tuple = ()
        self._loiter_drawn = False
        self._marker_listeners = 0
        self._drawn_key: Tuple[str, float] = ('', 0.0)
        self._rejected_total = 0

    # -- lifecycle --------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build a fresh session and the subscriptions: inputs are taken from now on."""
        try:
            values = self._values()
            params = session_params(values)
            problems = params.problems(METHODS) + choice_problems(PARAMETERS, values)
            if problems:
                return self._failed('configure', 'invalid parameters: ' + '; '.join(problems))
            self.session = GuidanceSession(params, clock=time.perf_counter,
                                           cpu_clock=time.thread_time)
            self._reset_outputs()
            self._input_subscriptions = [
                self.create_subscription(Odometry, 'odom', self._on_odom,
                                         qos_profile_sensor_data, raw=True),
                self.create_subscription(MarkerArray, 'obstacles', self._on_obstacles,
                                         qos_profile_sensor_data, raw=True),
                self.create_subscription(TwistStamped, 'current', self._on_current,
                                         qos_profile_sensor_data),
            ] + [self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, qos)
                 for qos in goal_qos(str(values['goal_durability']))]
            self._timer = self.create_timer(1.0 / params.rate_hz, self._on_timer)
        except Exception as exc:  # noqa: B902 - reported as the transition's failure
            self._release()
            return self._failed('configure', _one_line(exc))
        return self._entered('inactive')

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publish from now on; the first step runs at once on the current inputs."""
        if self.session is None:
            return self._failed('activate', 'not configured')
        try:
            self.session.core.reset()           # no side or turn memory from before
            self._last_markers_s = None
            self._zones_drawn_s = None
            self._active = True
            if self._now_s() > 0.0:             # sim time: nothing to do before /clock runs
                self._on_timer()                # first, so the diagnostics tell its state
            self._entered('active')
        except Exception as exc:  # noqa: B902 - reported as the transition's failure
            self._active = False
            return self._failed('activate', _one_line(exc))
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop publishing setpoints and markers; inputs are still taken."""
        self._active = False
        return self._entered('inactive')

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the subscriptions, the timer and the session (obstacles and goal forgotten)."""
        self._release()
        return self._entered('unconfigured')

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything (from any primary state)."""
        self._release()
        self._lifecycle = 'finalized'
        self.get_logger().info('lifecycle: shut down')
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything after an error: the node is back in ``unconfigured``."""
        self._release()
        self.get_logger().error('lifecycle: error in a transition; released everything, '
                                'unconfigured (configure again to resume)')
        self._entered('unconfigured')
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        self._active = False
        for sub in self._input_subscriptions:
            self.destroy_subscription(sub)
        self._input_subscriptions = []
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        self.session = None
        self._reset_outputs()

    def _entered(self, lifecycle: str) -> TransitionCallbackReturn:
        self._lifecycle = lifecycle
        self.get_logger().info(f'lifecycle: {lifecycle}')
        if self._now_s() > 0.0:                 # (sim time: not before /clock runs)
            self._publish_diagnostics()
        return TransitionCallbackReturn.SUCCESS

    def _failed(self, transition: str, reason: str) -> TransitionCallbackReturn:
        self.get_logger().error(f'lifecycle: {transition} failed: {reason}')
        return TransitionCallbackReturn.FAILURE

    # -- parameters -------------------------------------------------------------------------

    def _values(self, overrides: Optional[List[Parameter]] = None) -> Dict[str, Any]:
        return node_params.parameter_values(self, NAMES, overrides)

    def _on_set_parameters(self, parameters: List[Parameter]) -> SetParametersResult:
        """Refuse a parameter update that breaks a rule (the old values are kept)."""
        try:
            values = self._values(parameters)
            candidate = session_params(values)
        except (TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=_one_line(exc))
        problems = candidate.problems(METHODS) + choice_problems(PARAMETERS, values)
        if problems:
            return SetParametersResult(successful=False, reason='; '.join(problems))
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, parameters: List[Parameter]) -> None:
        """Apply accepted updates: they take effect on the next step."""
        names = {p.name for p in parameters}
        if not names & set(NAMES):
            return
        values = self._values()
        if self.session is not None:       # unconfigured: configure reads the parameters
            old_rate = self.session.params.rate_hz
            self.session.set_params(session_params(values))
            if ('rate_hz' in names and float(values['rate_hz']) != old_rate
                    and self._timer is not None):
                self.destroy_timer(self._timer)
                self._timer = self.create_timer(1.0 / float(values['rate_hz']), self._on_timer)
        if 'diagnostics_period' in names:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(float(values['diagnostics_period']),
                                                 self._publish_diagnostics)
        self.get_logger().info('parameters updated: ' + ', '.join(sorted(names)))

    # -- inputs -----------------------------------------------------------------------------

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _after_input(self, what: str) -> None:
        total = sum(self.session.rejected.values())
        if total != self._rejected_total:
            self._rejected_total = total
            reasons = ', '.join(f'{k} {v}' for k, v in sorted(self.session.rejected.items()))
            self.get_logger().warn(f'rejected input ({what}); totals: {reasons}',
                                   throttle_duration_sec=5.0)

    def _input_now(self, what: str, msg: Any = None) -> Optional[float]:
        """
        Return the node clock [s] for an input; None before the clock runs (or unconfigured).

        Before the clock runs (use_sim_time and no /clock yet), odometry and obstacles are
        dropped (counted as ``no_clock``); the latest goal and current are kept and applied
        once the clock runs, so a goal published once at start-up is not lost.
        """
        if self.session is None:            # a callback already queued before cleanup
            return None
        now_s = self._now_s()
        if now_s > 0.0:
            self._apply_pending()
            return now_s
        if what in ('goal_pose', 'current'):
            self._pending[what] = msg
        else:
            self.session.reject('no_clock')
            self.get_logger().warn('input before the clock started (use_sim_time without '
                                   '/clock?)', throttle_duration_sec=5.0)
        return None

    def _apply_pending(self) -> None:
        if not self._pending:
            return
        pending, self._pending = self._pending, {}
        if 'current' in pending:
            self._on_current(pending['current'])
        if 'goal_pose' in pending:
            self._on_goal(pending['goal_pose'])

    def _decoded(self, raw: bytes, read: Callable[[bytes], Any], msg_type: Any) -> Any:
        """
        Return the message of ``raw`` bytes: ``wire``'s view, else rclpy's decoding.

        Bytes that neither can decode give None, which the session rejects as malformed.
        """
        try:
            return read(raw)
        except wire.WireError:
            self.session.counters['decoded_by_rclpy'] += 1
        try:
            return deserialize_message(raw, msg_type)
        except Exception:  # noqa: B902 - undecodable bytes are counted as malformed input
            return None

    def _on_odom(self, raw: bytes) -> None:
        now_s = self._input_now('odom')
        if now_s is not None:
            self.session.on_odom(self._decoded(raw, wire.odometry_view, Odometry), now_s)
            self._after_input('odom')

    def _on_obstacles(self, raw: bytes) -> None:
        now_s = self._input_now('obstacles')
        if now_s is not None:
            limit = self.session.params.max_markers
            self.session.on_obstacles(self._decoded(
                raw, lambda b: wire.marker_array_view(b, limit), MarkerArray), now_s)
            self._after_input('obstacles')

    def _on_current(self, msg: TwistStamped) -> None:
        now_s = self._input_now('current', msg)
        if now_s is not None:
            self.session.on_current(msg, now_s)
            self._after_input('current')

    def _on_goal(self, msg: PoseStamped) -> None:
        now_s = self._input_now('goal_pose', msg)
        if now_s is None:
            return
        accepted = self.session.on_goal(msg, now_s)
        self._after_input('goal_pose')
        goal = self.session.goal
        if accepted and goal is not None and (goal.x_m, goal.y_m) != self._logged_goal:
            self._logged_goal = (goal.x_m, goal.y_m)    # a re-published goal is not news
            self.get_logger().info(f'goal ({goal.x_m:.1f}, {goal.y_m:.1f})')

    # -- the fixed-rate step ----------------------------------------------------------------

    def _on_timer(self) -> None:
        if not self._active or self.session is None:
            return                          # inactive: inputs are taken, nothing published
        now_s = self._now_s()
        self._apply_pending()
        result = self.session.tick(now_s)
        if result.state != self._last_state:
            self._log_state(result.state)
            self._last_state = result.state
            self._publish_diagnostics()
        out = result.output
        odom = self.session.odom
        if out is None or odom is None or result.odom_stamp_s is None:
            return
        p = self.session.params
        sp = self._setpoints
        if not sp.fill(out, odom.yaw_rad, result.odom_stamp_s, p.world_frame, p.base_frame,
                       p.guidance.cruise_speed_mps, p.heading_gain_per_s,
                       p.guidance.max_turn_rate_radps):
            self.get_logger().error('non-finite setpoint suppressed', throttle_duration_sec=5.0)
            return
        self.pub_course.publish(sp.course)
        self.pub_turn_rate.publish(sp.turn_rate)
        self.pub_gradient.publish(sp.gradient)
        self.pub_cmd_vel.publish(sp.cmd_vel)
        self._publish_markers(now_s, (odom.x_m, odom.y_m), out.gradient_xy)

    def _publish_markers(self, now_s: float, vehicle_xy: Tuple[float, float],
                         gradient_xy: Tuple[float, float]) -> None:
        rate = float(self.get_parameter('markers_rate_hz').value)
        if rate <= 0.0:
            return
        if self._last_markers_s is not None and 0.0 <= now_s - self._last_markers_s < 1.0 / rate:
            return
        self._last_markers_s = now_s
        # Nobody listens: nothing is built or serialised. A new listener gets the zones drawn
        # from scratch (DELETEALL first) at once.
        listeners = self.pub_markers.get_subscription_count()
        if listeners > self._marker_listeners:
            self._zones_drawn_s = None
        self._marker_listeners = listeners
        if listeners == 0:
            return
        p = self.session.params
        goal = self.session.goal
        zones = self.session.zones
        circle = getattr(self.session.core, 'loiter_circle', None)
        loiter = circle[:3] if circle is not None else None
        common = {'stamp': messages.time_from_s(now_s), 'world_frame': p.world_frame,
                  'vehicle_xy': vehicle_xy, 'gradient_xy': gradient_xy,
                  'goal_xy': (goal.x_m, goal.y_m) if goal else None,
                  'goal_tolerance_m': p.goal_tolerance_m, 'loiter': loiter}
        delete_loiter = self._loiter_drawn and loiter is None
        self._loiter_drawn = loiter is not None
        # Zones are redrawn only when they change (or every ZONES_REDRAW_S for late joiners);
        # otherwise only the arrow and the goal are replaced.
        if ((zones is not self._drawn_zones and zones != self._drawn_zones)
                or self._drawn_key != (p.guidance.method, self._ring_m(p.guidance))
                or self._zones_drawn_s is None
                or not 0.0 <= now_s - self._zones_drawn_s < ZONES_REDRAW_S):
            self._drawn_zones = zones
            self._drawn_key = (p.guidance.method, self._ring_m(p.guidance))
            self._zones_drawn_s = now_s
            self.pub_markers.publish(messages.zone_markers(
                zones, method=p.guidance.method, ring_width_m=self._ring_m(p.guidance),
                **common))
        else:
            self.pub_markers.publish(messages.vehicle_markers(**common,
                                                              delete_loiter=delete_loiter))

    @staticmethod
    def _ring_m(g: GuidanceParams) -> float:
        """Return the width [m] of the method's blending ring (inner for geometric)."""
        return g.inner_ring_m if g.method == 'geometric' else g.ring_width_m

    def _log_state(self, state: str) -> None:
        logger = self.get_logger()
        if state in ('no_odom', 'stale_odom', 'error'):
            logger.error(f'no setpoints: {state}', throttle_duration_sec=2.0)
        else:
            logger.info(f'state: {state}', throttle_duration_sec=1.0)

    def _publish_diagnostics(self) -> None:
        now_s = self._now_s()
        if self.session is None:
            level, message = D.OK, self._lifecycle
            values = {D.LIFECYCLE: self._lifecycle, D.STATE: self._lifecycle,
                      D.METHOD: str(self.get_parameter('method').value)}
        elif not self._active:
            self.session.observe(now_s)
            _, _, values = self.session.diagnostics(now_s)
            level, message = D.OK, 'inactive: no setpoints (inputs are taken)'
            values[D.STATE] = 'inactive'
            values[D.LIFECYCLE] = 'inactive'
        else:
            level, message, values = self.session.diagnostics(now_s)
            values[D.LIFECYCLE] = 'active'
        self.pub_diagnostics.publish(messages.diagnostic_array(
            level, message, values, messages.time_from_s(now_s),
            name=f'{self.get_name()}: guidance', hardware_id=self.get_fully_qualified_name()))


def _one_line(exc: BaseException) -> str:
    return one_line(exc, max_chars=None, empty=type(exc).__name__)


USAGE = """usage: guidance_node [-h] [--ros-args -p NAME:=VALUE ... --params-file FILE ...]

Reactive obstacle avoidance for AUVs (geometric gradient lines, DeepC 2005).
Subscribes odom, obstacles, current, goal_pose; publishes guidance/course, guidance/turn_rate,
guidance/gradient, guidance/cmd_vel, guidance/markers and /diagnostics at rate_hz.

parameters (ROS parameters, --ros-args -p NAME:=VALUE):
"""


FINALIZED_LINGER_S = 0.3
"""After the shutdown transition the process spins this long (the service answer leaves), then
exits 0 [s]."""


def _spin(node: GuidanceNode) -> int:
    executor = make_executor(str(node.get_parameter('executor').value))
    executor.add_node(node)
    # The modules, the node and its session are built: the collector need not scan them again
    # (a full collection walks every object, ~0.5 M after numpy, scipy and rclpy are imported).
    gc.collect()
    gc.freeze()
    while rclpy.ok() and not node.finalized:
        executor.spin_once(timeout_sec=0.5)
    end = time.monotonic() + FINALIZED_LINGER_S
    while rclpy.ok() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    return 0


def main(args: Optional[List[str]] = None) -> int:
    """Run guidance_node until shutdown; return the exit code."""
    return node_params.node_main('guidance_node', USAGE, PARAMETERS, args, GuidanceNode, _spin)


if __name__ == '__main__':
    sys.exit(main())
