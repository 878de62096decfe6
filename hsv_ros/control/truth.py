"""The unknown parameters of Section 3 as the vehicle's coefficients make them, and the box they lie in.

The three adaptive loops estimate (MODEL.md; the paper's (4), (20), (43)):

    P_V     = [C_T0, C_Da2, C_Da, C_D0, 1] / C_Tb              (C_T0 = 0: the linear thrust piece)
    P_gamma = [1] / C_La
    P_Q     = [C_Ma2, C_Ma - c_e, C_M0, C_MQa2, C_MQa, C_MQ0, 1] / c_e

:func:`true_parameters` gives them for a vehicle's coefficients (the oracle's
knowledge; plots of ``|P_hat - P|``). :func:`parameter_box` gives, component by
component, the interval each takes over every uncertainty case within
``deviation`` (each coefficient group of :mod:`hsv_ros.uncertainty` scaled by
``1 + d``, ``|d| <= deviation``), widened to hold zero (the estimates start
there): the box a projection keeps an estimate in. Each component is a ratio of
at most two groups' coefficients, monotone in each group's factor, so the corners
of the groups' hypercube bound it exactly.
"""
from __future__ import annotations

import functools
import itertools

import numpy as np

from hsv_ros.uncertainty import GROUPS, MAX_DEVIATION, UncertaintyCase
from hsv_ros.vehicle import NOMINAL, Coefficients

#: Size of each parameter vector.
SIZES = {'P_V': 5, 'P_gamma': 1, 'P_Q': 7}


def true_parameters(k: Coefficients) -> dict[str, np.ndarray]:
    """``P_V``, ``P_gamma`` and ``P_Q`` of the coefficients ``k``."""
    return {'P_V': np.array([0.0, k.C_Da2, k.C_Da, k.C_D0, 1.0]) / k.C_Tb,
            'P_gamma': np.array([1.0 / k.C_La]),
            'P_Q': np.array([k.C_Ma2, k.C_Ma - k.c_e, k.C_M0, k.C_MQa2, k.C_MQa, k.C_MQ0, 1.0]) / k.c_e}


@functools.lru_cache(maxsize=8)
def _corners(deviation: float, nominal: Coefficients) -> dict[str, np.ndarray]:
    """Every vector at the 2^6 corners of the groups' hypercube (a row a corner), read-only: each
    controller's projection box is made from it (64 cases: 6 ms a run uncached)."""
    corners = [true_parameters(UncertaintyCase('corner', dict(zip(GROUPS, signs))).apply(nominal))
               for signs in itertools.product((-deviation, deviation), repeat=len(GROUPS))]
    out = {name: np.array([c[name] for c in corners]) for name in SIZES}
    for values in out.values():
        values.flags.writeable = False
    return out


def parameter_box(deviation: float = MAX_DEVIATION, margin: float = 0.0,
                  nominal: Coefficients = NOMINAL) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{name: (low, high)}``: the interval of every component over the cases within ``deviation``,
    holding zero, each side moved out by ``margin`` times the interval's width."""
    out = {}
    for name, values in _corners(deviation, nominal).items():
        low, high = np.minimum(values.min(axis=0), 0.0), np.maximum(values.max(axis=0), 0.0)
        width = high - low
        out[name] = (low - margin * width, high + margin * width)
    return out
