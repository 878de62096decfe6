"""Build the plant, reference generator and controller from parameter values.

The direct engine and the nodes construct their pieces here, so both run the
same objects from the same parameters (see :mod:`hsv_ros.parameters`).
"""
from __future__ import annotations

import math
from typing import Any

from hsv_ros.actuators import ActuatorLimits, Elevator, Engine
from hsv_ros.control import ControllerParams, IIController
from hsv_ros.control.controller import ControllerOptions
from hsv_ros.parameters import defaults
from hsv_ros.plant import Plant, PlantState
from hsv_ros.reference import ReferenceGenerator, ReferenceOptions, ReferenceParams
from hsv_ros.uncertainty import get_case
from hsv_ros.vehicle import Vehicle


def _merged(values: dict[str, Any]) -> dict[str, Any]:
    return {**defaults(), **values}


def control_period(values: dict[str, Any]) -> float:
    """Control period in seconds."""
    return 1.0 / _merged(values)['control_rate_hz']


def control_period_ns(values: dict[str, Any]) -> int:
    """Control period in integer nanoseconds (stamps are ``k * period_ns``)."""
    return round(1e9 / _merged(values)['control_rate_hz'])


def step_count(values: dict[str, Any]) -> int:
    """Number of control periods in a run of ``duration``."""
    p = _merged(values)
    return round(p['duration'] * p['control_rate_hz'])


def make_plant(values: dict[str, Any]) -> Plant:
    """The plant of the configured uncertainty case, reset to the initial state."""
    p = _merged(values)
    vehicle = Vehicle(coefficients=get_case(p['uncertainty_case']).apply())
    elevator = Elevator(p['elevator_time_constant'], math.radians(p['elevator_limit_deg']),
                        math.radians(p['elevator_rate_limit_deg_s']))
    engine = Engine(p['engine_wn'], p['engine_zeta'], p['beta_min'], p['beta_max'])
    plant = Plant(vehicle=vehicle, elevator=elevator, engine=engine, dt=control_period(p),
                  substeps=p['plant_substeps'])
    plant.reset(p['V0'], p['h0'], p['gamma0'], p['theta0'], p['Q0'])
    return plant


def reference_params(values: dict[str, Any]) -> ReferenceParams:
    p = _merged(values)
    return ReferenceParams(k_h=p['k_h'], k_i=p['k_i'], V_wn=p['V_wn'], V_zeta=p['V_zeta'],
                           h_wn=p['h_wn'], h_zeta=p['h_zeta'])


def addition(values: dict[str, Any], name: str) -> bool:
    """Whether the addition ``name`` (a bool parameter) is on: off whenever ``paper_literal`` is."""
    p = _merged(values)
    return bool(p[name]) and not p['paper_literal']


def actuator_limits(values: dict[str, Any]) -> ActuatorLimits:
    p = _merged(values)
    return ActuatorLimits(math.radians(p['elevator_limit_deg']), p['beta_min'], p['beta_max'])


def make_reference(values: dict[str, Any], s0: PlantState | None = None) -> ReferenceGenerator:
    """Reference generator, started at the vehicle's first state ``s0`` when given (see :func:`start_reference`)."""
    p = _merged(values)
    options = ReferenceOptions(bumpless_start=addition(p, 'bumpless_start'),
                               governor=addition(p, 'reference_governor'), governor_gain=p['governor_gain'],
                               limits=actuator_limits(p))
    gen = ReferenceGenerator(reference_params(p), control_period(p), options)
    if s0 is not None:
        start_reference(gen, p, s0)
    return gen


def start_reference(gen: ReferenceGenerator, values: dict[str, Any], s0: PlantState) -> None:
    """Start ``gen`` from the vehicle's first state ``s0`` with the configured step targets."""
    p = _merged(values)
    gen.reset(s0)
    gen.set_targets(s0.V + p['V_step'], s0.h + p['h_step'])


def controller_params(values: dict[str, Any]) -> ControllerParams:
    p = _merged(values)
    return ControllerParams(lam=p['lam'], k_V=p['k_V'], r_V=p['r_V'], k_gamma=p['k_gamma'],
                            r_gamma=p['r_gamma'], k_theta=p['k_theta'], k_Q=p['k_Q'], r_Q=p['r_Q'],
                            command_filter_wn=p['command_filter_wn'])


def make_controller(values: dict[str, Any]) -> IIController:
    """The I&I controller with all estimates at zero."""
    p = _merged(values)
    options = ControllerOptions(saturation_aware=addition(p, 'saturation_aware_adaptation'),
                                q_ref=p['adaptation_q_ref'] if addition(p, 'normalised_adaptation') else 0.0,
                                limits=actuator_limits(p))
    return IIController(controller_params(values), control_period(values), options=options)
