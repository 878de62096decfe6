"""``ros2 launch hsv_ros sil.launch.py``'s arguments: a launch argument wins only when it is given.

:func:`hsv_sil.launch_plan.plan` is what the launch file runs (launch has no wheels, so the
launch file itself is checked by hand, docs/ros-tools.md "Checked by hand"); the nodes are then
built on real contexts from the plan's command lines, as launch_ros starts them.
"""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from hsv_ros.configuration import Config, known_specs
from hsv_ros.parameters import CONTROLLER, NAVIGATION, NODES, PLANT, RECORDER, REFERENCE, ConfigError
from hsv_sil.launch_plan import ARGUMENTS, PARAMETERS, plan

#: A parameter file whose value of every launch-argument parameter differs from its default.
FREE = {
    '/**': {'ros__parameters': {'control_rate_hz': 50.0}},
    PLANT: {'ros__parameters': {'uncertainty_case': 'minus40', 'duration': 30.0, 'lockstep': False,
                                'real_time_factor': 2.5}},
    CONTROLLER: {'ros__parameters': {'controller': 'ii_again'}},
}
FREE_VALUES = {'control_rate_hz': 50.0, 'uncertainty_case': 'minus40', 'duration': 30.0, 'lockstep': False,
               'real_time_factor': 2.5, 'controller': 'ii_again'}


@pytest.fixture(scope='module', autouse=True)
def second_controller_name() -> None:
    """``controller: ii_again`` is the I&I controller under another name, so the file can differ from the default."""
    from hsv_ros.control.controller import IIController
    from hsv_ros.control.registry import register

    register('ii_again', IIController)


@pytest.fixture
def free_file(tmp_path: Path) -> str:
    import yaml

    path = tmp_path / 'free.yaml'
    path.write_text(yaml.safe_dump(FREE))
    return str(path)


def test_the_file_differs_from_every_default() -> None:
    assert set(FREE_VALUES) == set(PARAMETERS)
    assert all(known_specs()[name].default != value for name, value in FREE_VALUES.items())


def rules(launch: Any) -> list[str]:
    args = list(launch.ros_arguments)
    return [args[i + 1] for i, a in enumerate(args) if a == '-p']


def test_arguments_left_out_give_no_rule(free_file: str) -> None:
    suite = plan({'params_file': free_file})
    assert [n.name for n in suite.nodes] == [PLANT, REFERENCE, CONTROLLER]
    for node in suite.nodes:
        assert list(node.ros_arguments) == ['--params-file', free_file], node
    assert suite.env == {}
    assert plan({name: '' for name in ARGUMENTS if name != 'params_file'} | {'params_file': free_file}) == suite


def test_given_arguments_become_rules_of_the_nodes_that_declare_them(free_file: str) -> None:
    suite = plan({'params_file': free_file, 'duration': '5', 'lockstep': 'true', 'controller': 'ii',
                  'control_rate_hz': '100', 'domain_id': '7'})
    assert rules(suite.node(PLANT)) == [f'{PLANT}:duration:=5.0', f'{PLANT}:lockstep:=true',
                                        f'{PLANT}:control_rate_hz:=100.0']
    assert rules(suite.node(CONTROLLER)) == [f'{CONTROLLER}:controller:=ii', f'{CONTROLLER}:control_rate_hz:=100.0']
    assert rules(suite.node(REFERENCE)) == [f'{REFERENCE}:control_rate_hz:=100.0']
    assert suite.env == {'ROS_DOMAIN_ID': '7'}


def test_the_run_s_case_reaches_the_controller_as_oracle_case() -> None:
    suite = plan({'uncertainty_case': 'random7'})
    assert rules(suite.node(PLANT)) == [f'{PLANT}:uncertainty_case:=random7']
    assert rules(suite.node(CONTROLLER)) == [f'{CONTROLLER}:oracle_case:=random7']  # only the oracle reads it


def test_record_starts_the_recorder_and_the_plant_waits_for_it() -> None:
    suite = plan({'record': 'true', 'output': 'run.mcap'})
    assert suite.node(PLANT).arguments == ('--state-subscribers', '3', '--wait-for', RECORDER)
    assert rules(suite.node(RECORDER)) == [f'{RECORDER}:output:=run.mcap', f'{RECORDER}:use_sim_time:=true']
    assert plan({}).node(PLANT).arguments == ('--state-subscribers', '2', '--wait-for', REFERENCE)
    with pytest.raises(KeyError):
        plan({}).node(RECORDER)


def test_live_starts_the_live_nodes_with_their_arguments(monkeypatch: pytest.MonkeyPatch) -> None:
    from hsv_sil import launch_plan

    monkeypatch.setitem(launch_plan.LIVE_NODES, 'hsv_live_view', {'file': 'output'})  # as a live-view node adds itself
    assert [n.name for n in plan({'live': 'false'}).nodes] == [PLANT, REFERENCE, CONTROLLER]
    live = plan({'live': 'true', 'output': 'x.mcap'}).node('hsv_live_view')
    assert rules(live) == ['hsv_live_view:file:=x.mcap']


def test_live_starts_the_foxglove_bridge_on_its_port() -> None:
    assert rules(plan({'live': 'true'}).node('hsv_foxglove_bridge')) == ['hsv_foxglove_bridge:port:=8765']
    assert rules(plan({'live': 'true', 'live_port': '8766'}).node('hsv_foxglove_bridge')) == \
        ['hsv_foxglove_bridge:port:=8766']


