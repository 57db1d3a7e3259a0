"""
Offline closed loop: world + sonar -> GuidanceSession -> setpoints -> autopilot + vehicle.

Pure Python, no rclpy, no DDS: the loop ``benchmark`` and the tests run. It uses the SAME
``GuidanceSession`` as ``guidance_node`` (inputs as plain ``push_*`` values, one ``tick`` per
guidance period at the session's ``rate_hz``) and the same vehicle model as ``sim_vehicle``.

The vehicle, world, sonar, time, trajectory and end of the run are the ``SimStepper`` of
``sim_vehicle`` (``deepc_avoidance.sim.stepper``). Per simulation step of ``dt_s`` (simulated
seconds):

1. odometry of the vehicle state goes to the session (every step);
2. when the sonar is due, its detections go to the session as ``MarkerUpdate`` values
   (``ground_truth=True``: every true obstacle, exact, every guidance period);
3. when a guidance period is due, the session ticks (compute time measured with
   ``time.perf_counter`` around ``tick``); its course and turn-rate setpoints are held;
4. the vehicle's autopilot follows the held setpoints under the scenario's turn-rate limit
   (``vehicle.max_turn_rate`` is also the guidance's ``max_turn_rate``).

The run ends when the vehicle is within ``goal_tolerance`` of the goal or at ``max_time``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import math
import time
from typing import Any, Dict, List, Mapping, Optional, Tuple

from deepc_avoidance.adapters import CurrentSample, GoalSample, MarkerUpdate, OdomSample
from deepc_avoidance.params import (scenario_session_params, session_params as node_params,
                                    SessionParams)
from deepc_avoidance.session import GuidanceSession
from deepc_avoidance.sim.faults import FaultyInputs
from deepc_avoidance.sim.metrics import flyability, VelocityAudit
from deepc_avoidance.sim.scan_sensor import ScanSensor
from deepc_avoidance.sim.scenario import Scenario
from deepc_avoidance.sim.sonar import SonarDetection
from deepc_avoidance.sim.stepper import SimStepper, vehicle_params  # noqa: F401 - re-exported
from deepc_avoidance.types import GuidanceParams

CURRENT_PERIOD_S = 1.0
"""The current estimate is sent to the guidance this often [s]."""


@dataclass
class RunResult:
    """
    Time series and result row of one run.

    :ivar scenario: the scenario run.
    :ivar method: guidance method.
    :ivar row: the result row (``deepc_avoidance.sim.metrics.result_row``).
    :ivar t_s, x_m, y_m, yaw_rad, r_radps: vehicle state per simulation step (r = actual rate).
    :ivar tick_t_s: time of each guidance tick that produced setpoints [s].
    :ivar turn_rate_radps, course_rad: published setpoints of those ticks.
    :ivar sector, inside_zone, goal_in_zone: guidance status of those ticks.
    :ivar step_us: compute time of every guidance tick [us].
    :ivar reached: goal reached; ``time_to_goal_s`` its time (None otherwise).
    :ivar zones: safety zones of the last guidance tick (for plots).
    :ivar detections: number of sonar detections delivered to the guidance.
    :ivar trapped_t_s: times of the guidance ticks that reported the vehicle trapped [s].
    :ivar fault_counts: what the scenario's ``faults`` did (``sim/faults.py``; empty: none).
    """

    scenario: Scenario
    method: str
    row: Dict[str, Any] = field(default_factory=dict)
    t_s: List[float] = field(default_factory=list)
    x_m: List[float] = field(default_factory=list)
    y_m: List[float] = field(default_factory=list)
    yaw_rad: List[float] = field(default_factory=list)
    r_radps: List[float] = field(default_factory=list)
    tick_t_s: List[float] = field(default_factory=list)
    turn_rate_radps: List[float] = field(default_factory=list)
    course_rad: List[float] = field(default_factory=list)
    sector: List[int] = field(default_factory=list)
    inside_zone: List[bool] = field(default_factory=list)
    goal_in_zone: List[bool] = field(default_factory=list)
    step_us: List[float] = field(default_factory=list)
    reached: bool = False
    time_to_goal_s: Optional[float] = None
    zones: Tuple[Any, ...] = ()
    detections: int = 0
    trapped_t_s: List[float] = field(default_factory=list)
    fault_counts: Dict[str, int] = field(default_factory=dict)


def guidance_params(scenario: Scenario, method: str,
                    overrides: Optional[Mapping[str, Any]] = None) -> GuidanceParams:
    """
    Guidance parameters for a scenario: vehicle length, cruise speed and turn-rate limit.

    :param scenario: the scenario (its vehicle sets length, cruise speed, max turn rate).
    :param method: guidance method.
    :param overrides: further ``GuidanceParams`` fields by name.
    :raises ValueError: an override names no field of ``GuidanceParams``.
    """
    params = scenario_session_params(scenario, method).guidance
    if overrides:
        names = {f.name for f in fields(GuidanceParams)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ValueError(f'unknown GuidanceParams field(s): {", ".join(unknown)}')
        params = replace(params, **dict(overrides))
    return params


def session_params(scenario: Scenario, method: str, *, rate_hz: float = 10.0,
                   guidance_overrides: Optional[Mapping[str, Any]] = None,
                   session_overrides: Optional[Mapping[str, Any]] = None,
                   params: Optional[Mapping[str, Any]] = None) -> SessionParams:
    """Build the session parameters of a run (``deepc_avoidance.params.scenario_values``).

    ``params``: guidance_node parameter values by name (``deepc_avoidance.params``), applied
    over the scenario's; then the field overrides.
    """
    out = scenario_session_params(scenario, method, rate_hz=rate_hz)
    if params:
        out = node_params(params, base=out)
    if guidance_overrides:
        guidance_params(scenario, method, guidance_overrides)    # the names are checked
        out = replace(out, guidance=replace(out.guidance, **dict(guidance_overrides)))
    if session_overrides:
        out = replace(out, **dict(session_overrides))
    return out


SENSORS = ('markers', 'scan')
"""Values of ``sensor``: the obstacle-list sonar, or raw scans through ``sonar_obstacles``."""


def sensor_of(scenario: Scenario, sensor: Optional[str] = None) -> str:
    """Return the sensor of a run: ``sensor`` if given, else the scenario's (``scan`` or not).

    :raises ValueError: an unknown sensor.
    """
    if sensor is None:
        return 'scan' if scenario.sonar.output == 'scan' else 'markers'
    if sensor not in SENSORS:
        raise ValueError(f'sensor must be one of {", ".join(SENSORS)}, got {sensor!r}')
    return sensor


def detection_to_update(det: SonarDetection) -> MarkerUpdate:
    """Convert a sonar detection to the session's ``MarkerUpdate``."""
    return MarkerUpdate(key=det.key, action=det.action, stamp_s=det.stamp_s, frame=det.frame,
                        x_m=det.x_m, y_m=det.y_m, yaw_rad=det.yaw_rad, a_m=det.a_m,
                        b_m=det.b_m, lifetime_s=det.lifetime_s)


