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

import math
from typing import Callable, Dict, List, Optional, Sequence

from deepc_avoidance.adapters import MarkerUpdate
from deepc_avoidance.perception.pipeline import perceive, PerceptionParams, SonarPerception
from deepc_avoidance.perception.returns import Mount, PoseHistory
from deepc_avoidance.sim.beams import BeamSonar, Pose, ScanFields
from deepc_avoidance.sim.collision import obstacle_signed_distance
from deepc_avoidance.sim.scenario import ObstacleSpec, SonarSpec
import numpy as np


FALSE_TRACK_DISTANCE_M = 5.0
"""A confirmed track whose centre stays farther than this from every true obstacle boundary
for its whole confirmed life is a false track [m]. 5 m is the association's gate at zero time
(``perception.tracks.GATE_M``, 3 m: the noise allowed of a centre estimate) plus one beam's
footprint at the default full range (120 deg / 128 beams at 150 m: 2.5 m, the widest a single
return is smeared sideways), rounded down: a track of a true body (its centre inside the body,
or on the part seen, even when the fan cuts it) comes within it at least once; a track that
never does is not that body. The run's rows also hold the counts at 2 m and 10 m
(``false_tracks_2m``, ``false_tracks_10m``) to show how much the figure depends on it."""


class TrackAudit:
    """
    Confirmed tracks against the ground truth: which of them never matched a true obstacle.

    After every ping, each confirmed track's centre is compared with the true obstacles at the
    track's stamp (its latest hit, so a mover's track is not judged against where the body
    moved since): its smallest signed distance to a true boundary over its confirmed life is
    kept. At the end, a track whose smallest distance stayed above ``distance_m`` is false.
    """

    def __init__(self) -> None:
        """Start with no track seen."""
        self.closest_m: Dict[int, float] = {}     # track id -> min distance to a true boundary

    def observe(self, perception: SonarPerception,
                obstacles_at: Callable[[float], Sequence[ObstacleSpec]]) -> None:
        """Compare the confirmed tracks of ``perception`` with the true obstacles."""
        truth: Dict[float, list] = {}
        for r in perception.confirmed():
            if r.stamp_s not in truth:
                truth[r.stamp_s] = [o.to_obstacle() for o in obstacles_at(r.stamp_s)]
            d = min((obstacle_signed_distance(o, r.x_m, r.y_m) for o in truth[r.stamp_s]),
                    default=math.inf)
            self.closest_m[r.track_id] = min(self.closest_m.get(r.track_id, math.inf), d)

    def confirmed(self) -> int:
        """Return the number of tracks that were confirmed."""
        return len(self.closest_m)

    def false_tracks(self, distance_m: float = FALSE_TRACK_DISTANCE_M) -> int:
        """Return the number of confirmed tracks never within ``distance_m`` of a true body."""
        return sum(1 for d in self.closest_m.values() if not d <= distance_m)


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
        self.audit = TrackAudit()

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
        """
        Ping now; return the obstacle list for the guidance (world frame, ns ``sonar``).

        The confirmed tracks are then checked against the true obstacles (``audit``).
        """
        self.last_scans = self.source.scans(t_s, obstacles_at)
        updates = perceive(self.perception, self.last_scans)
        self.audit.observe(self.perception, obstacles_at)
        return updates

    def track_fields(self) -> Dict[str, int]:
        """Return the result-row fields of the audit (confirmed and false tracks)."""
        audit = self.audit
        return {'confirmed_tracks': audit.confirmed(), 'false_tracks': audit.false_tracks(),
                'false_tracks_2m': audit.false_tracks(2.0),
                'false_tracks_10m': audit.false_tracks(10.0)}
