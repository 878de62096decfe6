"""The layout of the I&I parameter vector, which the backstepping laws of :mod:`hsv_ros.control.backstepping`
(the CE baseline, the oracle) extend: index constants only, shared by the controllers without tying them
to each other's modules.

The vector holds the gains, the regressor filter ``(a, b)``, the additions, the period, then the
actuator limits, the vehicle constants, the command filter's ``Ad`` (row-major) and ``Bd``, the robust
adaptation's settings and box, the observers and rate-aware adaptation (built by
:func:`hsv_ros.control.controller.parameters`).
"""
from __future__ import annotations

#: Parameter vector: gains, the regressor filter ``(a, b)``, the additions, the period, then the
#: actuator limits, the vehicle constants and the command filter's ``Ad`` (row-major) and ``Bd``.
(P_LAM, P_K_V, P_R_V, P_K_GAMMA, P_R_GAMMA, P_K_THETA, P_K_Q, P_R_Q, P_LAG_A, P_LAG_B, P_SATURATION_AWARE,
 P_Q_REF, P_R_Q_FACTOR, P_DT) = range(14)
P_LIMITS = 14
P_CONSTANTS = P_LIMITS + 3
P_COMMAND_FILTER = P_CONSTANTS + 8
#: Robust adaptation (:mod:`~hsv_ros.control.robust`, docs/design.md): on/off, the dead-zone widths of the
#: velocity, FPA and pitch-rate modules, the projection switch, sigma, the measurement filter ``(a, b)``
#: on gamma (``a = 0``: off), then the box ``low`` (13: P_V, P_gamma, P_Q) and ``high`` (13).
P_ROBUST = P_COMMAND_FILTER + 12
P_DEAD_ZONE = P_ROBUST + 1
P_PROJECTION = P_DEAD_ZONE + 3
P_SIGMA = P_PROJECTION + 1
P_MEAS_A = P_SIGMA + 1
P_MEAS_B = P_MEAS_A + 1
P_REF_A = P_MEAS_B + 1
P_REF_B = P_REF_A + 1
P_ALPHA_C_A = P_REF_B + 1
P_ALPHA_C_B = P_ALPHA_C_A + 1
#: Offsets of each module's parameters in the box vectors (P_V, P_gamma, P_Q), and their length.
BOX_V, BOX_GAMMA, BOX_Q, BOX_SIZE = 0, 5, 6, 13
P_BOX_LOW = P_ALPHA_C_B + 1
P_BOX_HIGH = P_BOX_LOW + BOX_SIZE
#: The observers' parameters, ``P_GAMMA_OBSERVER:P_RATE_AWARE`` (the ``Q_*`` vector of control/observers.py).
#: The FPA observer (docs/design.md): its gains ``l_1 = 2 w`` (0: off), ``l_2 = w^2`` and its model's lift slope.
P_GAMMA_OBSERVER = P_BOX_HIGH + BOX_SIZE
#: The altitude observer: its gain ``l_h`` (0: off) and the reference's ``k_h``, ``k_i`` of (3), with which
#: ``gamma_c`` and ``gamma_c'`` are taken at ``h_hat`` and ``V sin(gamma_hat)``.
P_H_OBSERVER = P_GAMMA_OBSERVER + 3
#: The FPA observer's innovation filter ``(a, b)`` (``a = -1``: none), then rate-aware adaptation's threshold
#: ``rate limit x time constant`` of the elevator (rad; 0: off).
P_INNOVATION_FILTER = P_H_OBSERVER + 3
P_RATE_AWARE = P_INNOVATION_FILTER + 2
N_PARAMS = P_RATE_AWARE + 1