class _OfflineLoop:
    """The guidance side of one offline run: inputs to the session, ticks, held setpoints."""

    def __init__(self, sim: SimStepper, session: GuidanceSession, result: RunResult, *,
                 rate_hz: float, ground_truth: bool, sonar_frame: str,
                 scan: Optional[ScanSensor] = None,
                 faults: Optional[FaultyInputs] = None) -> None:
        self.sim = sim
        self.faults = faults    # None: inputs reach the session as measured
        self.session = session
        self.result = result
        self.ground_truth = ground_truth
        self.sonar_frame = sonar_frame
        self.scan = scan
        self.tick_period = 1.0 / rate_hz
        self.next_tick = 0.0
        self.next_current = 0.0
        self.course = sim.scenario.vehicle.yaw
        self.turn_rate_ff = 0.0
        self.velocity_audit = VelocityAudit()

    def sense(self, t: float, tick_due: bool) -> None:
        """Send odometry, the current when due and the obstacles (sonar or ground truth)."""
        st = self.sim.vehicle.state
        session = self.session
        odom = OdomSample(t, st.x_m, st.y_m, st.yaw_rad, st.vx_mps, st.vy_mps)
        if self.faults is None:
            session.push_odom(odom, t)
        else:
            self.faults.odom.send(t, odom)
        if t >= self.next_current - 1e-9:
            cx, cy = self.sim.current()
            session.push_current(CurrentSample(t, cx, cy), t)
            self.next_current += CURRENT_PERIOD_S
        if self.scan is not None:
            self.sense_scan(t, st)
        elif self.ground_truth:
            if tick_due:
                session.push_markers([MarkerUpdate(f'truth/{o.obstacle_id}', 'add', t, 'world',
                                                   o.x, o.y, o.yaw, o.a, o.b, 0.0)
                                      for o in self.sim.obstacles()], t)
        elif self.sim.sonar_due():
            dets = self.sim.ping(self.sonar_frame)
            self.result.detections += sum(d.action == 'add' and d.stamp_s == t for d in dets)
            if dets:
                self.push_sonar([detection_to_update(d) for d in dets], t)

    def sense_scan(self, t: float, st: Any) -> None:
        """Raw scans through the ``sonar_obstacles`` core (``--sensor scan``)."""
        self.scan.push_pose(t, st.x_m, st.y_m, st.yaw_rad)
        if self.scan.due(t):
            updates = self.scan.ping(t, self.sim.world.obstacle_specs_at)
            self.result.detections += sum(u.action == 'add' for u in updates)
            if updates:
                self.push_sonar(updates, t)

    def push_sonar(self, updates: List[MarkerUpdate], t: float) -> None:
        """Send one sonar obstacle list (through the faulty link when there is one)."""
        if self.faults is None:
            self.session.push_markers(updates, t)
        else:
            self.faults.sonar.send(t, updates)

    def tick(self, t: float) -> None:
        """Tick the session once (timed) and hold the setpoints it gives."""
        result = self.result
        self.next_tick += self.tick_period
        start = time.perf_counter()
        tick = self.session.tick(t)
        result.step_us.append((time.perf_counter() - start) * 1e6)
        out = tick.output
        if out is not None:
            self.course = out.course_rad
            self.turn_rate_ff = out.turn_rate_radps
            result.tick_t_s.append(t)
            result.turn_rate_radps.append(out.turn_rate_radps)
            result.course_rad.append(out.course_rad)
            result.sector.append(out.sector)
            result.inside_zone.append(out.inside_zone)
            result.goal_in_zone.append(out.goal_in_zone)
            if getattr(self.session.core, 'trapped', None):
                result.trapped_t_s.append(t)
        elif tick.state == 'goal_reached':
            self.turn_rate_ff = 0.0

    def run(self) -> None:
        """Step until the goal or the end time."""
        sim = self.sim
        while True:
            t = sim.t_s
            sim.record()
            if sim.finished():
                break
            tick_due = t >= self.next_tick - 1e-9
            self.sense(t, tick_due)
            if self.faults is not None:
                self.faults.deliver(t)
            if tick_due:
                self.tick(t)
                if self.velocity_audit.due(t):
                    st = sim.vehicle.state
                    self.velocity_audit.observe(st.x_m, st.y_m, self.session.obstacles,
                                                sim.world.obstacle_specs_at(t))
            sim.advance(self.course, self.turn_rate_ff)


