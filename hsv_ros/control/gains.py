"""The backstepping gains the I&I controller, the CE baseline and the oracle share, declared once.

The three laws use the same error gains ``k`` of (4), (20), (35), (43), the regressor filter
pole ``lambda`` of (5)-(7), the command filter on ``theta_c`` and the same named additions
(saturation-aware and normalised adaptation, docs/design.md), so a comparison changes the
adaptation alone (docs/comparison.md). Each controller lists these specs in its own table
(:mod:`hsv_ros.control.controller`, :mod:`hsv_ros.control.ce`, :mod:`hsv_ros.control.oracle`).
"""
from __future__ import annotations

from hsv_ros.parameters import ParamSpec, table

#: The shared gains (the controller node's section).
PARAMETERS = table('backstepping gains', (
    ParamSpec(name='lam', default=20.0,
              description='Regressor filter pole lambda of (5)-(7), (21)-(24), (36)-(38), (44)-(45) (rad/s).',
              positive=True),
    ParamSpec(name='k_V', default=0.08,
              description='Velocity error gain k_V of (4) (1/s).',
              positive=True, read_only=False),
    ParamSpec(name='k_gamma', default=0.3,
              description='FPA error gain k_gamma of (20) (1/s).',
              positive=True, read_only=False),
    ParamSpec(name='k_theta', default=0.25,
              description='Pitch error gain k_theta of (35) (1/s).',
              positive=True, read_only=False),
    ParamSpec(name='k_Q', default=3.0,
              description='Pitch-rate error gain k_Q of (43) (1/s).',
              positive=True, read_only=False),
    ParamSpec(name='command_filter_wn', default=25.0,
              description='Bandwidth of the third-order command filter on theta_c (rad/s).',
              positive=True),
    ParamSpec(name='saturation_aware_adaptation', default=True,
              description='While an actuator sits at a limit, no estimate moves the command further into it '
                          '(docs/design.md).'),
    ParamSpec(name='normalised_adaptation', default=True,
              description='Gains scheduled on the dynamic pressure qbar: r_Q f (q_ref / qbar)^2, r_gamma and '
                          'k_gamma qbar / q_ref, r_V min(1, (q_ref / qbar)^2); q_ref = adaptation_q_ref, f = '
                          'adaptation_r_Q_factor (docs/design.md).'),
    ParamSpec(name='adaptation_q_ref', default=132081.0,
              description='Dynamic pressure at which the scheduled gains (r_Q, r_gamma, k_gamma, r_V) hold their '
                          "values (Pa): the paper's initial condition.",
              positive=True),
))
