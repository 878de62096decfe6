"""ROS 2 glue: the only part of hsv_ros that imports rclpy.

Importing it prepares the environment of this process before any DDS participant exists:

- ``AMENT_PREFIX_PATH``: the ROS 2 wheels do not set it (ROS2_NOTES.md), a sourced
  ROS install does. Without it ament_index_python finds no interface package, so
  it points at this environment when nothing set it.
- ``FASTRTPS_DEFAULT_PROFILES_FILE``: the suite's Fast DDS profile
  (``config/fastdds.xml``: participants re-announce every 0.25 s instead of 3 s, so
  a node process started after its peers is found at once), unless a profile file
  was chosen already.
"""
import os
import sys
from pathlib import Path

if not os.environ.get('AMENT_PREFIX_PATH'):
    os.environ['AMENT_PREFIX_PATH'] = sys.prefix


def _fastdds_profile() -> str | None:
    """``config/fastdds.xml`` of this checkout, else of an installed package share, else ``None``."""
    here = Path(__file__).resolve().parents[2] / 'config'
    prefixes = [p for p in os.environ['AMENT_PREFIX_PATH'].split(os.pathsep) if p]
    for config in (here, *(Path(p) / 'share' / 'hsv_ros' / 'config' for p in prefixes)):
        if (config / 'fastdds.xml').is_file():
            return str(config / 'fastdds.xml')
    return None


if not (os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE') or os.environ.get('FASTDDS_DEFAULT_PROFILES_FILE')):
    _profile = _fastdds_profile()
    if _profile is not None:
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = _profile
