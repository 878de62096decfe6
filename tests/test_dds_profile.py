"""The suite's Fast DDS profile: chosen at import unless the user chose one, and valid for Fast DDS."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest
from ros_fixtures import REPO

pytestmark = pytest.mark.ros  # needs rclpy and DDS

PROFILE = REPO / 'config' / 'fastdds.xml'
ENV_NAMES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def python(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    base = {k: v for k, v in os.environ.items() if k not in ENV_NAMES}
    return subprocess.run([sys.executable, '-c', code], env={**base, 'PYTHONPATH': str(REPO), **env},
                          capture_output=True, text=True, timeout=60)


def test_importing_the_ros_glue_points_fast_dds_at_the_profile() -> None:
    out = python("import os, hsv_ros.ros; print(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'])")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(PROFILE)


@pytest.mark.parametrize('name', ENV_NAMES)
def test_a_profile_the_user_chose_is_kept(name: str, tmp_path) -> None:
    mine = tmp_path / 'mine.xml'
    out = python("import os, hsv_ros.ros; print(os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '-'))",
                 **{name: str(mine)})
    assert out.stdout.strip() == (str(mine) if name == ENV_NAMES[0] else '-')


@pytest.mark.parametrize('profile, valid', [(PROFILE, True), (None, False)])
def test_fast_dds_parses_the_profile(profile, valid: bool, tmp_path) -> None:
    """A participant made with the profile logs no XML error (a broken profile does: the check can fail)."""
    if profile is None:
        profile = tmp_path / 'broken.xml'
        profile.write_text(PROFILE.read_text().replace('<sec>0</sec>', '<sec>soon</sec>'))
    out = python('import rclpy; from rclpy.context import Context; c = Context(); rclpy.init(context=c, domain_id=97); '
                 "n = rclpy.create_node('profile_check', context=c); n.destroy_node(); rclpy.shutdown(context=c)",
                 FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
    assert out.returncode == 0, out.stderr
    assert ('XMLPARSER' not in out.stderr + out.stdout) == valid, out.stderr
