"""
The raw-scan sonar as the offline runner sees it: beam casting + the perception core (no rclpy).

``ScanSensor`` has the ``due`` / ``ping`` shape of ``sim.sonar.Sonar`` but its ping returns the
obstacle list of ``sonar_obstacles`` (``MarkerUpdate`` values: ADD of every confirmed track,
DELETE of dropped ones) computed from simulated raw scans, so ``benchmark --sensor scan`` and
``closed_loop --sensor scan`` run the same perception code as the node. Wiring it into
``sim/runner.py`` (after the layout refactor)::

    sensor = ScanSensor(scenario.sonar, seed=seed)
    ...
    sensor.push_pose(t, st.x_m, st.y_m, st.yaw_rad)          # every simulation step
    if sensor.due(t):
        session.push_markers(sensor.ping(t, world.obstacle_specs_at), t)
"""

from __future__ import annotations

from typing import Callable, List, Optional, Sequence

from deepc_avoidance.adapters import MarkerUpdate
from deepc_avoidance.perception.pipeline import perceive, PerceptionParams, SonarPerception
from deepc_avoidance.perception.returns import Mount, PoseHistory
from deepc_avoidance.sim.beams import BeamSonar, Pose, ScanFields
from deepc_avoidance.sim.scenario import ObstacleSpec, SonarSpec
import numpy as np


def default_perception_params(spec: SonarSpec) -> PerceptionParams:
    """Return the pipeline's default parameters with the scenario's sonar mount and range."""
    m = spec.mount
    return PerceptionParams(mount=Mount(m.x, m.y, m.yaw), max_range_m=spec.range_m)


class ScanSource:
    """The simulated raw-scan sonar alone: beam casting with the vehicle pose at each beam.

    ``sim_vehicle`` publishes its scans on ``sonar/scan``; ``ScanSensor`` feeds them to the
    perception core offline.
    """

    def __init__(self, spec: SonarSpec, *, seed: int = 0, history_s: float = 120.0) -> None:
        """Create the beam sonar (seeded noise, dropouts, clutter) and its pose history."""
        self.sonar = BeamSonar(spec, seed=seed)
        self.poses = PoseHistory(history_s=history_s)

    def push_pose(self, t_s: float, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Record the vehicle pose at ``t_s`` (every simulation step)."""
        self.poses.push(t_s, x_m, y_m, yaw_rad)

    def due(self, t_s: float) -> bool:
        """Tell whether a ping is due at ``t_s``."""
        return self.sonar.due(t_s)

    def reset(self) -> None:
        """Start afresh (time jumped back)."""
        self.sonar.reset()
        self.poses.clear()

    def pose_at(self, t_s: float) -> Pose:
        """Return the vehicle pose at ``t_s`` interpolated from the pushed poses."""
        pose = self.poses.interpolate(np.array([t_s]))
        if pose is None:
            raise ValueError(f'no vehicle pose near t = {t_s:g} s: push_pose first')
        return float(pose[0][0]), float(pose[1][0]), float(pose[2][0])

    def scans(self, t_s: float, obstacles_at: Callable[[float], Sequence[ObstacleSpec]]
              ) -> List[ScanFields]:
        """Ping now: the scans measured since the previous ping (LaserScan field values)."""
        return self.sonar.ping(t_s, obstacles_at, self.pose_at)


class ScanSensor:
    """A simulated raw-scan sonar followed by the ``sonar_obstacles`` core."""

    def __init__(self, spec: SonarSpec, *, seed: int = 0,
                 params: Optional[PerceptionParams] = None) -> None:
        """Create the sonar (seeded noise, dropouts, clutter) and the perception pipeline."""
        self.perception = SonarPerception(params or default_perception_params(spec))
        self.source = ScanSource(spec, seed=seed)
        self.source.poses = self.perception.poses      # one pose history: the node's odometry
        self.last_scans: List[ScanFields] = []

    def push_pose(self, t_s: float, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Record the vehicle pose (the odometry of the node; also used to cast the beams)."""
        self.perception.poses.push(t_s, x_m, y_m, yaw_rad)

    def due(self, t_s: float) -> bool:
        """Tell whether a ping is due at ``t_s``."""
        return self.source.due(t_s)

    def reset(self) -> None:
        """Start afresh (time jumped back)."""
        self.source.sonar.reset()
        self.perception.reset()

    def ping(self, t_s: float, obstacles_at: Callable[[float], Sequence[ObstacleSpec]],
             ) -> List[MarkerUpdate]:
        """Ping now; return the obstacle list for the guidance (world frame, ns ``sonar``)."""
        self.last_scans = self.source.scans(t_s, obstacles_at)
        return perceive(self.perception, self.last_scans)
