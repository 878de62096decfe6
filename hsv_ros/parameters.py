"""Every tunable parameter of hsv_ros, declared once.

The same table drives the YAML parameter file (``config/hsv_params.yaml``, a ROS 2
``--params-file``), the direct engine and the ROS nodes' ``ParameterDescriptor``s,
so a value means the same thing wherever it is read.

The YAML layout is the ROS 2 one: ``<node>: {ros__parameters: {...}}``, with
``/**`` for parameters every node shares (the control rate).
"""
from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from hsv_ros.uncertainty import get_case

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
            if self.name == 'uncertainty_case':
                get_case(value)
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


def _p(name: str, section: str, default: Any, description: str, **kw: Any) -> ParamSpec:
    return ParamSpec(name, section, default, description, **kw)


SPECS: tuple[ParamSpec, ...] = (
    _p('control_rate_hz', COMMON, 100.0, 'Control rate: plant, reference and controller step at it (Hz).',
       low=1.0, high=10000.0),
    # Plant: vehicle, actuators, uncertainty, initial state, stepping.
    _p('uncertainty_case', PLANT, 'nominal',
       'Aerodynamic uncertainty case: nominal, plus40, minus40, thrust_low_drag_high, '
       'moment_low_lift_high, thrust_low, lift_low_drag_high or random<seed>.'),
    _p('plant_substeps', PLANT, 2, 'RK4 steps per control period.', low=1, high=1000),
    _p('duration', PLANT, 200.0, 'Simulated run length (s).', positive=True),
    _p('V0', PLANT, 4590.3, 'Initial velocity (m/s).', positive=True),
    _p('h0', PLANT, 33528.0, 'Initial altitude (m).', low=0.0),
    _p('gamma0', PLANT, 0.0, 'Initial flight-path angle (rad).', low=-0.5, high=0.5),
    _p('theta0', PLANT, 0.0, 'Initial pitch angle (rad).', low=-0.5, high=0.5),
    _p('Q0', PLANT, 0.0, 'Initial pitch rate (rad/s).', low=-0.5, high=0.5),
    _p('elevator_time_constant', PLANT, 0.05, 'Elevator first-order lag time constant (s).', positive=True),
    _p('elevator_limit_deg', PLANT, 20.0, 'Elevator deflection limit (deg).', positive=True, high=90.0),
    _p('elevator_rate_limit_deg_s', PLANT, 50.0, 'Elevator rate limit (deg/s).', positive=True),
    _p('engine_wn', PLANT, 20.0, 'Engine natural frequency (rad/s).', positive=True),
    _p('engine_zeta', PLANT, 0.7, 'Engine damping ratio.', positive=True),
    _p('beta_min', PLANT, 0.05, 'Lower limit of the fuel equivalence ratio.', low=0.0),
    _p('beta_max', PLANT, 1.5, 'Upper limit of the fuel equivalence ratio.', positive=True),
    _p('lockstep', PLANT, True, 'Lock-step (wait for each command) instead of free-run on a wall-clock timer.'),
    _p('real_time_factor', PLANT, 1.0, 'Free-run speed as a multiple of real time.', positive=True, read_only=False),
    _p('command_timeout', PLANT, 5.0, 'Lock-step: wall-clock seconds to wait for a command before the timeout policy.',
       positive=True, read_only=False),
    _p('timeout_policy', PLANT, 'abort',
       'Lock-step, when a command times out: hold (apply the last command and go on) or abort (end the run).',
       choices=('hold', 'abort'), read_only=False),
    _p('max_held_commands', PLANT, 10,
       'Lock-step with timeout_policy hold: periods in a row flown on a held command before the run is aborted.',
       low=1, high=1000000, read_only=False),
    _p('peer_change_policy', PLANT, 'abort',
       'When the controller or reference disappears or restarts while the plant steps: abort (end the run) '
       'or report (log it and go on).', choices=('abort', 'report'), read_only=False),
    _p('peer_wait_timeout', PLANT, 30.0, 'Wall-clock seconds to wait for reference and controller to match.',
       positive=True),
    # Reference generator: prefilter and (3).
    _p('k_h', REFERENCE, 1.1437e-4, 'Altitude gain k_h of (3) (1/m).', positive=True),
    _p('k_i', REFERENCE, 2.6687e-5, 'Integral gain k_i of (3) (1/(m s)).', positive=True),
    _p('V_wn', REFERENCE, 0.1, 'Velocity prefilter natural frequency (rad/s).', positive=True),
    _p('V_zeta', REFERENCE, 0.9, 'Velocity prefilter damping ratio.', positive=True),
    _p('h_wn', REFERENCE, 0.05, 'Altitude prefilter natural frequency (rad/s).', positive=True),
    _p('h_zeta', REFERENCE, 0.9, 'Altitude prefilter damping ratio.', positive=True),
    _p('V_step', REFERENCE, 100.0, 'Velocity step command relative to the initial velocity (m/s).',
       low=-1000.0, high=1000.0),
    _p('h_step', REFERENCE, 1000.0, 'Altitude step command relative to the initial altitude (m).',
       low=-10000.0, high=10000.0),
    # Controller: the I&I gains of Section 3.
    _p('lam', CONTROLLER, 20.0, 'Regressor filter pole lambda of (5)-(7), (21)-(24), (36)-(38), (44)-(45) (rad/s).',
       positive=True),
    _p('k_V', CONTROLLER, 0.08, 'Velocity error gain k_V of (4) (1/s).', positive=True, read_only=False),
    _p('r_V', CONTROLLER, 0.5205, 'Velocity adaptation gain r_V of (17).', positive=True, read_only=False),
    _p('k_gamma', CONTROLLER, 0.3, 'FPA error gain k_gamma of (20) (1/s).', positive=True, read_only=False),
    _p('r_gamma', CONTROLLER, 1.538e8, 'FPA adaptation gain r_gamma of (32).', positive=True, read_only=False),
    _p('k_theta', CONTROLLER, 0.25, 'Pitch error gain k_theta of (35) (1/s).', positive=True, read_only=False),
    _p('k_Q', CONTROLLER, 3.0, 'Pitch-rate error gain k_Q of (43) (1/s).', positive=True, read_only=False),
    _p('r_Q', CONTROLLER, 10.62, 'Pitch-rate adaptation gain r_Q of (53).', positive=True, read_only=False),
    _p('command_filter_wn', CONTROLLER, 25.0, 'Bandwidth of the third-order command filter on theta_c (rad/s).',
       positive=True),
)

