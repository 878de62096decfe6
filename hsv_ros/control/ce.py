"""The certainty-equivalence (CE) baseline, registered as ``ce``: command-filtered adaptive backstepping.

The law is :mod:`hsv_ros.control.backstepping` with every estimate starting at
zero and the Lyapunov-gradient updates ``P_hat' = Proj(Gamma Phi e_bar)``; the
gains are the I&I controller's ``k_V``, ``k_gamma``, ``k_theta``, ``k_Q`` and
``command_filter_wn`` and four adaptation gains of its own (``Gamma_V``,
``Gamma_gamma``, ``Gamma_Q``, ``Gamma_C_La``; docs/tuning.md, "The CE baseline").
"""
from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from hsv_ros.control import gains
from hsv_ros.control.backstepping import GAMMA_INDEX, BacksteppingController, parameters
from hsv_ros.parameters import ParamSpec, table

if TYPE_CHECKING:
    from hsv_ros.parameters import Values


class CEController(BacksteppingController):
    """CE adaptive backstepping from zero estimates (see the module docstring)."""
    #: Its parameters: the shared backstepping gains and its four adaptation gains (docs/tuning.md).
    PARAMETERS: ClassVar[tuple[ParamSpec, ...]] = gains.PARAMETERS + table('controller ce', (
        ParamSpec(name='Gamma_V', default=0.0003,
                  description="CE baseline: velocity adaptation gain, P_V' = Proj(Gamma_V D Phi_V V~) (D: the box "
                              'widths squared).',
                  positive=True, read_only=False),
        ParamSpec(name='Gamma_gamma', default=10000.0,
                  description="CE baseline: FPA adaptation gain, P_gamma' = Proj(Gamma_gamma D Phi_gamma gamma_bar).",
                  positive=True, read_only=False),
        ParamSpec(name='Gamma_Q', default=10.0,
                  description="CE baseline: pitch-rate adaptation gain, P_Q' = Proj(Gamma_Q D Phi_Q Q~).",
                  positive=True, read_only=False),
        ParamSpec(name='Gamma_C_La', default=1000000.0,
                  description="CE baseline: adaptation gain of the command-filter compensator's C_La estimate.",
                  positive=True, read_only=False),
    ))

    TITLE: ClassVar[str] = 'CE baseline controller'  #: what the controller node's start line calls it
    GAINS: ClassVar[dict[str, int]] = {**BacksteppingController.GAINS, **GAMMA_INDEX}
    RUNTIME_GAINS: ClassVar[tuple[str, ...]] = tuple(GAINS)
    #: The parameters ``adaptation_gain_factor`` multiplies (:func:`hsv_ros.components.make_controller`).
    ADAPTATION_GAINS: ClassVar[tuple[str, ...]] = tuple(GAMMA_INDEX)

    @classmethod
    def from_config(cls, config: Values) -> CEController:
        """The controller with the configured gains, every estimate at zero."""
        gammas = (config.Gamma_V, config.Gamma_gamma, config.Gamma_Q, config.Gamma_C_La)
        return cls(parameters(config, gammas, None))
