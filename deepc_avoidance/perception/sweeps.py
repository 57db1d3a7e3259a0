"""The pieces of a scanning sonar's sweep, joined across scans (no rclpy).

Split out of ``pipeline``: a cluster on the boundary between two pieces of a sweep waits for
the next piece (``Tail``), whose returns are appended (``concat``, ``shift_beams``); the
coverage of the piece is cut to what the joined returns looked at (``cut_coverage``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from deepc_avoidance.perception.association import Coverage
from deepc_avoidance.perception.returns import Scan, WorldReturns
import numpy as np


@dataclass
class Tail:
    """The waiting returns of a scanning sonar's sweep piece and where the next one starts."""

    returns: WorldReturns
    scan: Scan
    next_beam: int
    first_beam: int
    range_limit: float

    @property
    def stamp_s(self) -> float:
        """Stamp of the piece [s]."""
        return self.scan.stamp_s

    @property
    def beam_width(self) -> float:
        """Beam spacing [rad]."""
        return abs(self.scan.angle_increment)

    def continued_by(self, scan: Scan) -> bool:
        """Tell whether ``scan`` is the next piece of the same sweep."""
        prev = self.scan
        n = len(prev.ranges)
        if (scan.frame != prev.frame or scan.time_increment <= 0.0
                or abs(scan.angle_increment - prev.angle_increment) > 1e-9
                or abs(scan.time_increment - prev.time_increment) > 1e-9):
            return False
        next_angle = prev.angle_min + n * prev.angle_increment
        next_time = prev.stamp_s + n * prev.time_increment
        return (abs(scan.angle_min - next_angle) <= 0.5 * abs(prev.angle_increment)
                and abs(scan.stamp_s - next_time) <= 0.5 * prev.time_increment + 1e-6)


def concat(a: WorldReturns, b: WorldReturns) -> WorldReturns:
    """Return the returns of ``a`` followed by those of ``b``."""
    return WorldReturns(np.vstack([a.xy, b.xy]), np.vstack([a.origin, b.origin]),
                        np.concatenate([a.ranges, b.ranges]),
                        np.concatenate([a.times, b.times]),
                        np.concatenate([a.beam, b.beam]),
                        np.concatenate([a.bearing, b.bearing]))


def shift_beams(r: WorldReturns, offset: int) -> WorldReturns:
    """Return ``r`` with its beam indices shifted by ``offset``."""
    return WorldReturns(r.xy, r.origin, r.ranges, r.times, r.beam + offset, r.bearing)


def cut_coverage(coverage: Coverage, lo: float, hi: float) -> Coverage:
    """Return the coverage without the bearings [lo, hi] at its end (waiting returns)."""
    start = coverage.bearing_lo
    sign = 1.0 if coverage.span >= 0.0 else -1.0
    first = min(((b - start) * sign) % (2.0 * math.pi) for b in (lo, hi))
    return Coverage(coverage.origin, start, sign * max(0.0, first), coverage.min_range,
                    coverage.max_range, coverage.beam_bearing, coverage.beam_range)
