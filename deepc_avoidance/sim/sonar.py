"""
Forward-looking sonar model (pure Python + numpy, no rclpy).

At the sonar rate the sonar reports every true obstacle of which *any part* lies within
``range`` of the vehicle and within the field of view (``fov_deg`` total, centred on the
heading). Each report carries the obstacle's identity (ns ``sonar``, id = scenario id), its
centre with Gaussian position noise (``noise_std`` per axis, seeded ``numpy.random.Generator``),
its true semi-axes and orientation; each report is lost independently with probability
``dropout``. Reports are in the world frame or in the body frame of the vehicle pose at the
ping (REP-103 ENU / REP-103 body: x forward, y to port).

``list_style: deleteall`` publishes the way many sonar stacks keep RViz free of stale markers:
every ping is a DELETEALL followed by the complete list: the detections of this ping, and the
latest report of every obstacle seen within ``memory`` that this ping did not detect, re-sent
unchanged (same stamp, world frame). The detections are the same as with ``list_style: add``
(same random draws), only the way they are published differs.

Visibility is exact for ellipses: the nearest point of the ellipse within the (two convex
halves of the) field-of-view wedge is found from the unconstrained nearest point and, when
that lies outside the wedge half, from the first intersection of the half's edge ray with the
ellipse (the constrained minimum of a convex problem lies on the active constraint).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.sim.collision import closest_point_local, to_local
from deepc_avoidance.sim.scenario import ObstacleSpec, SonarSpec
import numpy as np

SONAR_NS = 'sonar'
"""Marker namespace of the sonar's obstacle reports."""

CYLINDER = 3
ADD = 0
DELETE = 2
DELETEALL = 3


@dataclass(frozen=True)
class SonarDetection:
    """
    One obstacle report, with the fields of a ``MarkerUpdate``.

    :ivar key: identity ``'sonar/<id>'`` (marker ns/id).
    :ivar ns, marker_id: marker namespace and id.
    :ivar action: ``'add'``, ``'delete'`` or ``'deleteall'``.
    :ivar stamp_s: time of the ping [s].
    :ivar frame: ``'world'`` or ``'body'``.
    :ivar x_m, y_m: centre in that frame [m].
    :ivar yaw_rad: orientation of the obstacle's x (a) axis in that frame [rad].
    :ivar a_m, b_m: semi-axes [m].
    :ivar lifetime_s: marker lifetime [s] (0 = until deleted / forgotten).
    """

    key: str
    ns: str
    marker_id: int
    action: str
    stamp_s: float
    frame: str
    x_m: float
    y_m: float
    yaw_rad: float
    a_m: float
    b_m: float
    lifetime_s: float = 0.0


def _ray_entry(a: float, b: float, ox: float, oy: float, dx: float, dy: float
               ) -> Optional[float]:
    """Smallest t >= 0 with (ox + t dx, oy + t dy) on/in the axis-aligned ellipse, or None."""
    # ((ox + t dx)/a)^2 + ((oy + t dy)/b)^2 = 1  ->  A t^2 + B t + C = 0
    qa = (dx / a) ** 2 + (dy / b) ** 2
    qb = 2.0 * (ox * dx / (a * a) + oy * dy / (b * b))
    qc = (ox / a) ** 2 + (oy / b) ** 2 - 1.0
    if qc <= 0.0:
        return 0.0
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0.0 or qa <= 0.0:
        return None
    root = (-qb - math.sqrt(disc)) / (2.0 * qa)
    return root if root >= 0.0 else None


def _angle_in(angle: float, lo: float, width: float) -> bool:
    """Tell whether angle lies in [lo, lo + width] (mod 2 pi), width in [0, pi]."""
    return (angle - lo) % (2.0 * math.pi) <= width + 1e-12


