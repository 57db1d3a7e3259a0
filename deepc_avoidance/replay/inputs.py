"""
What replay and compare share: feeding bag inputs to a session, stamps, the ground truth.

``sim/truth`` (closed_loop bags) holds the true obstacles: only the summary uses them (the
clearance to the truth), the guidance never sees them.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.adapters import yaw_from_quaternion
from deepc_avoidance.bag import BagMessage, namespace_of, OUTPUT_ROLES, ROLE_SUFFIX_TYPE, stamp_ns
from deepc_avoidance.session import GuidanceSession
from deepc_avoidance.sim.collision import obstacle_signed_distance
from deepc_avoidance.types import Obstacle


def clearance(obstacles: Sequence[Obstacle], x_m: float, y_m: float) -> Optional[float]:
    """Smallest signed distance from (x, y) to the obstacles' true boundaries [m]."""
    if not obstacles:
        return None
    best = min(obstacle_signed_distance(ob, x_m, y_m) for ob in obstacles)
    return best if math.isfinite(best) else None


def stamp_of(message: BagMessage) -> int:
    """
    Return the stamp of an input [ns] (log time if unstamped).

    An obstacle list's stamp is its newest marker's: a tracker (``sonar_obstacles``) re-sends
    the tracks out of view with the stamps of their latest hits next to those of this scan,
    so the first marker's stamp may be a minute old while the list holds this scan's news.
    """
    msg = message.msg
    try:
        if message.role == 'obstacles':
            stamp = max((stamp_ns(m.header.stamp) for m in msg.markers), default=0)
        else:
            stamp = stamp_ns(msg.header.stamp)
    except (AttributeError, TypeError, ValueError):
        stamp = 0
    if message.role == 'odom':
        return stamp  # odometry stamped 0 is the start of sim time, not 'unstamped'
    return stamp if stamp > 0 else message.log_time_ns


class Truth:
    """
    The true obstacles of ``sim/truth`` (1 Hz), extrapolated to any time from their last two.

    Only for the summary: the guidance never sees them.
    """

    def __init__(self) -> None:
        self.tracks: Dict[str, List[Tuple[float, float, float, float, float, float]]] = {}

    def update(self, msg: Any, now_s: float) -> None:
        """Take one MarkerArray of true obstacles (ADD markers of type SPHERE/CYLINDER)."""
        for marker in getattr(msg, 'markers', ()):
            try:
                if int(marker.type) not in (2, 3) or int(marker.action) != 0:
                    continue
                stamp = stamp_ns(marker.header.stamp) * 1e-9 or now_s
                values = (stamp, float(marker.pose.position.x), float(marker.pose.position.y),
                          0.5 * float(marker.scale.x), 0.5 * float(marker.scale.y),
                          yaw_from_quaternion(marker.pose.orientation))
            except Exception:  # noqa: B902 - a bad truth marker only loses a summary value
                continue
            if all(math.isfinite(v) for v in values) and values[3] > 0.0 and values[4] > 0.0:
                track = self.tracks.setdefault(f'{marker.ns}/{marker.id}', [])
                track[:] = (track + [values])[-2:]

    def clearance(self, x_m: float, y_m: float, t_s: float) -> Optional[float]:
        """Return the smallest signed distance to the true obstacles at ``t_s`` [m]."""
        best: Optional[float] = None
        for key, track in self.tracks.items():
            t1, x1, y1, a, b, yaw = track[-1]
            vx = vy = 0.0
            if len(track) == 2 and track[1][0] > track[0][0]:
                dt = track[1][0] - track[0][0]
                vx, vy = (x1 - track[0][1]) / dt, (y1 - track[0][2]) / dt
            dt = max(0.0, t_s - t1)
            ob = Obstacle(key, x1 + vx * dt, y1 + vy * dt, max(a, b), min(a, b),
                          yaw if a >= b else yaw + 0.5 * math.pi)
            d = obstacle_signed_distance(ob, x_m, y_m)
            if math.isfinite(d) and (best is None or d < best):
                best = d
        return best


def feed(session: GuidanceSession, message: BagMessage, now_s: Optional[float] = None) -> bool:
    """Hand one input message to the session at ``now_s`` (default: its log time)."""
    if now_s is None:
        now_s = message.log_time_ns * 1e-9
    if message.role == 'odom':
        return session.on_odom(message.msg, now_s)
    if message.role == 'obstacles':
        session.on_obstacles(message.msg, now_s)
        return True
    if message.role == 'current':
        return session.on_current(message.msg, now_s)
    return session.on_goal(message.msg, now_s)


class OdomStamps:
    """Exact integer stamps of the accepted odometry samples (the session keeps float s)."""

    def __init__(self) -> None:
        self.latest_ns: Optional[int] = None

    def note(self, message: BagMessage, accepted: bool) -> None:
        if accepted:
            self.latest_ns = stamp_ns(message.msg.header.stamp)

    def exact(self, stamp_s: float) -> int:
        """Return the integer stamp of the sample whose float stamp is ``stamp_s``."""
        if self.latest_ns is not None and abs(self.latest_ns * 1e-9 - stamp_s) < 1e-6:
            return self.latest_ns
        return int(round(stamp_s * 1e9))


class OutputTopics:
    """Topic names of the replayed outputs: the odometry's namespace + ``guidance/...``."""

    def __init__(self, odom_topic: str) -> None:
        ns = namespace_of(odom_topic, ROLE_SUFFIX_TYPE['odom'][0])
        self.names = {role: f'{ns}/{ROLE_SUFFIX_TYPE[role][0]}' for role in OUTPUT_ROLES}
