"""A run's configuration: the parameter tables of the components it flies, composed, at one value each.

Every component declares its parameters next to its equations (``PARAMETERS``, a tuple of
:class:`~hsv_ros.parameters.ParamSpec`: :data:`COMPONENTS` below, and each controller
class). A run's table is the components' tables, the choice of controller
(:mod:`hsv_ros.control.registry`) and the table of the controller it flies, which may be
a plugin's own gains (docs/controllers.md). :class:`Config` holds one value of each, so a
value means the same thing in the YAML parameter file (``config/hsv_params.yaml``, a
ROS 2 ``--params-file``), the engines, the nodes' ``ParameterDescriptor``s, a recording and
a campaign axis. :meth:`Config.of` is the only place where values and defaults meet.

Names never collide silently: a controller whose table names another component's
parameter, or a parameter of another controller with a different declaration, is refused
when it is registered or loaded (:func:`parameter_conflict`); a value given for a parameter
of a controller the run does not fly is refused with the line ``k_V belongs to controller
ii; this run flies example_pd`` (one at its default is dropped: the shipped file lists
every built-in controller's).
"""
from __future__ import annotations

import difflib
from collections.abc import Callable, Iterator, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

from hsv_ros import (
    actuators,
    atmosphere,
    envelope,
    environment,
    governor,
    navigation,
    plant,
    reference,
    run_options,
    sensors,
    uncertainty,
)
from hsv_ros.control import registry
from hsv_ros.control.base import Controller
from hsv_ros.parameters import (
    COMMON,
    CONTROLLER,
    NODE_OPTIONS,
    NODES,
    RECORDER,
    ConfigError,
    ParamSpec,
    read_yaml,
    value_text,
)

#: The components whose tables every run has, in the order of the shipped parameter file.
COMPONENTS = (run_options, actuators, uncertainty, plant, envelope, sensors, navigation, environment, atmosphere,
              reference, governor)
#: Their parameters and the choice of controller: the table of every run, whatever it flies.
BASE: tuple[ParamSpec, ...] = (*(s for m in COMPONENTS for s in m.PARAMETERS), *registry.PARAMETERS)
_BASE_BY_NAME = {s.name: s for s in BASE}
#: Pairs of parameters whose first must be below the second.
ORDERED = actuators.ORDERED + envelope.ORDERED
#: The components' checks of a whole configuration (a value against others): each returns '' or the problem.
CHECKS: tuple[Callable[[Config], str], ...] = tuple(c for m in COMPONENTS for c in getattr(m, 'CHECKS', ()))

_tables: dict[type[Controller], tuple[ParamSpec, ...]] = {}


def flies_the_filter(values: Mapping[str, Any]) -> bool:
    """A run of these parameter values (a recording's, any node's) flies the navigation filter:
    :func:`hsv_ros.navigation.is_on` over the values it reads (``navigation`` and the sensor model's), the others
    at their defaults."""
    return navigation.is_on(Config.of({n: v for n, v in values.items()
                                       if n == 'navigation' or n.startswith('sensor_')}))


def controller_table(name: str) -> tuple[ParamSpec, ...]:
    """The table of a run that flies controller ``name``: :data:`BASE` and the controller's own parameters.

    :raises ValueError: an unknown controller (listing the known ones).
    :raises hsv_ros.control.registry.PluginError: a plugin that cannot be used, its parameters included.
    """
    cls = registry.controller_class(name)
    cached = _tables.get(cls)
    if cached is None:
        cached = _tables[cls] = BASE + registry.parameters_of(cls)
    return cached


def parameter_conflict(name: str, cls: type[Controller]) -> str:
    """What keeps controller ``name``'s parameters from joining the suite's ('' if nothing): a name of another
    component's parameter, or of another controller's declared otherwise."""
    try:
        specs = registry.parameters_of(cls)
    except ValueError as exc:
        return f'PARAMETERS: {exc}'
    for spec in specs:
        base = _BASE_BY_NAME.get(spec.name)
        if base is not None:
            return f'parameter {spec.name} is already the {base.owner}\'s ({base.section}): choose another name'
        for other, other_cls in registry.loaded().items():
            if other == name:
                continue
            theirs = next((s for s in registry.parameters_of(other_cls) if s.name == spec.name), None)
            if theirs is not None and not theirs.same_as(spec):
                return (f'parameter {spec.name} is declared otherwise by controller {other} '
                        f'({theirs.owner}): choose another name, or declare it as {other} does')
    return ''


