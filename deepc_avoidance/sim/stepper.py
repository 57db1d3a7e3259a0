"""
The simulation stepper shared by the offline runner and the ``sim_vehicle`` node (no rclpy).

One ``SimStepper`` is one simulated run of a scenario: the vehicle model, the world (true
obstacles and current), the sonar, simulated time ``t_s = k * dt_s``, the recorded trajectory,
collisions against the true obstacle shapes, the end of the run (goal within the scenario's
``goal_tolerance`` or ``max_time``) and the result row. The caller decides what the vehicle
steers by (the offline runner ticks a ``GuidanceSession`` in between, ``sim_vehicle`` takes the
setpoints it received over DDS) and what is sent where.

The sonar is a swappable part: anything with ``due(t_s)`` and ``ping(t_s, obstacles, x_m, y_m,
yaw_rad, frame=...)`` returning ``SonarDetection`` values (``SonarModel``) can be passed in,
e.g. a raw-scan beam-casting sonar; the default is the marker sonar of ``sim/sonar.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Dict, List, Optional, Protocol, Sequence, Tuple

from deepc_avoidance.sim.metrics import result_row
from deepc_avoidance.sim.scenario import ObstacleSpec, Scenario
from deepc_avoidance.sim.sonar import Sonar, SonarDetection
from deepc_avoidance.sim.vehicle import Vehicle, VehicleParams
from deepc_avoidance.sim.world import World

END_EPS_S = 1e-9
"""A run ends at ``max_time`` within this much [s] (``t_s`` is a multiple of ``dt_s``)."""


class SonarModel(Protocol):
    """What the stepper needs of a sonar."""

    def due(self, t_s: float) -> bool:
        """Tell whether a ping is due at ``t_s``."""

    def ping(self, t_s: float, obstacles: Sequence[ObstacleSpec], x_m: float, y_m: float,
             yaw_rad: float, *, frame: str = 'world') -> List[SonarDetection]:
        """Return the detections of one ping."""


def vehicle_params(scenario: Scenario) -> VehicleParams:
    """Return the vehicle model parameters of a scenario."""
    v = scenario.vehicle
    return VehicleParams(length_m=v.length, cruise_speed_mps=v.cruise_speed,
                         max_turn_rate_radps=v.max_turn_rate,
                         turn_time_constant_s=v.turn_time_constant,
                         heading_gain_per_s=v.heading_gain)


@dataclass
class Trajectory:
    """Recorded vehicle states: time [s], position [m], yaw [rad], actual yaw rate [rad/s]."""

    t_s: List[float] = field(default_factory=list)
    x_m: List[float] = field(default_factory=list)
    y_m: List[float] = field(default_factory=list)
    yaw_rad: List[float] = field(default_factory=list)
    r_radps: List[float] = field(default_factory=list)


@dataclass(frozen=True)
class Collision:
    """The first contact of the hull (circle of diameter L) with a true obstacle."""

    t_s: float
    obstacle_id: int
    clearance_m: float


class SimStepper:
    """One simulated run: vehicle + world + sonar, time, trajectory, collision, end, result."""

    def __init__(self, scenario: Scenario, *, dt_s: float = 0.05, seed: int = 0,
                 sonar: Optional[SonarModel] = None, max_time_s: Optional[float] = None,
                 watch_collisions: bool = False) -> None:
        """
        Create the run at t = 0 with the vehicle at the scenario's start.

        Args:
            scenario: the validated scenario.
            dt_s: simulation step [s].
            seed: seed of the default sonar's noise and dropouts.
            sonar: the sonar model (default: ``Sonar(scenario.sonar, seed=seed)``).
            max_time_s: end time [s] (default: the scenario's ``max_time``).
            watch_collisions: check the clearance at every recorded state (``collision``).
        """
        self.scenario = scenario
        self.dt_s = dt_s
        self.world = World(scenario)
        self.sonar: SonarModel = sonar if sonar is not None else Sonar(scenario.sonar, seed=seed)
        v = scenario.vehicle
        self.vehicle = Vehicle(vehicle_params(scenario), x_m=v.x, y_m=v.y, yaw_rad=v.yaw)
        self.vehicle.set_current(self.world.current_at(0.0))
        self.end_s = scenario.max_time if max_time_s is None else max_time_s
        self.watch_collisions = watch_collisions
        self.k = 0
        self.trajectory = Trajectory()
        self.collision: Optional[Collision] = None
        self.reached = False
        self.time_to_goal_s: Optional[float] = None

    @property
    def t_s(self) -> float:
        """Return the simulated time [s]."""
        return self.k * self.dt_s

    def record(self) -> Optional[Collision]:
        """Record the vehicle state at ``t_s``; return the collision if it begins here."""
        st = self.vehicle.state
        t = self.t_s
        traj = self.trajectory
        traj.t_s.append(t)
        traj.x_m.append(st.x_m)
        traj.y_m.append(st.y_m)
        traj.yaw_rad.append(st.yaw_rad)
        traj.r_radps.append(st.turn_rate_radps)
        if not self.watch_collisions or self.collision is not None:
            return None
        clearance, index = self.world.clearance(t, st.x_m, st.y_m)
        if math.isfinite(clearance) and clearance < self.scenario.vehicle.length / 2.0:
            self.collision = Collision(t, self.scenario.obstacles[index].obstacle_id, clearance)
            return self.collision
        return None

    def finished(self) -> bool:
        """Tell whether the run ends at ``t_s``: the goal is reached (latched) or time is up."""
        st = self.vehicle.state
        gx, gy = self.scenario.goal
        if math.hypot(gx - st.x_m, gy - st.y_m) <= self.scenario.goal_tolerance:
            self.reached = True
            self.time_to_goal_s = self.t_s
            return True
        return self.t_s >= self.end_s - END_EPS_S

    def current(self) -> Tuple[float, float]:
        """Return the true sea current at ``t_s`` [m/s]."""
        return self.world.current_at(self.t_s)

    def obstacles(self) -> List[ObstacleSpec]:
        """Return the true obstacles at ``t_s``."""
        return self.world.obstacle_specs_at(self.t_s)

    def sonar_due(self) -> bool:
        """Tell whether the sonar pings at ``t_s``."""
        return self.sonar.due(self.t_s)

    def ping(self, frame: str = 'world') -> List[SonarDetection]:
        """Ping the sonar from the vehicle's pose at ``t_s`` (reports in ``frame``)."""
        st = self.vehicle.state
        return self.sonar.ping(self.t_s, self.obstacles(), st.x_m, st.y_m, st.yaw_rad,
                               frame=frame)

    def advance(self, course_rad: float, turn_rate_ff_radps: float) -> None:
        """Step the vehicle by ``dt_s``: the autopilot follows the course, with feed-forward."""
        self.vehicle.step(self.dt_s, course_rad=course_rad, turn_rate_ff_radps=turn_rate_ff_radps,
                          current_xy=self.current())
        self.k += 1

    def result_row(self, method: str, *, turn_rate_setpoints_radps: Sequence[float],
                   step_us: Sequence[float] = (), **options: Any) -> Dict[str, Any]:
        """Return the result row of the run so far (``deepc_avoidance.sim.metrics``)."""
        traj = self.trajectory
        return result_row(self.scenario, method, t_s=traj.t_s, x_m=traj.x_m, y_m=traj.y_m,
                          turn_rate_setpoints_radps=turn_rate_setpoints_radps,
                          reached=self.reached, time_to_goal_s=self.time_to_goal_s,
                          step_us=step_us, **options)
