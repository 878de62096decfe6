"""The parameter table, the YAML file, and clear errors for bad input."""
import dataclasses
import subprocess
import sys

import pytest

from hsv_ros import components, parameters
from hsv_ros.control import ControllerParams, IIController
from hsv_ros.reference import ReferenceParams


def test_shipped_file_loads_and_matches_the_table():
    values = parameters.load_file(parameters.default_params_file())
    assert set(values) == {s.name for s in parameters.SPECS}
    assert values == {**parameters.Config().values(), **values}
    assert values == parameters.Config().values(), 'config/hsv_params.yaml and hsv_ros/parameters.py disagree'


def test_dataclass_defaults_equal_the_table():
    d = parameters.Config().values()
    assert IIController.from_config(parameters.Config()).params == ControllerParams()
    assert components.reference_params(parameters.Config()) == ReferenceParams()
    for f in dataclasses.fields(ControllerParams):
        assert getattr(ControllerParams(), f.name) == d[f.name]


@pytest.mark.parametrize(('text', 'message'), [
    ('hsv_controller_node:\n  ros__parameters:\n    k_V: -1.0\n', 'hsv_controller_node.k_V must be > 0'),
    ('hsv_controller_node:\n  ros__parameters:\n    lam: 0.0\n', 'lam must be > 0'),
    ('hsv_plant_node:\n  ros__parameters:\n    uncertainty_case: plus50\n', 'unknown uncertainty case'),
    ('hsv_plant_node:\n  ros__parameters:\n    plant_substeps: 1.5\n', 'must be an integer'),
    ('hsv_plant_node:\n  ros__parameters:\n    k_V: 1.0\n', 'belongs to hsv_controller_node'),
    ('hsv_plant_node:\n  ros__parameters:\n    bogus: 1.0\n', 'bogus: unknown parameter'),
    ('/**:\n  ros__parameters:\n    control_rate_hz: -5.0\n', 'control_rate_hz must be >= 1.0'),
    ('hsv_plant_node:\n  ros__parameters:\n    beta_min: 2.0\n', 'beta_min (2.0) must be < beta_max'),
    ('hsv_plant_node: [1, 2\n', 'not valid YAML'),
    ('- 1\n- 2\n', 'expected a mapping'),
    ('hsv_plant_node: 3\n', 'must hold a ros__parameters mapping'),
])
def test_broken_files_are_refused_with_file_and_key(tmp_path, text, message):
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    with pytest.raises(parameters.ConfigError, match=message.replace('(', r'\(').replace(')', r'\)')) as exc:
        parameters.load_file(f)
    assert str(f) in str(exc.value)


def test_missing_file(tmp_path):
    with pytest.raises(parameters.ConfigError, match='cannot read'):
        parameters.load_file(tmp_path / 'nope.yaml')


def test_yaml_exponent_without_sign_reads_as_a_number(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('hsv_controller_node:\n  ros__parameters:\n    r_gamma: 1.5e8\n')
    assert parameters.load_file(f) == {'r_gamma': 1.5e8}


def test_other_nodes_sections_are_ignored(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('some_other_node:\n  ros__parameters:\n    anything: 1\n')
    assert parameters.load_file(f) == {}


def test_ros_parameter_file_round_trips(tmp_path):
    import yaml
    f = tmp_path / 'p.yaml'
    f.write_text(yaml.safe_dump(parameters.ros_parameter_file(parameters.Config.of({'k_V': 0.1}))))
    assert parameters.load_file(f) == parameters.Config.of({'k_V': 0.1}).values()


def test_core_never_imports_rclpy():
    code = ('import sys, pkgutil, importlib, hsv_ros\n'
            'def walk(package):\n'
            '    for m in pkgutil.iter_modules(package.__path__, package.__name__ + "."):\n'
            '        if m.name != "hsv_ros.ros":\n'
            '            module = importlib.import_module(m.name)\n'
            '            if m.ispkg: walk(module)\n'
            'walk(hsv_ros)\n'
            'assert "rclpy" not in sys.modules, sorted(k for k in sys.modules if "rcl" in k)\n')
    subprocess.run([sys.executable, '-c', code], check=True)
