"""Build the plant, reference generator and controller from a configuration.

The direct engine and the nodes construct their pieces here, so both run the
same objects from the same parameters (see :mod:`hsv_ros.parameters`).
"""
from __future__ import annotations

import math

from hsv_ros import atmosphere, environment
from hsv_ros.actuators import ActuatorLimits, Elevator, Engine
from hsv_ros.configuration import Config
from hsv_ros.control.base import Controller
from hsv_ros.control.registry import controller_class
from hsv_ros.plant import Plant, PlantState
from hsv_ros.reference import ReferenceGenerator, ReferenceOptions, ReferenceParams
from hsv_ros.uncertainty import get_case
from hsv_ros.vehicle import Vehicle


def make_plant(c: Config) -> Plant:
    """The plant of the configured uncertainty case, atmosphere and fault schedule, reset to the initial state."""
    vehicle = Vehicle(constants=atmosphere.constants(c), coefficients=get_case(c.uncertainty_case).apply())
    elevator = Elevator(c.elevator_time_constant, math.radians(c.elevator_limit_deg),
                        math.radians(c.elevator_rate_limit_deg_s))
    engine = Engine(c.engine_wn, c.engine_zeta, c.beta_min, c.beta_max)
    plant = Plant(vehicle=vehicle, elevator=elevator, engine=engine, dt=c.control_period, substeps=c.plant_substeps)
    plant.reset(c.V0, c.h0, c.gamma0, c.theta0, c.Q0)
    plant.faults = environment.schedule(c)
    plant.wind = atmosphere.vertical_wind(c)
    return plant


def reference_params(c: Config) -> ReferenceParams:
    return ReferenceParams(k_h=c.k_h, k_i=c.k_i, V_wn=c.V_wn, V_zeta=c.V_zeta, h_wn=c.h_wn, h_zeta=c.h_zeta)


def make_reference(c: Config, s0: PlantState | None = None) -> ReferenceGenerator:
    """Reference generator, started at the vehicle's first state ``s0`` when given (see :func:`start_reference`)."""
    options = ReferenceOptions(bumpless_start=c.addition('bumpless_start'), governor=c.addition('reference_governor'),
                               governor_gain=c.governor_gain, bumpless_wn=c.bumpless_wn,
                               bumpless_order=c.bumpless_order, limits=ActuatorLimits.from_config(c))
    gen = ReferenceGenerator(reference_params(c), c.control_period, options)
    if s0 is not None:
        start_reference(gen, c, s0)
    return gen


def start_reference(gen: ReferenceGenerator, c: Config, s0: PlantState,
                    targets: tuple[float, float] | None = None) -> None:
    """Start ``gen`` from the vehicle's first state ``s0`` with ``targets`` ``(V_cmd, h_cmd)``, by default the
    configured steps from ``s0``."""
    gen.reset(s0, targets if targets is not None else (s0.V + c.V_step, s0.h + c.h_step))


def make_controller(c: Config) -> Controller:
    """The configured controller (parameter ``controller``) with all estimates at zero, its adaptation
    gains (:func:`adaptation_gains`) times ``adaptation_gain_factor``."""
    cls = controller_class(c.controller)
    if c.adaptation_gain_factor != 1.0:
        c = c.replace(**scaled_gains(cls, c, {name: getattr(c, name) for name in adaptation_gains(cls)}))
    return cls.from_config(c)


def adaptation_gains(cls: type[Controller]) -> tuple[str, ...]:
    """The parameters a controller class names as its adaptation gains (``ADAPTATION_GAINS``, if any)."""
    return tuple(getattr(cls, 'ADAPTATION_GAINS', ()))


def scaled_gains(cls: type[Controller], c: Config, gains: dict[str, float]) -> dict[str, float]:
    """``gains`` (parameter values) as the controller applies them: its adaptation gains times
    ``adaptation_gain_factor``, the others as they are (a gain changed at run time goes through here too)."""
    scaled = adaptation_gains(cls)
    return {name: value * c.adaptation_gain_factor if name in scaled else value for name, value in gains.items()}
