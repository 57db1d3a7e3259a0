"""Tests of deepc_avoidance.bag: reading rosbag2/MCAP bags of the contract topics, and writing."""

import math
from pathlib import Path
import shutil

import bag_helpers as H
from deepc_avoidance import bag as B
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

ODOM = 'nav_msgs/msg/Odometry'


def _inputs(n_odom=20, ns='/auv1'):
    """Return (topic, message, log_time_ns) of a small input recording, in writing order."""
    out = [(f'{ns}/goal_pose', H.pose_stamped_msg(0, 'map', 300.0, 0.0), 5)]
    for k in range(n_odom):
        t_ns = k * 100_000_000
        out.append((f'{ns}/odom', H.odometry_msg(t_ns, 2.0 * 0.1 * k, 1.0, 0.0, 2.0, 0.0),
                    t_ns + 1000))
        if k % 5 == 0:
            out.append((f'{ns}/obstacles', H.marker_array_msg(
                t_ns, 'map', [{'id': 1, 'x': 100.0, 'y': 0.0, 'radius': 10.0}]), t_ns + 2000))
    out.append((f'{ns}/current', B.twist_stamped_msg(0, 'map', 0.0, -0.3), 7))
    return out


def _write_mcap_dir(path, records):
    with B.BagWriter(path) as writer:
        for topic, msg, t_ns in records:
            writer.write(topic, msg, t_ns)
    return path


def _write_rosbags(path, records, storage):
    store = B.jazzy_typestore()
    conns = {}
    with Writer(path, version=9, storage_plugin=storage) as writer:
        for topic, msg, t_ns in records:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=store)
            writer.write(conns[topic], t_ns, store.serialize_cdr(msg, msg.__msgtype__))
    return path


def _bare_mcap(bag_dir, dest):
    (src,) = list(Path(bag_dir).glob('*.mcap'))
    shutil.copy(src, dest)
    return dest


def _read_all(path, **kwargs):
    with B.BagReader(path, **kwargs) as reader:
        return reader.topics, list(reader.messages())


def test_mcap_directory_round_trip_finds_namespaced_topics_in_log_order(tmp_path):
    records = _inputs()
    _write_mcap_dir(tmp_path / 'bag', records)
    topics, messages = _read_all(tmp_path / 'bag')
    assert topics == {'odom': '/auv1/odom', 'obstacles': '/auv1/obstacles',
                      'current': '/auv1/current', 'goal': '/auv1/goal_pose'}
    assert len(messages) == len(records)
    times = [m.log_time_ns for m in messages]
    assert times == sorted(times)
    assert messages[0].role == 'goal' and messages[1].role == 'current'
    odom = [m for m in messages if m.role == 'odom']
    assert [m.msg.pose.pose.position.x for m in odom] == pytest.approx(
        [0.2 * k for k in range(20)])
    assert odom[3].msg.header.stamp.sec == 0 and odom[3].msg.header.stamp.nanosec == 300_000_000
    # The world velocity (2, 0) at yaw 0 is stored as body-frame twist (REP-105).
    assert odom[0].msg.twist.twist.linear.x == pytest.approx(2.0)
    marker = [m for m in messages if m.role == 'obstacles'][0].msg.markers[0]
    assert (marker.type, marker.scale.x, marker.scale.y) == (3, 20.0, 20.0)


