"""Tests of deepc_avoidance.bag.messages: Jazzy typestore message objects."""

from deepc_avoidance import bag as B
import pytest


def test_message_builders_reject_unknown_types_and_fields():
    with pytest.raises(B.BagWriteError, match='unknown message type'):
        B.new_message('acme_msgs/msg/Nothing')
    with pytest.raises(B.BagWriteError, match='no field'):
        B.new_message('std_msgs/msg/Float64', value=1.0)
    assert B.stamp_ns(B.time_msg(12_345_678_901)) == 12_345_678_901
