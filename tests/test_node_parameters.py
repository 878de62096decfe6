"""What a ROS user types takes effect: ``-p``, ``--params-file``, ``node:`` rules, ``ros2 param set``.

The nodes are built on contexts initialised with rclpy's own argument parsing (rcl parses
``--ros-args``), either process-wide (``rclpy.init(args=...)`` through
:func:`hsv_ros.ros.node_params.init`) or per node (``Node(cli_args=...)``).
"""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from ros_fixtures import REPO

from hsv_ros.parameters import CONTROLLER, PLANT, ConfigError
from hsv_ros.ros import command_line

pytestmark = pytest.mark.ros  # needs rclpy and DDS

pytest_plugins = ['ros_fixtures']  # the harness fixture

PARAMS = str(REPO / 'config' / 'hsv_params.yaml')


@pytest.fixture
def init_with(ros_domain_id: int) -> Iterator[Any]:
    """``init_with(*args)``: a context initialised by rclpy with ``args`` (the process-wide command line)."""
    import rclpy
    from rclpy.context import Context

    from hsv_ros.ros.node_params import init

    contexts: list[Context] = []

    def make(*args: str) -> Context:
        context = Context()
        init(['hsv_test_node', *args], context=context, domain_id=ros_domain_id)
        contexts.append(context)
        return context

    yield make
    for context in contexts:
        rclpy.try_shutdown(context=context)


def plant_values(context: Any, **kwargs: Any) -> dict[str, Any]:
    from hsv_plant_node.node import PlantNode

    node = PlantNode(context=context, **kwargs)
    try:
        return node.config.values()
    finally:
        node.destroy_node()


@pytest.mark.parametrize('args', [
    ['--params-file', PARAMS, '-p', 'uncertainty_case:=minus40'],
    ['-p', 'uncertainty_case:=minus40', '--params-file', PARAMS],
    ['-p', 'uncertainty_case:=minus40'],
], ids=['file_then_p', 'p_then_file', 'p_alone'])
def test_plain_p_beats_the_files_node_section_in_any_order(init_with: Any, args: list[str]) -> None:
    assert plant_values(init_with('--ros-args', *args))['uncertainty_case'] == 'minus40'


def test_p_for_the_node_beats_a_plain_p_and_the_last_of_a_kind_wins(init_with: Any) -> None:
    context = init_with('--ros-args', '-p', 'hsv_plant_node:duration:=3.0', '--params-file', PARAMS,
                        '-p', 'duration:=2.0', '-p', 'lockstep:=true', '-p', 'lockstep:=false')
    values = plant_values(context)
    assert values['duration'] == 3.0 and values['lockstep'] is False


def test_cli_args_of_the_node_take_effect_over_its_file(ros_context: Any, tmp_path: Path) -> None:
    """``Node(cli_args=...)``, a whole number for a double (rcl reads an INTEGER), and a file's own rules."""
    f = tmp_path / 'p.yaml'
    f.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'duration': 7.0, 'V0': 4600}},
                                 PLANT: {'ros__parameters': {'duration': 9.0}}}))
    values = plant_values(ros_context, cli_args=['--ros-args', '--params-file', str(f)])
    assert values['duration'] == 9.0 and values['V0'] == 4600.0  # a node's section beats /** within files
    values = plant_values(ros_context, cli_args=['--ros-args', '--params-file', str(f), '-p', 'duration:=30'])
    assert values['duration'] == 30.0 and isinstance(values['duration'], float)


def test_explicit_overrides_win_over_the_command_line(init_with: Any) -> None:
    from rclpy.parameter import Parameter

    context = init_with('--ros-args', '-p', 'duration:=2.0')
    assert plant_values(context, parameter_overrides=[Parameter('duration', value=4.0)])['duration'] == 4.0


