"""hsv_plant_node on real DDS: lock-step stepping, bad commands, retries, timeout policy, parameters."""
from __future__ import annotations

import math
import time

import pytest
from ros_fixtures import Harness

from hsv_ros import components, signals
from hsv_ros.configuration import Config
from hsv_ros.parameters import PLANT, ConfigError

pytestmark = pytest.mark.ros  # needs rclpy and DDS

pytest_plugins = ['ros_fixtures']  # the harness fixture

PERIOD = Config().control_period_ns
COMMAND = [0.01, 0.3]


def make_plant(h: Harness, subscribers: int = 1, **values: object):
    from rclpy.parameter import Parameter

    from hsv_plant_node.node import PlantNode

    overrides = [Parameter(k, value=v) for k, v in {'duration': 0.05, **values}.items()]
    return h.add(PlantNode(context=h.context, parameter_overrides=overrides, state_subscribers=subscribers,
                           peers=()))


@pytest.fixture
def plant(harness: Harness):
    """A plant whose only peer is the probe (it listens to the state and publishes commands)."""
    harness.listen(signals.TOPIC_STATE)
    harness.publisher(signals.TOPIC_COMMAND)
    node = make_plant(harness)
    assert harness.spin_until(lambda: len(harness.received[signals.TOPIC_STATE]) == 1), 'no first state'
    return node


def states(h: Harness) -> list[tuple[int, dict[str, float]]]:
    """States received, one per stamp (the plant re-sends an unanswered state: a repeat is not a step)."""
    seen: dict[int, dict[str, float]] = {}
    for ns, values in h.received[signals.TOPIC_STATE]:
        seen.setdefault(ns, values)
    return sorted(seen.items())


def direct_states(commands: list[list[float]]) -> list[dict[str, float]]:
    p = components.make_plant(Config.of({'duration': 0.05}))
    out = [dict(zip(signals.STATE, signals.state_values(p.output())))]
    for c in commands:
        p.step(*c)
        out.append(dict(zip(signals.STATE, signals.state_values(p.output()))))
    return out


def test_integrates_one_period_per_command_of_the_pending_stamp(harness: Harness, plant) -> None:
    for k in range(4):
        harness.send(signals.TOPIC_COMMAND, k * PERIOD, signals.COMMAND, COMMAND)
        assert harness.spin_until(lambda: len(states(harness)) == k + 2)
    harness.send(signals.TOPIC_COMMAND, 4 * PERIOD, signals.COMMAND, COMMAND)
    assert harness.spin_until(plant.finished.done)
    assert plant.finished.result() is True and plant.abort_reason is None and plant.exit_code() == 0
    assert plant.k == 5  # five periods integrated; a run of N steps publishes N states
    outcome = plant.outcome_line()  # the line the plant logs at the end
    assert outcome.startswith('run over: 5 of 5 steps (0.05 s simulated) in ') and 'real-time factor' in outcome
    assert outcome.endswith('every state answered in time') and 'convergence unknown' in outcome  # no reference
    harness.settle()
    assert [ns for ns, _ in states(harness)] == [k * PERIOD for k in range(5)]
    assert [v for _, v in states(harness)] == direct_states([COMMAND] * 4)


@pytest.mark.parametrize('bad', ['nan', 'missing_name', 'unequal_lengths', 'stamp_ahead', 'stamp_backwards'])
def test_bad_command_is_ignored(harness: Harness, plant, bad: str) -> None:
    harness.send(signals.TOPIC_COMMAND, 0, signals.COMMAND, COMMAND)
    assert harness.spin_until(lambda: len(states(harness)) == 2)
    names, values, ns = list(signals.COMMAND), list(COMMAND), PERIOD
    if bad == 'nan':
        values[1] = math.nan
    elif bad == 'missing_name':
        names, values = names[:1], values[:1]
    elif bad == 'unequal_lengths':
        values = values + [0.0]
    elif bad == 'stamp_ahead':
        ns = 2 * PERIOD
    else:
        ns = -PERIOD
    harness.send(signals.TOPIC_COMMAND, ns, names, values)
    assert harness.spin_until(lambda: plant.rejected == 1), 'the bad command was not rejected'
    harness.settle()
    assert len(states(harness)) == 2 and plant.k == 1
    harness.send(signals.TOPIC_COMMAND, PERIOD, signals.COMMAND, COMMAND)
    assert harness.spin_until(lambda: len(states(harness)) == 3)
    assert [v for _, v in states(harness)] == direct_states([COMMAND] * 2)


