"""The fault matrix: a real rclpy intruder against the real nodes, and what must come of it.

Each test is one row of the README's "What the suite survives". A fault either leaves
the run bit-for-bit equal to the direct engine or stops it with a reason (never a
wrong result with exit 0). Runs are short (0.5 s simulated, in process).
"""
from __future__ import annotations

import pytest
from intruder import NAME, Intruder, factory
from test_sil_runs import assert_bitwise_equal

from hsv_ros import signals
from hsv_ros.simulation import simulate

PERIOD = 10_000_000
K = 20  #: the intruder strikes at t = 0.2 s
AT = K * PERIOD
VALUES = {'duration': 0.5, 'uncertainty_case': 'minus40', 'command_timeout': 2.0}
DIRECT = simulate(VALUES)
STATE_K = list(DIRECT[signals.TOPIC_STATE].values[K])
REFERENCE_K = list(DIRECT[signals.TOPIC_REFERENCE].values[K])
SPOOF = {
    signals.TOPIC_COMMAND: (signals.COMMAND, [0.349, 1.5]),
    signals.TOPIC_REFERENCE: (signals.REFERENCE, [*REFERENCE_K[:2], REFERENCE_K[2] + 500.0, *REFERENCE_K[3:]]),
    signals.TOPIC_STATE: (signals.STATE, [STATE_K[0] + 50.0, *STATE_K[1:]]),
}


def run_with(ros_domain_id: int, params: dict | None = None, **intruder):
    from hsv_ros.ros.sil import run_inproc

    made: list[Intruder] = []
    record = run_inproc({**VALUES, **(params or {})}, domain_id=ros_domain_id,
                        extra_nodes=[factory(made, **intruder)])
    assert made[0].sent == 1, 'the intruder never struck'
    return record


def spoof(topic: str, stamp_ns: int = AT) -> dict:
    names, values = SPOOF[topic]
    return {'topic': topic, 'names': names, 'values': values, 'stamp_ns': stamp_ns}


# -- 1. foreign publishers -----------------------------------------------------------


@pytest.mark.parametrize(('topic', 'trigger'), [
    (signals.TOPIC_COMMAND, signals.TOPIC_STATE),  # race: the forged command is in before the controller's
    (signals.TOPIC_COMMAND, signals.TOPIC_COMMAND),  # late: after the controller's
    (signals.TOPIC_REFERENCE, signals.TOPIC_STATE),  # race: before the reference node's
    (signals.TOPIC_REFERENCE, signals.TOPIC_REFERENCE),  # late
    (signals.TOPIC_STATE, signals.TOPIC_STATE),  # late (the plant's state comes first by construction)
], ids=['command-race', 'command-late', 'reference-race', 'reference-late', 'state-late'])
def test_a_forged_sample_for_a_taken_stamp_stops_the_run_naming_the_publishers(
        ros_domain_id: int, topic: str, trigger: str) -> None:
    record = run_with(ros_domain_id, trigger=trigger, at_ns=AT, **spoof(topic))
    reason = record.meta['aborted']
    assert reason is not None, 'a forged sample went unnoticed'
    assert f'conflict on {topic} at stamp {AT} ns' in reason
    assert f'/{NAME} ' in reason and '[foreign]' in reason and graph_name(topic) in reason


def graph_name(topic: str) -> str:
    from hsv_ros.ros.graph import EXPECTED_PUBLISHER

    return f'/{EXPECTED_PUBLISHER[topic]} '


# -- 2. stamps that could wedge a node ------------------------------------------------


@pytest.mark.parametrize('ahead_ns', [10**9, 1000 * 10**9], ids=['+1s', '+1000s'])
@pytest.mark.parametrize('topic', [signals.TOPIC_STATE, signals.TOPIC_REFERENCE])
def test_a_future_stamp_is_refused_and_the_run_stays_exact(ros_domain_id: int, topic: str, ahead_ns: int) -> None:
    record = run_with(ros_domain_id, trigger=signals.TOPIC_STATE, at_ns=AT, **spoof(topic, AT + ahead_ns))
    assert record.meta['aborted'] is None
    assert_bitwise_equal(record, DIRECT)


@pytest.mark.parametrize('topic', [signals.TOPIC_STATE, signals.TOPIC_REFERENCE])
def test_the_next_stamp_forged_is_refused_or_stops_the_run(ros_domain_id: int, topic: str) -> None:
    """+1 period is a stamp the plant may publish next: taken if it comes first, then a conflict."""
    record = run_with(ros_domain_id, trigger=signals.TOPIC_STATE, at_ns=AT, **spoof(topic, AT + PERIOD))
    if record.meta['aborted'] is None:
        assert_bitwise_equal(record, DIRECT)
    else:
        assert f'conflict on {topic} at stamp {AT + PERIOD} ns' in record.meta['aborted']


def test_a_past_stamp_zero_from_a_foreign_node_is_not_a_new_run(ros_domain_id: int) -> None:
    record = run_with(ros_domain_id, trigger=signals.TOPIC_STATE, at_ns=AT, **spoof(signals.TOPIC_STATE, 0))
    assert record.meta['aborted'] is None
    assert_bitwise_equal(record, DIRECT)


# -- 3. size ------------------------------------------------------------------------------


def test_a_20_mb_state_and_a_million_names_are_refused_unread(ros_domain_id: int) -> None:
    from hsv_ros.ros.messages import joint_state

    huge = joint_state(AT, ['V'], [0.0] * 2_500_000)  # 20 MB of positions
    record = run_with(ros_domain_id, trigger=signals.TOPIC_STATE, at_ns=AT, topic=signals.TOPIC_STATE, msg=huge)
    assert record.meta['aborted'] is None
    assert_bitwise_equal(record, DIRECT)
    many = joint_state(AT, [f'n{i}' for i in range(1_000_000)], [])
    record = run_with(ros_domain_id, trigger=signals.TOPIC_STATE, at_ns=AT, topic=signals.TOPIC_REFERENCE, msg=many)
    assert record.meta['aborted'] is None
    assert_bitwise_equal(record, DIRECT)
