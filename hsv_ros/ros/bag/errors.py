"""What every part of the bag package shares: the error, the file magic and rosbag2's constants."""
from __future__ import annotations

from importlib import metadata as importlib_metadata

MAGIC = b'\x89MCAP0\r\n'
ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9


def _package_version() -> str:
    try:
        return importlib_metadata.version('hsv_ros')
    except importlib_metadata.PackageNotFoundError:
        return 'unknown'


HSV_ROS_VERSION = _package_version()


class BagError(Exception):
    """A bag that cannot be written or read; the one-line message names the file and the problem."""