def test_state_is_sent_again_when_no_command_comes(harness: Harness, plant) -> None:
    # The first state(0) is "lost": the probe does not answer it and waits for the repeat.
    sent = harness.received[signals.TOPIC_STATE]
    assert harness.spin_until(lambda: len(sent) >= 2, 2.0), 'state(t_0) not re-published'
    assert {ns for ns, _ in sent} == {0}
    assert len({tuple(v.values()) for _, v in sent}) == 1
    harness.send(signals.TOPIC_COMMAND, 0, signals.COMMAND, COMMAND)
    assert harness.spin_until(lambda: PERIOD in {ns for ns, _ in states(harness)})
    harness.send(signals.TOPIC_COMMAND, 0, signals.COMMAND, COMMAND)  # a late duplicate: not a new step
    harness.settle()
    assert plant.k == 1 and plant.rejected == 0 and plant.timeouts == 0


@pytest.mark.parametrize('policy', ['hold', 'abort'])
def test_missing_controller_gets_the_timeout_policy(harness: Harness, policy: str) -> None:
    from hsv_reference_node.node import ReferenceNode

    harness.add(ReferenceNode(context=harness.context))
    plant = make_plant(harness, subscribers=2, duration=0.03, command_timeout=0.3, timeout_policy=policy,
                       peer_wait_timeout=0.2)
    harness.listen(signals.TOPIC_STATE)
    started = time.monotonic()
    assert harness.spin_until(plant.finished.done, 5.0), 'the plant hung without a controller'
    elapsed = time.monotonic() - started
    if policy == 'hold':
        assert plant.abort_reason is None and plant.exit_code() == 0
        assert plant.k == 3 and plant.timeouts == 3
        assert plant.outcome_line().endswith('incomplete: 3 states not answered in time (command held or run aborted)')
        assert elapsed >= 0.2 + 3 * 0.3
        held = direct_states([[0.0, Config().beta_min]] * 2)  # the actuators held where they started
        assert harness.spin_until(lambda: len(states(harness)) >= 3)
        assert [v for _, v in states(harness)] == held
    else:
        assert plant.k == 0 and plant.timeouts == 1 and plant.exit_code() == 1
        assert 'command_timeout=0.3' in plant.abort_reason and 't=0.000' in plant.abort_reason
        assert elapsed < 2.0


def test_runtime_parameters(harness: Harness, plant) -> None:
    [ok] = harness.set_parameters(PLANT, {'command_timeout': 2.0})
    assert ok.successful and plant.config.command_timeout == 2.0
    [ok] = harness.set_parameters(PLANT, {'timeout_policy': 'hold'})
    assert ok.successful and plant.config.timeout_policy == 'hold'
    for name, value, why in [('command_timeout', -1.0, 'command_timeout must be > 0'),
                             ('timeout_policy', 'later', 'timeout_policy must be one of hold, abort'),
                             ('real_time_factor', 0.0, 'real_time_factor must be > 0'),
                             ('duration', 1.0, 'read-only')]:
        [result] = harness.set_parameters(PLANT, {name: value})
        assert not result.successful and why in result.reason, (name, result.reason)
    assert plant.config.command_timeout == 2.0 and plant.config.duration == 0.05


@pytest.mark.parametrize(('values', 'named'), [
    ({'gamma0': 1.0}, 'gamma0'), ({'plant_substeps': 0}, 'plant_substeps'),
    ({'uncertainty_case': 'nonsense'}, 'uncertainty_case'), ({'beta_min': 2.0}, 'beta_min'),
    ({'timeout_policy': 'retry'}, 'timeout_policy'), ({'use_sim_time': True}, 'use_sim_time'),
])
def test_bad_start_up_parameter_is_a_config_error_naming_it(harness: Harness, values: dict,
                                                           named: str) -> None:
    with pytest.raises(ConfigError, match=named):
        make_plant(harness, **values)


@pytest.mark.parametrize(('duration', 'converged'), [(1.0, True), (5.0, False)])
def test_outcome_gives_the_metrics_verdict(harness: Harness, duration: float, converged: bool) -> None:
    """The plant's last line says converged or not as ``hsv_ros.metrics`` says the vehicle tracks its
    references (``tracking_converged``; the plant does not know the targets) for the same run
    (1 s: the references have hardly moved; 5 s: the altitude error is still 14 m)."""
    from hsv_controller_node.node import ControllerNode
    from hsv_reference_node.node import ReferenceNode
    from hsv_ros import metrics
    from hsv_ros.simulation import simulate

    harness.add(ReferenceNode(context=harness.context))
    harness.add(ControllerNode(context=harness.context))
    plant = make_plant(harness, subscribers=2, duration=duration)
    assert harness.spin_until(plant.finished.done, 30.0), 'the run did not end'
    m = metrics.compute(simulate({'duration': duration}))
    assert m['tracking_converged'] is converged
    verdict = 'converged' if m['tracking_converged'] else 'not converged'
    assert (f', {verdict} (final 20 s: |V - V_c| <= {m["final_abs_V_error"]:.3g} m/s, '
            f'|h - h_c| <= {m["final_abs_h_error"]:.3g} m; |alpha| <= {m["max_abs_alpha_deg"]:.3g} deg)'
            in plant.outcome_line()), plant.outcome_line()
