"""Bags and command lines of the replay tests (deepc_avoidance.replay and cli/replay.py)."""

from pathlib import Path
import shutil

import bag_helpers as H
from deepc_avoidance import bag as B
from deepc_avoidance.cli import replay as C
from deepc_avoidance.session import cmd_vel_turn_rate, GuidanceSession
from rosbags.rosbag2 import Writer

REPO = Path(__file__).resolve().parents[1]
BAGS = REPO / 'bags'
MS = 1_000_000


def write_bag(path, records, storage=None):
    """Write (topic, message, log_time_ns) records as MCAP (BagWriter) or with rosbags."""
    if storage is None:
        with B.BagWriter(path) as writer:
            for topic, msg, t_ns in sorted(records, key=lambda r: r[2]):
                writer.write(topic, msg, t_ns)
        return path
    store = B.jazzy_typestore()
    conns = {}
    with Writer(path, version=9, storage_plugin=storage) as writer:
        for topic, msg, t_ns in sorted(records, key=lambda r: r[2]):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=store)
            writer.write(conns[topic], t_ns, store.serialize_cdr(msg, msg.__msgtype__))
    return path


def straight_run(goal=(300.0, 50.0), obstacles=(), y0_m=0.0, speed_mps=2.0, n=100,
                 period_ns=50 * MS):
    """Odometry of a vehicle running east at ``speed_mps`` along y = y0, plus goal/obstacles."""
    records = [('/goal_pose', H.pose_stamped_msg(0, 'map', *goal), 0)]
    if obstacles:
        records.append(('/obstacles', H.marker_array_msg(0, 'map', list(obstacles)), 10))
    for k in range(n):
        t_ns = k * period_ns
        x_m = speed_mps * t_ns * 1e-9
        records.append(('/odom', H.odometry_msg(t_ns, x_m, y0_m, 0.0, speed_mps, 0.0),
                        t_ns + 100_000))
    return records


def bag_messages(path):
    with B.BagReader(path) as reader:
        return [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]


def run_cli(capsys, *argv):
    rc = C.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def node_like_recording(params, *, phase_ns=49_900_000, duration_s=30.0, t0_ns=0):
    """
    Simulate the node and the recorder with their own timing and write what a recorder logs.

    Odometry at 20 Hz (published at t, logged at t + 0.1 ms, received by the node at
    t + 0.2 ms; from 20 s to 24 s the recorder logs it 2 s late), sonar obstacles at 2 Hz (one
    moving), a current; the node ticks at ``phase_ns`` + k / rate_hz on the GuidanceSession and
    its outputs are logged 0.3 ms later. With a phase just before an odometry publication, a
    newer odometry sample is logged before the gradient computed on the older one. All times
    start at ``t0_ns`` (0: sim time; ~1.7e18: wall-clock stamps of a vehicle).
    """
    events = []  # (node receive time ns, kind, message, recorder log time ns, topic)
    events.append((t0_ns, 'goal', H.pose_stamped_msg(t0_ns, 'map', 250.0, 0.0), t0_ns + 100_000,
                   '/goal_pose'))
    events.append((t0_ns + 300_000, 'current', B.twist_stamped_msg(t0_ns, 'map', 0.1, -0.2),
                   t0_ns + 250_000, '/current'))
    end_ns = int(duration_s * 1e9)
    for t_ns in range(0, end_ns, 50 * MS):
        t_s = t_ns * 1e-9
        odom = H.odometry_msg(t0_ns + t_ns, 2.0 * t_s, 1.0 + 0.05 * t_s, 0.02, 2.0, 0.1)
        backlog_ns = 2_000 * MS if 20.0 <= t_s < 24.0 else 0  # the recorder falls behind
        events.append((t0_ns + t_ns + 200_000, 'odom', odom,
                       t0_ns + t_ns + 100_000 + backlog_ns, '/odom'))
    # Sonar scans 10 ms before an odometry sample: the node ticks on the older sample with the
    # newer scan already received (stamped after the sample it uses).
    for t_ns in range(240 * MS, end_ns, 500 * MS):
        t_s = t_ns * 1e-9
        obs = [{'id': 1, 'x': 60.0, 'y': -2.0, 'radius': 6.0},
               {'id': 2, 'x': 95.0 - 0.5 * t_s, 'y': 12.0, 'a': 9.0, 'b': 5.0, 'yaw': 0.3}]
        events.append((t0_ns + t_ns + 400_000, 'obstacles',
                       H.marker_array_msg(t0_ns + t_ns, 'map', obs), t0_ns + t_ns + 350_000,
                       '/obstacles'))
    events.sort(key=lambda e: e[0])
    session = GuidanceSession(params)
    period_ns = int(round(1e9 / params.rate_hz))
    records = [(e[4], e[2], e[3]) for e in events]
    i = 0
    for tick_ns in range(t0_ns + phase_ns, t0_ns + end_ns, period_ns):
        while i < len(events) and events[i][0] <= tick_ns:
            _, kind, msg, _, _ = events[i]
            getattr(session, f'on_{kind}')(msg, events[i][0] * 1e-9)
            i += 1
        res = session.tick(tick_ns * 1e-9)
        if res.output is None:
            continue
        out, odom = res.output, session.odom
        stamp = int(round(res.odom_stamp_s * 1e9))  # the node's float round trip
        wz = cmd_vel_turn_rate(out.course_rad, odom.yaw_rad, out.turn_rate_radps,
                               params.heading_gain_per_s, params.guidance.max_turn_rate_radps)
        log_ns = tick_ns + 300_000
        records += [
            ('/guidance/course', B.float64_msg(out.course_rad), log_ns),
            ('/guidance/turn_rate', B.float64_msg(out.turn_rate_radps), log_ns + 10_000),
            ('/guidance/gradient', B.vector3_stamped_msg(stamp, 'map', *out.gradient_xy),
             log_ns + 20_000),
            ('/guidance/cmd_vel', B.twist_stamped_msg(
                stamp, 'base_link', params.guidance.cruise_speed_mps, 0.0, wz), log_ns + 30_000),
        ]
    return records


