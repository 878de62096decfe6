"""Named scenarios: a set of uncertainty cases flown with common parameter overrides."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: The paper's Section 4 case set (nominal and ±40 % mixes).
PAPER_CASES = ('nominal', 'plus40', 'minus40', 'thrust_low_drag_high', 'moment_low_lift_high')


@dataclass(frozen=True)
class Scenario:
    """Cases to fly and the parameter values every case shares."""

    name: str
    description: str
    cases: tuple[str, ...]
    overrides: dict[str, Any] = field(default_factory=dict)


SCENARIOS = {
    s.name: s for s in (
        Scenario('paper', "The paper's Section 4: +1000 m and +100 m/s steps from level flight, 200 s.",
                 PAPER_CASES, {'duration': 200.0}),
        Scenario('random', 'Twenty seeded random cases, each coefficient group uniform in ±40 %, 200 s.',
                 tuple(f'random{i}' for i in range(20)), {'duration': 200.0}),
        Scenario('short', 'The paper set over the first 20 s (smoke runs, tests).', PAPER_CASES,
                 {'duration': 20.0}),
    )
}


def get_scenario(name: str) -> Scenario:
    """:raises ValueError: for an unknown scenario name."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f'unknown scenario {name!r}; known: {", ".join(SCENARIOS)}') from None
