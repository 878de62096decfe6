"""Where a result comes from: the installed hsv_ros version and the git revision of the checkout it runs from.

Light on purpose (no ROS, no numerics): recordings (:mod:`hsv_ros.ros.run_bag`) and campaign reports
(``hsv campaign``) both carry these, and a campaign asks for them while its runs fly.
"""
from __future__ import annotations

import subprocess
from importlib import metadata as importlib_metadata
from pathlib import Path


def _package_version() -> str:
    try:
        return importlib_metadata.version('hsv_ros')
    except importlib_metadata.PackageNotFoundError:
        return 'unknown'


HSV_ROS_VERSION = _package_version()


def git_revision() -> str:
    """``git rev-parse HEAD`` of the checkout hsv_ros runs from, or ``unknown`` (installed, no git)."""
    checkout = Path(__file__).resolve().parents[1]
    try:
        out = subprocess.run(['git', '-C', str(checkout), 'rev-parse', '--show-toplevel', 'HEAD'],
                             capture_output=True, text=True, timeout=5, check=True).stdout.split()
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    # An install tree inside some other repository must not report that repository's revision.
    if len(out) != 2 or Path(out[0]).resolve() != checkout:
        return 'unknown'
    return out[1]
