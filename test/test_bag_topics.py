"""Tests of deepc_avoidance.bag.topics: finding the contract topics (suffix, type, namespace)."""

from bag_helpers import input_records, ODOM, pose_stamped_msg, read_all, write_mcap_dir
from deepc_avoidance import bag as B
import pytest


def test_topic_overrides_and_ambiguity(tmp_path):
    records = input_records(ns='/a') + input_records(ns='/b')
    write_mcap_dir(tmp_path / 'bag', records)
    with pytest.raises(B.TopicError, match='several odom topics.*--odom-topic'):
        B.BagReader(tmp_path / 'bag')
    topics, _ = read_all(tmp_path / 'bag', topics={'odom': '/b/odom'})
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


def test_no_odometry(tmp_path):
    records = [r for r in input_records() if not r[0].endswith('/odom')]
    write_mcap_dir(tmp_path / 'bag', records)
    with pytest.raises(B.NoOdometryError, match='no odometry topic'):
        B.BagReader(tmp_path / 'bag')


def test_odometry_of_the_wrong_type(tmp_path):
    records = [r for r in input_records() if not r[0].endswith('/odom')]
    records.append(('/auv1/odom', B.float64_msg(1.0), 10))
    write_mcap_dir(tmp_path / 'bag', records)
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
        msg = pose_stamped_msg(0, 'map', 1.0, 2.0)
        writer.add_message(goal, log_time=2, data=store.serialize_cdr(msg, goal_type),
                           publish_time=2)
        writer.finish()
    with pytest.raises(B.UnknownMessageTypeError, match='topic /odom has no message type'):
        B.BagReader(path)