@pytest.mark.parametrize(('given', 'message'), [
    ({'duration': '-5'}, 'launch argument duration:=-5: must be > 0, got -5.0'),
    ({'lockstep': 'maybe'}, "launch argument lockstep:=maybe: must be true or false, got 'maybe'"),
    ({'uncertainty_case': 'minus50'}, 'launch argument uncertainty_case:=minus50: '),
    ({'controller': 'pid'}, "launch argument controller:=pid: must be a registered controller"),
    ({'record': 'yes'}, 'launch argument record:=yes: must be true or false'),
    ({'domain_id': '300'}, 'launch argument domain_id:=300: must be an integer from 0 to 232'),
    ({'durration': '5'}, "unknown launch argument 'durration'"),
    ({'live': 'true', 'live_port': '87650000'}, 'launch argument live_port:=87650000: must be a TCP port from 0'),
    ({'live_port': 'http'}, 'launch argument live_port:=http: must be a TCP port'),
])
def test_a_bad_argument_is_one_line_naming_it(given: dict[str, str], message: str) -> None:
    with pytest.raises(ConfigError) as info:
        plan(given)
    assert str(info.value).startswith(message) and '\n' not in str(info.value), info.value


# -- the nodes built from the plan's command lines, on real contexts ------------


@pytest.fixture
def built(ros_domain_id: int) -> Iterator[Any]:
    """``built(launch)``: the node of a :class:`NodeLaunch` on a context initialised with its command line."""
    import rclpy
    from rclpy.context import Context

    from hsv_controller_node.node import ControllerNode
    from hsv_navigation_node.node import NavigationNode
    from hsv_plant_node.node import PlantNode
    from hsv_reference_node.node import ReferenceNode
    from hsv_ros.ros.node_params import init

    classes = {PLANT: PlantNode, REFERENCE: ReferenceNode, CONTROLLER: ControllerNode, NAVIGATION: NavigationNode}
    made: list[Any] = []

    def build(launch: Any) -> Config:
        context = Context()
        argv = launch.argv()
        init([*argv[:argv.index('--ros-args') + 1], '-r', f'__node:={launch.name}', *launch.ros_arguments],
             context=context, domain_id=ros_domain_id)
        made.append(context)
        node = classes[launch.name](context=context)
        made.append(node)
        config: Config = node.config
        return config

    yield build
    for item in reversed(made):
        if isinstance(item, Context):
            rclpy.try_shutdown(context=item)
        else:
            item.destroy_node()


@pytest.mark.ros
def test_params_file_alone_flies_the_files_values(built: Any, free_file: str) -> None:
    """The issue: ``params_file:=free.yaml`` (30 s, free run) flew 200 s lock-step; now it flies the file."""
    suite = plan({'params_file': free_file})
    for node in NODES:
        values = built(suite.node(node)).values()
        assert {k: values[k] for k in FREE_VALUES if k in Config().section(node)} == {
            k: v for k, v in FREE_VALUES.items() if k in Config().section(node)}, node


@pytest.mark.ros
def test_given_arguments_win_over_the_file(built: Any, free_file: str) -> None:
    given = {'duration': '5', 'lockstep': 'true', 'real_time_factor': '1', 'uncertainty_case': 'plus40',
             'controller': 'ii', 'control_rate_hz': '100'}
    suite = plan({'params_file': free_file, **given})
    plant = built(suite.node(PLANT))
    assert (plant.duration, plant.lockstep, plant.real_time_factor, plant.uncertainty_case,
            plant.control_rate_hz) == (5.0, True, 1.0, 'plus40', 100.0)
    controller = built(suite.node(CONTROLLER))
    assert (controller.controller, controller.control_rate_hz) == ('ii', 100.0)


@pytest.mark.ros
def test_no_argument_flies_the_packaged_file(built: Any) -> None:
    assert built(plan({}).node(PLANT)).values() == Config().values()


@pytest.fixture
def navigated_file(tmp_path: Path) -> str:
    import yaml

    path = tmp_path / 'navigated.yaml'
    path.write_text(yaml.safe_dump({PLANT: {'ros__parameters': {
        'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'navigation_process_V': 0.2}}}))
    return str(path)


def test_a_file_with_navigation_starts_the_navigation_node(navigated_file: str) -> None:
    suite = plan({'params_file': navigated_file, 'record': 'true', 'duration': '5'})
    assert [n.name for n in suite.nodes] == [PLANT, NAVIGATION, REFERENCE, CONTROLLER, RECORDER]
    assert suite.node(PLANT).arguments == ('--state-subscribers', '2', '--wait-for', RECORDER)
    assert rules(suite.node(NAVIGATION)) == rules(suite.node(PLANT)) == [f'{PLANT}:duration:=5.0']
    for node in (REFERENCE, CONTROLLER):
        assert rules(suite.node(node))[-1] == f'{node}:use_navigation:=true'
    assert plan({'params_file': navigated_file}).node(PLANT).arguments == ('--state-subscribers', '1',
                                                                            '--wait-for', REFERENCE)


@pytest.mark.ros
def test_the_navigation_node_flies_the_plant_s_values_of_the_file(built: Any, navigated_file: str) -> None:
    suite = plan({'params_file': navigated_file, 'control_rate_hz': '50'})
    navigation = built(suite.node(NAVIGATION))
    assert (navigation.sensor_profile, navigation.navigation, navigation.navigation_process_V,
            navigation.control_rate_hz) == ('air_data_poor', 'ekf', 0.2, 50.0)
