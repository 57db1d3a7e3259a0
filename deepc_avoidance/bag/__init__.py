"""
rosbag2 recordings of the contract topics (no rclpy): topics, reader, writer, errors.

- ``topics``: contract roles, their suffixes and types, ``resolve_topics``;
- ``reader``: ``BagReader`` (rosbag2 directories, bare MCAP files, damaged files recovered);
- ``recovery``: what a truncated or torn bag still holds (``Recovery``: recovered and lost);
- ``writer``: ``BagWriter`` (MCAP, renamed into place only when complete);
- ``messages``: Jazzy typestore message objects (``new_message`` and the replay's builders);
- ``errors``: ``BagError`` and its subclasses, each with a one-line message.
"""

from deepc_avoidance.bag.errors import (BagCorruptError, BagError, BagNotFoundError,
                                        BagWriteError, NoOdometryError, TopicError,
                                        UnknownMessageTypeError, WrongTopicTypeError)
from deepc_avoidance.bag.messages import (float64_msg, header_msg, jazzy_typestore, new_message,
                                          time_msg, twist_stamped_msg, vector3_stamped_msg)
from deepc_avoidance.bag.reader import BagMessage, BagReader, stamp_ns
from deepc_avoidance.bag.recovery import Recovery
from deepc_avoidance.bag.topics import (INPUT_ROLES, namespace_of, OPTIONAL_ROLES, OUTPUT_ROLES,
                                        resolve_topics, ROLE_SUFFIX_TYPE)
from deepc_avoidance.bag.writer import BagWriter

__all__ = [
    'BagCorruptError', 'BagError', 'BagNotFoundError', 'BagWriteError', 'NoOdometryError',
    'TopicError', 'UnknownMessageTypeError', 'WrongTopicTypeError', 'float64_msg', 'header_msg',
    'jazzy_typestore', 'new_message', 'time_msg', 'twist_stamped_msg', 'vector3_stamped_msg',
    'BagMessage', 'BagReader', 'stamp_ns', 'Recovery',
    'INPUT_ROLES', 'namespace_of', 'OPTIONAL_ROLES',
    'OUTPUT_ROLES', 'resolve_topics', 'ROLE_SUFFIX_TYPE', 'BagWriter',
]