@pytest.mark.parametrize(('args', 'message'), [
    (['-p', 'duration:=-5'], 'duration must be > 0, got -5.0'),
    (['-p', 'hsv_plant_node:durration:=5.0'], "unknown parameter 'durration'"),
    (['-p', 'beta_max:=-1.0'], 'beta_max must be > 0, got -1.0'),
])
def test_bad_values_are_refused_by_the_parameters_rule(init_with: Any, args: list[str], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        plant_values(init_with('--ros-args', *args))


def test_param_set_with_a_whole_number_sets_the_double(harness: Any) -> None:
    """``ros2 param set hsv_controller_node k_V 1`` sends an INTEGER: taken as 1.0, applied to the controller."""
    from rclpy.parameter import Parameter

    from hsv_controller_node.node import ControllerNode

    node = harness.add(ControllerNode(context=harness.context))
    [result] = harness.set_parameters(CONTROLLER, {'k_V': 1})
    assert result.successful, result.reason
    assert node.get_parameter('k_V').type_ == Parameter.Type.DOUBLE and node.config.k_V == 1.0
    assert node.controller.gain('k_V') == 1.0
    [result] = harness.set_parameters(CONTROLLER, {'k_V': -1})
    assert not result.successful and 'k_V must be > 0, got -1.0' in result.reason


def test_the_plant_says_what_it_will_fly(init_with: Any) -> None:
    from hsv_plant_node.node import PlantNode

    node = PlantNode(context=init_with('--ros-args', '-p', 'uncertainty_case:=minus40', '-p', 'duration:=20',
                                       '-p', 'plant_substeps:=4'))
    try:
        plan = node.plan()
    finally:
        node.destroy_node()
    for text in ('flying minus40 for 20 s at 100 Hz (2000 steps)', 'lock-step (command_timeout 5 s, then abort)',
                 'V0 4590.3 m/s', 'h0 33528 m', 'plant_substeps=4 (default 2)'):
        assert text in plan, plan


def test_command_line_reading_follows_rcl() -> None:
    args = command_line.parse(['prog', '--flag', '--ros-args', '-r', '__node:=x', '-p', 'a:=1', '--params-file',
                               'f.yaml', '--param', 'n:b:=[1, 2]', '--log-level', 'debug', '-p', 'c:=1.5e8', '--',
                               '-p', 'ignored:=1', '--ros-args', '-p', '/n:d:=text'])
    assert args.params_files == ('f.yaml',)
    assert args.for_node('n') == ({'a': 1, 'c': '1.5e8'}, {'b': [1, 2], 'd': 'text'})
    assert command_line.program_args(['prog', '--x', '--ros-args', '-p', 'a:=1', '--', '--y']) == [
        'prog', '--x', '--y']
    with pytest.raises(ValueError, match='expected'):
        command_line.parse(['--ros-args', '-p', 'novalue'])


@pytest.mark.parametrize(('args', 'message'), [
    (['-p', 'controller:=ce', '-p', 'r_V:=1.0'],
     '^hsv_controller_node: r_V belongs to controllers? ii.*; this run flies ce$'),
    (['-p', 'hsv_controller_node:Gamma_V:=0.1'], '^hsv_controller_node: Gamma_V belongs to controllers ce, oracle.*; '
     'this run flies ii$'),
    (['-p', 'controller:=ce', '-p', 'Gamma_V:=-1.0'], '^hsv_controller_node: Gamma_V must be > 0, got -1.0$'),
])
def test_the_controller_node_refuses_what_its_controller_would_ignore(init_with: Any, args: list[str],
                                                                      message: str) -> None:
    """Issue 34: a value for another controller's parameter is one line, not silently unused; at its default
    it passes (the shipped file lists every built-in controller's parameters)."""
    from hsv_controller_node.node import ControllerNode

    with pytest.raises(ConfigError, match=message):
        ControllerNode(context=init_with('--ros-args', *args))
    node = ControllerNode(context=init_with('--ros-args', '--params-file', PARAMS, '-p', 'controller:=ce'))
    try:
        assert node.get_parameter('Gamma_V').value == 3e-4 and not node.has_parameter('r_V')
        assert node.describe_parameter('Gamma_V').additional_constraints == '> 0'
    finally:
        node.destroy_node()
