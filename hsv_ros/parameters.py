"""Every tunable parameter of hsv_ros, declared once: the fields of :class:`Config`.

The same table drives the YAML parameter file (``config/hsv_params.yaml``, a ROS 2
``--params-file``), the direct engine and the ROS nodes' ``ParameterDescriptor``s,
so a value means the same thing wherever it is read. Parameters reach the code as
one :class:`Config`: typed, validated, built from values over the defaults by
:meth:`Config.of` (the only place where values and defaults meet).

The YAML layout is the ROS 2 one: ``<node>: {ros__parameters: {...}}``, with
``/**`` for parameters every node shares (the control rate).
"""
from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import yaml

from hsv_ros.uncertainty import check_case_name

COMMON = '/**'
PLANT = 'hsv_plant_node'
REFERENCE = 'hsv_reference_node'
CONTROLLER = 'hsv_controller_node'
RECORDER = 'hsv_recorder_node'
NODES = (PLANT, REFERENCE, CONTROLLER)


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: where it lives, its default, its admissible values and its meaning."""

    name: str
    section: str  #: ``/**`` or a node name
    default: float | int | bool | str
    description: str
    low: float | None = None  #: inclusive lower bound (numbers)
    high: float | None = None  #: inclusive upper bound (numbers)
    positive: bool = False  #: strictly > 0
    read_only: bool = True  #: changing it mid-run makes no sense
    choices: tuple[str, ...] = ()
    check: Callable[[str], object] | None = None  #: a string's further check; raises ValueError

    def validate(self, value: Any) -> Any:
        """Return ``value`` converted to the parameter's type, or raise ``ValueError`` saying why."""
        kind = type(self.default)
        if kind is bool:
            if not isinstance(value, bool):
                raise ValueError(f'must be true or false, got {value!r}')
            return value
        if kind is str:
            if not isinstance(value, str):
                raise ValueError(f'must be a string, got {value!r}')
            if self.choices and value not in self.choices:
                raise ValueError(f'must be one of {", ".join(self.choices)}, got {value!r}')
            if self.check is not None:
                self.check(value)
            return value
        if kind is float and isinstance(value, str):
            # YAML 1.1 reads ``1.5e8`` as a string; rcl's parameter parser reads a double. Do as rcl.
            with contextlib.suppress(ValueError):
                value = float(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'must be a number, got {value!r}')
        if kind is int and not float(value).is_integer():
            raise ValueError(f'must be an integer, got {value!r}')
        value = kind(value)
        if not math.isfinite(value):
            raise ValueError(f'must be finite, got {value!r}')
        if self.positive and not value > 0:
            raise ValueError(f'must be > 0, got {value!r}')
        if self.low is not None and value < self.low:
            raise ValueError(f'must be >= {self.low}, got {value!r}')
        if self.high is not None and value > self.high:
            raise ValueError(f'must be <= {self.high}, got {value!r}')
        return value


def require_positive(params: Any, what: str) -> None:
    """Every field of the dataclass ``params`` finite and > 0 (gains, poles, time constants).

    :raises ValueError: naming the first field that is not.
    """
    for f in fields(params):
        value = getattr(params, f.name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f'{what} parameter {f.name} must be finite and > 0, got {value}')


class ConfigError(ValueError):
    """A parameter file or value that cannot be used; the message says what and where."""


#: Pairs of parameters whose first must be below the second.
ORDERED = (('beta_min', 'beta_max'), ('envelope_V_min', 'envelope_V_max'), ('envelope_h_min', 'envelope_h_max'))


def _registered(name: str) -> object:
    """The controller class registered as ``name``; raises ValueError for an unknown name."""
    from hsv_ros.control.registry import controller_class  # the controllers import this module

    return controller_class(name)


def _p(section: str, default: Any, description: str, **kw: Any) -> Any:
    """A field of :class:`Config`: its default and, in its metadata, the rest of its table entry."""
    return field(default=default, metadata={'section': section, 'description': description, **kw})


