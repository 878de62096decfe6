"""Signal lookup by name: the checks every receiving node relies on."""
from __future__ import annotations

import math

import pytest

from hsv_ros import signals
from hsv_ros.signals import STATE, SignalError, lookup

VALUES = [float(i) + 0.5 for i in range(len(STATE))]


def test_values_in_the_senders_order_come_back_as_they_are() -> None:
    assert lookup(STATE, VALUES, STATE) == VALUES


def test_values_in_another_order_are_looked_up_by_name() -> None:
    names, values = list(reversed(STATE)), list(reversed(VALUES))
    assert lookup(names + ['extra'], values + [9.0], STATE) == VALUES


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('order', ['same', 'reversed'])
def test_a_non_finite_value_is_named(bad: float, order: str) -> None:
    values = list(VALUES)
    values[3] = bad
    names = list(STATE)
    if order == 'reversed':
        names, values = names[::-1], values[::-1]
    with pytest.raises(SignalError, match=f'non-finite value of {STATE[3]}'):
        lookup(names, values, STATE)


def test_huge_finite_values_pass_even_when_their_sum_overflows() -> None:
    values = [1e308] * len(STATE)
    assert lookup(STATE, values, STATE) == values


@pytest.mark.parametrize('names, values, match', [
    (STATE[:-1], VALUES[:-1], 'missing signal'),
    (STATE, VALUES[:-1], 'names but'),
    ((*STATE[:-1], STATE[0]), VALUES, 'duplicate'),
])
def test_malformed_signal_sets_are_refused(names, values, match: str) -> None:
    with pytest.raises(SignalError, match=match):
        lookup(names, values, STATE)


def test_state_from_builds_the_plant_state() -> None:
    s = signals.state_from(1.5, STATE, VALUES)
    assert s.t == 1.5 and signals.state_values(s) == VALUES
