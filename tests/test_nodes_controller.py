"""hsv_controller_node on real DDS: one step per stamp, bad messages, run-time gains."""
from __future__ import annotations

import math

import pytest
from ros_fixtures import Harness

from hsv_ros import components, signals
from hsv_ros.configuration import Config
from hsv_ros.control import IIController
from hsv_ros.parameters import CONTROLLER
from hsv_ros.plant import PlantState
from hsv_ros.reference import Reference

pytestmark = pytest.mark.ros  # needs rclpy and DDS

pytest_plugins = ['ros_fixtures']  # the harness fixture

PERIOD = Config().control_period_ns


def state(k: int) -> list[float]:
    return [4590.3 + 0.1 * k, 33528.0 + 0.5 * k, 1e-4 * k, 0.02, 1e-3 * k, 0.02 - 1e-4 * k, 0.001, 0.2, 0.0]


def reference(k: int) -> list[float]:
    return [4590.3 + 0.05 * k, 0.4, 33528.0 + 0.3 * k, 0.1, 1e-4, 0.0]


def expected(steps: list[tuple[list[float], list[float]]], **gains: float) -> list[tuple[dict, dict]]:
    """Command and internals of the controller stepped directly on ``(state, reference)`` pairs."""
    controller = components.make_controller(Config())
    out = []
    for k, (s, r) in enumerate(steps):
        if k == 1 and gains:
            controller.set_gains(**gains)
        t = k * PERIOD * 1e-9
        result = controller.step(PlantState(t, *s), Reference(t, *r))
        out.append((dict(zip(signals.COMMAND, signals.command_values(result.command))),
                    dict(zip(IIController.INTERNALS, result.internal_values()))))
    return out


@pytest.fixture
def controller(harness: Harness):
    from hsv_controller_node.node import ControllerNode

    node = harness.add(ControllerNode(context=harness.context))
    harness.listen(signals.TOPIC_COMMAND, signals.TOPIC_INTERNALS)
    harness.publisher(signals.TOPIC_STATE)
    harness.publisher(signals.TOPIC_REFERENCE)
    assert harness.spin_until(harness.matched), 'probe and controller node did not match'
    return node


def answers(h: Harness) -> list[tuple[int, dict[str, float]]]:
    return h.received[signals.TOPIC_COMMAND]


def step(h: Harness, k: int, s: list[float], r: list[float], count: int) -> None:
    h.send(signals.TOPIC_STATE, k * PERIOD, signals.STATE, s)
    h.send(signals.TOPIC_REFERENCE, k * PERIOD, signals.TRACKED, r)
    assert h.spin_until(lambda: len(answers(h)) >= count and len(h.received[signals.TOPIC_INTERNALS]) >= count)


def test_steps_once_state_and_reference_of_a_stamp_are_in(harness: Harness, controller) -> None:
    pairs = [(state(k), reference(k)) for k in range(3)]
    harness.send(signals.TOPIC_STATE, 0, signals.STATE, pairs[0][0])
    harness.settle()
    assert answers(harness) == []  # no reference of that stamp yet
    harness.send(signals.TOPIC_REFERENCE, 0, signals.TRACKED, pairs[0][1])
    assert harness.spin_until(lambda: len(answers(harness)) == 1)
    for k in (1, 2):
        step(harness, k, *pairs[k], k + 1)
    want = expected(pairs)
    assert [ns for ns, _ in answers(harness)] == [0, PERIOD, 2 * PERIOD]
    assert [c for _, c in answers(harness)] == [c for c, _ in want]
    internals = harness.received[signals.TOPIC_INTERNALS]
    assert [list(v) for _, v in internals] == [list(IIController.INTERNALS)] * 3
    assert [v for _, v in internals] == [i for _, i in want]
    assert controller.steps == 3 and controller.rejected == 0


