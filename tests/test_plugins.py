"""Controller plugins: installed packages register controllers through the entry point group
``hsv_ros.controllers``; a missing or broken one is one line naming it, exit code 2.

The plugins here are a distribution's metadata written into ``tmp_path`` (what ``pip
install`` leaves: a ``*.dist-info`` with ``entry_points.txt``) and a module next to it;
``tests/test_examples.py`` installs a real package with pip.
"""
from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from ros_fixtures import node_env

from hsv_ros import jit
from hsv_ros.configuration import Config
from hsv_ros.control import registry
from hsv_ros.parameters import ConfigError
from hsv_ros.simulation import simulate

MODULE = '''
from hsv_ros.control.base import ActuatorCommand, CompiledController


class Out:
    def __init__(self, command):
        self.command = command

    def internal_values(self):
        return [self.command.delta_e_cmd]


class Hold:
    INTERNALS = ('delta_e_hold',)
    RUNTIME_GAINS = ()

    @classmethod
    def from_config(cls, config):
        return cls()

    def step(self, s, ref):
        return Out(ActuatorCommand(s.t, -0.5 * s.Q, 0.2))

    def set_gains(self, **gains):
        pass

    def reset(self):
        pass


class NoStep(Hold):
    step = None


class ForeignGain(Hold):
    RUNTIME_GAINS = ('not_a_parameter',)


from hsv_ros.parameters import ParamSpec


class OwnGain(Hold):
    """A controller with a gain of its own: ``delta_e = -my_gain Q``."""
    PARAMETERS = (ParamSpec(name='my_gain', default=0.5, description='Pitch-rate gain (s).', low=0.0, high=10.0,
                            read_only=False),
                  ParamSpec(name='my_mode', default='soft', description='A mode.', choices=('soft', 'hard')))
    RUNTIME_GAINS = ('my_gain',)

    def __init__(self, gain=0.5):
        self.gain = gain

    @classmethod
    def from_config(cls, config):
        return cls(config.my_gain)

    def step(self, s, ref):
        return Out(ActuatorCommand(s.t, -self.gain * s.Q, 0.2))


class SameGainOtherwise(Hold):
    PARAMETERS = (ParamSpec(name='my_gain', default=2.0, description='Another gain of the same name.'),)


class TakesDuration(Hold):
    PARAMETERS = (ParamSpec(name='duration', default=2.0, description='My own duration.'),)


class RedeclaresKV(Hold):
    PARAMETERS = (ParamSpec(name='k_V', default=1.0, description='My own k_V.'),)


class ReadOnlyRuntimeGain(Hold):
    PARAMETERS = (ParamSpec(name='fixed_gain', default=1.0, description='Read-only.'),)
    RUNTIME_GAINS = ('fixed_gain',)


class NotASpec(Hold):
    PARAMETERS = ({'name': 'my_gain', 'default': 0.5},)


def plain_step(x, p, y, ref, cmd, internals):
    cmd[0] = cmd[1] = 0.0


class UncompiledStep(CompiledController):
    INTERNALS = ()
    N_STATE = 0
    STEP = plain_step

    @classmethod
    def from_config(cls, config):
        import numpy as np
        return cls(np.zeros(0))
'''

ENTRY_POINTS = {
    'fake_hold': 'hsv_fake_plugin:Hold',
    'fake_missing': 'no_such_module_xyz:Controller',
    'fake_raises': 'hsv_fake_plugin_raises:Controller',
    'fake_no_step': 'hsv_fake_plugin:NoStep',
    'fake_foreign_gain': 'hsv_fake_plugin:ForeignGain',
    'fake_uncompiled': 'hsv_fake_plugin:UncompiledStep',
    'fake_not_a_class': 'hsv_fake_plugin:MODULE_CONSTANT',
    'fake_own_gain': 'hsv_fake_plugin:OwnGain',
    'fake_same_gain_otherwise': 'hsv_fake_plugin:SameGainOtherwise',
    'fake_takes_duration': 'hsv_fake_plugin:TakesDuration',
    'fake_redeclares_k_V': 'hsv_fake_plugin:RedeclaresKV',
    'fake_read_only_gain': 'hsv_fake_plugin:ReadOnlyRuntimeGain',
    'fake_not_a_spec': 'hsv_fake_plugin:NotASpec',
}


