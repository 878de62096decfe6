"""Aerodynamic and propulsion uncertainty: independent scaling of coefficient groups.

Each group of (2) is scaled by ``1 + d`` with ``d`` in [-0.4, 0.4] for the paper's
"maximum variation within 40 %". Groups:

========  ==========================================
group     coefficients of :class:`~hsv_ros.vehicle.Coefficients`
========  ==========================================
C_L       C_La
C_D       C_Da2, C_Da, C_D0
C_T       C_Tb, C_T0_hi, C_Tb_hi (both pieces)
C_M_alpha C_Ma2, C_Ma, C_M0
C_M_Q     C_MQa2, C_MQa, C_MQ0
c_e       c_e
========  ==========================================
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from hsv_ros.parameters import PLANT, ParamSpec, table
from hsv_ros.vehicle import NOMINAL, Coefficients

GROUPS: dict[str, tuple[str, ...]] = {
    'C_L': ('C_La',),
    'C_D': ('C_Da2', 'C_Da', 'C_D0'),
    'C_T': ('C_Tb', 'C_T0_hi', 'C_Tb_hi'),
    'C_M_alpha': ('C_Ma2', 'C_Ma', 'C_M0'),
    'C_M_Q': ('C_MQa2', 'C_MQa', 'C_MQ0'),
    'c_e': ('c_e',),
}

MAX_DEVIATION = 0.4

#: Named cases: group -> relative deviation (missing groups are nominal).
NAMED_CASES: dict[str, dict[str, float]] = {
    'nominal': {},
    'plus40': dict.fromkeys(GROUPS, 0.4),
    'minus40': dict.fromkeys(GROUPS, -0.4),
    'thrust_low_drag_high': {'C_T': -0.4, 'C_D': 0.4},
    'moment_low_lift_high': {'C_M_alpha': -0.4, 'C_M_Q': -0.4, 'c_e': -0.4, 'C_L': 0.4},
    'thrust_low': {'C_T': -0.4},
    'lift_low_drag_high': {'C_L': -0.4, 'C_D': 0.4},
}

_RANDOM = re.compile(r'^random(\d+)$')


@dataclass(frozen=True)
class UncertaintyCase:
    """A named set of relative deviations per coefficient group."""

    name: str
    deviations: dict[str, float]

    def __post_init__(self) -> None:
        for group, d in self.deviations.items():
            if group not in GROUPS:
                raise ValueError(f'uncertainty case {self.name!r}: unknown group {group!r} (known: {sorted(GROUPS)})')
            if not (np.isfinite(d) and abs(d) <= MAX_DEVIATION + 1e-12):
                raise ValueError(f'uncertainty case {self.name!r}: deviation of {group} = {d} '
                                 f'is outside ±{MAX_DEVIATION}')

    def apply(self, coefficients: Coefficients = NOMINAL) -> Coefficients:
        """Perturbed coefficients: every coefficient of a group times ``1 + d``."""
        factors = {c: 1.0 + d for g, d in self.deviations.items() for c in GROUPS[g]}
        return coefficients.scaled(factors)


def random_case(seed: int) -> UncertaintyCase:
    """Seeded random case: each group uniform in ±40 % (``numpy`` PCG64, ``seed``)."""
    rng = np.random.default_rng(seed)
    devs = rng.uniform(-MAX_DEVIATION, MAX_DEVIATION, size=len(GROUPS))
    return UncertaintyCase(f'random{seed}', {g: float(d) for g, d in zip(GROUPS, devs)})


def case_names() -> list[str]:
    """Names accepted by :func:`get_case` (plus ``random<seed>``)."""
    return [*NAMED_CASES, 'random<seed>']


def check_case_name(name: str) -> str:
    """``name`` if :func:`get_case` knows it (without drawing a random case's deviations).

    :raises ValueError: for an unknown name.
    """
    if name in NAMED_CASES or _RANDOM.match(name):
        return name
    raise ValueError(f'unknown uncertainty case {name!r}; known: {", ".join(case_names())}')


def get_case(name: str) -> UncertaintyCase:
    """Look up a named case, or ``random<seed>`` for a seeded random one.

    :raises ValueError: for an unknown name.
    """
    if check_case_name(name) in NAMED_CASES:
        return UncertaintyCase(name, dict(NAMED_CASES[name]))
    return random_case(int(name[len('random'):]))


#: The parameters of the uncertainty: the aerodynamic uncertainty case the plant flies.
PARAMETERS = table('uncertainty', (
    ParamSpec(name='uncertainty_case', default='nominal', section=PLANT,
              description='Aerodynamic uncertainty case: nominal, plus40, minus40, thrust_low_drag_high, '
                          'moment_low_lift_high, thrust_low, lift_low_drag_high or random<seed>.',
              check=check_case_name),
))
