"""Run-time parameter changes are data (issue 18): refused unless the run allows them, else logged, published
with the stamp from which they act, recorded, reported by the plant and ``hsv info``, and applied by
``hsv replay --verify-controller``; and the recorder gets every node's parameters, or names who never told them.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from ros_fixtures import Harness

from hsv_ros import signals
from hsv_ros.configuration import Config
from hsv_ros.control.base import ActuatorCommand, StepOutput
from hsv_ros.parameters import CONTROLLER, PLANT, REFERENCE, ParamSpec
from hsv_ros.simulation import simulate

pytestmark = pytest.mark.ros  # needs rclpy and DDS

pytest_plugins = ['ros_fixtures']  # the harness fixture

VALUES = {'duration': 0.5, 'uncertainty_case': 'minus40'}
CHANGE_AT = 20  #: the step from which k_V changes
PERIOD_NS = Config().control_period_ns


def overrides(node: str, **options: Any) -> list[Any]:
    from rclpy.parameter import Parameter

    return [Parameter(k, value=v) for k, v in {**Config.of(VALUES).section(node), **options}.items()]


@pytest.mark.parametrize('allowed', [False, True])
def test_a_node_refuses_every_change_unless_its_run_allows_them(harness: Harness, allowed: bool) -> None:
    from hsv_controller_node.node import ControllerNode

    controller = harness.add(ControllerNode(context=harness.context, parameter_overrides=overrides(
        CONTROLLER, allow_runtime_changes=allowed)))
    [result] = harness.set_parameters(CONTROLLER, {'k_V': 0.5})
    assert result.successful == allowed, result.reason
    assert controller.config.k_V == (0.5 if allowed else Config().k_V)
    if not allowed:
        assert 'allow_runtime_changes is false' in result.reason and '--allow-runtime-changes' in result.reason
        [result] = harness.set_parameters(CONTROLLER, {'use_sim_time': True})  # whatever the parameter
        assert not result.successful


class Changer:
    """A foreign node that asks the controller for ``k_V: 0.5`` through its parameter service at the first state."""

    def __init__(self, context: Any) -> None:
        from rclpy.node import Node
        from rclpy.parameter_client import AsyncParameterClient
        from sensor_msgs.msg import JointState

        from hsv_ros.ros import topics

        self.node = Node('intruder', context=context)
        self.client = AsyncParameterClient(self.node, CONTROLLER)
        self.future: Any = None
        self.node.create_subscription(JointState, topics.STATE.name, self._state, topics.STATE.qos)

    def _state(self, _msg: Any) -> None:
        from rclpy.parameter import Parameter

        if self.future is None:
            self.future = self.client.set_parameters([Parameter('k_V', value=0.5)])


@pytest.mark.parametrize('allowed', [False, True])
def test_a_sil_run_refuses_changes_unless_it_allows_them(allowed: bool) -> None:
    """What ``hsv sil`` flies (authenticated, ``--allow-runtime-changes`` or not), with a foreign node changing a
    gain mid-run: refused, the run is the direct engine's bit for bit (issue 19's parameters rule)."""
    from hsv_sil.cli import build_parser
    from hsv_sil.inproc import run_inproc

    assert build_parser().parse_args(['sil']).allow_runtime_changes is False  # hsv sil's default
    changers: list[Changer] = []

    def changer(context: Any) -> Any:
        changers.append(Changer(context))
        return changers[-1].node

    record = run_inproc({'duration': 2.0}, extra_nodes=[changer], allow_runtime_changes=allowed, authenticate=True)
    assert record.meta['authenticated']
    future = changers[0].future
    assert future is not None and future.done(), 'the change was not answered within the run'
    [result] = future.result().results
    assert result.successful is allowed, result.reason
    changes = record.meta['parameter_changes']
    if allowed:
        assert changes.startswith('1 parameter change: hsv_controller_node k_V=0.5 from t='), changes
    else:
        assert changes == '' and 'allow_runtime_changes is false' in result.reason
        assert record.topics[signals.TOPIC_COMMAND].values.tobytes() == simulate({'duration': 2.0}).topics[
            signals.TOPIC_COMMAND].values.tobytes()  # flown as the direct engine flies it


def test_the_plant_says_every_change_it_heard_of_in_its_outcome_line(harness: Harness) -> None:
    from hsv_plant_node.node import PlantNode

    plant = harness.add(PlantNode(context=harness.context, parameter_overrides=overrides(PLANT)))
    assert 'parameter change' not in plant.outcome_line()
    [result] = harness.set_parameters(PLANT, {'command_timeout': 2})
    assert result.successful, result.reason
    assert harness.spin_until(lambda: plant.parameter_change_count == 1)
    assert plant.outcome_line().endswith(', 1 parameter change: hsv_plant_node command_timeout=2.0 from t=0.000 s')


def drive(harness: Harness, controller: Any, change: dict[str, float]) -> None:
    """Play the plant and the reference of the direct run, step by step, and change ``change`` before CHANGE_AT."""
    run = simulate(VALUES)
    state, ref = run.topics[signals.TOPIC_STATE], run.topics[signals.TOPIC_REFERENCE]
    for k in range(len(state.t)):
        ns = k * PERIOD_NS
        if k == CHANGE_AT:
            [result] = harness.set_parameters(CONTROLLER, change)  # as ros2 param set does
            assert result.successful, result.reason
        harness.send(signals.TOPIC_STATE, ns, state.names, state.values[k])
        harness.send(signals.TOPIC_REFERENCE, ns, ref.names, ref.values[k])
        assert harness.spin_until(lambda: controller.steps == k + 1), k


def record_a_change(harness: Harness, path: Path, values: dict[str, Any], change: dict[str, float]) -> Any:
    """A controller node of ``values`` and a recorder: the direct run's states and references played to the
    controller, ``change`` set before CHANGE_AT (:func:`drive`), everything recorded to ``path``; the controller."""
    from rclpy.parameter import Parameter

    from hsv_controller_node.node import ControllerNode
    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.ros import graph, topics
    from hsv_ros.ros.run_bag import run_metadata

    controller = harness.add(ControllerNode(context=harness.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in Config.of(values).section(CONTROLLER).items()]))
    recorder = harness.add(RecorderNode(context=harness.context, parameter_overrides=[
        Parameter('output', value=str(path))]))
    for name, data in run_metadata(values, 'test', 'test').items():
        recorder.add_metadata(name, data)
    harness.listen(signals.TOPIC_COMMAND)
    for topic in (signals.TOPIC_STATE, signals.TOPIC_REFERENCE):  # as the plant and the reference: recorded
        harness.publisher(topic, sender=graph.EXPECTED_PUBLISHER[topic])
    assert harness.spin_until(lambda: all(
        harness.publishers[t].get_subscription_count() == 2 for t in (signals.TOPIC_STATE, signals.TOPIC_REFERENCE))
        and controller._cmd_pub.get_subscription_count() == 2 and controller.changes._pub.get_subscription_count() == 1
        and harness.matched(), 10.0)
    drive(harness, controller, change)
    assert harness.spin_until(lambda: recorder.counts[signals.TOPIC_COMMAND] == len(harness.received[
        signals.TOPIC_COMMAND]) and recorder.counts[topics.PARAMETER_CHANGES.name] == 1)
    recorder.close()
    return controller


def test_a_change_mid_run_is_recorded_with_its_stamp_and_verified_bit_for_bit(harness: Harness,
                                                                              tmp_path: Path) -> None:

    from hsv_ros.ros.bag import BagReader, info_text
    from hsv_ros.ros.run_bag import read_run
    from hsv_sil.verify import verify_controller

    path = tmp_path / 'changed.mcap'
    record_a_change(harness, path, VALUES, {'k_V': 0.5})

    with BagReader(path) as bag:
        assert bag.metadata['hsv_parameter_changes'] == {'count': '1',
                                                         '1': 'hsv_controller_node k_V=0.5 from t=0.200 s'}
    assert 'hsv_parameter_changes: 1=hsv_controller_node k_V=0.5 from t=0.200 s' in info_text(path)
    recorded, direct = read_run(path), simulate(VALUES)
    commands = recorded.topics[signals.TOPIC_COMMAND].values, direct.topics[signals.TOPIC_COMMAND].values
    assert (commands[0][:CHANGE_AT] == commands[1][:CHANGE_AT]).all()  # the start values, bit for bit
    assert (commands[0][CHANGE_AT] != commands[1][CHANGE_AT]).any()  # the change acted from its stamp on

    result = verify_controller(path)
    assert result.ok and result.steps == len(direct.topics[signals.TOPIC_COMMAND].t), result
    assert [(c.stamp_ns, c.node, c.values) for c in result.changes] == [
        (CHANGE_AT * PERIOD_NS, CONTROLLER, {'k_V': 0.5})]


# -- the recorder gets the parameters -------------------------------------------


class LateParameters:
    """``hsv_reference_node`` whose parameter service drops the first ``dropped`` requests (answers lost in DDS).

    Its service is handled by hand, not by an executor: :meth:`serve` takes what came.
    """

    def __init__(self, context: Any, dropped: float) -> None:
        from rcl_interfaces.srv import GetParameters
        from rclpy.node import Node

        from hsv_ros.ros.node_params import declare_parameters

        self.node = Node(REFERENCE, context=context, start_parameter_services=False)
        declare_parameters(self.node, REFERENCE)
        self.service = self.node.create_service(GetParameters, f'/{REFERENCE}/get_parameters', lambda r, s: s)
        self.dropped = dropped
        self.requests = 0

    def serve(self) -> bool:
        """Take a request if one came, and answer it unless it is dropped; ``False`` (for ``spin_until``)."""
        from rcl_interfaces.srv import GetParameters

        with self.service.handle:
            request, header = self.service.handle.service_take_request(GetParameters.Request)
        if header is None:
            return False
        self.requests += 1
        if self.requests > self.dropped:
            response = GetParameters.Response(
                values=[p.get_parameter_value() for p in self.node.get_parameters(list(request.names))])
            self.service.send_response(response, header)
        return False

    def destroy(self) -> None:
        self.node.destroy_node()


def suite_stand_ins(harness: Harness, *nodes: str, **controller: Any) -> None:
    """Suite nodes (plant and controller by default) with their parameters and services, nothing else (the
    recorder only asks them); ``controller`` values go to the controller node (``controller='ce'``)."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from hsv_ros.ros.node_params import declare_parameters

    for name in nodes or (PLANT, CONTROLLER):
        overrides = [Parameter(k, value=v) for k, v in controller.items()] if name == CONTROLLER else []
        declare_parameters(harness.add(Node(name, context=harness.context, parameter_overrides=overrides)), name)


