"""Analytic scans and small simulations shared by the perception tests (no rclpy)."""

import math
from typing import List, Sequence, Tuple

from deepc_avoidance.perception.pipeline import perceive, PerceptionParams, SonarPerception
from deepc_avoidance.perception.returns import Mount, PoseHistory, Scan
from deepc_avoidance.sim.beams import BeamSonar, ray_ranges
from deepc_avoidance.sim.scenario import ObstacleSpec, SonarMount, SonarSpec
import numpy as np


def circle(oid: int, x: float, y: float, r: float, vx: float = 0.0,
           vy: float = 0.0) -> ObstacleSpec:
    """Return a true circle."""
    return ObstacleSpec(oid, x, y, r, r, 0.0, vx, vy)


def fan_scan(obstacles: Sequence[ObstacleSpec], *, beams: int = 256, fov_deg: float = 120.0,
             max_range: float = 150.0, stamp_s: float = 0.0, frame: str = 'world',
             origin: Tuple[float, float, float] = (0.0, 0.0, 0.0),
             noise_std: float = 0.0, seed: int = 0) -> Scan:
    """Return an exact (or noisy) sector scan cast from ``origin`` (the scan frame pose)."""
    fov = math.radians(fov_deg)
    angles = -0.5 * fov + fov * np.arange(beams) / (beams - 1)
    ox, oy, yaw = origin
    ranges = ray_ranges(np.full(beams, ox), np.full(beams, oy), yaw + angles, obstacles,
                        max_range)
    if noise_std:
        rng = np.random.default_rng(seed)
        ranges = np.where(np.isfinite(ranges), ranges + rng.normal(0, noise_std, beams), ranges)
    if frame == 'world':
        # a world-frame scan starts at the world origin: cast from there
        assert origin == (0.0, 0.0, 0.0)
    return Scan(stamp_s, frame, float(angles[0]), float(angles[1] - angles[0]), 0.0, 0.5,
                max_range, ranges)


def outline(o: ObstacleSpec, n: int = 180) -> np.ndarray:
    """Return points on the true boundary of an obstacle (n, 2)."""
    th = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    c, s = math.cos(o.yaw), math.sin(o.yaw)
    px, py = o.a * np.cos(th), o.b * np.sin(th)
    return np.column_stack([o.x + c * px - s * py, o.y + s * px + c * py])


def inside(shape, points: np.ndarray, slack_m: float = 0.0) -> np.ndarray:
    """Tell which points lie inside the shape's ellipse grown by ``slack_m``."""
    c, s = math.cos(shape.yaw_rad), math.sin(shape.yaw_rad)
    t = points - (shape.x_m, shape.y_m)
    u = (c * t[:, 0] + s * t[:, 1]) / (shape.a_m + slack_m)
    v = (-s * t[:, 0] + c * t[:, 1]) / (shape.b_m + slack_m)
    return u * u + v * v <= 1.0 + 1e-9


def simulate(obstacles: Sequence[ObstacleSpec], *, duration_s: float, spec: SonarSpec = None,
             params: PerceptionParams = None, seed: int = 0,
             pose_at=lambda t: (0.0, 0.0, 0.0), every=None):
    """
    Run the beam sonar and the perception pipeline; return (perception, list of updates).

    ``every(t, perception, updates)`` is called after each ping.
    """
    spec = spec or SonarSpec(beams=256, mount=SonarMount(0.0, 0.0, 0.0))
    params = params or PerceptionParams(mount=Mount(spec.mount.x, spec.mount.y, spec.mount.yaw))
    sonar = BeamSonar(spec, seed=seed)
    perception = SonarPerception(params)
    history: List = []
    t = 0.0
    dt = 0.1
    while t <= duration_s + 1e-9:
        x, y, yaw = pose_at(t)
        perception.poses.push(t, x, y, yaw)
        if sonar.due(t):
            scans = sonar.ping(t, lambda tt: [o.at(tt) for o in obstacles], pose_at)
            updates = perceive(perception, scans)
            history.append((t, updates))
            if every is not None:
                every(t, perception, updates)
        t = round(t + dt, 9)
    return perception, history


def static_poses(t0: float = -10.0, t1: float = 1000.0) -> PoseHistory:
    """Return the pose history of a vehicle at rest at the origin heading east."""
    poses = PoseHistory(history_s=1e9, max_gap_s=1e9)
    poses.push(t0, 0.0, 0.0, 0.0)
    poses.push(t1, 0.0, 0.0, 0.0)
    return poses