def run_offline(scenario: Scenario, method: str = 'geometric', *, seed: int = 0,
                dt_s: float = 0.05, rate_hz: float = 10.0, ground_truth: bool = False,
                sonar_frame: str = 'world',
                guidance_overrides: Optional[Mapping[str, Any]] = None,
                session_overrides: Optional[Mapping[str, Any]] = None,
                max_time_s: Optional[float] = None, sensor: Optional[str] = None,
                params: Optional[Mapping[str, Any]] = None) -> RunResult:
    """
    Fly one scenario in the offline closed loop.

    :param scenario: the validated scenario.
    :param method: guidance method (``geometric``, ``geometric_2005``, ``dipole``, ``apf``).
    :param seed: seed of the sonar's noise and dropouts.
    :param dt_s: simulation step [s] (the guidance ticks every ``1 / rate_hz``).
    :param rate_hz: guidance rate [Hz].
    :param ground_truth: give the guidance every true obstacle exactly (no sonar).
    :param sonar_frame: ``'world'`` or ``'body'`` frame of the sonar reports.
    :param guidance_overrides: ``GuidanceParams`` fields to override.
    :param session_overrides: ``SessionParams`` fields to override (not ``guidance``).
    :param max_time_s: end time [s] (default: the scenario's ``max_time``).
    :param sensor: ``'markers'`` (the obstacle-list sonar) or ``'scan'`` (the raw-scan sonar
        model and the ``sonar_obstacles`` core in the loop); default: ``scan`` when the
        scenario's ``sonar.output`` is ``scan``, else ``markers``.
    :param params: guidance_node parameter values by name (``deepc_avoidance.params``
        ``GUIDANCE_NODE``, e.g. ``{'safety_factor': 3.0}``) over the scenario's; None or
        empty: the scenario's alone.
    :return: the run's time series and result row.
    :raises ValueError: bad arguments (non-positive step or rate, unknown override, bad params).
    """
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f'dt_s must be finite and > 0, got {dt_s!r}')
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f'rate_hz must be finite and > 0, got {rate_hz!r}')
    sensor = sensor_of(scenario, sensor)
    sp = session_params(scenario, method, rate_hz=rate_hz,
                        guidance_overrides=guidance_overrides,
                        session_overrides=session_overrides, params=params)
    session = GuidanceSession(sp)
    sim = SimStepper(scenario, dt_s=dt_s, seed=seed, max_time_s=max_time_s)
    traj = sim.trajectory
    result = RunResult(scenario, method, t_s=traj.t_s, x_m=traj.x_m, y_m=traj.y_m,
                       yaw_rad=traj.yaw_rad, r_radps=traj.r_radps)
    gx, gy = scenario.goal
    session.push_goal(GoalSample(0.0, gx, gy), 0.0)
    scan = ScanSensor(scenario.sonar, seed=seed) if sensor == 'scan' else None
    faults = (FaultyInputs(scenario.faults, seed, session.push_odom, session.push_markers)
              if scenario.faults.active else None)
    loop = _OfflineLoop(sim, session, result, rate_hz=rate_hz, ground_truth=ground_truth,
                        sonar_frame=sonar_frame, scan=scan, faults=faults)
    loop.run()
    if faults is not None:
        result.fault_counts = dict(faults.counts())
    result.reached = sim.reached
    result.time_to_goal_s = sim.time_to_goal_s
    result.zones = session.zones
    result.row = sim.result_row(method, turn_rate_setpoints_radps=result.turn_rate_radps,
                                step_us=result.step_us, safety_factor=sp.guidance.safety_factor)
    result.row.update(flyability(result.turn_rate_radps, result.inside_zone, result.course_rad,
                                 result.r_radps))
    # raw scans: confirmed tracks and false tracks (never near a true obstacle; ScanSensor)
    result.row.update(scan.track_fields() if scan is not None else
                      dict.fromkeys(('confirmed_tracks', 'false_tracks', 'false_tracks_2m',
                                     'false_tracks_10m')))
    # the obstacle velocities the guidance used against the true ones (sim.metrics)
    result.row.update(loop.velocity_audit.fields())
    return result