@dataclass(frozen=True)
class Config:
    """Every parameter at one value: the table (a field each) and one validated configuration.

    Build one with :meth:`of` (values over the defaults, checked) or ``Config()`` (the
    defaults); change one with :meth:`replace`. Any instance is valid: construction
    checks every value against its table entry and the cross-checks.
    """

    control_rate_hz: float = _p(COMMON, 100.0, 'Control rate: plant, reference and controller step at it (Hz).',
        low=1.0, high=10000.0)
    paper_literal: bool = _p(COMMON, False,
        "Fly the paper's law exactly: turns off bumpless_start, reference_governor, "
        'saturation_aware_adaptation and normalised_adaptation whatever their values (docs/design.md).')
    # Actuator limits: the plant applies them, the reference and the controller see when an output sits at one.
    elevator_limit_deg: float = _p(COMMON, 20.0, 'Elevator deflection limit (deg).', positive=True, high=90.0)
    beta_min: float = _p(COMMON, 0.05, 'Lower limit of the fuel equivalence ratio.', low=0.0)
    beta_max: float = _p(COMMON, 1.5, 'Upper limit of the fuel equivalence ratio.', positive=True)
    # Plant: vehicle, actuators, uncertainty, initial state, stepping.
    uncertainty_case: str = _p(PLANT, 'nominal',
        'Aerodynamic uncertainty case: nominal, plus40, minus40, thrust_low_drag_high, '
        'moment_low_lift_high, thrust_low, lift_low_drag_high or random<seed>.', check=check_case_name)
    plant_substeps: int = _p(PLANT, 2, 'RK4 steps per control period.', low=1, high=1000)
    duration: float = _p(PLANT, 200.0, 'Simulated run length (s).', positive=True)
    V0: float = _p(PLANT, 4590.3, 'Initial velocity (m/s).', positive=True)
    h0: float = _p(PLANT, 33528.0, 'Initial altitude (m).', low=0.0)
    gamma0: float = _p(PLANT, 0.0, 'Initial flight-path angle (rad).', low=-0.5, high=0.5)
    theta0: float = _p(PLANT, 0.0, 'Initial pitch angle (rad).', low=-0.5, high=0.5)
    Q0: float = _p(PLANT, 0.0, 'Initial pitch rate (rad/s).', low=-0.5, high=0.5)
    elevator_time_constant: float = _p(COMMON, 0.05, 'Elevator first-order lag time constant (s).', positive=True)
    elevator_rate_limit_deg_s: float = _p(COMMON, 50.0, 'Elevator rate limit (deg/s).', positive=True)
    engine_wn: float = _p(PLANT, 20.0, 'Engine natural frequency (rad/s).', positive=True)
    engine_zeta: float = _p(PLANT, 0.7, 'Engine damping ratio.', positive=True)
    envelope_alpha_deg: float = _p(PLANT, 20.0, 'Envelope: the run stops when |alpha| exceeds this (deg).',
        positive=True)
    envelope_Q_deg_s: float = _p(PLANT, 30.0, 'Envelope: the run stops when |Q| exceeds this (deg/s).', positive=True)
    envelope_V_min: float = _p(PLANT, 1000.0, 'Envelope: the run stops when V falls below this (m/s).', low=0.0)
    envelope_V_max: float = _p(PLANT, 8000.0, 'Envelope: the run stops when V exceeds this (m/s).', positive=True)
    envelope_h_min: float = _p(PLANT, 10000.0, 'Envelope: the run stops when h falls below this (m).', low=0.0)
    envelope_h_max: float = _p(PLANT, 60000.0, 'Envelope: the run stops when h exceeds this (m).', positive=True)
    # Sensors (hsv_ros/sensors.py): what the nodes see of the truth; docs/realism.md.
    sensor_profile: str = _p(PLANT, 'ideal', 'Sensor profile: ideal (the truth), ins_grade or air_data_poor '
        '(magnitudes in docs/realism.md); a non-zero sensor_* parameter replaces its entry.',
        choices=('ideal', 'ins_grade', 'air_data_poor'))
    sensor_noise_scale: float = _p(PLANT, 1.0, 'Sensor: every white-noise and drift sigma times this.', low=0.0)
    sensor_delay_periods: int = _p(PLANT, 0, 'Sensor: the state delivered at t_k is that of t_(k-D) '
        '(whole control periods; 0: the profile\'s).', low=0, high=1000000)
    sensor_dropout: float = _p(PLANT, 0.0, 'Sensor: probability that a sample is lost (the previous one is '
        'delivered again).', low=0.0, high=1.0)
    sensor_seed: int = _p(PLANT, 0, 'Sensor: seed of the noise, drift and dropout draws.', low=0, high=2**63 - 1)
    sensor_noise_V: float = _p(PLANT, 0.0, "Sensor: white-noise sigma of V (m/s); 0: the profile's.", low=0.0)
    sensor_noise_h: float = _p(PLANT, 0.0, "Sensor: white-noise sigma of h (m); 0: the profile's.", low=0.0)
    sensor_noise_gamma: float = _p(PLANT, 0.0, "Sensor: white-noise sigma of gamma (rad); 0: the profile's.", low=0.0)
    sensor_noise_theta: float = _p(PLANT, 0.0, "Sensor: white-noise sigma of theta (rad); 0: the profile's.", low=0.0)
    sensor_noise_Q: float = _p(PLANT, 0.0, "Sensor: white-noise sigma of Q (rad/s); 0: the profile's.", low=0.0)
    sensor_bias_V: float = _p(PLANT, 0.0, "Sensor: constant bias of V (m/s); 0: the profile's.")
    sensor_bias_h: float = _p(PLANT, 0.0, "Sensor: constant bias of h (m); 0: the profile's.")
    sensor_bias_gamma: float = _p(PLANT, 0.0, "Sensor: constant bias of gamma (rad); 0: the profile's.")
    sensor_bias_theta: float = _p(PLANT, 0.0, "Sensor: constant bias of theta (rad); 0: the profile's.")
    sensor_bias_Q: float = _p(PLANT, 0.0, "Sensor: constant bias of Q (rad/s); 0: the profile's.")
    sensor_drift_V: float = _p(PLANT, 0.0, "Sensor: Gauss-Markov sigma of V (m/s); 0: the profile's.", low=0.0)
    sensor_drift_h: float = _p(PLANT, 0.0, "Sensor: Gauss-Markov sigma of h (m); 0: the profile's.", low=0.0)
    sensor_drift_gamma: float = _p(PLANT, 0.0, "Sensor: Gauss-Markov sigma of gamma (rad); 0: the profile's.", low=0.0)
    sensor_drift_theta: float = _p(PLANT, 0.0, "Sensor: Gauss-Markov sigma of theta (rad); 0: the profile's.", low=0.0)
    sensor_drift_Q: float = _p(PLANT, 0.0, "Sensor: Gauss-Markov sigma of Q (rad/s); 0: the profile's.", low=0.0)
    sensor_drift_tau_V: float = _p(PLANT, 0.0, "Sensor: drift correlation time of V (s); 0: the profile's.", low=0.0)
    sensor_drift_tau_h: float = _p(PLANT, 0.0, "Sensor: drift correlation time of h (s); 0: the profile's.", low=0.0)
    sensor_drift_tau_gamma: float = _p(PLANT, 0.0, "Sensor: drift correlation time of gamma (s); 0: the profile's.",
        low=0.0)
    sensor_drift_tau_theta: float = _p(PLANT, 0.0, "Sensor: drift correlation time of theta (s); 0: the profile's.",
        low=0.0)
    sensor_drift_tau_Q: float = _p(PLANT, 0.0, "Sensor: drift correlation time of Q (s); 0: the profile's.", low=0.0)
    sensor_quant_V: float = _p(PLANT, 0.0, "Sensor: quantisation step of V (m/s); 0: the profile's.", low=0.0)
    sensor_quant_h: float = _p(PLANT, 0.0, "Sensor: quantisation step of h (m); 0: the profile's.", low=0.0)
    sensor_quant_gamma: float = _p(PLANT, 0.0, "Sensor: quantisation step of gamma (rad); 0: the profile's.", low=0.0)
    sensor_quant_theta: float = _p(PLANT, 0.0, "Sensor: quantisation step of theta (rad); 0: the profile's.", low=0.0)
    sensor_quant_Q: float = _p(PLANT, 0.0, "Sensor: quantisation step of Q (rad/s); 0: the profile's.", low=0.0)
    # Navigation filter (hsv_ros/navigation.py, issue 32): an EKF between the sensors and the control law;
    # docs/design.md, "Navigation". Its measurement noise and sensor-error models are the sensor model's.
    navigation: str = _p(PLANT, 'none', 'Navigation: none (reference and controller see /hsv/state) or ekf (they see '
        "the extended Kalman filter's estimate of it; needs a sensor model).", choices=('none', 'ekf'))
    navigation_measurement_scale: float = _p(PLANT, 1.0, "Navigation: the filter's measurement noise is the sensor "
        "model's (white noise and quantisation) times this.", positive=True)
    navigation_process_V: float = _p(PLANT, 0.05, "Navigation: random-walk intensity of the model error in V' "
        '(m/s^2 per sqrt(s)).', low=0.0)
    navigation_process_gamma: float = _p(PLANT, 1e-4, "Navigation: random-walk intensity of the model error in "
        "gamma' (rad/s per sqrt(s)).", low=0.0)
    navigation_process_Q: float = _p(PLANT, 0.1, "Navigation: random-walk intensity of the model error in Q' "
        '(rad/s^2 per sqrt(s)).', low=0.0)
    navigation_nis_gate: float = _p(PLANT, 40.0, 'Navigation: the filter has diverged when its normalised '
        'innovation squared (5 degrees of freedom) stays beyond this for navigation_divergence_time.', positive=True)
    navigation_divergence_time: float = _p(PLANT, 1.0, 'Navigation: how long the NIS may stay beyond its gate (s).',
        positive=True)
    # Actuator faults (hsv_ros/environment.py), each from its onset (s); set at run time, from the next stamp.
    fault_elevator_effectiveness: float = _p(PLANT, 1.0, 'Fault: the elevator deflection the vehicle feels is '
        'this times the actuator output (1: healthy).', low=0.0, high=2.0, read_only=False)
    fault_elevator_effectiveness_onset: float = _p(PLANT, 0.0, 'Fault: when the elevator effectiveness applies (s).',
        low=0.0, read_only=False)
    fault_elevator_stuck: bool = _p(PLANT, False, 'Fault: the elevator stays at its deflection of the onset.',
        read_only=False)
    fault_elevator_stuck_onset: float = _p(PLANT, 0.0, 'Fault: when the elevator sticks (s).', low=0.0,
        read_only=False)
    fault_elevator_bias_deg: float = _p(PLANT, 0.0, 'Fault: a deflection added to the elevator output (deg).',
        low=-20.0, high=20.0, read_only=False)
    fault_elevator_bias_onset: float = _p(PLANT, 0.0, 'Fault: when the elevator bias applies (s).', low=0.0,
        read_only=False)
    fault_thrust_effectiveness: float = _p(PLANT, 1.0, 'Fault: the thrust coefficient C_T times this (1: healthy).',
        low=0.0, high=2.0, read_only=False)
    fault_thrust_onset: float = _p(PLANT, 0.0, 'Fault: when the thrust effectiveness applies (s).', low=0.0,
        read_only=False)
    # Atmosphere (hsv_ros/atmosphere.py): density dispersion, a 1-cosine gust, Dryden turbulence; docs/realism.md.
    density_factor: float = _p(PLANT, 1.0, 'Atmosphere: the plant\'s sea-level density rho0 times this.',
        positive=True)
    scale_height_factor: float = _p(PLANT, 1.0, 'Atmosphere: the plant\'s density scale height times this.',
        positive=True)
    gust_amplitude: float = _p(PLANT, 0.0, 'Atmosphere: peak vertical wind of a 1-cosine gust (m/s, up > 0).')
    gust_onset: float = _p(PLANT, 0.0, 'Atmosphere: when the 1-cosine gust begins (s).', low=0.0)
    gust_length: float = _p(PLANT, 4590.3, 'Atmosphere: length of the 1-cosine gust (m), flown at V0.',
        positive=True)
    turbulence_sigma_w: float = _p(PLANT, 0.0, 'Atmosphere: Dryden vertical turbulence intensity sigma_w (m/s).',
        low=0.0)
    turbulence_length: float = _p(PLANT, 533.4, 'Atmosphere: Dryden vertical scale length L_w (m; MIL-F-8785C '
        'above 2000 ft: 1750 ft).', positive=True)
    turbulence_seed: int = _p(PLANT, 0, 'Atmosphere: seed of the turbulence\'s white noise.', low=0,
        high=2**63 - 1)
    lockstep: bool = _p(PLANT, True, 'Lock-step (wait for each command) instead of free-run on a wall-clock timer.')
    real_time_factor: float = _p(PLANT, 1.0, 'Free-run speed as a multiple of real time.', positive=True,
        read_only=False)
    command_timeout: float = _p(PLANT, 5.0,
        'Lock-step: wall-clock seconds to wait for a command before the timeout policy.', positive=True,
        read_only=False)
    timeout_policy: str = _p(PLANT, 'abort',
        'Lock-step, when a command times out: hold (apply the last command and go on) or abort (end the run).',
        choices=('hold', 'abort'), read_only=False)
    max_held_commands: int = _p(PLANT, 10,
        'Lock-step with timeout_policy hold: periods in a row flown on a held command before the run is aborted.',
        low=1, high=1000000, read_only=False)
    peer_change_policy: str = _p(PLANT, 'abort',
        'When the controller or reference disappears or restarts while the plant steps: abort (end the run) '
        'or report (log it and go on).', choices=('abort', 'report'), read_only=False)
    peer_wait_timeout: float = _p(PLANT, 30.0, 'Wall-clock seconds to wait for reference and controller to match.',
        positive=True)
    # Reference generator: prefilter and (3).
    k_h: float = _p(REFERENCE, 1.1437e-4, 'Altitude gain k_h of (3) (1/m).', positive=True)
    k_i: float = _p(REFERENCE, 2.6687e-5, 'Integral gain k_i of (3) (1/(m s)).', positive=True)
    V_wn: float = _p(REFERENCE, 0.1, 'Velocity prefilter natural frequency (rad/s).', positive=True)
    V_zeta: float = _p(REFERENCE, 0.9, 'Velocity prefilter damping ratio.', positive=True)
    h_wn: float = _p(REFERENCE, 0.05, 'Altitude prefilter natural frequency (rad/s).', positive=True)
    h_zeta: float = _p(REFERENCE, 0.9, 'Altitude prefilter damping ratio.', positive=True)
    bumpless_start: bool = _p(REFERENCE, True,
        "Start the reference from the vehicle's state: h_c' = V0 sin(gamma0), gamma_c(0) = gamma0 (docs/design.md).")
    bumpless_wn: float = _p(REFERENCE, 0.07, "Bumpless start: frequency of the engagement transient that carries "
        "h_c'(0) = V0 sin(gamma0) away, critically damped (rad/s).", positive=True)
    bumpless_order: int = _p(REFERENCE, 2, "Bumpless start: order of the engagement transient, 2 "
        "(e'' = -2 w e' - w^2 e) or 3 ((s + w)^3, e''(0) = 0: no pull-up asked at engagement) (docs/design.md).",
        low=2, high=3)
    reference_governor: bool = _p(REFERENCE, True,
        'While beta (delta_e) sits at a limit and the vehicle lags, the velocity (altitude) prefilter waits for it.')
    governor_gain: float = _p(REFERENCE, 1.0, 'Feedback of the governed (closed-loop) reference model (1/s).',
        positive=True)
    V_step: float = _p(REFERENCE, 100.0, 'Velocity step command relative to the initial velocity (m/s).',
        low=-1000.0, high=1000.0)
    h_step: float = _p(REFERENCE, 1000.0, 'Altitude step command relative to the initial altitude (m).',
        low=-10000.0, high=10000.0)
    # Controller: which one, and the I&I gains of Section 3.
    controller: str = _p(CONTROLLER, 'ii', 'Controller implementation: a name registered in '
                         'hsv_ros.control.registry (ii: the I&I controller of Section 3; ce: the certainty-'
                         'equivalence baseline; oracle: the same backstepping with the true parameters).',
                         check=_registered)
    lam: float = _p(CONTROLLER, 20.0,
        'Regressor filter pole lambda of (5)-(7), (21)-(24), (36)-(38), (44)-(45) (rad/s).', positive=True)
    k_V: float = _p(CONTROLLER, 0.08, 'Velocity error gain k_V of (4) (1/s).', positive=True, read_only=False)
    r_V: float = _p(CONTROLLER, 0.5205, 'Velocity adaptation gain r_V of (17).', positive=True, read_only=False)
    k_gamma: float = _p(CONTROLLER, 0.3, 'FPA error gain k_gamma of (20) (1/s).', positive=True, read_only=False)
    r_gamma: float = _p(CONTROLLER, 1.538e8, 'FPA adaptation gain r_gamma of (32).', positive=True, read_only=False)
    k_theta: float = _p(CONTROLLER, 0.25, 'Pitch error gain k_theta of (35) (1/s).', positive=True, read_only=False)
    k_Q: float = _p(CONTROLLER, 3.0, 'Pitch-rate error gain k_Q of (43) (1/s).', positive=True, read_only=False)
    r_Q: float = _p(CONTROLLER, 10.62, 'Pitch-rate adaptation gain r_Q of (53).', positive=True, read_only=False)
    saturation_aware_adaptation: bool = _p(CONTROLLER, True,
        'While an actuator sits at a limit, no estimate moves the command further into it (docs/design.md).')
    normalised_adaptation: bool = _p(CONTROLLER, True,
        'Gains scheduled on the dynamic pressure qbar: r_Q f (q_ref / qbar)^2, r_gamma and k_gamma qbar / q_ref, '
        'r_V min(1, (q_ref / qbar)^2); q_ref = adaptation_q_ref, f = adaptation_r_Q_factor (docs/design.md).')
    adaptation_q_ref: float = _p(CONTROLLER, 132081.0,
        "Dynamic pressure at which the scheduled gains (r_Q, r_gamma, k_gamma, r_V) hold their values (Pa): "
        "the paper's initial condition.", positive=True)
    adaptation_r_Q_factor: float = _p(CONTROLLER, 2.0, 'With normalised_adaptation: r_Q times this at '
        'adaptation_q_ref, the pitch-rate adaptation the off-trim starts need (docs/envelope.md).', positive=True)
    command_filter_wn: float = _p(CONTROLLER, 25.0, 'Bandwidth of the third-order command filter on theta_c (rad/s).',
        positive=True)
    robust_adaptation: bool = _p(CONTROLLER, True,
        'Robust I&I estimators under measurement noise: dead zones, projection of the estimates on the +-40 % box, '
        'sigma-modification, measured-gamma filter (the robust_* parameters below; docs/design.md).')
    dead_zone_V: float = _p(CONTROLLER, 0.0, 'Robust adaptation: dead-zone width on the filtered velocity error '
        'V~_f of (5) (m s); 0: none.', low=0.0)
    dead_zone_gamma: float = _p(CONTROLLER, 0.0, 'Robust adaptation: dead-zone width on the filtered FPA error '
        'gamma~_f of (21) (rad s); 0: none.', low=0.0)
    dead_zone_Q: float = _p(CONTROLLER, 0.0, 'Robust adaptation: dead-zone width on the filtered pitch-rate error '
        'Q~_f of (38) (rad); 0: none.', low=0.0)
    estimate_projection: bool = _p(CONTROLLER, False, 'Robust adaptation: project the estimates P_hat + delta '
        'on the +-40 % box of P_V, P_gamma, P_Q (control/truth.py).')
    estimate_box_margin: float = _p(CONTROLLER, 0.1, 'Robust adaptation: the projection box widened by this '
        'fraction of its width on each side.', low=0.0, high=10.0)
    sigma_modification: float = _p(CONTROLLER, 0.0, 'Robust adaptation: switching sigma-modification, leakage of '
        'an estimate outside the box back to it (1/s); 0: none.', low=0.0)
    fpa_reference_filter_wn: float = _p(CONTROLLER, 0.0, 'Robust adaptation: one first-order filter (unit gain) '
        "on the gamma_c and gamma_c' the FPA loop tracks (rad/s); 0: none.", low=0.0)
    gamma_filter_wn: float = _p(CONTROLLER, 0.0, 'Robust adaptation: first-order filter (unit gain) on the '
        'measured gamma the FPA loop uses (rad/s; needs fpa_reference_filter_wn); 0: none.', low=0.0)
    alpha_c_filter_wn: float = _p(CONTROLLER, 0.0, 'Robust adaptation: first-order filter (unit gain) on the '
        'angle of attack the FPA loop asks, theta_c - gamma (rad/s); 0: none.', low=0.0)
    gamma_observer_wn: float = _p(CONTROLLER, 0.0, 'Robust adaptation: bandwidth w (rad/s) of the FPA observer '
        "gamma_hat' = qS/(mV) C_La_hat (theta - gamma_hat) - (mu - V^2 r) cos(gamma_hat)/(V r^2) + b + 2 w e, "
        "b' = w^2 e, e = gamma - gamma_hat, whose gamma_hat and alpha = theta - gamma_hat the controller uses "
        '(docs/design.md section 5); 0: none.', low=0.0)
    gamma_observer_lift: float = _p(CONTROLLER, 0.7, "Robust adaptation: the FPA observer's lift slope C_La_hat "
        'as a fraction of the nominal C_La (within the +-40 % box: 0.6-1.4).', low=0.6, high=1.4)
    h_observer_gain: float = _p(CONTROLLER, 1.0, "Robust adaptation: with the FPA observer, gain l (1/s) of the "
        "altitude observer h_hat' = V sin(gamma_hat) + l (h - h_hat); gamma_c and gamma_c' of (3) are then taken at "
        'h_hat and V sin(gamma_hat); 0: none.', low=0.0)
    gamma_observer_innovation_wn: float = _p(CONTROLLER, 0.0, 'Robust adaptation: with the FPA observer, bandwidth '
        "w_f (rad/s) of a first-order filter on its innovation: e_f' = w_f (gamma - gamma_hat - e_f) takes the place "
        'of e in its correction (docs/design.md section 5); 0: none (e itself).', low=0.0)
    rate_aware_adaptation: bool = _p(CONTROLLER, False, 'Robust adaptation: saturation-aware adaptation also while '
        'the elevator moves at its rate limit, |clip(delta_e_cmd) - delta_e| > elevator_rate_limit x '
        'elevator_time_constant at the last command (needs saturation_aware_adaptation; docs/design.md section 5).')
    # Controller: the CE baseline's adaptation gains (docs/tuning.md), the sweep knob, the oracle's case.
    Gamma_V: float = _p(CONTROLLER, 3e-4,
        "CE baseline: velocity adaptation gain, P_V' = Proj(Gamma_V D Phi_V V~) (D: the box widths squared).",
        positive=True, read_only=False)
    Gamma_gamma: float = _p(CONTROLLER, 1e4,
        "CE baseline: FPA adaptation gain, P_gamma' = Proj(Gamma_gamma D Phi_gamma gamma_bar).", positive=True,
        read_only=False)
    Gamma_Q: float = _p(CONTROLLER, 10.0, "CE baseline: pitch-rate adaptation gain, P_Q' = Proj(Gamma_Q D Phi_Q Q~).",
        positive=True, read_only=False)
    Gamma_C_La: float = _p(CONTROLLER, 1e6,
        "CE baseline: adaptation gain of the command-filter compensator's C_La estimate.", positive=True,
        read_only=False)
    adaptation_gain_factor: float = _p(CONTROLLER, 1.0,
        "Multiplies every adaptation gain of the controller (I&I: r_V, r_gamma, r_Q; CE: the Gamma): a sweep knob "
        "for comparisons, not an addition (paper_literal leaves it alone).", positive=True)
    oracle_case: str = _p(CONTROLLER, '', "Controller oracle: the uncertainty case whose true parameters it flies "
        "with; '' = the run's uncertainty_case (the runners hand the controller node the plant's). Only the oracle "
        "reads it.", check=lambda name: name == '' or check_case_name(name))

    def __post_init__(self) -> None:
        for spec in SPECS:
            try:
                object.__setattr__(self, spec.name, spec.validate(getattr(self, spec.name)))
            except ValueError as exc:
                raise ConfigError(f'{spec.name} {exc}') from None
        for low, high in ORDERED:
            if not getattr(self, low) < getattr(self, high):
                raise ConfigError(f'{low} ({getattr(self, low)}) must be < {high} ({getattr(self, high)})')
        if self.navigation != 'none':  # issue 32: a filter has nothing to filter without a sensor model
            from hsv_ros import sensors

            if not sensors.is_on(sensors.parameters(self)):
                raise ConfigError(f'navigation {self.navigation} needs a sensor model: sensor_profile '
                                  f'{self.sensor_profile} with no sensor_* errors delivers the truth')
        if self.sensor_delay_periods >= self.step_count:
            raise ConfigError(f'sensor_delay_periods ({self.sensor_delay_periods}) must be < the run\'s '
                              f'{self.step_count} control periods')

    @classmethod
    def of(cls, values: Mapping[str, Any] | Config | None = None, where: str = 'parameters') -> Config:
        """The configuration with ``values`` over the defaults (a Config is returned as it is).

        :raises ConfigError: an unknown name or a bad value, saying ``where``.
        """
        if isinstance(values, Config):
            return values
        values = values or {}
        for name in values:
            if name not in SPEC_BY_NAME:
                raise ConfigError(f'{where}: unknown parameter {name!r}')
        try:  # every value is checked once, by __post_init__
            return cls(**values)
        except ConfigError as exc:
            raise ConfigError(f'{where}: {exc}') from None

    def replace(self, **changes: Any) -> Config:
        """This configuration with ``changes``.

        :raises ConfigError: an unknown name or a bad value.
        """
        return replace(self, **validate(changes))

    def values(self) -> dict[str, Any]:
        """``{name: value}`` of every parameter."""
        return {spec.name: getattr(self, spec.name) for spec in SPECS}

    def section(self, node: str) -> dict[str, Any]:
        """``{name: value}`` of the parameters ``node`` declares (:func:`specs_for`), as a runner hands them
        to it: the controller node's ``oracle_case`` is :attr:`oracle_uncertainty_case` (it cannot see the
        plant's ``uncertainty_case``)."""
        values = {spec.name: getattr(self, spec.name) for spec in specs_for(node)}
        if 'oracle_case' in values:
            values['oracle_case'] = self.oracle_uncertainty_case
        return values

    @property
    def oracle_uncertainty_case(self) -> str:
        """The case whose truth controller ``oracle`` flies with: ``oracle_case``, or the run's case."""
        return self.oracle_case or self.uncertainty_case

    def addition(self, name: str) -> bool:
        """Whether the addition ``name`` (a bool parameter) is on: off whenever ``paper_literal`` is."""
        return bool(getattr(self, name)) and not self.paper_literal

    @property
    def control_period(self) -> float:
        """Control period in seconds."""
        return 1.0 / self.control_rate_hz

    @property
    def control_period_ns(self) -> int:
        """Control period in integer nanoseconds (stamps are ``k * control_period_ns``)."""
        return round(1e9 / self.control_rate_hz)

    @property
    def step_count(self) -> int:
        """Number of control periods in a run of ``duration``."""
        return round(self.duration * self.control_rate_hz)