registry.PARAMETER_CHECKS.append(parameter_conflict)


def owners(name: str) -> list[str]:
    """The controllers, registered or loaded, whose tables hold parameter ``name``."""
    return [other for other, cls in registry.loaded().items()
            if any(s.name == name for s in registry.parameters_of(cls))]


def _plugin_owners(name: str) -> list[str]:
    """The installed plugins (loaded for it) whose tables hold ``name``: for a line about an unknown name."""
    found = []
    for plugin in sorted(set(registry.plugins()) - set(registry.loaded())):
        try:
            cls = registry.controller_class(plugin)
        except (ValueError, metadata.PackageNotFoundError):
            continue  # a broken plugin says so when it is flown
        if any(s.name == name for s in registry.parameters_of(cls)):
            found.append(plugin)
    return found


def foreign_problem(name: str, controller: str) -> str:
    """Why ``name`` is no parameter of a run flying ``controller``: another controller's, or unknown."""
    others = [o for o in owners(name) if o != controller] or _plugin_owners(name)
    if others:
        whose = 'controller ' + others[0] if len(others) == 1 else 'controllers ' + ', '.join(others)
        return f'{name} belongs to {whose}; this run flies {controller}'
    return f'unknown parameter {name!r}'


def default_elsewhere(name: str) -> Any:
    """The default of ``name`` in a loaded controller's table (``...`` if none declares it)."""
    spec = _known_now().get(name)
    return ... if spec is None or spec.name in _BASE_BY_NAME else spec.default