def recorder_of(harness: Harness, path: Path, wait: float) -> Any:
    from rclpy.parameter import Parameter

    from hsv_recorder_node.node import RecorderNode

    return harness.add(RecorderNode(context=harness.context, parameter_overrides=[
        Parameter('output', value=str(path)), Parameter('topics', value=[signals.TOPIC_STATE]),
        Parameter('parameter_wait', value=wait)]))


def test_the_recorder_asks_again_a_node_whose_answer_was_lost(harness: Harness, tmp_path: Path) -> None:
    from hsv_ros.ros.bag import BagReader
    from hsv_ros.ros.run_bag import parameters_from_metadata

    late = LateParameters(harness.context, dropped=1)
    try:
        suite_stand_ins(harness)
        recorder = recorder_of(harness, tmp_path / 'late.mcap', 10.0)
        assert harness.spin_until(lambda: late.serve() or recorder.recording, 8.0), 'the parameters never came'
        recorder.close()
    finally:
        late.destroy()
    assert late.requests == 2
    with BagReader(tmp_path / 'late.mcap') as bag:
        assert f'{REFERENCE}.k_h' in bag.metadata['hsv_parameters']
        assert parameters_from_metadata(bag.metadata) == Config().values()


@pytest.mark.parametrize('flown', [{'controller': 'ce', 'Gamma_V': 5e-4},
                                   {'controller': 'rate_damper', 'rate_damper_gain': 0.9}], ids=['ce', 'plugin'])
