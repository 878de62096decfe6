"""``example_pd``: a compiled PD autopilot, the smallest useful :class:`~hsv_ros.control.base.CompiledController`.

Velocity: PI on ``V_c - V`` around the trim throttle,
``beta = beta_trim + pd_k_V (V_c - V) + pd_k_I int (V_c - V) dt``. Flight path: the pitch command
``theta_c = alpha_trim + gamma_c + pd_k_gamma (gamma_c - gamma)``, held by a PD elevator law
around the trim elevator, ``delta_e = delta_e_trim - pd_k_theta (theta - theta_c) - pd_k_Q Q``.
The trim comes from :func:`hsv_ros.trim.trim` at the run's start. Its gains are its own
parameters (:attr:`PDController.PARAMETERS`, docs/controllers.md): ``-p pd_k_theta:=6.0``,
the controller node's section of a parameter file, a campaign axis; ``pd_k_theta`` and
``pd_k_Q`` may change mid-run (``ros2 param set /hsv_controller_node pd_k_Q 3.0``).
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from hsv_ros.configuration import Config
from hsv_ros.control.base import CompiledController
from hsv_ros.jit import jit
from hsv_ros.parameters import ParamSpec
from hsv_ros.plant import Y_GAMMA, Y_Q, Y_THETA, Y_V
from hsv_ros.reference import R_GAMMA_C, R_V_C
from hsv_ros.trim import trim
from hsv_ros.vehicle import Vehicle

#: Parameter vector.
P_K_V, P_K_I, P_K_GAMMA, P_K_THETA, P_K_Q, P_DT, P_ALPHA_TRIM, P_DELTA_E_TRIM, P_BETA_TRIM = range(9)
#: State vector: the integral of the velocity error.
X_V_INTEGRAL = 0


@jit('void(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])')
def step(x: np.ndarray, p: np.ndarray, y: np.ndarray, ref: np.ndarray, cmd: np.ndarray,
         internals: np.ndarray) -> None:
    """Commands at ``t_k`` into ``cmd`` and ``internals``; then advance ``x`` (the signature of CONTROL_STEP)."""
    V_err = ref[R_V_C] - y[Y_V]
    theta_c = p[P_ALPHA_TRIM] + ref[R_GAMMA_C] + p[P_K_GAMMA] * (ref[R_GAMMA_C] - y[Y_GAMMA])
    theta_err = y[Y_THETA] - theta_c
    cmd[0] = p[P_DELTA_E_TRIM] - p[P_K_THETA] * theta_err - p[P_K_Q] * y[Y_Q]
    cmd[1] = p[P_BETA_TRIM] + p[P_K_V] * V_err + p[P_K_I] * x[X_V_INTEGRAL]
    internals[0], internals[1], internals[2] = theta_c, theta_err, V_err
    internals[3] = x[X_V_INTEGRAL]
    x[X_V_INTEGRAL] += p[P_DT] * V_err


class PDController(CompiledController):
    """The PD autopilot of this module, registered as ``example_pd``."""

    INTERNALS: ClassVar[tuple[str, ...]] = ('theta_c', 'theta_err', 'V_err', 'V_err_integral')
    #: Its gains: declared here, set like any hsv_ros parameter (the controller node's section).
    PARAMETERS: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec(name='pd_k_V', default=0.1, description='PD autopilot: beta per m/s of velocity error.',
                  positive=True, high=10.0),
        ParamSpec(name='pd_k_I', default=0.01, description='PD autopilot: beta per m of integrated velocity error.',
                  low=0.0, high=10.0),
        ParamSpec(name='pd_k_gamma', default=8.0,
                  description='PD autopilot: pitch command (rad) per rad of flight-path error.', positive=True,
                  high=100.0),
        ParamSpec(name='pd_k_theta', default=8.0, description='PD autopilot: elevator rad per rad of pitch error.',
                  positive=True, high=100.0, read_only=False),
        ParamSpec(name='pd_k_Q', default=4.0, description='PD autopilot: elevator rad per rad/s of pitch rate.',
                  positive=True, high=100.0, read_only=False),
    )
    GAINS: ClassVar[dict[str, int]] = {'pd_k_theta': P_K_THETA, 'pd_k_Q': P_K_Q}
    RUNTIME_GAINS: ClassVar[tuple[str, ...]] = tuple(GAINS)
    TITLE: ClassVar[str] = 'example PD autopilot'
    N_STATE: ClassVar[int] = 1
    STEP = step

    @classmethod
    def from_config(cls, config: Config) -> PDController:
        point = trim(Vehicle(), config.V0, config.h0)
        return cls(np.array([config.pd_k_V, config.pd_k_I, config.pd_k_gamma, config.pd_k_theta, config.pd_k_Q,
                             config.control_period, point.alpha, point.delta_e, point.beta]))
