"""The example controller package (examples/hsv_example_controllers), as a user gets it: installed with
pip into a temporary location, flown by its entry point names through every tool (each command of
docs/controllers.md), and its tests (docs/testing.md's) run by pytest with hsv_ros's plugin."""
from __future__ import annotations

import json
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from ros_fixtures import REPO, node_env

from hsv_ros import simulation
from hsv_ros.control import registry

EXAMPLE = REPO / 'examples' / 'hsv_example_controllers'
DOCS = REPO / 'docs'


@pytest.fixture(scope='module')
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The example package installed into a folder of its own (no network, no build isolation)."""
    root = tmp_path_factory.mktemp('example')
    source = shutil.copytree(EXAMPLE, root / 'source', ignore=shutil.ignore_patterns('__pycache__', 'tests'))
    target = root / 'site'
    subprocess.run([sys.executable, '-m', 'pip', 'install', '--quiet', '--no-deps', '--no-build-isolation',
                    '--no-index', '--target', str(target), str(source)], check=True, capture_output=True,
                   timeout=300)
    return target


@pytest.fixture
def installed(site: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """The installed example on this process's path and its subprocesses' ``PYTHONPATH``."""
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv('PYTHONPATH', f'{site}:{REPO}')
    monkeypatch.setattr(registry, '_CONTROLLERS', dict(registry._CONTROLLERS))
    monkeypatch.setattr(simulation, '_NOTED', set())
    registry.forget_plugins()
    yield site
    registry.forget_plugins()


def doc_commands(path: Path) -> list[str]:
    """The ``hsv ...`` lines of the ``sh`` blocks of a document."""
    blocks = re.findall(r'```sh\n(.*?)```', path.read_text(), re.S)
    return [line for block in blocks for line in block.splitlines() if line.startswith('hsv ')]


@pytest.mark.ros
def test_every_command_of_docs_controllers_md_flies_the_example(installed: Path, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch,
                                                                capfd: pytest.CaptureFixture[str]) -> None:
    from hsv_ros.ros.run_bag import read_run
    from hsv_sil.cli import main
    from hsv_sil.testing import assert_records_equal

    monkeypatch.chdir(REPO)
    commands = doc_commands(DOCS / 'controllers.md')
    assert len(commands) == 7
    for line in commands:
        code = main(shlex.split(line.replace('runs/', f'{tmp_path}/runs/'))[1:])
        out, err = capfd.readouterr()
        assert code == 0, f'{line}: exit {code}: {err}'
        if 'replay' in line:
            assert 'controller verified: 1000 commands bitwise equal' in out
        if 'example_pitch_hold' in line and 'campaign' not in line:
            assert "hsv_ros: controller 'example_pitch_hold' has no compiled step: it flies interpreted" in err
        if 'campaign' in line and 'example_pitch_hold' in line:
            assert err.splitlines() == [  # one line, the core's own note left out
                "hsv campaign: controller 'example_pitch_hold' has no compiled step: its runs fly interpreted with "
                "the direct engine's loop, one at a time on each worker (batch engine)"], err
    runs = tmp_path / 'runs'
    direct, nodes = read_run(runs / 'pd' / 'nominal.mcap'), read_run(runs / 'pd-nodes' / 'nominal.mcap')
    assert nodes.meta['engine'] == 'inproc' and nodes.meta['parameters']['controller'] == 'example_pd'
    assert_records_equal(nodes, direct, 'the direct engine')
    assert nodes['/hsv/controller/internals'].names == ('theta_c', 'theta_err', 'V_err', 'V_err_integral')
    for name in ('fig1.png', 'fig2.png', 'fig3.png', 'internals.png'):
        assert (runs / 'pd-figures' / name).stat().st_size > 20_000
    campaign = json.loads((runs / 'pd-campaign' / 'campaign.json').read_text())
    assert campaign['engine'] == 'batch' and len(campaign['runs']) == 6
    assert all(r['completed'] for r in campaign['runs'])
    by_gain = {g: [r for r in campaign['runs'] if r['pd_k_theta'] == g] for g in (6.0, 8.0)}  # the plugin's own axis
    assert all(len(runs) == 3 for runs in by_gain.values())
    assert by_gain[6.0][0]['max_abs_alpha_deg'] != by_gain[8.0][0]['max_abs_alpha_deg']
    hold = json.loads((runs / 'hold-campaign' / 'campaign.json').read_text())
    assert len(hold['runs']) == 2 and all(r['completed'] for r in hold['runs'])


@pytest.mark.ros
def test_the_example_tests_pass_as_a_user_runs_them(site: Path, tmp_path: Path) -> None:
    """pytest finds hsv_ros's fixtures through its pytest11 entry point, the controllers through theirs."""
    env = {**node_env(0), 'PYTHONPATH': f'{site}:{REPO}'}
    del env['ROS_DOMAIN_ID']  # the fixture leases a free one
    done = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '--rootdir',
                           str(tmp_path), '-c', '/dev/null', str(EXAMPLE / 'tests')], env=env,
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert re.search(r'\b5 passed\b', done.stdout), done.stdout[-2000:]


def test_docs_testing_md_quotes_the_example_tests_as_they_are() -> None:
    """Each ``python`` block of docs/testing.md that names a file holds that file, whole."""
    blocks = re.findall(r'```python\n# (\S+)\n(.*?)```', (DOCS / 'testing.md').read_text(), re.S)
    assert [path for path, _ in blocks] == ['examples/hsv_example_controllers/tests/test_my_controller.py',
                                            'examples/hsv_example_controllers/tests/test_my_node_in_the_loop.py']
    for path, text in blocks:
        assert text == (REPO / path).read_text(), f'docs/testing.md quotes an old {path}'
    assert doc_commands(DOCS / 'testing.md') == []  # its one command (pytest ...) is the test above
