"""What a parameter is: :class:`ParamSpec`, the sections it lives in, and the rules every table obeys.

Each component declares its own parameters next to its equations, as a tuple
``PARAMETERS`` of :class:`ParamSpec` (the vehicle's in :mod:`hsv_ros.plant`, the
sensors' in :mod:`hsv_ros.sensors`, the I&I gains in
:mod:`hsv_ros.control.controller`, a plugin's in its own module), as PX4 keeps a
module's parameters in files beside its code. :mod:`hsv_ros.configuration` composes the
tables of the components a run uses into one :class:`~hsv_ros.configuration.Config`,
and the YAML sections, the nodes' ``ParameterDescriptor``s, ``-p`` rules, ``hsv
info`` and the docs' parameter lists all come from those tables.

This module imports nothing of hsv_ros: every component may import it.

The YAML layout is the ROS 2 one: ``<node>: {ros__parameters: {...}}``, with
``/**`` for parameters every node shares (the control rate).
"""
from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Protocol

import yaml

COMMON = '/**'
PLANT = 'hsv_plant_node'
REFERENCE = 'hsv_reference_node'
CONTROLLER = 'hsv_controller_node'
RECORDER = 'hsv_recorder_node'
#: The navigation node (``navigation`` not ``none``): it has no section of its own, it flies the plant's values
#: of the filter's parameters (the sensor model, actuators and ``navigation_*``: :mod:`hsv_navigation_node.node`).
NAVIGATION = 'hsv_navigation_node'
NODES = (PLANT, REFERENCE, CONTROLLER)


class ConfigError(ValueError):
    """A parameter file or value that cannot be used; the message says what and where."""


class Values(Protocol):
    """A run's parameters at their values, as a component reads them (``values.k_V``): what its
    ``from_config`` takes. :class:`hsv_ros.configuration.Config` is one; naming this protocol instead keeps
    the components free of the module that composes their tables (no import cycle, even for the types)."""

    def __getattr__(self, name: str) -> Any: ...

    def addition(self, name: str) -> bool:
        """Whether the addition ``name`` is on (off whenever ``paper_literal`` is)."""
        ...

    def replace(self, **changes: Any) -> Values:
        """These values with ``changes``."""
        ...

    @property
    def control_period(self) -> float: ...

    @property
    def step_count(self) -> int: ...


@dataclass(frozen=True, kw_only=True)
class ParamSpec:
    """One parameter: its name, default, admissible values, meaning, and where it lives.

    Declared with keywords, e.g. ``ParamSpec(name='k_p', default=0.5, description='Pitch gain (1/s).',
    low=0.0, high=10.0, read_only=False)``. The type is the default's (float, int, bool or str).
    """

    name: str
    default: float | int | bool | str
    description: str
    low: float | None = None  #: inclusive lower bound (numbers)
    high: float | None = None  #: inclusive upper bound (numbers)
    positive: bool = False  #: strictly > 0
    read_only: bool = True  #: False: may change while the node runs (``ros2 param set``)
    choices: tuple[str, ...] = ()
    check: Callable[[str], object] | None = None  #: a string's further check; raises ValueError
    #: ``/**`` or a node name; a controller's parameters are the controller node's (the default, ``''``).
    section: str = ''
    #: The component that declares it (set by :func:`table`): ``plant``, ``sensors``, ``controller ii`` ...
    owner: str = ''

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

    def rule(self) -> str:
        """The admissible values in words (``> 0, <= 90``; '' for any value of its type): descriptors, docs."""
        parts = []
        if self.positive:
            parts.append('> 0')
        if self.low is not None:
            parts.append(f'>= {self.low}')
        if self.high is not None:
            parts.append(f'<= {self.high}')
        if self.choices:
            parts.append('one of ' + ', '.join(self.choices))
        return ', '.join(parts)

    def same_as(self, other: ParamSpec) -> bool:
        """Whether ``other`` declares this parameter identically (its owner aside): a shared declaration."""
        return all(getattr(self, f.name) == getattr(other, f.name) for f in fields(self) if f.name != 'owner')