def test_the_recorder_records_the_parameters_of_the_controller_that_flies(harness: Harness, tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch,
                                                                         flown: dict[str, Any]) -> None:
    """A standalone recorder asks the controller node which controller it flies, then that one's own table (a node
    answers nothing when asked for a name it lacks: asked for the I&I table, a ce node told none, and the
    recorder died, 3 of 3 under ros2 launch)."""
    from hsv_ros.control import registry
    from hsv_ros.ros.bag import BagReader
    from hsv_ros.ros.run_bag import parameters_from_metadata

    monkeypatch.setattr(registry, '_CONTROLLERS', dict(registry._CONTROLLERS))
    registry.register('rate_damper', RateDamper)
    suite_stand_ins(harness, PLANT, REFERENCE, CONTROLLER, **flown)
    recorder = recorder_of(harness, tmp_path / 'flown.mcap', 10.0)
    assert harness.spin_until(lambda: recorder.recording, 8.0), 'the parameters never came'
    recorder.close()
    with BagReader(tmp_path / 'flown.mcap') as bag:
        assert 'foreign' not in ' '.join(bag.metadata['hsv_run']), bag.metadata['hsv_run']
        assert parameters_from_metadata(bag.metadata) == Config.of(flown).values()


def test_a_node_that_never_answers_is_named_and_verification_says_so(harness: Harness, tmp_path: Path,
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    from hsv_ros.ros.bag import BagReader
    from hsv_sil import cli

    path = tmp_path / 'unknown.mcap'
    silent = LateParameters(harness.context, dropped=float('inf'))
    try:
        suite_stand_ins(harness)
        recorder = recorder_of(harness, path, 1.0)
        assert harness.spin_until(lambda: silent.serve() or recorder.recording, 5.0)  # gave up waiting at 1 s
        assert harness.spin_until(lambda: silent.serve() or silent.requests >= 3, 5.0)  # and asks on
        recorder.close()
    finally:
        silent.destroy()
    with BagReader(path) as bag:
        assert 'hsv_parameters' not in bag.metadata
        why = bag.metadata['hsv_run']['parameters_unknown']
        assert why.startswith(f'no answer from {REFERENCE} (asked ') and PLANT not in why, why
        assert bag.metadata['hsv_recording']['completeness'] == f'run parameters unknown ({why})'
    capsys.readouterr()
    assert cli.main(['replay', str(path), '--verify-controller']) == 2
    err = capsys.readouterr().err
    assert err == (f'hsv replay: {path}: run parameters unknown, cannot verify the controller: the recorder had '
                   f'{why}\n'), err


def test_a_change_carries_its_code_and_any_edit_fails_it() -> None:
    """In an authenticated run the event's node field is ``<name> hmac:<hex>`` over the event without it."""
    from builtin_interfaces.msg import Time
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message

    from hsv_ros.ros import auth, parameter_changes

    signer = auth.Signer(b'k' * 32, '/hsv/parameter_changes')
    event = parameter_changes.sign(ParameterEvent(stamp=Time(sec=0, nanosec=200_000_000), node='/hsv_controller_node',
                                                  changed_parameters=[Parameter('k_V', value=0.5).to_parameter_msg()]),
                                   signer)
    assert event.node.startswith('/hsv_controller_node hmac:') and len(event.node.split(' ')[1]) == auth.FRAME_ID_LENGTH
    assert parameter_changes.check(event, signer) is None
    assert str(parameter_changes.from_message(event)) == 'hsv_controller_node k_V=0.5 from t=0.200 s'
    assert parameter_changes.check(event, auth.Signer(b'o' * 32, '/hsv/parameter_changes')) == auth.BAD_CODE
    edited = parameter_changes.event(serialize_message(event))
    edited.changed_parameters = [Parameter('k_V', value=0.6).to_parameter_msg()]
    assert parameter_changes.check(edited, signer) == auth.BAD_CODE
    edited.changed_parameters, edited.stamp = event.changed_parameters, Time(sec=0, nanosec=300_000_000)
    assert parameter_changes.check(edited, signer) == auth.BAD_CODE
    edited.stamp, edited.node = event.stamp, '/hsv_controller_node'
    assert parameter_changes.check(edited, signer) == auth.UNAUTHENTICATED


def test_in_an_authenticated_run_a_forged_change_is_neither_reported_nor_recorded(ros_domain_id: int,
                                                                                  tmp_path: Path) -> None:
    """A change announced in the controller's name by a process without the run's key (it would make the
    record say that the run flew another gain, and a verification re-fly it): the plant does not report it,
    the recorder does not record it (both count it), and the run is the direct engine's."""
    from builtin_interfaces.msg import Time
    from intruder import Intruder, factory
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.parameter import Parameter

    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.ros.bag import BagReader
    from hsv_sil.inproc import run_inproc

    path = tmp_path / 'run.mcap'

    def recorder(context: Any, keyed: list[Any]) -> RecorderNode:
        return RecorderNode(context=context, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('parameter_wait', value=0.0), *keyed])

    forged = ParameterEvent(stamp=Time(sec=0, nanosec=CHANGE_AT * PERIOD_NS), node='/hsv_controller_node',
                            changed_parameters=[Parameter('k_V', value=0.5).to_parameter_msg()])
    made: list[Intruder] = []
    record = run_inproc(VALUES, domain_id=ros_domain_id, recorder=recorder, authenticate=True,
                        extra_nodes=[factory(made, topic='/hsv/parameter_changes', msg=forged,
                                             at_ns=(CHANGE_AT - 5) * PERIOD_NS)])
    assert made[0].sent == 1, 'the intruder never struck'
    assert record.meta['aborted'] is None and record.meta['parameter_changes'] == '', record.meta
    assert record.meta['refused'][PLANT] == {'unauthenticated': 1}, record.meta['refused']
    assert record.meta['refused']['hsv_recorder_node'] == {'/hsv/parameter_changes unauthenticated': 1}
    assert record[signals.TOPIC_COMMAND].values.tobytes() == simulate(VALUES)[signals.TOPIC_COMMAND].values.tobytes()
    with BagReader(path) as bag:
        assert not [m for m in bag.messages() if m.topic == '/hsv/parameter_changes']