@pytest.mark.parametrize('storage', [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_rosbags_written_directories_read_the_same(tmp_path, storage):
    records = _inputs()
    _write_rosbags(tmp_path / 'bag', records, storage)
    _write_mcap_dir(tmp_path / 'ref', records)
    topics, messages = _read_all(tmp_path / 'bag')
    _, reference = _read_all(tmp_path / 'ref')
    assert topics['odom'] == '/auv1/odom'
    assert [(m.role, m.log_time_ns, m.data) for m in messages] == [
        (m.role, m.log_time_ns, m.data) for m in reference]


def test_bare_mcap_file_reads_like_its_directory(tmp_path):
    _write_mcap_dir(tmp_path / 'bag', _inputs())
    bare = _bare_mcap(tmp_path / 'bag', tmp_path / 'single.mcap')
    _, messages = _read_all(bare)
    _, reference = _read_all(tmp_path / 'bag')
    assert [(m.topic, m.log_time_ns, m.data) for m in messages] == [
        (m.topic, m.log_time_ns, m.data) for m in reference]


def test_mcap_from_another_tool_is_read_with_the_mcap_decoder(tmp_path):
    from mcap.writer import Writer as McapWriter
    store = B.jazzy_typestore()
    path = tmp_path / 'foreign.mcap'
    with open(path, 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='', library='some-other-tool')  # not the rosbag2 'ros2' profile
        schema = writer.register_schema(ODOM, 'ros2msg',
                                        store.generate_msgdef(ODOM, ros_version=2)[0].encode())
        channel = writer.register_channel('/vehicle/odom', 'cdr', schema)
        for k in range(5):
            msg = H.odometry_msg(k * 10**8, float(k), 2.0, 0.5)
            data = store.serialize_cdr(msg, ODOM)
            writer.add_message(channel, log_time=k * 10**8, data=data, publish_time=k * 10**8)
        writer.finish()
    topics, messages = _read_all(path)
    assert topics == {'odom': '/vehicle/odom'}
    assert [m.msg.pose.pose.position.x for m in messages] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert messages[2].msg.pose.pose.orientation.z == pytest.approx(math.sin(0.25))


def test_topic_overrides_and_ambiguity(tmp_path):
    records = _inputs(ns='/a') + _inputs(ns='/b')
    _write_mcap_dir(tmp_path / 'bag', records)
    with pytest.raises(B.TopicError, match='several odom topics.*--odom-topic'):
        B.BagReader(tmp_path / 'bag')
    topics, _ = _read_all(tmp_path / 'bag', topics={'odom': '/b/odom'})
    # The other roles follow the namespace of the chosen odometry.
    assert topics == {'odom': '/b/odom', 'obstacles': '/b/obstacles', 'current': '/b/current',
                      'goal': '/b/goal_pose'}
    with pytest.raises(B.TopicError, match="'/c/odom' given for odom is not in the bag"):
        B.BagReader(tmp_path / 'bag', topics={'odom': '/c/odom'})


def test_suffix_matching_uses_whole_name_components():
    available = {'/x/odom': ODOM, '/x/myodom': ODOM, '/x/guidance/course': 'std_msgs/msg/Float64',
                 '/x/course': 'std_msgs/msg/Float64'}
    assert B.resolve_topics(available) == {'odom': '/x/odom', 'course': '/x/guidance/course'}
    assert B.namespace_of('/x/guidance/course', 'guidance/course') == '/x'
    assert B.namespace_of('/odom', 'odom') == ''


def test_ground_truth_is_optional_and_ignored_when_unclear():
    base = {'/odom': ODOM}
    marker_array = 'visualization_msgs/msg/MarkerArray'
    assert B.resolve_topics({**base, '/sim/truth': marker_array})['truth'] == '/sim/truth'
    assert 'truth' not in B.resolve_topics({**base, '/sim/truth': 'std_msgs/msg/Float64'})
    assert 'truth' not in B.resolve_topics({**base, '/a/sim/truth': marker_array,
                                            '/b/sim/truth': marker_array})


def test_missing_path_and_non_bag_directory(tmp_path):
    with pytest.raises(B.BagNotFoundError, match='no such file or directory'):
        B.BagReader(tmp_path / 'nope')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(B.BagNotFoundError, match='no metadata.yaml'):
        B.BagReader(tmp_path / 'empty')


@pytest.mark.parametrize('keep', [0.5, 0.98])
def test_truncated_mcap_is_a_clear_corrupt_error(tmp_path, keep):
    _write_mcap_dir(tmp_path / 'bag', _inputs())
    (mcap,) = list((tmp_path / 'bag').glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * keep)])
    with pytest.raises(B.BagCorruptError) as err:
        _read_all(tmp_path / 'bag')
    assert '\n' not in str(err.value) and 'cannot read bag' in str(err.value)
    bare = tmp_path / 'cut.mcap'
    bare.write_bytes(data[:int(len(data) * keep)])
    with pytest.raises(B.BagCorruptError):
        _read_all(bare)


