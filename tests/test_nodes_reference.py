"""hsv_reference_node on real DDS: answers, bad messages, repeated stamps, setpoints."""
from __future__ import annotations

import math

import pytest
from ros_fixtures import Harness

from hsv_ros import components, signals
from hsv_ros.configuration import Config
from hsv_ros.plant import PlantState
from hsv_ros.ros import topics

pytestmark = pytest.mark.ros  # needs rclpy and DDS

pytest_plugins = ['ros_fixtures']  # the harness fixture

PERIOD = Config().control_period_ns


def state(k: int, h_offset: float = 0.0) -> list[float]:
    """A plausible state at step ``k`` (values in STATE order)."""
    return [4590.3 + 0.1 * k, 33528.0 + h_offset + 0.5 * k, 1e-4 * k, 0.01, 0.0, 0.01 - 1e-4 * k, 0.0, 0.2, 0.0]


def expected(states: list[list[float]], targets: tuple[float, float] | None = None) -> list[dict[str, float]]:
    """What the generator gives for ``states`` (k = 0, 1, ...) stepped directly, started toward ``targets`` (a setpoint
    before the first state: the third-order engagement starts from them, docs/design.md section 5)."""
    c = Config()
    gen = components.make_reference(c)
    components.start_reference(gen, c, PlantState(0.0, *states[0]), targets)
    out = []
    for k, values in enumerate(states):
        ref = gen.step(PlantState(k * PERIOD * 1e-9, *values))
        out.append(dict(zip(signals.REFERENCE, signals.reference_values(ref))))
    return out


@pytest.fixture
def reference(harness: Harness):
    from hsv_reference_node.node import ReferenceNode

    node = harness.add(ReferenceNode(context=harness.context))
    harness.listen(signals.TOPIC_REFERENCE)
    harness.publisher(signals.TOPIC_STATE)
    assert harness.spin_until(harness.matched), 'probe and reference node did not match'
    return node


def step(h: Harness, k: int, values: list[float], answers: int) -> None:
    h.send(signals.TOPIC_STATE, k * PERIOD, signals.STATE, values)
    assert h.spin_until(lambda: len(h.received[signals.TOPIC_REFERENCE]) >= answers), f'no answer to state {k}'


def test_answers_each_state_with_the_reference_of_the_direct_generator(harness: Harness, reference) -> None:
    states = [state(k) for k in range(3)]
    for k, values in enumerate(states):
        step(harness, k, values, k + 1)
    got = harness.received[signals.TOPIC_REFERENCE]
    assert [ns for ns, _ in got] == [0, PERIOD, 2 * PERIOD]
    assert [values for _, values in got] == expected(states)
    assert reference.rejected == 0


@pytest.mark.parametrize('bad', ['nan', 'missing_name', 'unequal_lengths', 'stamp_backwards', 'off_grid'])
def test_bad_state_is_ignored_and_the_last_good_input_kept(harness: Harness, reference, bad: str) -> None:
    states = [state(k) for k in range(3)]
    step(harness, 0, states[0], 1)
    step(harness, 1, states[1], 2)
    names, values, ns = list(signals.STATE), list(state(2)), 2 * PERIOD
    if bad == 'nan':
        values[1] = math.nan
    elif bad == 'missing_name':
        names, values = names[1:], values[1:]
    elif bad == 'unequal_lengths':
        values = values[:-1]
    elif bad == 'off_grid':
        ns = PERIOD + 1234  # within one period of the last: only the grid says it is nobody's stamp of the run
    else:
        ns = 0
    harness.send(signals.TOPIC_STATE, ns, names, values)
    assert harness.spin_until(lambda: reference.rejected == 1), 'the bad state was not rejected'
    harness.settle()
    assert len(harness.received[signals.TOPIC_REFERENCE]) == 2  # nothing answered the bad one
    step(harness, 2, states[2], 3)
    assert [v for _, v in harness.received[signals.TOPIC_REFERENCE]] == expected(states)


def test_a_first_state_off_the_grid_is_refused_and_the_run_begins_at_the_plants(harness: Harness, reference) -> None:
    """Before any plant: a stranger's state stamped 1000 s + 1234 ns is no stamp of the run (not k periods):
    refused as off the grid, not taken as the run's first; the plant's t = 0 then begins it."""
    harness.send(signals.TOPIC_STATE, 1000 * 10**9 + 1234, signals.STATE, state(5))
    assert harness.spin_until(lambda: reference.refused['off grid'] == 1), reference.refused
    step(harness, 0, state(0), 1)
    step(harness, 1, state(1), 2)
    assert [v for _, v in harness.received[signals.TOPIC_REFERENCE]] == expected([state(0), state(1)])
    assert reference.rejected == 1


def test_repeated_stamp_is_answered_again_without_stepping_twice(harness: Harness, reference) -> None:
    states = [state(k) for k in range(2)]
    step(harness, 0, states[0], 1)
    step(harness, 0, states[0], 2)  # the plant asking again: same answer
    step(harness, 1, states[1], 3)
    got = [v for _, v in harness.received[signals.TOPIC_REFERENCE]]
    want = expected(states)
    assert got == [want[0], want[0], want[1]]
    assert reference.rejected == 0


