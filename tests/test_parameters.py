"""The parameter table, the YAML file, and clear errors for bad input."""
import dataclasses
import subprocess
import sys

import pytest

from hsv_ros import components, configuration, parameters
from hsv_ros.control import ControllerParams, IIController
from hsv_ros.reference import ReferenceParams


def test_shipped_file_loads_and_matches_the_tables():
    """config/hsv_params.yaml holds every component's and every built-in controller's parameter at its default."""
    values = configuration.load_file(configuration.default_params_file())
    assert values == {s.name: s.default for s in configuration.shipped_specs()}, \
        'config/hsv_params.yaml and the components\' tables disagree'
    assert configuration.Config.of(values) == configuration.Config()
    assert list(configuration.Config().values()) == [s.name for s in configuration.controller_table('ii')]


def test_each_component_declares_its_own_parameters():
    """One owner per parameter, declared in the module of its equations; the section file layout follows."""
    from hsv_ros import sensors
    from hsv_ros.control import registry

    owners = {s.name: s.owner for s in configuration.shipped_specs()}
    assert owners['sensor_profile'] == 'sensors' and sensors.PARAMETERS[0].name == 'sensor_profile'
    assert owners['k_V'] == 'backstepping gains' and owners['r_V'] == 'controller ii'
    assert owners['Gamma_V'] == 'controller ce' and owners['oracle_case'] == 'controller choice'
    assert owners['controller'] == 'controller choice' and owners['uncertainty_case'] == 'uncertainty'
    for name, cls in registry.BUILT_IN.items():
        table = configuration.controller_table(name)
        assert all(s.section == parameters.CONTROLLER for s in registry.parameters_of(cls)), name
        assert len({s.name for s in table}) == len(table), name
    assert all(spec.owner for spec in configuration.shipped_specs())


def test_no_import_cycle_among_the_core_modules() -> None:
    """The core's modules import one way (issue 34: the one parameter table tied 11 modules into a cycle),
    imports for annotations only (``if TYPE_CHECKING:``) included: a component names
    :class:`hsv_ros.parameters.Values`, not the module that composes its table. The packages' ``__init__``
    modules, which gather their submodules' names, are left out.
    """
    import grimp

    graph = grimp.build_graph('hsv_ros')
    core = {m for m in graph.modules if not m.startswith('hsv_ros.ros') and m not in ('hsv_ros', 'hsv_ros.control')}
    edges = {m: graph.find_modules_directly_imported_by(m) & core - {m} for m in core}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(m: str) -> None:  # Tarjan's strongly connected components
        index[m] = low[m] = len(index)
        stack.append(m)
        for n in sorted(edges[m]):
            if n not in index:
                visit(n)
                low[m] = min(low[m], low[n])
            elif n in stack:
                low[m] = min(low[m], index[n])
        if low[m] == index[m]:
            component = [stack.pop()]
            while component[-1] != m:
                component.append(stack.pop())
            if len(component) > 1:
                cycles.append(sorted(component))

    for m in sorted(core):
        if m not in index:
            visit(m)
    assert not cycles, f'import cycles among the core modules: {cycles}'


def test_dataclass_defaults_equal_the_table():
    d = configuration.Config().values()
    assert IIController.from_config(configuration.Config()).params == ControllerParams()
    assert components.reference_params(configuration.Config()) == ReferenceParams()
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
    ('/**:\n  ros__parameters:\n    beta_min: 2.0\n', 'beta_min (2.0) must be < beta_max'),
    ('hsv_plant_node: [1, 2\n', 'not valid YAML'),
    ('- 1\n- 2\n', 'expected a mapping'),
    ('hsv_plant_node: 3\n', 'must hold a ros__parameters mapping'),
    # typos that left every value unread and flew the defaults (found by an attack)
    ('hsv_plant_node:\n  ros_parameters:\n    duration: 5.0\n', "'ros_parameters' is not ros__parameters"),
    ('hsv_plantnode:\n  ros__parameters:\n    duration: 5.0\n', "did you mean 'hsv_plant_node'"),
    ('hsv_controler_node:\n  ros__parameters:\n    k_V: 1.0\n', "did you mean 'hsv_controller_node'"),
    ('Hsv_Plant_Node:\n  ros__parameters:\n    duration: 5.0\n', "did you mean 'hsv_plant_node'"),
    ('hsv-plant-node:\n  ros__parameters:\n    duration: 5.0\n', "did you mean 'hsv_plant_node'"),
])
def test_broken_files_are_refused_with_file_and_key(tmp_path, text, message):
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    with pytest.raises(parameters.ConfigError, match=message.replace('(', r'\(').replace(')', r'\)')) as exc:
        configuration.load_file(f)
    assert str(f) in str(exc.value)


def test_missing_file(tmp_path):
    with pytest.raises(parameters.ConfigError, match='cannot read'):
        configuration.load_file(tmp_path / 'nope.yaml')


def test_yaml_exponent_without_sign_reads_as_a_number(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('hsv_controller_node:\n  ros__parameters:\n    r_gamma: 1.5e8\n')
    assert configuration.load_file(f) == {'r_gamma': 1.5e8}


@pytest.mark.parametrize('name', ['some_other_node', 'hsv_my_controller', 'hsv_controller_node_py', 'hsv_plant'])
def test_other_nodes_sections_are_ignored(tmp_path, name):
    f = tmp_path / 'p.yaml'
    f.write_text(f'{name}:\n  ros__parameters:\n    anything: 1\n')
    assert configuration.load_file(f) == {}


def test_a_nodes_full_name_is_its_section(tmp_path):
    """``/hsv_plant_node:`` is the plant's section as rcl reads it (an attack's finding: it was refused)."""
    f = tmp_path / 'p.yaml'
    f.write_text('/hsv_plant_node:\n  ros__parameters:\n    duration: 5.0\n'
                 '/hsv_controller_node:\n  ros__parameters:\n    k_V: 0.5\n')
    assert configuration.load_file(f) == {'duration': 5.0, 'k_V': 0.5}


def test_ros_parameter_file_round_trips(tmp_path):
    import yaml
    f = tmp_path / 'p.yaml'
    f.write_text(yaml.safe_dump(configuration.ros_parameter_file(configuration.Config.of({'k_V': 0.1}))))
    assert configuration.load_file(f) == configuration.Config.of({'k_V': 0.1}).values()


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


def test_the_parameters_page_is_the_tables():
    """docs/parameters.md ends with ``hsv params --format markdown``: the tables, not a copy kept by hand."""
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / 'docs' / 'parameters.md').read_text()
    table = configuration.reference_markdown(configuration.shipped_specs())
    assert page.rstrip('\n').endswith(table), 'docs/parameters.md is stale: rewrite its table with hsv params'
    assert all(f'| `{s.name}` |' in page for s in configuration.shipped_specs())


def test_hsv_params_lists_a_plugins_own_parameters_and_refuses_an_unknown_controller():
    done = subprocess.run([sys.executable, '-m', 'hsv_sil.cli', 'params', '--controller', 'ce'],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and 'Gamma_V = 0.0003' in done.stdout and 'r_V =' not in done.stdout
    bad = subprocess.run([sys.executable, '-m', 'hsv_sil.cli', 'params', '--controller', 'nope'],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count('\n') == 1 and "got 'nope'" in bad.stderr, bad.stderr
