"""Tests of deepc_avoidance.bag.reader: rosbag2 directories, bare and foreign MCAP, damage."""

import math
import shutil

from bag_helpers import (bare_mcap, input_records, ODOM, odometry_msg, pose_stamped_msg, read_all,
                         write_mcap_dir, write_rosbags)
from deepc_avoidance import bag as B
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer


def test_mcap_directory_round_trip_finds_namespaced_topics_in_log_order(tmp_path):
    records = input_records()
    write_mcap_dir(tmp_path / 'bag', records)
    topics, messages = read_all(tmp_path / 'bag')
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
    records = input_records()
    write_rosbags(tmp_path / 'bag', records, storage)
    write_mcap_dir(tmp_path / 'ref', records)
    topics, messages = read_all(tmp_path / 'bag')
    _, reference = read_all(tmp_path / 'ref')
    assert topics['odom'] == '/auv1/odom'
    assert [(m.role, m.log_time_ns, m.data) for m in messages] == [
        (m.role, m.log_time_ns, m.data) for m in reference]


def test_bare_mcap_file_reads_like_its_directory(tmp_path):
    write_mcap_dir(tmp_path / 'bag', input_records())
    bare = bare_mcap(tmp_path / 'bag', tmp_path / 'single.mcap')
    _, messages = read_all(bare)
    _, reference = read_all(tmp_path / 'bag')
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
            msg = odometry_msg(k * 10**8, float(k), 2.0, 0.5)
            data = store.serialize_cdr(msg, ODOM)
            writer.add_message(channel, log_time=k * 10**8, data=data, publish_time=k * 10**8)
        writer.finish()
    topics, messages = read_all(path)
    assert topics == {'odom': '/vehicle/odom'}
    assert [m.msg.pose.pose.position.x for m in messages] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert messages[2].msg.pose.pose.orientation.z == pytest.approx(math.sin(0.25))


def test_missing_path_and_non_bag_directory(tmp_path):
    with pytest.raises(B.BagNotFoundError, match='no such file or directory'):
        B.BagReader(tmp_path / 'nope')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(B.BagNotFoundError, match='no metadata.yaml'):
        B.BagReader(tmp_path / 'empty')


@pytest.mark.parametrize('keep', [0.5, 0.98])
def test_truncated_mcap_is_recovered_or_refused_on_request(tmp_path, keep):
    write_mcap_dir(tmp_path / 'bag', input_records())
    _, reference = read_all(tmp_path / 'bag')
    (mcap,) = list((tmp_path / 'bag').glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * keep)])
    with B.BagReader(tmp_path / 'bag') as reader:
        messages = list(reader.messages())
        recovery = reader.recovery
    assert recovery is not None and recovery.messages == len(messages) > 0
    # What is recovered is the front of the recording, byte for byte.
    assert [(m.topic, m.log_time_ns, m.data) for m in messages] == [
        (m.topic, m.log_time_ns, m.data) for m in reference[:len(messages)]]
    assert recovery.expected_messages == len(reference)
    assert '\n' not in recovery.describe() and 'recovered' in recovery.describe()
    with pytest.raises(B.BagCorruptError) as err:
        B.BagReader(tmp_path / 'bag', recover_damage=False)
    assert '\n' not in str(err.value) and 'cannot read bag' in str(err.value)
    bare = tmp_path / 'cut.mcap'
    bare.write_bytes(data[:int(len(data) * keep)])
    _, bare_messages = read_all(bare)
    assert [m.data for m in bare_messages] == [m.data for m in messages]
    bare.write_bytes(data[:40])  # magic and header only: nothing to recover
    with pytest.raises(B.BagCorruptError, match='no complete message'):
        read_all(bare)


