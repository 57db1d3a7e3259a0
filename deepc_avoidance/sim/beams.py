"""
Raw-scan sonar model: beams cast against the true shapes (pure numpy, no rclpy).

Produces the field values of a ``sensor_msgs/LaserScan`` in the sonar frame (``sonar_link``,
mounted on the body at ``sonar.mount``; x forward, y left, angles CCW, REP-103/REP-117):

* ``mode: sector``: every ping measures ``beams`` beams spread evenly over ``fov_deg`` at once
  (``time_increment`` 0), at ``rate_hz``.
* ``mode: scanning``: a mechanically scanning head sweeps ``fov_deg`` from its right edge to
  its left edge in ``sweep_period_s`` with ``beams`` beams per sweep, then flies back. Each
  ping (at ``rate_hz``) publishes the beams measured since the previous one, with
  ``time_increment`` = sweep_period_s / beams; every beam is cast from the vehicle pose and
  against the obstacles at its own time. A ping that spans the fly-back is split in two scans.

Each beam returns the range to the first true boundary it hits (circles and ellipses, moving
ones at the beam's time), ``+inf`` when none lies within ``range`` (REP-117: no return). Range
noise (Gaussian, ``range_noise_std``), beam dropouts (probability ``beam_dropout``: the return
is lost, +inf) and clutter (a Poisson number of false returns, mean ``clutter_per_scan`` per
``beams`` beams, at uniform random ranges, kept when nearer than the beam's true return) are
drawn from a seeded ``numpy.random.Generator``. Intensities: 1.0 for true returns, uniform in
[0.3, 1.0] for clutter.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, List, Optional, Sequence, Tuple

from deepc_avoidance.sim.scenario import ObstacleSpec, SonarSpec
import numpy as np

RANGE_MIN_M = 0.5
"""``range_min`` of the simulated scans [m]."""

Pose = Tuple[float, float, float]
"""(x [m], y [m], yaw [rad]) of the vehicle, world frame."""


@dataclass(frozen=True)
class ScanFields:
    """The field values of one ``sensor_msgs/LaserScan`` (header frame: ``sonar_link``)."""

    stamp_s: float
    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: np.ndarray
    intensities: np.ndarray


def ray_ranges(ox: np.ndarray, oy: np.ndarray, bearing: np.ndarray,
               obstacles: Sequence[ObstacleSpec], max_range_m: float) -> np.ndarray:
    """
    Return the range of the first hit of each ray (+inf for none within ``max_range_m``).

    :param ox, oy: (n,) ray origins, world frame [m].
    :param bearing: (n,) ray directions, world frame [rad].
    :param obstacles: true shapes (ellipses; a ray starting inside one hits at range 0).
    """
    best = np.full(len(bearing), np.inf)
    dx, dy = np.cos(bearing), np.sin(bearing)
    for o in obstacles:
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        px, py = ox - o.x, oy - o.y
        lx, ly = (c * px + s * py) / o.a, (-s * px + c * py) / o.b
        ux, uy = (c * dx + s * dy) / o.a, (-s * dx + c * dy) / o.b
        qa = ux * ux + uy * uy
        qb = 2.0 * (lx * ux + ly * uy)
        qc = lx * lx + ly * ly - 1.0
        disc = qb * qb - 4.0 * qa * qc
        with np.errstate(invalid='ignore'):
            root = (-qb - np.sqrt(disc)) / (2.0 * qa)
        t = np.where(qc <= 0.0, 0.0, np.where((disc >= 0.0) & (root >= 0.0), root, np.inf))
        np.minimum(best, t, out=best)
    best[best > max_range_m] = np.inf
    return best


class BeamSonar:
    """
    A raw-scan sonar on a simulated vehicle.

    Example::

        sonar = BeamSonar(scenario.sonar, seed=0)
        if sonar.due(t_s):
            for fields in sonar.ping(t_s, world.obstacle_specs_at, pose_at):
                publish(fields)
    """

    def __init__(self, spec: SonarSpec, *, seed: int = 0) -> None:
        """Create the sonar; ``seed`` makes noise, dropouts and clutter reproducible."""
        self.spec = spec
        self.rng = np.random.default_rng(seed)
        self.period_s = 1.0 / spec.rate_hz
        self.fov_rad = math.radians(spec.fov_deg)
        self._next_ping_s: Optional[float] = None
        self._next_beam = 0              # scanning: global index of the next beam to measure
        self._sweep_start_s: Optional[float] = None
        self.pings = 0

    def due(self, t_s: float) -> bool:
        """Tell whether a ping is due at simulated time t_s (first ping at the first call)."""
        return self._next_ping_s is None or t_s >= self._next_ping_s - 1e-9

    def reset(self) -> None:
        """Restart (e.g. after time jumped back): the next call of :meth:`due` pings."""
        self._next_ping_s = None
        self._sweep_start_s = None
        self._next_beam = 0

    @property
    def beam_period_s(self) -> float:
        """Time between two beams of the scanning head [s]."""
        return self.spec.sweep_period_s / self.spec.beams

    def beam_angles(self) -> np.ndarray:
        """Beam angles of a sector ping in the sonar frame [rad] (right edge to left edge)."""
        n = self.spec.beams
        if n == 1:
            return np.zeros(1)
        half = 0.5 * self.fov_rad
        if self.spec.fov_deg >= 360.0:
            return -math.pi + 2.0 * math.pi * np.arange(n) / n
        return -half + self.fov_rad * np.arange(n) / (n - 1)

    def ping(self, t_s: float, obstacles_at: Callable[[float], Sequence[ObstacleSpec]],
             pose_at: Callable[[float], Pose]) -> List[ScanFields]:
        """
        Ping now: the scans measured since the previous ping.

        :param t_s: ping time [s].
        :param obstacles_at: true obstacles at a time.
        :param pose_at: vehicle pose at a time (the simulator's, interpolated for scanning).
        :return: One scan (sector) or one or two (scanning, split at the fly-back).
        """
        if self._next_ping_s is None:
            self._next_ping_s = t_s
        while self._next_ping_s <= t_s + 1e-9:
            self._next_ping_s += self.period_s
        self.pings += 1
        if self.spec.mode == 'sector':
            angles = self.beam_angles()
            times = np.full(len(angles), t_s)
            return [self._cast(t_s, angles, times, 0.0, obstacles_at, pose_at, 1.0)]
        return self._scanning(t_s, obstacles_at, pose_at)

    def _scanning(self, t_s: float, obstacles_at: Callable[[float], Sequence[ObstacleSpec]],
                  pose_at: Callable[[float], Pose]) -> List[ScanFields]:
        n = self.spec.beams
        dt = self.beam_period_s
        if self._sweep_start_s is None:
            self._sweep_start_s = t_s - self.period_s
            self._next_beam = 0
        last = int(math.floor((t_s - self._sweep_start_s) / dt + 1e-9))
        out: List[ScanFields] = []
        step = self.fov_rad / n
        while self._next_beam <= last:
            start = self._next_beam
            sweep_end = (start // n + 1) * n - 1
            stop = min(last, sweep_end)
            k = np.arange(start, stop + 1)
            times = self._sweep_start_s + k * dt
            angles = -0.5 * self.fov_rad + (k % n + 0.5) * step
            out.append(self._cast(float(times[0]), angles, times, dt, obstacles_at, pose_at,
                                  len(k) / n))
            self._next_beam = stop + 1
        return out

    def _cast(self, stamp_s: float, angles: np.ndarray, times: np.ndarray, time_increment: float,
              obstacles_at: Callable[[float], Sequence[ObstacleSpec]],
              pose_at: Callable[[float], Pose], fraction: float) -> ScanFields:
        spec = self.spec
        m = spec.mount
        ranges = np.full(len(angles), np.inf)
        unique_times = np.unique(times)
        for t in unique_times:
            sel = times == t
            x, y, yaw = pose_at(float(t))
            c, s = math.cos(yaw), math.sin(yaw)
            ox, oy = x + c * m.x - s * m.y, y + s * m.x + c * m.y
            bearing = yaw + m.yaw + angles[sel]
            count = int(sel.sum())
            ranges[sel] = ray_ranges(np.full(count, ox), np.full(count, oy), bearing,
                                     obstacles_at(float(t)), spec.range_m)
        # draw in a fixed order: noise, dropout, clutter (reproducible whatever is hit)
        noise = self.rng.normal(0.0, 1.0, len(ranges)) * spec.range_noise_std_m
        lost = self.rng.random(len(ranges)) < spec.beam_dropout
        hit = np.isfinite(ranges)
        ranges = np.where(hit, np.clip(ranges + noise, RANGE_MIN_M, spec.range_m), ranges)
        ranges[lost] = np.inf
        intensities = np.where(np.isfinite(ranges), 1.0, 0.0)
        clutter = int(self.rng.poisson(spec.clutter_per_scan * fraction))
        if clutter:
            beams = self.rng.integers(0, len(ranges), clutter)
            fake = self.rng.uniform(RANGE_MIN_M, spec.range_m, clutter)
            level = self.rng.uniform(0.3, 1.0, clutter)
            for b, r, i in zip(beams, fake, level):
                if r < ranges[b]:
                    ranges[b], intensities[b] = r, i
        increment = float(angles[1] - angles[0]) if len(angles) > 1 else (
            self.fov_rad / spec.beams if spec.mode == 'scanning' else 1e-3)
        if increment == 0.0:
            increment = 1e-3
        return ScanFields(stamp_s, float(angles[0]), float(angles[-1]), increment,
                          time_increment, self.period_s, RANGE_MIN_M, spec.range_m,
                          ranges, intensities)