@pytest.fixture
def plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """The fake plugins installed on ``sys.path`` for this test; the registry as it was afterwards."""
    (tmp_path / 'hsv_fake_plugin.py').write_text(MODULE + '\nMODULE_CONSTANT = 3\n')
    (tmp_path / 'hsv_fake_plugin_raises.py').write_text("raise RuntimeError('the plugin broke\\non two lines')\n")
    info = tmp_path / 'hsv_fake_plugin-0.1.dist-info'
    info.mkdir()
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: hsv-fake-plugin\nVersion: 0.1\n')
    (info / 'entry_points.txt').write_text(
        f'[{registry.GROUP}]\n' + ''.join(f'{k} = {v}\n' for k, v in ENTRY_POINTS.items()))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, '_CONTROLLERS', dict(registry._CONTROLLERS))
    registry.forget_plugins()
    yield tmp_path
    registry.forget_plugins()


def test_a_plugin_flies_by_its_entry_point_name(plugins: Path) -> None:
    assert {'ii', 'fake_hold'} <= set(registry.names())
    record = simulate({'controller': 'fake_hold', 'duration': 0.5})
    assert record['/hsv/controller/internals'].names == ('delta_e_hold',) and record.meta['steps'] == 50


def test_a_built_in_controller_never_reads_the_entry_points(plugins: Path) -> None:
    Config.of({'controller': 'ii'})
    assert registry._plugins is None
    with pytest.raises(ConfigError, match=r"must be a registered controller \(.*fake_hold.*\bii\b.*\), got 'nope'"):
        Config.of({'controller': 'nope'})


BROKEN = [
    ('fake_missing', "cannot be loaded: ModuleNotFoundError: No module named 'no_such_module_xyz'"),
    ('fake_raises', 'cannot be loaded: RuntimeError: the plugin broke'),
    ('fake_no_step', 'lacks step (the Controller interface'),
    ('fake_foreign_gain', "RUNTIME_GAINS ['not_a_parameter'] are not among its PARAMETERS"),
    ('fake_takes_duration', "parameter duration is already the run's (hsv_plant_node): choose another name"),
    ('fake_redeclares_k_V', 'parameter k_V is declared otherwise by controller ii'),
    ('fake_read_only_gain', "RUNTIME_GAINS ['fixed_gain'] are declared read_only in its PARAMETERS"),
    ('fake_not_a_spec', "PARAMETERS: {'name': 'my_gain', 'default': 0.5} is not a hsv_ros.parameters.ParamSpec"),
    ('fake_not_a_class', 'is not a class but int'),
]
if jit.COMPILED:
    BROKEN.append(('fake_uncompiled', 'STEP is not compiled with the signature of hsv_ros.jit.CONTROL_STEP'))


@pytest.mark.parametrize(('name', 'why'), BROKEN, ids=[b[0] for b in BROKEN])
def test_a_broken_plugin_is_one_line_naming_it_and_its_entry_point(plugins: Path, name: str, why: str) -> None:
    with pytest.raises(ConfigError) as caught:
        Config.of({'controller': name})
    text = str(caught.value)
    assert '\n' not in text
    assert text.startswith(f'parameters: controller plugin {name!r} '
                           f'(entry point hsv_ros.controllers: {name} = {ENTRY_POINTS[name]})'), text
    assert why in text, text


@pytest.mark.parametrize('program', [['hsv', 'sil', '--engine', 'direct', '--duration', '1'],
                                     pytest.param(['hsv_controller_node', '--ros-args'], marks=pytest.mark.ros)],
                         ids=['hsv sil', 'controller node'])
def test_a_broken_plugin_ends_the_tools_in_one_line_with_exit_2(plugins: Path, program: list[str],
                                                                ros_domain_id: int) -> None:
    exe = str(Path(sys.executable).with_name(program[0]))
    env = {**node_env(ros_domain_id), 'PYTHONPATH': f'{plugins}:{node_env(ros_domain_id)["PYTHONPATH"]}'}
    arg = ['-p', 'controller:=fake_missing']
    done = subprocess.run([exe, *program[1:], *arg], env=env, capture_output=True, text=True, timeout=120)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert "plugin 'fake_missing' (entry point hsv_ros.controllers: fake_missing = no_such_module_xyz:Controller)" \
        in lines[0]