def test_truncated_and_garbage_sqlite3_are_corrupt(tmp_path):
    write_rosbags(tmp_path / 'bag', input_records(), StoragePlugin.SQLITE3)
    (db3,) = list((tmp_path / 'bag').glob('*.db3'))
    data = db3.read_bytes()
    db3.write_bytes(data[:len(data) // 2])
    with pytest.raises(B.BagCorruptError, match='cannot read bag'):
        read_all(tmp_path / 'bag')
    db3.write_bytes(b'not a database' * 100)
    with pytest.raises(B.BagCorruptError):
        read_all(tmp_path / 'bag')


@pytest.mark.parametrize('where', ['chunk', 'index'])
def test_overwritten_bytes_are_detected_in_the_data_and_harmless_elsewhere(tmp_path, where):
    """64 bytes of 0xff inside the message chunk: a corrupt-bag error; after it: same data."""
    from mcap.reader import make_reader
    write_mcap_dir(tmp_path / 'bag', input_records(n_odom=200))
    _, reference = read_all(tmp_path / 'bag')
    assert len(reference) > 200
    (mcap,) = list((tmp_path / 'bag').glob('*.mcap'))
    with open(mcap, 'rb') as f:
        (chunk,) = make_reader(f).get_summary().chunk_indexes
    data = bytearray(mcap.read_bytes())
    if where == 'chunk':                 # the compressed, CRC'd records of every message
        at = chunk.chunk_start_offset + chunk.chunk_length // 2
    else:                                # the message indexes and summary after the chunk
        at = chunk.chunk_start_offset + chunk.chunk_length + 64
    data[at:at + 64] = b'\xff' * 64
    mcap.write_bytes(bytes(data))
    if where == 'chunk':
        with pytest.raises(B.BagCorruptError):
            read_all(tmp_path / 'bag')
    else:
        _, messages = read_all(tmp_path / 'bag')
        assert [(m.topic, m.log_time_ns, m.data) for m in messages] == \
            [(m.topic, m.log_time_ns, m.data) for m in reference]


def test_garbage_file_and_broken_metadata_are_corrupt(tmp_path):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'hello world' * 100)
    with pytest.raises(B.BagCorruptError, match='junk.mcap'):
        B.BagReader(junk)
    write_mcap_dir(tmp_path / 'bag', input_records())
    (tmp_path / 'bag' / 'metadata.yaml').write_text('rosbag2_bagfile_information: [1\n')
    with pytest.raises(B.BagCorruptError) as err:
        B.BagReader(tmp_path / 'bag')
    assert '\n' not in str(err.value)


def test_odometry_topic_without_messages(tmp_path):
    store = B.jazzy_typestore()
    with Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection('/odom', ODOM, typestore=store)
        goal = writer.add_connection('/goal_pose', 'geometry_msgs/msg/PoseStamped',
                                     typestore=store)
        msg = pose_stamped_msg(0, 'map', 1.0, 2.0)
        writer.write(goal, 1, store.serialize_cdr(msg, msg.__msgtype__))
    with pytest.raises(B.NoOdometryError, match='/odom has no messages'):
        B.BagReader(tmp_path / 'bag')


# Undetected changes of the data that a damaged bag may read back as: none for MCAP (every
# chunk carries a CRC); sqlite3 rows have no checksum, so a flipped bit in a CDR payload reads
# back as other data: 8 of the 30 damages (seed 5, measured; 6 before the bag recovery code
# left main) do, a format limit, pinned here so a change of the reader shows.
SILENT_ALLOWED = {'mcap': 0, 'sqlite3': 8}


@pytest.mark.parametrize('kind', ['mcap', 'sqlite3'])
def test_any_damage_gives_messages_or_a_bag_error_never_a_crash(tmp_path, kind):
    """Truncations and byte flips all over a bag: either it reads, or BagError; nothing else."""
    import random
    rng = random.Random(5)
    storage = StoragePlugin.MCAP if kind == 'mcap' else StoragePlugin.SQLITE3
    src = write_rosbags(tmp_path / 'src', input_records(n_odom=30), storage) if kind == 'sqlite3' \
        else write_mcap_dir(tmp_path / 'src', input_records(n_odom=30))
    (data_file,) = [p for p in src.iterdir() if p.name != 'metadata.yaml']
    data = data_file.read_bytes()
    _, reference = read_all(src)
    expected = [(m.topic, m.log_time_ns, m.data) for m in reference]
    outcomes = {'read': 0, 'error': 0, 'silent': 0}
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
                got = []
                for message in reader.messages():
                    assert message.msg is not None
                    got.append((message.topic, message.log_time_ns, message.data))
            # a bag that reads gives back what was written, or a prefix of it (truncated)
            if got == expected or (trial % 3 == 0 and got == expected[:len(got)]):
                outcomes['read'] += 1
            else:
                outcomes['silent'] += 1
        except B.BagError as err:
            assert '\n' not in str(err)
            outcomes['error'] += 1
    print(kind, outcomes)
    assert outcomes['error'] > 0
    assert outcomes['silent'] <= SILENT_ALLOWED[kind], outcomes