def test_truncated_and_garbage_sqlite3_are_corrupt(tmp_path):
    _write_rosbags(tmp_path / 'bag', _inputs(), StoragePlugin.SQLITE3)
    (db3,) = list((tmp_path / 'bag').glob('*.db3'))
    data = db3.read_bytes()
    db3.write_bytes(data[:len(data) // 2])
    with pytest.raises(B.BagCorruptError, match='cannot read bag'):
        _read_all(tmp_path / 'bag')
    db3.write_bytes(b'not a database' * 100)
    with pytest.raises(B.BagCorruptError):
        _read_all(tmp_path / 'bag')


def test_overwritten_chunk_never_passes_silently(tmp_path):
    """A bag whose data is damaged in the middle either fails or yields the same messages."""
    _write_mcap_dir(tmp_path / 'bag', _inputs(n_odom=200))
    _, reference = _read_all(tmp_path / 'bag')
    (mcap,) = list((tmp_path / 'bag').glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = b'\xff' * 64
    mcap.write_bytes(bytes(data))
    with pytest.raises(B.BagCorruptError):
        topics, messages = _read_all(tmp_path / 'bag')
        # Garbage that still decodes must at least be noticed as different data.
        assert [(m.topic, m.data) for m in messages] == [(m.topic, m.data) for m in reference]
        raise B.BagCorruptError('identical')  # pragma: no cover - cannot hide damage


def test_garbage_file_and_broken_metadata_are_corrupt(tmp_path):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'hello world' * 100)
    with pytest.raises(B.BagCorruptError, match='junk.mcap'):
        B.BagReader(junk)
    _write_mcap_dir(tmp_path / 'bag', _inputs())
    (tmp_path / 'bag' / 'metadata.yaml').write_text('rosbag2_bagfile_information: [1\n')
    with pytest.raises(B.BagCorruptError) as err:
        B.BagReader(tmp_path / 'bag')
    assert '\n' not in str(err.value)


def test_no_odometry(tmp_path):
    records = [r for r in _inputs() if not r[0].endswith('/odom')]
    _write_mcap_dir(tmp_path / 'bag', records)
    with pytest.raises(B.NoOdometryError, match='no odometry topic'):
        B.BagReader(tmp_path / 'bag')


def test_odometry_topic_without_messages(tmp_path):
    store = B.jazzy_typestore()
    with Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection('/odom', ODOM, typestore=store)
        goal = writer.add_connection('/goal_pose', 'geometry_msgs/msg/PoseStamped',
                                     typestore=store)
        msg = H.pose_stamped_msg(0, 'map', 1.0, 2.0)
        writer.write(goal, 1, store.serialize_cdr(msg, msg.__msgtype__))
    with pytest.raises(B.NoOdometryError, match='/odom has no messages'):
        B.BagReader(tmp_path / 'bag')


def test_odometry_of_the_wrong_type(tmp_path):
    records = [r for r in _inputs() if not r[0].endswith('/odom')]
    records.append(('/auv1/odom', B.float64_msg(1.0), 10))
    _write_mcap_dir(tmp_path / 'bag', records)
    with pytest.raises(B.WrongTopicTypeError,
                       match='/auv1/odom is std_msgs/msg/Float64, expected nav_msgs/msg/Odometry'):
        B.BagReader(tmp_path / 'bag')


def test_unknown_message_type(tmp_path):
    """A contract topic whose type nobody defines: a schemaless MCAP channel."""
    from mcap.writer import Writer as McapWriter
    store = B.jazzy_typestore()
    path = tmp_path / 'schemaless.mcap'
    with open(path, 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros2', library='test')
        odom = writer.register_channel('/odom', 'cdr', 0)  # schema id 0: no schema at all
        writer.add_message(odom, log_time=1, data=b'\x00\x01\x00\x00', publish_time=1)
        goal_type = 'geometry_msgs/msg/PoseStamped'
        schema = writer.register_schema(
            goal_type, 'ros2msg', store.generate_msgdef(goal_type, ros_version=2)[0].encode())
        goal = writer.register_channel('/goal_pose', 'cdr', schema)
        msg = H.pose_stamped_msg(0, 'map', 1.0, 2.0)
        writer.add_message(goal, log_time=2, data=store.serialize_cdr(msg, goal_type),
                           publish_time=2)
        writer.finish()
    with pytest.raises(B.UnknownMessageTypeError, match='topic /odom has no message type'):
        B.BagReader(path)


def test_writer_is_atomic_and_never_overwrites(tmp_path):
    target = tmp_path / 'out'
    with pytest.raises(RuntimeError):
        with B.BagWriter(target) as writer:
            writer.write('/odom', H.odometry_msg(0, 0.0, 0.0, 0.0), 0)
            raise RuntimeError('failure half-way')
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary directory left behind
    _write_mcap_dir(target, _inputs(n_odom=2))
    assert (target / 'metadata.yaml').is_file() and (target / 'out.mcap').is_file()
    with pytest.raises(B.BagWriteError, match='exists already'):
        B.BagWriter(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out']


def test_message_builders_reject_unknown_types_and_fields():
    with pytest.raises(B.BagWriteError, match='unknown message type'):
        B.new_message('acme_msgs/msg/Nothing')
    with pytest.raises(B.BagWriteError, match='no field'):
        B.new_message('std_msgs/msg/Float64', value=1.0)
    assert B.stamp_ns(B.time_msg(12_345_678_901)) == 12_345_678_901


@pytest.mark.parametrize('kind', ['mcap', 'sqlite3'])
def test_any_damage_gives_messages_or_a_bag_error_never_a_crash(tmp_path, kind):
    """Truncations and byte flips all over a bag: either it reads, or BagError; nothing else."""
    import random
    rng = random.Random(5)
    storage = StoragePlugin.MCAP if kind == 'mcap' else StoragePlugin.SQLITE3
    src = _write_rosbags(tmp_path / 'src', _inputs(n_odom=30), storage) if kind == 'sqlite3' \
        else _write_mcap_dir(tmp_path / 'src', _inputs(n_odom=30))
    (data_file,) = [p for p in src.iterdir() if p.name != 'metadata.yaml']
    data = data_file.read_bytes()
    outcomes = {'read': 0, 'error': 0}
    for trial in range(30):
        bag = tmp_path / f'bag{trial}'
        shutil.copytree(src, bag)
        damaged = bytearray(data)
        if trial % 3 == 0:
            damaged = damaged[:rng.randrange(len(damaged))]
        else:
            for _ in range(rng.randint(1, 8)):
                damaged[rng.randrange(len(damaged))] ^= 1 << rng.randrange(8)
        (bag / data_file.name).write_bytes(bytes(damaged))
        try:
            with B.BagReader(bag) as reader:
                for message in reader.messages():
                    assert message.msg is not None
            outcomes['read'] += 1
        except B.BagError as err:
            assert '\n' not in str(err)
            outcomes['error'] += 1
    assert outcomes['error'] > 0