@pytest.mark.parametrize('profile', [topics.SETPOINT_QOS, topics.SETPOINT_VOLATILE],
                         ids=['transient_local', 'volatile'])
@pytest.mark.parametrize('before_first_state', [True, False])
def test_setpoint_changes_the_targets(harness: Harness, reference, before_first_state: bool, profile) -> None:
    """From a publisher that keeps its setpoint and from one that does not (``ros2 topic pub``'s default)."""
    targets = (4800.0, 35000.0)  # V_cmd, h_cmd: absolute
    states = [state(k) for k in range(3)]

    def send_setpoint() -> None:
        publisher = harness.publisher(signals.TOPIC_SETPOINT, qos=profile)
        assert harness.spin_until(lambda: publisher.get_subscription_count() > 0), 'setpoint publisher unmatched'
        harness.send(signals.TOPIC_SETPOINT, 0, signals.SETPOINT, [targets[1], targets[0]], qos=profile)
        assert harness.spin_until(lambda: reference.targets == targets), 'setpoint not applied'

    if before_first_state:
        send_setpoint()
        for k, values in enumerate(states):
            step(harness, k, values, k + 1)
        assert [v for _, v in harness.received[signals.TOPIC_REFERENCE]] == expected(states, targets)
    else:
        step(harness, 0, states[0], 1)
        send_setpoint()
        step(harness, 1, states[1], 2)
        step(harness, 2, states[2], 3)
        gen = components.make_reference(Config(), PlantState(0.0, *states[0]))
        got = [v for _, v in harness.received[signals.TOPIC_REFERENCE]]
        for k, values in enumerate(states):
            if k == 1:
                gen.set_targets(*targets)
            ref = gen.step(PlantState(k * PERIOD * 1e-9, *values))
            assert got[k] == dict(zip(signals.REFERENCE, signals.reference_values(ref)))
    assert (reference.generator.V_cmd, reference.generator.h_cmd) == targets


def test_setpoint_kept_by_its_publisher_is_honoured_by_a_reference_started_later(harness: Harness) -> None:
    from hsv_reference_node.node import ReferenceNode

    harness.send(signals.TOPIC_SETPOINT, 0, signals.SETPOINT, [35000.0, 4800.0], qos=topics.SETPOINT_QOS)
    harness.settle(0.2)  # published with nobody listening
    node = harness.add(ReferenceNode(context=harness.context))
    assert harness.spin_until(lambda: node.targets == (4800.0, 35000.0)), 'kept setpoint not honoured'
    assert node.rejected == 0


def test_bad_setpoint_is_ignored(harness: Harness, reference) -> None:
    step(harness, 0, state(0), 1)
    before = (reference.generator.V_cmd, reference.generator.h_cmd)
    harness.send(signals.TOPIC_SETPOINT, 0, ['h_cmd'], [35000.0], qos=topics.SETPOINT_QOS)
    assert harness.spin_until(lambda: reference.rejected == 1)
    assert (reference.generator.V_cmd, reference.generator.h_cmd) == before
    assert before == (state(0)[0] + Config().V_step, state(0)[1] + Config().h_step)


@pytest.mark.parametrize('required', [False, True], ids=['optional', 'required'])
def test_an_authenticated_reference_takes_setpoints_by_their_code(harness: Harness, tmp_path, required: bool) -> None:
    """With the run's key: a signed setpoint counts; one with a wrong code never; one without a code
    (``ros2 topic pub``) unless ``require_setpoint_auth``."""
    from rclpy.parameter import Parameter

    from hsv_reference_node.node import ReferenceNode
    from hsv_ros.ros import auth
    from hsv_ros.ros.messages import JointStateCodec

    key = auth.write_key(tmp_path / 'key')
    node = harness.add(ReferenceNode(context=harness.context, parameter_overrides=[
        Parameter(auth.PARAMETER, value=str(key)), Parameter('require_setpoint_auth', value=required)]))
    publisher = harness.publisher(signals.TOPIC_SETPOINT, qos=topics.SETPOINT_VOLATILE)
    assert harness.spin_until(lambda: publisher.get_subscription_count() > 0)
    forged = JointStateCodec(signals.SETPOINT, auth.Signer(b'not the key' * 4, signals.TOPIC_SETPOINT))
    publisher.publish(forged.encode(0, [35000.0, 4800.0]))
    assert harness.spin_until(lambda: node.refused['bad code'] == 1) and node.targets is None
    harness.send(signals.TOPIC_SETPOINT, 0, signals.SETPOINT, [35100.0, 4810.0], qos=topics.SETPOINT_VOLATILE)
    if required:
        assert harness.spin_until(lambda: node.refused['unauthenticated'] == 1) and node.targets is None
    else:
        assert harness.spin_until(lambda: node.targets == (4810.0, 35100.0)), 'an unsigned setpoint was refused'
    signed = JointStateCodec(signals.SETPOINT, auth.Signer(auth.read_key(key), signals.TOPIC_SETPOINT))
    publisher.publish(signed.encode(0, [35200.0, 4820.0]))
    assert harness.spin_until(lambda: node.targets == (4820.0, 35200.0)), 'a signed setpoint was refused'