@pytest.mark.ros
def test_the_largest_internals_a_controller_may_have_fit_a_suite_message() -> None:
    from hsv_ros.ros.inputs import MAX_MESSAGE_BYTES, MAX_NAMES
    from hsv_ros.ros.messages import JointStateCodec

    names = tuple(f'{i:0{registry.MAX_NAME_LENGTH}d}' for i in range(registry.MAX_INTERNALS))
    assert registry.MAX_INTERNALS <= MAX_NAMES
    assert len(JointStateCodec(names).encode(10**18, [1.0] * len(names))) <= MAX_MESSAGE_BYTES


def test_a_plugin_declares_gains_of_its_own(plugins: Path) -> None:
    config = Config.of({'controller': 'fake_own_gain', 'my_gain': 2.0, 'duration': 0.5})
    assert config.my_gain == 2.0 and config.my_mode == 'soft'
    spec = next(s for s in config.specs if s.name == 'my_gain')
    assert spec.section == 'hsv_controller_node' and not spec.read_only
    record = simulate(config)
    assert record.meta['parameters']['my_gain'] == 2.0
    states, commands = record['/hsv/state'], record['/hsv/controller/internals']
    assert list(commands['delta_e_hold']) == [-2.0 * q for q in states['Q']]
    assert 'my_gain' not in Config().values()


@pytest.mark.parametrize(('values', 'line'), [
    ({'controller': 'fake_own_gain', 'my_gain': 11.0}, 'parameters: my_gain must be <= 10.0, got 11.0'),
    ({'controller': 'fake_own_gain', 'my_mode': 'loud'}, "parameters: my_mode must be one of soft, hard, got 'loud'"),
    ({'controller': 'fake_own_gain', 'k_V': 0.2},  # (and any other loaded controller sharing the I&I table)
     r'parameters: k_V belongs to controllers ii, ce, oracle(, \w+)*; this run flies fake_own_gain'),
    ({'my_gain': 2.0}, 'parameters: my_gain belongs to controller fake_own_gain; this run flies ii'),
    ({'controller': 'ce', 'r_V': 1.0}, r'parameters: r_V belongs to controllers? ii(, \w+)*; this run flies ce'),
])
def test_a_value_a_run_cannot_use_is_one_line(plugins: Path, values: dict, line: str) -> None:
    with pytest.raises(ConfigError) as caught:
        Config.of(values)
    assert re.fullmatch(line if line.startswith('parameters: k_V') or 'r_V' in line else re.escape(line),
                        str(caught.value)), str(caught.value)


def test_a_parameter_at_its_default_of_another_controller_passes(plugins: Path) -> None:
    """The shipped file lists every built-in controller's parameters: a run of a plugin takes it as it is."""
    from hsv_ros.configuration import default_params_file, load_file

    values = {**load_file(default_params_file()), 'controller': 'fake_own_gain', 'my_gain': 1.5}
    config = Config.of(values)
    assert config.my_gain == 1.5 and 'r_V' not in config.values()


def test_two_plugins_may_not_declare_one_name_two_ways(plugins: Path) -> None:
    Config.of({'controller': 'fake_own_gain'})
    with pytest.raises(ConfigError, match=r"^parameters: controller plugin 'fake_same_gain_otherwise' .*: parameter "
                       r'my_gain is declared otherwise by controller fake_own_gain'):
        Config.of({'controller': 'fake_same_gain_otherwise'})


def test_a_plugins_gain_is_a_command_line_parameter(plugins: Path, tmp_path: Path) -> None:
    exe = str(Path(sys.executable).with_name('hsv'))
    env = {**node_env(0), 'PYTHONPATH': f'{plugins}:{node_env(0)["PYTHONPATH"]}'}
    base = [exe, 'sil', '--engine', 'direct', '--duration', '0.5', '--no-plot', '-p', 'controller:=fake_own_gain']
    done = subprocess.run([*base, '-p', 'my_gain:=3.0', '--out', str(tmp_path / 'run')], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    bad = subprocess.run([*base, '-p', 'my_gain:=30.0', '--no-record'], env=env, capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        'hsv sil: command line: my_gain must be <= 10.0, got 30.0'], bad.stderr