def params_file(path, section, **values):
    lines = [f'{section}:', '  ros__parameters:']
    lines += [f'    {k}: {v!r}' if isinstance(v, str) else f'    {k}: {v}'
              for k, v in values.items()]
    path.write_text('\n'.join(lines) + '\n')
    return path


def chunk_middle(path):
    """Return the file offset of the middle of the first MCAP chunk."""
    from mcap.reader import make_reader
    with open(path, 'rb') as stream:
        chunk = make_reader(stream).get_summary().chunk_indexes[0]
    return chunk.chunk_start_offset + chunk.chunk_length // 2


def error_cases(tmp_path):
    good = write_bag(tmp_path / 'good', straight_run(n=40))
    data = next(good.glob('*.mcap')).read_bytes()
    truncated = tmp_path / 'truncated'
    shutil.copytree(good, truncated)
    next(truncated.glob('*.mcap')).write_bytes(data[:40])  # cut before any message
    corrupt = tmp_path / 'corrupt.mcap'
    damaged = bytearray(data)
    middle = chunk_middle(next(good.glob('*.mcap')))  # inside the compressed message data
    damaged[middle:middle + 40] = b'\x00' * 40
    corrupt.write_bytes(bytes(damaged))
    no_odom = write_bag(tmp_path / 'no_odom', [r for r in straight_run(n=5) if r[0] != '/odom'])
    wrong = write_bag(tmp_path / 'wrong', [('/odom', B.float64_msg(1.0), 1)])
    return [
        (tmp_path / 'does_not_exist', 'no such file or directory'),
        (truncated, 'cannot read bag'),
        (corrupt, 'corrupt.mcap'),
        (no_odom, 'no odometry topic'),
        (wrong, 'expected nav_msgs/msg/Odometry'),
    ]


def shipped_bags():
    return sorted(p.parent for p in BAGS.glob('*/metadata.yaml'))


class OutReader:
    """Read an --out bag (no odometry inside, so not through BagReader's role check)."""

    def __init__(self, path):
        from rosbags.highlevel import AnyReader
        self.rows = []
        self.raw = []
        with AnyReader([Path(path)], default_typestore=B.jazzy_typestore()) as reader:
            for conn, t_ns, raw in reader.messages():
                self.rows.append((conn.topic, t_ns, reader.deserialize(raw, conn.msgtype)))
                self.raw.append((conn.topic, t_ns, bytes(raw)))

    def __enter__(self):
        return self.rows

    def __exit__(self, *exc):
        return False