def _spec(f: Any) -> ParamSpec:
    meta = dict(f.metadata)
    return ParamSpec(f.name, meta.pop('section'), f.default, meta.pop('description'), **meta)


SPECS: tuple[ParamSpec, ...] = tuple(_spec(f) for f in fields(Config))
SPEC_BY_NAME = {s.name: s for s in SPECS}


#: Whether a node takes parameter changes while it runs: an option of the ROS nodes, not a flight parameter
#: (no engine reads it, a run's ``hsv_parameters`` does not list it, ``Config`` has no field for it). Every
#: suite node declares it (:mod:`hsv_ros.ros.node_params`); parameter files and ``-p`` rules may set it.
ALLOW_RUNTIME_CHANGES = ParamSpec(
    'allow_runtime_changes', COMMON, True,
    'Accept parameter changes while the node runs (ros2 param set, another node, a live view); each is logged '
    'and published on /hsv/parameter_changes with the stamp from which it acts. hsv sil sets it false '
    '(a SIL run is an experiment) unless --allow-runtime-changes.')
#: The options of the ROS nodes besides the table, by name.
NODE_OPTIONS = {ALLOW_RUNTIME_CHANGES.name: ALLOW_RUNTIME_CHANGES}


def specs_for(node: str) -> list[ParamSpec]:
    """Parameters a node declares: the common ones plus its own section."""
    return [s for s in SPECS if s.section in (COMMON, node)]