class Config:
    """Every parameter of a run at one value: a run's table (:func:`controller_table`) and its values.

    Build one with :meth:`of` (values over the defaults, checked) or ``Config()`` (the
    defaults); change one with :meth:`replace`. Any instance is valid: construction
    checks every value against its table entry and the cross-checks. A parameter is an
    attribute (``config.k_V``); instances are immutable, compare by value and hash.
    """

    def __init__(self, **values: Any) -> None:
        controller = values.get('controller', registry.DEFAULT)
        try:
            specs = controller_table(registry.PARAMETERS[0].validate(controller))
        except ValueError as exc:  # PluginError included: its line names the plugin
            raise ConfigError(f'controller {exc}') from None
        known = {s.name for s in specs}
        for name in values:
            if name not in known:
                default = default_elsewhere(name)
                if default is ... or values[name] != default:
                    raise ConfigError(foreign_problem(name, controller))
        out = self.__dict__
        for spec in specs:
            try:
                out[spec.name] = spec.validate(values.get(spec.name, spec.default))
            except ValueError as exc:
                raise ConfigError(f'{spec.name} {exc}') from None
        for low, high in ORDERED:
            if not out[low] < out[high]:
                raise ConfigError(f'{low} ({out[low]}) must be < {high} ({out[high]})')
        for check in CHECKS:
            problem = check(self)
            if problem:
                raise ConfigError(problem)

    def __getattr__(self, name: str) -> Any:
        """Only reached for a name that is no parameter of this run."""
        if name.startswith('_'):
            raise AttributeError(name)
        raise AttributeError(f'{foreign_problem(name, self.__dict__.get("controller", "?"))} (Config.{name})')

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f'a Config is immutable: use replace({name}=...)')

    def __delattr__(self, name: str) -> None:
        raise AttributeError('a Config is immutable')

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Config) and self.__dict__ == other.__dict__

    def __hash__(self) -> int:
        return hash(tuple(self.__dict__.items()))

    def __repr__(self) -> str:
        return f'Config({", ".join(f"{k}={v!r}" for k, v in self.__dict__.items())})'

    def __reduce__(self) -> tuple[Any, ...]:
        return _restore, (self.values(),)

    @classmethod
    def of(cls, values: Mapping[str, Any] | Config | None = None, where: str = 'parameters') -> Config:
        """The configuration with ``values`` over the defaults (a Config is returned as it is).

        :raises ConfigError: an unknown name or a bad value, saying ``where``.
        """
        if isinstance(values, Config):
            return values
        try:  # every value is checked once, by __init__
            return cls(**(values or {}))
        except ConfigError as exc:
            raise ConfigError(f'{where}: {exc}') from None

    def replace(self, **changes: Any) -> Config:
        """This configuration with ``changes`` (another ``controller`` drops the old one's parameters at their
        defaults).

        :raises ConfigError: an unknown name or a bad value.
        """
        values = self.values()
        if 'controller' in changes and changes['controller'] != values['controller']:
            old = {s.name: s for s in self.specs if s.owner not in {b.owner for b in BASE}}
            values = {k: v for k, v in values.items() if k not in old or v != old[k].default}
        return Config.of({**values, **changes})

    @property
    def specs(self) -> tuple[ParamSpec, ...]:
        """This run's table: the components' and its controller's parameters."""
        return controller_table(self.__dict__['controller'])

    def values(self) -> dict[str, Any]:
        """``{name: value}`` of every parameter, in table order."""
        return dict(self.__dict__)

    def __iter__(self) -> Iterator[str]:
        return iter(self.__dict__)

    def section(self, node: str) -> dict[str, Any]:
        """``{name: value}`` of the parameters ``node`` declares (:meth:`specs_for`), as a runner hands them
        to it: the controller node's ``oracle_case`` is :attr:`oracle_uncertainty_case` (it cannot see the
        plant's ``uncertainty_case``)."""
        values = {spec.name: self.__dict__[spec.name] for spec in self.specs_for(node)}
        if 'oracle_case' in values:
            values['oracle_case'] = self.oracle_uncertainty_case
        return values

    def specs_for(self, node: str) -> list[ParamSpec]:
        """The parameters ``node`` declares in this run: the common ones plus its own section."""
        return [s for s in self.specs if s.section in (COMMON, node)]

    @property
    def oracle_uncertainty_case(self) -> str:
        """The case whose truth controller ``oracle`` flies with: ``oracle_case``, or the run's case."""
        return str(self.__dict__.get('oracle_case') or self.__dict__['uncertainty_case'])

    def addition(self, name: str) -> bool:
        """Whether the addition ``name`` (a bool parameter) is on: off whenever ``paper_literal`` is."""
        return bool(self.__dict__[name]) and not self.__dict__['paper_literal']

    @property
    def control_period(self) -> float:
        """Control period in seconds."""
        return 1.0 / float(self.__dict__['control_rate_hz'])

    @property
    def control_period_ns(self) -> int:
        """Control period in integer nanoseconds (stamps are ``k * control_period_ns``)."""
        return round(1e9 / float(self.__dict__['control_rate_hz']))

    @property
    def step_count(self) -> int:
        """Number of control periods in a run of ``duration``."""
        return round(float(self.__dict__['duration']) * float(self.__dict__['control_rate_hz']))


def _restore(values: dict[str, Any]) -> Config:
    return Config(**values)


_known: dict[tuple[type[Controller], ...], dict[str, ParamSpec]] = {}


def _known_now() -> dict[str, ParamSpec]:
    """:func:`known_specs`, built once for each set of controllers (not to be changed)."""
    classes = tuple(registry.loaded().values())
    out = _known.get(classes)
    if out is None:
        out = _known[classes] = {s.name: s for s in BASE}
        for cls in classes:
            for spec in registry.parameters_of(cls):
                out.setdefault(spec.name, spec)
    return out


def known_specs() -> dict[str, ParamSpec]:
    """Every parameter known now by name: :data:`BASE` and the tables of the controllers registered or loaded."""
    return dict(_known_now())


def spec_named(name: str) -> ParamSpec | None:
    """The declaration of parameter ``name`` (:func:`known_specs`, then the installed plugins'), else ``None``."""
    spec = known_specs().get(name)
    if spec is None and _plugin_owners(name):
        spec = known_specs().get(name)
    return spec


def specs_for(node: str, controller: str = registry.DEFAULT) -> list[ParamSpec]:
    """Parameters ``node`` declares when the run flies ``controller``: the common ones plus its own section."""
    return [s for s in controller_table(controller) if s.section in (COMMON, node)]