@pytest.mark.parametrize('topic', [signals.TOPIC_STATE, signals.TOPIC_REFERENCE])
@pytest.mark.parametrize('bad', ['nan', 'missing_name', 'unequal_lengths'])
def test_bad_message_is_ignored_and_the_last_good_input_kept(harness: Harness, controller, topic: str,
                                                             bad: str) -> None:
    pairs = [(state(k), reference(k)) for k in range(2)]
    step(harness, 0, *pairs[0], 1)
    # The good input of step 1 on the other topic first, then the bad one, then the good one.
    other = signals.TOPIC_REFERENCE if topic == signals.TOPIC_STATE else signals.TOPIC_STATE
    good = {signals.TOPIC_STATE: (signals.STATE, pairs[1][0]),
            signals.TOPIC_REFERENCE: (signals.TRACKED, pairs[1][1])}
    harness.send(other, PERIOD, *good[other])
    names, values = list(good[topic][0]), list(good[topic][1])
    if bad == 'nan':
        values[0] = math.inf if topic == signals.TOPIC_STATE else math.nan
    elif bad == 'missing_name':
        names, values = names[:-1], values[:-1]
    else:
        names = names + ['extra']
    harness.send(topic, PERIOD, names, values)
    assert harness.spin_until(lambda: controller.rejected == 1), 'the bad message was not rejected'
    harness.settle()
    assert len(answers(harness)) == 1  # the bad message gave no command
    harness.send(topic, PERIOD, *good[topic])
    assert harness.spin_until(lambda: len(answers(harness)) == 2)
    assert [c for _, c in answers(harness)] == [c for c, _ in expected(pairs)]
    assert controller.steps == 2


def test_stamp_going_back_is_rejected(harness: Harness, controller) -> None:
    pairs = [(state(k), reference(k)) for k in range(3)]
    step(harness, 0, *pairs[0], 1)
    step(harness, 1, *pairs[1], 2)
    harness.send(signals.TOPIC_STATE, 0, signals.STATE, [v + 1.0 for v in pairs[0][0]])
    harness.send(signals.TOPIC_REFERENCE, 0, signals.TRACKED, [v + 1.0 for v in pairs[0][1]])
    assert harness.spin_until(lambda: controller.rejected == 2)
    harness.settle()
    assert len(answers(harness)) == 2
    step(harness, 2, *pairs[2], 3)
    assert [c for _, c in answers(harness)] == [c for c, _ in expected(pairs)]


def test_repeated_state_gets_the_same_command_without_a_second_step(harness: Harness, controller) -> None:
    pairs = [(state(k), reference(k)) for k in range(2)]
    step(harness, 0, *pairs[0], 1)
    harness.send(signals.TOPIC_STATE, 0, signals.STATE, pairs[0][0])  # the plant asking again
    assert harness.spin_until(lambda: len(answers(harness)) == 2)
    step(harness, 1, *pairs[1], 3)
    want = [c for c, _ in expected(pairs)]
    assert [c for _, c in answers(harness)] == [want[0], want[0], want[1]]
    assert controller.steps == 2


def test_runtime_gain_change_takes_effect(harness: Harness, controller) -> None:
    pairs = [(state(k), reference(k)) for k in range(2)]
    step(harness, 0, *pairs[0], 1)
    results = harness.set_parameters(CONTROLLER, {'k_V': 0.16, 'r_Q': 5.0})
    assert all(r.successful for r in results), [r.reason for r in results]
    assert controller.controller.params.k_V == 0.16 and controller.controller.gain('k_V') == 0.16
    assert controller.controller.gain('r_Q') == 5.0
    step(harness, 1, *pairs[1], 2)
    assert [c for _, c in answers(harness)] == [c for c, _ in expected(pairs, k_V=0.16, r_Q=5.0)]


@pytest.mark.parametrize(('name', 'value', 'why'), [
    ('k_V', -1.0, 'k_V must be > 0'),
    ('k_gamma', math.nan, 'k_gamma must be finite'),
    ('lam', 10.0, 'read-only'),
    ('k_Q', 'fast', 'type'),
])
def test_bad_runtime_parameter_is_refused_with_a_reason(harness: Harness, controller, name: str, value: object,
                                                       why: str) -> None:
    before = controller.controller.params
    [result] = harness.set_parameters(CONTROLLER, {name: value})
    assert not result.successful
    assert why in result.reason
    assert controller.controller.params == before
    assert controller.get_parameter(name).value == getattr(Config(), name)
