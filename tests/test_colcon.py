"""The package as colcon installs it: layout, ament index, and a lock-step run of the installed nodes."""
from __future__ import annotations

import os
import py_compile
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from ros_fixtures import REPO, wait_for

pytestmark = pytest.mark.ros  # needs rclpy and DDS

EXECUTABLES = ('hsv', 'hsv_plant_node', 'hsv_reference_node', 'hsv_controller_node', 'hsv_navigation_node',
               'hsv_recorder_node')
VENV = Path(sys.prefix)
COLCON = VENV / 'bin' / 'colcon'


def sources() -> list[str]:
    """The working tree's files as git sees them (tracked and new, not ignored)."""
    out = subprocess.run(['git', 'ls-files', '--cached', '--others', '--exclude-standard'], cwd=REPO,
                         capture_output=True, text=True, check=True).stdout
    return [f for f in out.splitlines() if (REPO / f).is_file()]


@pytest.fixture(scope='module')
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``colcon build`` of a copy of the repository; the install base."""
    if not COLCON.exists() or shutil.which('git') is None:
        pytest.skip('colcon or git not available')
    toplevel = subprocess.run(['git', 'rev-parse', '--show-toplevel'], cwd=REPO, capture_output=True, text=True)
    if toplevel.returncode != 0 or Path(toplevel.stdout.strip()).resolve() != REPO.resolve():
        pytest.skip('not a git checkout of hsv_ros (e.g. under colcon test): nothing to copy from')
    base = tmp_path_factory.mktemp('colcon')
    for name in sources():
        target = base / 'src' / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, target)
    env = {**os.environ, 'AMENT_PREFIX_PATH': str(VENV)}
    result = subprocess.run([str(COLCON), '--log-base', str(base / 'log'), 'build', '--base-paths', str(base / 'src'),
                             '--build-base', str(base / 'build'), '--install-base', str(base / 'install')],
                            cwd=base, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    # The installed copy's compiled core is compiled once here (numba caches by source path), not by each
    # node process at once under peer_wait_timeout (three parallel compiles on a busy machine exceeded it).
    compile_installed = 'import hsv_ros, hsv_ros.jit as jit; jit.compile_all(); print(hsv_ros.__file__)'
    jit = subprocess.run([sys.executable, '-c', compile_installed], env=installed_env(base / 'install', 0), cwd=base,
                         capture_output=True, text=True, timeout=600)
    assert jit.returncode == 0 and jit.stdout.startswith(str(base / 'install')), jit.stdout + jit.stderr
    return base / 'install'


def installed_env(install: Path, domain_id: int) -> dict[str, str]:
    """What sourcing the workspace does, for this package: PYTHONPATH and AMENT_PREFIX_PATH."""
    site = install / 'hsv_ros' / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' / 'site-packages'
    return {**os.environ, 'PYTHONPATH': str(site), 'AMENT_PREFIX_PATH': f'{install / "hsv_ros"}{os.pathsep}{VENV}',
            'ROS_DOMAIN_ID': str(domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def test_launch_file_is_valid_python() -> None:
    py_compile.compile(str(REPO / 'launch' / 'sil.launch.py'), doraise=True)


def test_installed_nodes_use_the_installed_dds_profile(install: Path) -> None:
    env = {k: v for k, v in installed_env(install, 0).items() if not k.endswith('_DEFAULT_PROFILES_FILE')}
    script = "import os, hsv_ros.ros; print(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'])"
    out = subprocess.run([sys.executable, '-c', script],
                         env=env, cwd=install, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(install / 'hsv_ros' / 'share' / 'hsv_ros' / 'config' / 'fastdds.xml')


def test_install_layout(install: Path) -> None:
    prefix = install / 'hsv_ros'
    for exe in EXECUTABLES:
        path = prefix / 'lib' / 'hsv_ros' / exe
        assert path.is_file() and os.access(path, os.X_OK), exe
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'hsv_ros').is_file()
    assert (prefix / 'share' / 'hsv_ros' / 'config' / 'hsv_params.yaml').is_file()
    assert (prefix / 'share' / 'hsv_ros' / 'config' / 'fastdds.xml').is_file()
    assert (prefix / 'share' / 'hsv_ros' / 'launch' / 'sil.launch.py').is_file()
    assert (prefix / 'share' / 'hsv_ros' / 'package.xml').is_file()


def test_colcon_test_runs_pytest_and_test_result_counts_it(install: Path) -> None:
    """``colcon test`` uses pytest (not unittest's "Ran 0 tests"); a tiny selection keeps it fast here."""
    import re

    base = install.parent
    selection = 'tests/test_parameters.py'
    env = {**os.environ, 'AMENT_PREFIX_PATH': str(VENV)}
    result = subprocess.run([str(COLCON), '--log-base', str(base / 'log'), 'test', '--packages-select', 'hsv_ros',
                             '--base-paths', str(base / 'src'), '--build-base', str(base / 'build'),
                             '--install-base', str(install), '--test-result-base', str(base / 'test_results'),
                             '--pytest-args', selection], cwd=base, env=env, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = subprocess.run([str(COLCON), 'test-result', '--test-result-base', str(base / 'test_results'),
                              '--verbose'], cwd=base, capture_output=True, text=True, timeout=60).stdout
    collected = subprocess.run([sys.executable, '-m', 'pytest', '--collect-only', '-q', selection], cwd=REPO,
                               capture_output=True, text=True, timeout=120).stdout
    match = re.search(r'(\d+) tests? collected', collected)
    assert match is not None, collected
    expected = int(match.group(1))
    assert f'Summary: {expected} tests, 0 errors, 0 failures, 0 skipped' in summary, summary


LAUNCH = """
import sys
from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch_ros.substitutions import FindPackageShare
from launch.substitutions import PathJoinSubstitution

service = LaunchService()
service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
    PythonLaunchDescriptionSource(PathJoinSubstitution([FindPackageShare('hsv_ros'), 'launch', 'sil.launch.py'])),
    launch_arguments=[a.split(':=', 1) for a in sys.argv[1:]])]))
sys.exit(service.run())
"""


def test_launch_arguments_take_effect(install: Path, ros_domain_id: int, tmp_path: Path) -> None:
    """``ros2 launch hsv_ros sil.launch.py uncertainty_case:=minus40 duration:=0.5 record:=true``, through
    launch's own LaunchService: the plant flies what was asked and the recording says so."""
    pytest.importorskip('launch_ros', reason='launch and launch_ros are not installed (no wheels)')
    from hsv_ros.ros.bag import BagReader
    from hsv_ros.ros.run_bag import parameters_from_metadata

    output = tmp_path / 'launched.mcap'
    result = subprocess.run([sys.executable, '-c', LAUNCH, 'uncertainty_case:=minus40', 'duration:=0.5',
                             'record:=true', f'output:={output}'], env=installed_env(install, ros_domain_id),
                            cwd=tmp_path, capture_output=True, text=True, timeout=120)
    log = result.stdout + result.stderr
    assert result.returncode == 0, log
    assert 'flying minus40 for 0.5 s at 100 Hz (50 steps)' in log, log
    with BagReader(output) as bag:
        meta = bag.metadata
    values = parameters_from_metadata(meta)
    assert (values['uncertainty_case'], values['duration']) == ('minus40', 0.5)
    assert meta['hsv_recording']['/hsv/state'].endswith(' 50 stamps, 0 missing'), meta['hsv_recording']
    assert meta['hsv_recording']['complete'] == 'true', meta['hsv_recording']


def test_a_params_file_alone_is_what_the_launch_flies(install: Path, ros_domain_id: int, tmp_path: Path) -> None:
    """``params_file:=F`` without other arguments flies F (issue 18: the launch file's defaults overrode it)."""
    pytest.importorskip('launch_ros', reason='launch and launch_ros are not installed (no wheels)')
    params = tmp_path / 'free.yaml'
    params.write_text('hsv_plant_node:\n  ros__parameters:\n    duration: 0.3\n    lockstep: false\n'
                      '    real_time_factor: 2.0\n    uncertainty_case: plus40\n')
    result = subprocess.run([sys.executable, '-c', LAUNCH, f'params_file:={params}'],
                            env=installed_env(install, ros_domain_id), cwd=tmp_path, capture_output=True, text=True,
                            timeout=120)
    log = result.stdout + result.stderr
    assert result.returncode == 0, log
    assert 'flying plus40 for 0.3 s at 100 Hz (30 steps), free-run at 2x real time' in log, log


def test_installed_package_is_what_the_executables_import(install: Path, ros_domain_id: int) -> None:
    env = installed_env(install, ros_domain_id)
    code = 'import hsv_ros, hsv_plant_node.node; print(hsv_ros.__file__)'
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True, check=True,
                         cwd=install).stdout
    assert Path(out.strip()).is_relative_to(install)


#: The navigation node between the plant and reference and controller, as ``ros2 run`` starts them: it takes the
#: plant's node-qualified rules (it flies the plant's values), reference and controller read its estimate.
NAVIGATED = {'hsv_plant_node': ['-p', 'hsv_plant_node:navigation:=ekf',
                                '-p', 'hsv_plant_node:sensor_profile:=ins_grade'],
             'hsv_reference_node': ['-p', 'hsv_reference_node:use_navigation:=true'],
             'hsv_controller_node': ['-p', 'hsv_controller_node:use_navigation:=true']}


@pytest.mark.parametrize('navigated', [False, True], ids=['measured', 'navigated'])
def test_installed_nodes_complete_a_lockstep_run(install: Path, ros_domain_id: int, tmp_path: Path,
                                                 navigated: bool) -> None:
    env = installed_env(install, ros_domain_id)
    find = 'from ament_index_python.packages import get_package_prefix as p; print(p("hsv_ros"))'
    prefix = Path(subprocess.run([sys.executable, '-c', find], env=env, capture_output=True, text=True,
                                 check=True).stdout.strip())
    assert prefix == install / 'hsv_ros'  # found the way `ros2 run` finds it
    params = prefix / 'share' / 'hsv_ros' / 'config' / 'hsv_params.yaml'
    # rcl lets a node's own section of a parameter file beat a global `-p duration:=1.0`
    # (that is a `/**` rule); a node-qualified rule beats the file.
    duration = 'hsv_plant_node:duration:=1.0'
    procs = {}
    logs = {}
    try:
        serving = ('hsv_navigation_node',) * navigated + ('hsv_reference_node', 'hsv_controller_node')
        for name in (*serving, 'hsv_plant_node'):
            rules = NAVIGATED['hsv_plant_node' if name == 'hsv_navigation_node' else name] if navigated else []
            logs[name] = tmp_path / f'{name}.log'
            with open(logs[name], 'wb') as log:
                procs[name] = subprocess.Popen(
                    [str(prefix / 'lib' / 'hsv_ros' / name), '--ros-args', '--params-file', str(params),
                     '-p', duration, *rules], env=env, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)
        plant = procs['hsv_plant_node']
        assert plant.wait(timeout=60) == 0, logs['hsv_plant_node'].read_text()
        assert 'every state answered in time' in logs['hsv_plant_node'].read_text()
        for name in serving:
            assert procs[name].poll() is None, logs[name].read_text()  # still serving until told to stop
            procs[name].send_signal(signal.SIGINT)
            assert procs[name].wait(timeout=10) == 0, logs[name].read_text()
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert wait_for(lambda: all(p.poll() is not None for p in procs.values()), 1.0)
    assert not any('Traceback' in log.read_text() for log in logs.values())