def base_specs_for(node: str) -> list[ParamSpec]:
    """Parameters ``node`` declares whatever controller the run flies (:data:`BASE`'s of its section)."""
    return [s for s in BASE if s.section in (COMMON, node)]


def shipped_specs() -> tuple[ParamSpec, ...]:
    """The parameters of the shipped file: :data:`BASE` and every built-in controller's, each once."""
    out = {s.name: s for s in BASE}
    for cls in registry.BUILT_IN.values():
        for spec in registry.parameters_of(cls):
            out.setdefault(spec.name, spec)
    return tuple(out.values())


def parameter_reference(controller: str | None = None) -> tuple[ParamSpec, ...]:
    """The parameters to list: a run's of ``controller`` (:func:`controller_table`), else :func:`shipped_specs`.

    :raises ValueError: an unknown or unusable controller.
    """
    return shipped_specs() if controller is None else controller_table(controller)


def kind(spec: ParamSpec) -> str:
    """The parameter's type and rule in words: ``float, > 0, <= 90``."""
    return ', '.join(p for p in (type(spec.default).__name__, spec.rule()) if p)


def reference_markdown(specs: tuple[ParamSpec, ...]) -> str:
    """``specs`` as a Markdown table a row each, grouped by owner in table order (docs/parameters.md)."""
    rows = ['| parameter | default | node | values | at run time | meaning |', '|---|---|---|---|---|---|']
    owner = None
    for s in specs:
        if s.owner != owner:
            owner = s.owner
            rows.append(f'| **{owner}** | | | | | |')
        default = repr(s.default) if isinstance(s.default, str) else value_text(s.default)
        rows.append(f'| `{s.name}` | `{default}` | {s.section} | {kind(s)} | {"yes" if not s.read_only else ""} | '
                    f'{s.description.replace("|", "/")} |')
    return '\n'.join(rows)


def validate(values: Mapping[str, Any], where: str = 'parameters', controller: str | None = None) -> dict[str, Any]:
    """Check names and values; cross-checks included (``beta_min < beta_max``).

    :param controller: the run's controller, where ``values`` do not say (the default's).
    :raises ConfigError: naming the first bad parameter and why.
    """
    flown = values.get('controller', controller or registry.DEFAULT)
    try:
        specs = {s.name: s for s in controller_table(registry.PARAMETERS[0].validate(flown))}
    except ValueError as exc:
        raise ConfigError(f'{where}: controller {exc}') from None
    out = {}
    for name, value in values.items():
        spec = specs.get(name) or known_specs().get(name)
        if spec is None:
            raise ConfigError(f'{where}: {foreign_problem(name, flown)}')
        try:
            out[name] = spec.validate(value)
        except ValueError as exc:
            raise ConfigError(f'{where}: {name} {exc}') from None
    for low_name, high_name in ORDERED:
        low, high = (out.get(name, _BASE_BY_NAME[name].default) for name in (low_name, high_name))
        if not low < high:
            raise ConfigError(f'{where}: {low_name} ({low}) must be < {high_name} ({high})')
    return out


def _file_controller(path: Path, data: Mapping[str, Any]) -> str | None:
    """The ``controller`` a parameter file sets (its controller node's section wins over ``/**``), if any."""
    for section in (CONTROLLER, '/' + CONTROLLER, COMMON):
        body = data.get(section)
        params = body.get('ros__parameters') if isinstance(body, dict) else None
        if isinstance(params, dict) and 'controller' in params:
            value = params['controller']
            try:
                return str(registry.PARAMETERS[0].validate(value))
            except ValueError as exc:
                raise ConfigError(f'{path}: {section}.controller {exc}') from None
    return None


#: How close (difflib's ratio, and a length one character apart at most) another node's section name may come to a
#: suite node's before it is taken for a typo of it: ``hsv_plantnode`` (0.96) and ``hsv_controler_node`` (0.97)
#: are; ``hsv_my_controller`` (0.78) and ``hsv_controller_node_py`` (0.93, three characters longer) are not.
NEAR_MISS = 0.9


