"""The oracle, registered as ``oracle``: the CE baseline's backstepping with the run's true parameters.

No adaptation: ``P_V``, ``P_gamma``, ``P_Q`` and ``C_La`` are those of the
uncertainty case the plant flies (:func:`hsv_ros.control.backstepping.true_estimates`
of :mod:`hsv_ros.control.truth`), so the oracle is the closed loop both adaptive
laws try to recover, and the comparison measures the distance to it
(:mod:`hsv_ros.metrics`). It still meets the mismatch of the control-oriented
model (the thrust above ``beta = 1``, ``T sin(alpha)``, the actuators).

Only the oracle may know the truth, and it learns it from one parameter of its
own, ``oracle_case`` (the controller node's section): the uncertainty case is
the plant's parameter, which no other node declares. ``oracle_case: ''`` (the
default) means "the run's ``uncertainty_case``": where the whole configuration is
known (the direct and batch engines, campaigns, replay verification) that is
read from it, and the runners that start a controller node hand the node the
plant's case (:meth:`hsv_ros.configuration.Config.section`). A controller node
left with ``''`` has no case to read and refuses to start
(:attr:`OracleController.NEEDS_UNCERTAINTY_CASE`).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from hsv_ros.control.backstepping import BacksteppingController, parameters, true_estimates
from hsv_ros.control.ce import CEController
from hsv_ros.parameters import CONTROLLER, ParamSpec
from hsv_ros.uncertainty import get_case

if TYPE_CHECKING:
    from hsv_ros.parameters import Values


class OracleController(BacksteppingController):
    """Backstepping with the true parameters of ``config.oracle_uncertainty_case`` (see the module docstring)."""

    #: Its parameters: the CE baseline's (its backstepping; the adaptation gains unused).
    PARAMETERS: ClassVar[tuple[ParamSpec, ...]] = CEController.PARAMETERS

    TITLE: ClassVar[str] = 'oracle controller (true parameters)'  #: the controller node's start line
    #: The controller node refuses ``oracle_case: ''``: it cannot see the plant's case.
    NEEDS_UNCERTAINTY_CASE: ClassVar[bool] = True
    #: The controller parameters the oracle's law depends on (the others it ignores: :func:`twin`).
    READS: ClassVar[tuple[str, ...]] = ('k_V', 'k_gamma', 'k_theta', 'k_Q', 'command_filter_wn',
                                        'normalised_adaptation', 'adaptation_q_ref', 'oracle_case')

    @classmethod
    def from_config(cls, config: Values) -> OracleController:
        """The oracle of the configured case; its gains are the I&I controller's ``k`` and command filter."""
        truth = true_estimates(get_case(config.oracle_uncertainty_case).apply())
        return cls(parameters(config, (config.Gamma_V, config.Gamma_gamma, config.Gamma_Q, config.Gamma_C_La),
                              truth))


def twin(config: Values) -> Values:
    """The oracle's flight of the run ``config``: controller ``oracle`` with the truth of its case, every
    controller parameter the oracle does not read (:attr:`OracleController.READS`) at its default, so
    that runs differing only in those (the controller, its adaptation gains) share one twin."""
    reset = {s.name: s.default for s in config.specs
             if s.section == CONTROLLER and s.name not in OracleController.READS}
    return config.replace(**{**reset, 'controller': 'oracle', 'oracle_case': config.oracle_uncertainty_case})