def validate(values: Mapping[str, Any], where: str = 'parameters') -> dict[str, Any]:
    """Check names and values; cross-checks included (``beta_min < beta_max``).

    :raises ConfigError: naming the first bad parameter and why.
    """
    out = {}
    for name, value in values.items():
        spec = SPEC_BY_NAME.get(name)
        if spec is None:
            raise ConfigError(f'{where}: unknown parameter {name!r}')
        try:
            out[name] = spec.validate(value)
        except ValueError as exc:
            raise ConfigError(f'{where}: {name} {exc}') from None
    for low_name, high_name in ORDERED:
        low, high = (out.get(name, SPEC_BY_NAME[name].default) for name in (low_name, high_name))
        if not low < high:
            raise ConfigError(f'{where}: {low_name} ({low}) must be < {high_name} ({high})')
    return out


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """What is wrong and where, on one line."""
    mark = getattr(exc, 'problem_mark', None)
    where = f'line {mark.line + 1}, column {mark.column + 1}: ' if mark is not None else ''
    return where + (getattr(exc, 'problem', None) or ' '.join(str(exc).split()))


#: libyaml's safe loader where PyYAML was built with it (2.3 ms for config/hsv_params.yaml against 21 ms; the same
#: values, the same error marks), else PyYAML's own.
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def read_yaml(path: str | Path) -> Any:
    """The contents of a YAML file (``None`` for an empty one).

    :raises ConfigError: ``<path>: cannot read: <why>`` or ``<path>: not valid YAML: line L, column C: <what>``.
    """
    try:
        return yaml.load(Path(path).read_text(), Loader=_SAFE_LOADER)
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML: {_yaml_problem(exc)}') from None


