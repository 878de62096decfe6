"""Named scenarios: a set of uncertainty cases flown with common parameter overrides."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: The paper's Section 4 case set (nominal and ±40 % mixes).
PAPER_CASES = ('nominal', 'plus40', 'minus40', 'thrust_low_drag_high', 'moment_low_lift_high')


#: The realistic conditions of ``hsv sil --scenario realistic`` (issue 32, item 7): ins_grade sensors (sensor seed 0),
#: a 1-cos gust of 10 m/s at 50 s and half the elevator's effectiveness lost at 100 s (the shipped ``navigation:
#: auto`` flies no filter on ins_grade's white noise).
REALISTIC = {'sensor_profile': 'ins_grade', 'sensor_seed': 0, 'gust_amplitude': 10.0, 'gust_onset': 50.0,
             'fault_elevator_effectiveness': 0.5, 'fault_elevator_effectiveness_onset': 100.0}


@dataclass(frozen=True)
class Scenario:
    """Cases to fly and the parameter values every case shares; ``conditions``: values that make the flight realistic,
    whose table ``hsv sil`` prints beside the same cases flown without them (each at its parameter file's value)."""

    name: str
    description: str
    cases: tuple[str, ...]
    overrides: dict[str, Any] = field(default_factory=dict)
    conditions: dict[str, Any] = field(default_factory=dict)


SCENARIOS = {
    s.name: s for s in (
        Scenario('paper', "The paper's Section 4: +1000 m and +100 m/s steps from level flight, 200 s.",
                 PAPER_CASES, {'duration': 200.0}),
        Scenario('random', 'Twenty seeded random cases, each coefficient group uniform in ±40 %, 200 s.',
                 tuple(f'random{i}' for i in range(20)), {'duration': 200.0}),
        Scenario('short', 'The paper set over the first 20 s (smoke runs, tests).', PAPER_CASES,
                 {'duration': 20.0}),
        Scenario('realistic', "The paper's Section 4 under ins_grade sensors, a 10 m/s gust at 50 s and a 50 % "
                 'elevator loss at 100 s, beside the same without them.', PAPER_CASES, {'duration': 200.0},
                 REALISTIC),
    )
}


def get_scenario(name: str) -> Scenario:
    """:raises ValueError: for an unknown scenario name."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f'unknown scenario {name!r}; known: {", ".join(SCENARIOS)}') from None