def _near_miss(name: str, suite: tuple[str, ...]) -> str | None:
    """The suite node's section that ``name`` is a typo of (:data:`NEAR_MISS`; case and ``-`` for ``_`` aside)."""
    folded = name.lower().replace('-', '_').lstrip('/')
    if folded in suite:
        return folded
    near = difflib.get_close_matches(folded, suite, n=1, cutoff=NEAR_MISS)
    return near[0] if near and abs(len(near[0]) - len(folded)) <= 1 else None


def load_sections(path: str | Path, controller: str | None = None) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter YAML file into validated values per hsv section (``/**`` and the nodes).

    Sections other than ``/**`` and the hsv nodes are ignored (a file may carry
    parameters of other nodes), but for a near miss of an hsv node's name (:data:`NEAR_MISS`: a typo);
    an hsv section holds ``ros__parameters`` only; within an hsv section every name must be known: a parameter of
    the components, of the controller the file (or else ``controller``) names, or of another
    known controller (checked when a run is composed from the values: :class:`Config`).

    :raises ConfigError: unreadable file, bad YAML, wrong layout or bad value, with the file and key.
    """
    path = Path(path)
    data = read_yaml(path)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping of node names to {{ros__parameters: ...}}')
    flown = _file_controller(path, data) or controller or registry.DEFAULT
    try:
        table = {s.name: s for s in controller_table(flown)}
    except ValueError as exc:
        raise ConfigError(f'{path}: controller {exc}') from None
    sections: dict[str, dict[str, Any]] = {}
    suite = (COMMON, *NODES, RECORDER)
    for named, body in data.items():
        # a node's full name (/hsv_plant_node) is the node's section, as rcl reads it
        section = named[1:] if isinstance(named, str) and named[1:] in NODES + (RECORDER,) else named
        if section not in suite:  # another node's; but a near miss of a suite node's name is a typo, not a node
            near = _near_miss(str(section), suite)
            if near:
                raise ConfigError(f'{path}: section {named!r} is no node of the suite: did you mean {near!r}?')
            continue
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters', {}), dict):
            raise ConfigError(f'{path}: section {section!r} must hold a ros__parameters mapping')
        stray = [key for key in body if key != 'ros__parameters']
        if stray:  # rcl would take it for a node namespace, and none of these values would reach the node
            raise ConfigError(f'{path}: section {section!r}: {stray[0]!r} is not ros__parameters (a node section '
                              'holds only ros__parameters)')
        values = sections.setdefault(section, {})
        for name, value in (body.get('ros__parameters') or {}).items():
            if name in NODE_OPTIONS and section != RECORDER:
                try:
                    NODE_OPTIONS[name].validate(value)
                except ValueError as exc:
                    raise ConfigError(f'{path}: {section}.{name} {exc}') from None
                continue
            spec = table.get(name) or known_specs().get(name)
            if spec is None:
                if section == RECORDER or name == 'use_sim_time':
                    continue
                problem = foreign_problem(name, flown)
                raise ConfigError(f'{path}: {section}.{name}: '
                                  + ('unknown parameter' if problem.startswith('unknown') else problem))
            if section not in (COMMON, spec.section):
                raise ConfigError(f'{path}: {section}.{name}: belongs to {spec.section}')
            try:
                values[name] = spec.validate(value)
            except ValueError as exc:
                raise ConfigError(f'{path}: {section}.{name} {exc}') from None
    validate({k: v for values in sections.values() for k, v in values.items()}, str(path), flown)
    return sections


def load_file(path: str | Path, controller: str | None = None) -> dict[str, Any]:
    """Read a ROS 2 parameter YAML file into validated parameter values (see :func:`load_sections`).

    :raises ConfigError: unreadable file, bad YAML, wrong layout or bad value, with the file and key.
    """
    return {k: v for values in load_sections(path, controller).values() for k, v in values.items()}


def ros_parameter_file(config: Config, told: bool = False) -> dict[str, Any]:
    """A configuration laid out as a ROS 2 parameter file mapping.

    :param told: with each node's values as a runner hands them to it (:meth:`Config.section`: the
        controller's ``oracle_case`` resolved), for a file the nodes of one run read.
    """
    out: dict[str, Any] = {}
    for spec in config.specs:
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