SPEC_BY_NAME = {s.name: s for s in SPECS}


class ConfigError(ValueError):
    """A parameter file or value that cannot be used; the message says what and where."""


def specs_for(node: str) -> list[ParamSpec]:
    """Parameters a node declares: the common ones plus its own section."""
    return [s for s in SPECS if s.section in (COMMON, node)]


def defaults() -> dict[str, Any]:
    """Every parameter at its default value."""
    return {s.name: s.default for s in SPECS}


def validate(values: dict[str, Any], where: str = 'parameters') -> dict[str, Any]:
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
    merged = {**defaults(), **out}
    if not merged['beta_min'] < merged['beta_max']:
        raise ConfigError(f'{where}: beta_min ({merged["beta_min"]}) must be < beta_max ({merged["beta_max"]})')
    return out


def load_file(path: str | Path) -> dict[str, Any]:
    """Read a ROS 2 parameter YAML file into validated parameter values.

    Sections other than ``/**`` and the hsv nodes are ignored (a file may carry
    parameters of other nodes); within an hsv section every name must be known.

    :raises ConfigError: unreadable file, bad YAML, wrong layout or bad value, with the file and key.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML: {exc}') from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping of node names to {{ros__parameters: ...}}')
    values: dict[str, Any] = {}
    for section, body in data.items():
        if section not in (COMMON, *NODES, RECORDER):
            continue
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters', {}), dict):
            raise ConfigError(f'{path}: section {section!r} must hold a ros__parameters mapping')
        params = body.get('ros__parameters') or {}
        for name, value in params.items():
            spec = SPEC_BY_NAME.get(name)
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
    validate(values, str(path))
    return values


def ros_parameter_file(values: dict[str, Any]) -> dict[str, Any]:
    """Values (over defaults) laid out as a ROS 2 parameter file mapping."""
    merged = {**defaults(), **values}
    out: dict[str, Any] = {}
    for spec in SPECS:
        out.setdefault(spec.section, {'ros__parameters': {}})['ros__parameters'][spec.name] = merged[spec.name]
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