def nearest_distance_in_fov(obstacle: ObstacleSpec, x_m: float, y_m: float, yaw_rad: float,
                            fov_rad: float) -> float:
    """
    Distance from the vehicle to the nearest part of the obstacle inside the fov wedge [m].

    :param obstacle: the true obstacle (at the ping time).
    :param x_m, y_m, yaw_rad: vehicle pose.
    :param fov_rad: total field of view [rad], (0, 2 pi].

    :return: The distance (0 when the vehicle is inside the obstacle), +inf when no part of the
        obstacle is in the wedge.
    """
    lx, ly = to_local(obstacle.x, obstacle.y, obstacle.yaw, x_m, y_m)
    a, b = obstacle.a, obstacle.b
    if (lx / a) ** 2 + (ly / b) ** 2 <= 1.0:
        return 0.0
    qx, qy, _ = closest_point_local(a, b, lx, ly)
    free_dist = math.hypot(qx - lx, qy - ly)
    if fov_rad >= 2.0 * math.pi - 1e-12:
        return free_dist
    # bearing of the unconstrained nearest point, world frame
    c, s = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
    wx, wy = c * (qx - lx) - s * (qy - ly), s * (qx - lx) + c * (qy - ly)
    bearing = math.atan2(wy, wx)
    half = 0.5 * fov_rad
    best = math.inf
    for lo in (yaw_rad - half, yaw_rad):          # two convex halves, each <= pi wide
        if _angle_in(bearing, lo, half):
            return free_dist
        for edge in (lo, lo + half):
            ex, ey = math.cos(edge), math.sin(edge)
            # edge direction in the ellipse frame
            dx, dy = c * ex + s * ey, -s * ex + c * ey
            t = _ray_entry(a, b, lx, ly, dx, dy)
            if t is not None:
                best = min(best, t)
    return best


