"""What every part of the bag package shares: the error, the file magic and rosbag2's constants."""
from __future__ import annotations

MAGIC = b'\x89MCAP0\r\n'
ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9


class BagError(Exception):
    """A bag that cannot be written or read; the one-line message names the file and the problem."""