def spec_problem(spec: object) -> str:
    """What makes ``spec`` unusable as a table entry ('' if nothing): the checks a plugin's table passes."""
    if not isinstance(spec, ParamSpec):
        return f'{spec!r} is not a hsv_ros.parameters.ParamSpec'
    if not spec.name.isidentifier() or len(spec.name) > 64:
        return f'parameter name {spec.name!r} must be an identifier of at most 64 characters'
    if type(spec.default) not in (float, int, bool, str):
        return f'parameter {spec.name}: the default must be a float, int, bool or str, got {spec.default!r}'
    if not isinstance(spec.description, str) or not spec.description.strip():
        return f'parameter {spec.name}: a description is required'
    try:
        spec.validate(spec.default)
    except ValueError as exc:
        return f'parameter {spec.name}: its default {exc}'
    return ''


def table(owner: str, specs: Iterable[ParamSpec], section: str = CONTROLLER) -> tuple[ParamSpec, ...]:
    """``specs`` as the table of ``owner``: each stamped with its owner, and ``section`` where it has none.

    :raises ValueError: a spec that is not usable (:func:`spec_problem`) or a name given twice.
    """
    out: list[ParamSpec] = []
    for spec in specs:
        problem = spec_problem(spec)
        if problem:
            raise ValueError(problem)
        if any(s.name == spec.name for s in out):
            raise ValueError(f'parameter {spec.name} declared twice')
        out.append(replace(spec, owner=spec.owner or owner, section=spec.section or section))
    return tuple(out)


def require_positive(params: Any, what: str) -> None:
    """Every field of the dataclass ``params`` finite and > 0 (gains, poles, time constants).

    :raises ValueError: naming the first field that is not.
    """
    for f in fields(params):
        value = getattr(params, f.name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f'{what} parameter {f.name} must be finite and > 0, got {value}')


#: Whether a node takes parameter changes while it runs: an option of the ROS nodes, not a flight parameter
#: (no engine reads it, a run's ``hsv_parameters`` does not list it, ``Config`` has no field for it). Every
#: suite node declares it (:mod:`hsv_ros.ros.node_params`); parameter files and ``-p`` rules may set it.
ALLOW_RUNTIME_CHANGES = ParamSpec(
    name='allow_runtime_changes', section=COMMON, default=True, owner='nodes',
    description='Accept parameter changes while the node runs (ros2 param set, another node, a live view); each '
    'is logged and published on /hsv/parameter_changes with the stamp from which it acts. hsv sil sets it false '
    '(a SIL run is an experiment) unless --allow-runtime-changes.')
#: Whether an authenticated reference node takes a setpoint without the run's code (an operator's ``ros2 topic
#: pub``): a node option of the reference node. ``hsv sil`` requires the code unless --allow-runtime-changes (an
#: experiment: a stranger's setpoint must not change it; tests/test_flood.py).
REQUIRE_SETPOINT_AUTH = ParamSpec(
    name='require_setpoint_auth', section=REFERENCE, default=False, owner='nodes',
    description="In an authenticated run, take only setpoints carrying the run's code (else also those without "
    'one, as ros2 topic pub sends). hsv sil sets it true unless --allow-runtime-changes.')
#: Whether reference and controller read the navigation node's estimate (``/hsv/navigation``) instead of the
#: measurement (``/hsv/state``): a node option of both, which ``hsv sil``, the launch file and the pytest plugin set
#: when ``navigation`` is not ``none`` (the plant's parameter, which these nodes do not see).
USE_NAVIGATION = ParamSpec(
    name='use_navigation', section=COMMON, default=False, owner='nodes',
    description='Reference and controller: read the state from /hsv/navigation (the navigation node\'s estimate) '
    'instead of /hsv/state (the measurement). hsv sil and the launch file set it when navigation is not none.')
#: The options of the ROS nodes besides the tables, by name.
NODE_OPTIONS = {ALLOW_RUNTIME_CHANGES.name: ALLOW_RUNTIME_CHANGES, REQUIRE_SETPOINT_AUTH.name: REQUIRE_SETPOINT_AUTH,
                USE_NAVIGATION.name: USE_NAVIGATION}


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


def value_text(value: Any) -> str:
    """A parameter value as the text ROS reads back as that value (``-p name:=text``, a metadata record).

    Floats keep every digit (``repr``), booleans are ``true``/``false``.
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return repr(value) if isinstance(value, float) else str(value)