def load_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter YAML file into validated values per hsv section (``/**`` and the nodes).

    Sections other than ``/**`` and the hsv nodes are ignored (a file may carry
    parameters of other nodes); within an hsv section every name must be known.

    :raises ConfigError: unreadable file, bad YAML, wrong layout or bad value, with the file and key.
    """
    path = Path(path)
    data = read_yaml(path)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping of node names to {{ros__parameters: ...}}')
    sections: dict[str, dict[str, Any]] = {}
    for section, body in data.items():
        if section not in (COMMON, *NODES, RECORDER):
            continue
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters', {}), dict):
            raise ConfigError(f'{path}: section {section!r} must hold a ros__parameters mapping')
        values = sections.setdefault(section, {})
        for name, value in (body.get('ros__parameters') or {}).items():
            spec = SPEC_BY_NAME.get(name)
            if name in NODE_OPTIONS and section != RECORDER:
                try:
                    NODE_OPTIONS[name].validate(value)
                except ValueError as exc:
                    raise ConfigError(f'{path}: {section}.{name} {exc}') from None
                continue
            if spec is None:
                if section == RECORDER or name == 'use_sim_time':
                    continue
                raise ConfigError(f'{path}: {section}.{name}: unknown parameter')
            if section not in (COMMON, spec.section):
                raise ConfigError(f'{path}: {section}.{name}: belongs to {spec.section}')
            try:
                values[name] = spec.validate(value)
            except ValueError as exc:
                raise ConfigError(f'{path}: {section}.{name} {exc}') from None
    validate({k: v for values in sections.values() for k, v in values.items()}, str(path))
    return sections


def load_file(path: str | Path) -> dict[str, Any]:
    """Read a ROS 2 parameter YAML file into validated parameter values (see :func:`load_sections`).

    :raises ConfigError: unreadable file, bad YAML, wrong layout or bad value, with the file and key.
    """
    return {k: v for values in load_sections(path).values() for k, v in values.items()}


def value_text(value: Any) -> str:
    """A parameter value as the text ROS reads back as that value (``-p name:=text``, a metadata record).

    Floats keep every digit (``repr``), booleans are ``true``/``false``.
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return repr(value) if isinstance(value, float) else str(value)


def ros_parameter_file(config: Config, told: bool = False) -> dict[str, Any]:
    """A configuration laid out as a ROS 2 parameter file mapping.

    :param told: with each node's values as a runner hands them to it (:meth:`Config.section`: the
        controller's ``oracle_case`` resolved), for a file the nodes of one run read.
    """
    out: dict[str, Any] = {}
    for spec in SPECS:
        value = config.section(spec.section)[spec.name] if told else getattr(config, spec.name)
        out.setdefault(spec.section, {'ros__parameters': {}})['ros__parameters'][spec.name] = value
    return out


def default_params_file() -> Path:
    """``config/hsv_params.yaml`` of this checkout, else of the installed package share."""
    here = Path(__file__).resolve().parents[1] / 'config' / 'hsv_params.yaml'
    if here.is_file():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('hsv_ros')) / 'config' / 'hsv_params.yaml'
    except (ImportError, LookupError, ValueError):
        raise ConfigError(f'no parameter file: neither {here} nor an installed hsv_ros share') from None
