"""
The recorded node ticks of a bag, for ``compare``.

Each recorded ``guidance/gradient`` is one node tick; the ``course``, ``turn_rate`` and
``cmd_vel`` the node published in the same tick are paired with it by log time.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Dict, List, Optional, Tuple

from deepc_avoidance.bag import BagReader, OUTPUT_ROLES, stamp_ns
from deepc_avoidance.types import wrap_angle


@dataclass
class Recorded:
    """One node tick as recorded: the gradient and the outputs paired with it."""

    log_ns: int
    odom_stamp_ns: int
    odom_index: int
    gradient_xy: Tuple[float, float]
    course_rad: Optional[float] = None
    turn_rate_radps: Optional[float] = None
    cmd: Optional[Tuple[float, float]] = None


def recorded_value(role: str, msg: Any) -> Tuple[float, ...]:
    """Return the compared values of a recorded output message."""
    if role == 'cmd_vel':
        return (float(msg.twist.linear.x), float(msg.twist.angular.z),
                float(stamp_ns(msg.header.stamp)))
    return (float(msg.data),)


def pair_outputs(records: List[Recorded], role: str,
                 messages: List[Tuple[int, Tuple[float, ...]]], max_gap_ns: int) -> None:
    """
    Pair the recorded ``course``/``turn_rate``/``cmd_vel`` messages with the gradient records.

    The node publishes the four outputs of a tick one after the other, so the k-th message of a
    topic belongs to the (k + offset)-th gradient, where the offset counts messages the
    recorder lost on one topic but not the other (at discovery). The offset is the one that
    pairs the most messages consistently: log times within ``max_gap_ns``, the course equal to
    the direction of the gradient, the cmd_vel stamped with the gradient's odometry stamp.
    """
    n, m = len(records), len(messages)
    if not n or not m:
        return

    def good(k: int, j: int) -> bool:
        rec = records[j]
        log_ns, value = messages[k]
        if abs(rec.log_ns - log_ns) > max_gap_ns:
            return False
        if role == 'course':
            direction = math.atan2(rec.gradient_xy[1], rec.gradient_xy[0])
            return abs(wrap_angle(value[0] - direction)) <= 1e-6
        if role == 'cmd_vel':
            return int(value[2]) == 0 or abs(int(value[2]) - rec.odom_stamp_ns) <= 1000
        return True

    offsets = sorted({o for base in (0, n - m) for o in range(base - 3, base + 4)})
    best_key, best_pairs = None, []
    for off in offsets:
        pairs = [(k, k + off) for k in range(max(0, -off), min(m, n - off)) if good(k, k + off)]
        gap = sum(abs(records[j].log_ns - messages[k][0]) for k, j in pairs)
        key = (-len(pairs), gap)
        if best_key is None or key < best_key:
            best_key, best_pairs = key, pairs
    for k, j in best_pairs:
        value = messages[k][1]
        if role == 'course':
            records[j].course_rad = value[0]
        elif role == 'turn_rate':
            records[j].turn_rate_radps = value[0]
        else:
            records[j].cmd = (value[0], value[1])


def recorded_ticks(reader: BagReader, period_ns: int) -> List[Recorded]:
    """Read the recorded outputs: one record per recorded gradient, the others paired to it."""
    records: List[Recorded] = []
    others: Dict[str, List[Tuple[int, Tuple[float, ...]]]] = {r: [] for r in OUTPUT_ROLES}
    for message in reader.messages(list(OUTPUT_ROLES)):
        if message.role == 'gradient':
            v = message.msg.vector
            records.append(Recorded(message.log_time_ns, stamp_ns(message.msg.header.stamp), -1,
                                    (float(v.x), float(v.y))))
        else:
            others[message.role].append((message.log_time_ns,
                                         recorded_value(message.role, message.msg)))
    records.sort(key=lambda r: r.log_ns)
    for role in ('course', 'turn_rate', 'cmd_vel'):
        pair_outputs(records, role, others[role], period_ns // 2)
    return records