class RateDamper:
    """A plugin-like controller with a runtime gain of its own: ``delta_e = -rate_damper_gain Q``."""

    INTERNALS: ClassVar[tuple[str, ...]] = ('delta_e_damper',)
    PARAMETERS: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec(name='rate_damper_gain', default=0.5, description='Elevator rad per rad/s of Q.', positive=True,
                  high=10.0, read_only=False),)
    RUNTIME_GAINS: ClassVar[tuple[str, ...]] = ('rate_damper_gain',)

    def __init__(self, gain: float) -> None:
        self.gain = gain

    @classmethod
    def from_config(cls, config: Any) -> RateDamper:
        return cls(config.rate_damper_gain)

    def step(self, s: Any, ref: Any) -> Any:
        command = ActuatorCommand(s.t, -self.gain * s.Q, 0.2)
        return StepOutput(command, np.array([command.delta_e_cmd]))

    def set_gains(self, **gains: float) -> None:
        self.gain = gains.get('rate_damper_gain', self.gain)

    def reset(self) -> None:
        pass


def test_a_plugins_own_gain_changes_mid_run_and_verification_honours_it(harness: Harness, tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 34: ``ros2 param set`` of a controller's own runtime gain is recorded with its stamp, and
    ``--verify-controller`` restores the gain and replays the change (without it the commands would differ)."""

    from hsv_ros.control import registry
    from hsv_ros.ros.bag import info_text
    from hsv_sil.verify import verify_controller

    monkeypatch.setattr(registry, '_CONTROLLERS', dict(registry._CONTROLLERS))
    registry.register('rate_damper', RateDamper)
    values = {**VALUES, 'controller': 'rate_damper', 'rate_damper_gain': 0.7}
    path = tmp_path / 'damper.mcap'
    controller = record_a_change(harness, path, values, {'rate_damper_gain': 2.5})
    assert controller.get_parameter('rate_damper_gain').value == 2.5  # started at 0.7 (the recording says)

    text = info_text(path)
    assert 'hsv_parameters: hsv_controller_node.rate_damper_gain=0.7' in text
    assert 'hsv_parameter_changes: 1=hsv_controller_node rate_damper_gain=2.5 from t=0.200 s' in text
    result = verify_controller(path)
    assert result.ok, result
    assert [(c.stamp_ns, c.values) for c in result.changes] == [(CHANGE_AT * PERIOD_NS, {'rate_damper_gain': 2.5})]
    assert not verify_controller(path, {'rate_damper_gain': 0.8}).ok  # the restored gain is what flew
