"""
Builders of raw-sonar messages from the simulator's plain values.

For sim_vehicle's ``sonar.output: scan`` (``sonar/scan`` in ``sonar_link``).
"""

from __future__ import annotations

import math
from typing import Any

from sensor_msgs.msg import LaserScan

from .messages import time_from_s

SONAR_FRAME = 'sonar_link'
"""Frame of the simulated scans (mounted on the body at the scenario's ``sonar.mount``)."""


def laser_scan_msg(fields: Any, frame_id: str = SONAR_FRAME) -> LaserScan:
    """
    Return a sensor_msgs/LaserScan of ``sim.beams.ScanFields``.

    REP-117 values (+inf = no return) are kept; NaN never occurs in simulated scans.
    """
    msg = LaserScan()
    msg.header.stamp = time_from_s(fields.stamp_s)
    msg.header.frame_id = frame_id
    msg.angle_min = float(fields.angle_min)
    msg.angle_max = float(fields.angle_max)
    msg.angle_increment = float(fields.angle_increment)
    msg.time_increment = float(fields.time_increment)
    msg.scan_time = float(fields.scan_time)
    msg.range_min = float(fields.range_min)
    msg.range_max = float(fields.range_max)
    msg.ranges = [float(r) if not math.isnan(r) else math.inf for r in fields.ranges]
    msg.intensities = [float(i) for i in fields.intensities]
    return msg
