"""The bag errors: every failure of reading or writing a bag is a ``BagError`` (one line)."""

from __future__ import annotations

from deepc_avoidance.text import one_line


class BagError(Exception):
    """Base class of every bag problem; ``str(err)`` is one line naming the problem."""

    def __init__(self, message: str) -> None:
        """Create the error with its message collapsed onto one line."""
        super().__init__(one_line(message))


class BagNotFoundError(BagError):
    """The bag path does not exist (or is not a bag directory / bag file)."""


class BagCorruptError(BagError):
    """The bag is truncated, corrupt or otherwise unreadable."""


class NoOdometryError(BagError):
    """The bag has no odometry topic or no odometry message."""


class UnknownMessageTypeError(BagError):
    """A contract topic has a message type that neither the bag nor ROS 2 Jazzy defines."""


class WrongTopicTypeError(BagError):
    """A contract topic has another message type than the contract's."""


class TopicError(BagError):
    """A topic named explicitly is not in the bag, or a role is ambiguous."""


class BagWriteError(BagError):
    """The output bag cannot be written (exists already, disk, unknown type)."""