class Sonar:
    """
    A sonar that pings at a fixed rate and reports what it sees.

    Example::

        sonar = Sonar(scenario.sonar, seed=0)
        if sonar.due(t_s):
            detections = sonar.ping(t_s, world.obstacle_specs_at(t_s), x, y, yaw, frame='world')
    """

    def __init__(self, spec: SonarSpec, *, seed: int = 0) -> None:
        """Create the sonar; ``seed`` makes noise and dropouts reproducible."""
        self.spec = spec
        self.rng = np.random.default_rng(seed)
        self.period_s = 1.0 / spec.rate_hz
        self._next_ping_s: Optional[float] = None
        self.pings = 0
        self.seen_counts: Dict[int, int] = {}
        self._reported: Dict[int, SonarDetection] = {}   # latest report per id, world frame

    def due(self, t_s: float) -> bool:
        """Tell whether a ping is due at simulated time t_s (first ping at the first call)."""
        if self._next_ping_s is None:
            return True
        return t_s >= self._next_ping_s - 1e-9

    def reset(self) -> None:
        """Ping at the next call of :meth:`due` (e.g. after time jumped back)."""
        self._next_ping_s = None
        self._reported.clear()

    def visible(self, obstacle: ObstacleSpec, x_m: float, y_m: float, yaw_rad: float) -> bool:
        """Tell whether any part of the obstacle is within range and field of view."""
        # Every boundary point lies within max(a, b) of the centre, so an obstacle whose
        # centre is farther than range + max(a, b) is out of range whatever the wedge: the
        # exact root-finding below is skipped (with a margin, the same answer).
        reach = self.spec.range_m + max(obstacle.a, obstacle.b)
        if math.hypot(obstacle.x - x_m, obstacle.y - y_m) > reach * (1.0 + 1e-9) + 1e-6:
            return False
        fov = math.radians(self.spec.fov_deg)
        return nearest_distance_in_fov(obstacle, x_m, y_m, yaw_rad, fov) <= self.spec.range_m

    def ping(self, t_s: float, obstacles: Sequence[ObstacleSpec], x_m: float, y_m: float,
             yaw_rad: float, *, frame: str = 'world') -> List[SonarDetection]:
        """
        Ping now: detections of the visible obstacles (after noise and dropout).

        :param t_s: ping time [s].
        :param obstacles: true obstacles at t_s.
        :param x_m, y_m, yaw_rad: vehicle pose at t_s.
        :param frame: ``'world'`` or ``'body'``.

        :return: One ``add`` detection per visible, not dropped obstacle; with ``list_style:
            deleteall`` preceded by a ``deleteall`` and followed by the re-sent reports.
        """
        if frame not in ('world', 'body'):
            raise ValueError(f"frame must be 'world' or 'body', got {frame!r}")
        if self._next_ping_s is None:
            self._next_ping_s = t_s
        while self._next_ping_s <= t_s + 1e-9:
            self._next_ping_s += self.period_s
        self.pings += 1
        out: List[SonarDetection] = []
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        for o in obstacles:
            if not self.visible(o, x_m, y_m, yaw_rad):
                continue
            # draw the random numbers in a fixed order so results do not depend on dropouts
            noise = self.rng.normal(0.0, 1.0, 2) * self.spec.noise_std_m
            lost = self.rng.random() < self.spec.dropout
            if lost:
                continue
            self.seen_counts[o.obstacle_id] = self.seen_counts.get(o.obstacle_id, 0) + 1
            wx, wy = o.x + float(noise[0]), o.y + float(noise[1])
            if frame == 'world':
                px, py, pyaw = wx, wy, o.yaw
            else:
                dx, dy = wx - x_m, wy - y_m
                px, py = c * dx + s * dy, -s * dx + c * dy
                pyaw = math.atan2(math.sin(o.yaw - yaw_rad), math.cos(o.yaw - yaw_rad))
            key = f'{SONAR_NS}/{o.obstacle_id}'
            out.append(SonarDetection(key, SONAR_NS, o.obstacle_id, 'add', t_s, frame,
                                      px, py, pyaw, o.a, o.b, 0.0))
            self._reported[o.obstacle_id] = SonarDetection(
                key, SONAR_NS, o.obstacle_id, 'add', t_s, 'world', wx, wy, o.yaw, o.a, o.b, 0.0)
        if self.spec.list_style == 'deleteall':
            return self._complete_list(t_s, out)
        return out

    def _complete_list(self, t_s: float, detections: List[SonarDetection],
                       ) -> List[SonarDetection]:
        """DELETEALL, this ping's detections, then the remembered reports not detected now."""
        fresh = {d.marker_id for d in detections}
        for oid in [i for i, d in self._reported.items() if t_s - d.stamp_s > self.spec.memory_s]:
            del self._reported[oid]
        resent = [d for oid, d in sorted(self._reported.items()) if oid not in fresh]
        deleteall = SonarDetection('', '', 0, 'deleteall', t_s, 'world',
                                   0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        return [deleteall] + detections + resent


def yaw_to_quaternion(yaw_rad: float) -> Tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by yaw about +z."""
    return (0.0, 0.0, math.sin(0.5 * yaw_rad), math.cos(0.5 * yaw_rad))


def marker_fields(det: SonarDetection, frame_id: str, *, height_m: float = 2.0) -> Dict:
    """
    Field values of a ``visualization_msgs/Marker`` for one detection.

    :param det: the detection.
    :param frame_id: header frame id matching ``det.frame`` (e.g. ``map`` or ``base_link``).
    :param height_m: scale.z of the cylinder [m] (display only).

    :return: A dict: ``frame_id, stamp_s, ns, id, type (3 = CYLINDER), action (0/2/3), position
        (x, y, z), orientation (x, y, z, w), scale (x, y, z) = (2a, 2b, height), color
        (r, g, b, a), lifetime_s``.
    """
    action = {'add': ADD, 'delete': DELETE, 'deleteall': DELETEALL}[det.action]
    return {
        'frame_id': frame_id,
        'stamp_s': det.stamp_s,
        'ns': det.ns,
        'id': det.marker_id,
        'type': CYLINDER,
        'action': action,
        'position': (det.x_m, det.y_m, 0.0),
        'orientation': yaw_to_quaternion(det.yaw_rad),
        'scale': (2.0 * det.a_m, 2.0 * det.b_m, height_m),
        'color': (1.0, 0.5, 0.0, 0.8),
        'lifetime_s': det.lifetime_s,
    }


def truth_marker_fields(obstacle: ObstacleSpec, stamp_s: float, frame_id: str, *,
                        height_m: float = 2.0) -> Dict:
    """Field values of a ``visualization_msgs/Marker`` of a TRUE obstacle (``sim/truth``)."""
    det = SonarDetection(f'truth/{obstacle.obstacle_id}', 'truth', obstacle.obstacle_id, 'add',
                         stamp_s, 'world',
                         obstacle.x, obstacle.y, obstacle.yaw, obstacle.a, obstacle.b, 0.0)
    fields = marker_fields(det, frame_id, height_m=height_m)
    fields['color'] = (0.6, 0.6, 0.6, 0.9)
    return fields
