"""Controllers by name: the ``controller`` parameter picks one of them (:mod:`hsv_ros.control.base`).

The built-in controllers are registered here; any installed package adds its own
through the entry point group ``hsv_ros.controllers`` (docs/controllers.md), e.g.
in its ``pyproject.toml``::

    [project.entry-points."hsv_ros.controllers"]
    my_pd = "my_package.pd:PDController"

The entry points are read once, the first time a name is not among the registered
ones (a run of a built-in controller never reads them), and a plugin's module is
imported only when its name is asked for. A plugin that cannot be imported, or whose
class does not have the interface, is a :class:`PluginError`: one line naming the
plugin and its entry point, which the tools report with exit code 2. A built-in name
always wins over a plugin of the same name.
"""
from __future__ import annotations

import inspect
from collections.abc import Callable
from importlib import metadata
from typing import Any

from hsv_ros.control.base import CompiledController, Controller
from hsv_ros.control.ce import CEController
from hsv_ros.control.controller import IIController
from hsv_ros.control.oracle import OracleController
from hsv_ros.parameters import CONTROLLER, ParamSpec, spec_problem, table
from hsv_ros.uncertainty import check_case_name

#: The entry point group through which installed packages register controllers.
GROUP = 'hsv_ros.controllers'

#: The most internals a controller may publish, and the longest name: the message then stays below the
#: size any suite receiver takes (``hsv_ros.ros.inputs``: 64 names, 4096 bytes; tests/test_plugins.py).
MAX_INTERNALS, MAX_NAME_LENGTH = 64, 32

#: The built-in controllers; :data:`DEFAULT` is the one a run flies unless ``controller`` says otherwise.
BUILT_IN: dict[str, type[Controller]] = {'ii': IIController, 'ce': CEController, 'oracle': OracleController}
DEFAULT = 'ii'
_CONTROLLERS: dict[str, type[Controller]] = dict(BUILT_IN)
_plugins: dict[str, metadata.EntryPoint] | None = None
#: Checks of a controller's parameters against the rest of the suite's, installed by :mod:`hsv_ros.configuration`
#: (which knows every component's table): each returns '' or what is wrong.
PARAMETER_CHECKS: list[Callable[[str, type[Controller]], str]] = []


class PluginError(ValueError):
    """A controller plugin that cannot be used; the message names it and its entry point."""


def register(name: str, cls: type[Controller]) -> None:
    """Make ``cls`` available as ``controller: <name>`` (a test's or a script's own controller).

    :raises ValueError: ``name`` taken by another class.
    :raises PluginError: ``cls`` lacks the interface.
    """
    if _CONTROLLERS.get(name, cls) is not cls:
        raise ValueError(f'controller {name!r} is already registered ({_CONTROLLERS[name].__name__})')
    problem = interface_problem(cls) or _parameter_problem(name, cls)
    if problem:
        raise PluginError(f'controller {name!r} ({cls.__qualname__}): {problem}')
    _CONTROLLERS[name] = cls


def _parameter_problem(name: str, cls: Any) -> str:
    """What the suite's other tables hold against ``cls``'s parameters (:data:`PARAMETER_CHECKS`)."""
    for check in PARAMETER_CHECKS:
        problem = check(name, cls)
        if problem:
            return problem
    return ''


_TABLES: dict[type[Controller], tuple[ParamSpec, ...]] = {}


def parameters_of(cls: type[Controller]) -> tuple[ParamSpec, ...]:
    """The parameters controller class ``cls`` declares (``PARAMETERS``; none if it declares none), each in
    the controller node's section and owned by the class; checked and stamped once a class.

    :raises ValueError: a table that is not usable (:func:`hsv_ros.parameters.table`).
    """
    specs = _TABLES.get(cls)
    if specs is None:
        specs = _TABLES[cls] = table(f'controller class {cls.__qualname__}', getattr(cls, 'PARAMETERS', ()),
                                     CONTROLLER)
    return specs


def loaded() -> dict[str, type[Controller]]:
    """The controllers registered or loaded so far, by name (the built-in ones first)."""
    return dict(_CONTROLLERS)


def plugins() -> dict[str, metadata.EntryPoint]:
    """The entry points of :data:`GROUP` by name, read once (:func:`forget_plugins` reads them again)."""
    global _plugins
    if _plugins is None:
        _plugins = {ep.name: ep for ep in metadata.entry_points(group=GROUP)}
    return _plugins


def forget_plugins() -> None:
    """Read the entry points again on the next look-up (a package installed since); keeps loaded ones."""
    global _plugins
    _plugins = None


def names() -> list[str]:
    """Every controller name: the registered ones and the installed plugins'."""
    return sorted({*_CONTROLLERS, *plugins()})


def controller_class(name: str) -> type[Controller]:
    """The class registered as ``name``, a plugin's loaded on first use.

    :raises ValueError: an unknown name, listing the known ones.
    :raises PluginError: a plugin that cannot be imported or lacks the interface.
    """
    cls = _CONTROLLERS.get(name)
    if cls is not None:
        return cls
    ep = plugins().get(name)
    if ep is None:
        raise ValueError(f'must be a registered controller ({", ".join(names())}), got {name!r}')
    cls = load(ep)
    problem = _parameter_problem(name, cls)
    if problem:
        raise PluginError(f'plugin {ep.name!r} (entry point {GROUP}: {ep.name} = {ep.value}): {problem}')
    _CONTROLLERS[name] = cls
    return cls


def is_compiled(name: str) -> bool:
    """Whether controller ``name`` has a compiled step (else it flies interpreted, one Python call a period)."""
    return issubclass(controller_class(name), CompiledController)


def load(ep: metadata.EntryPoint) -> type[Controller]:
    """The controller class of entry point ``ep``, checked. :raises PluginError: saying why not."""
    where = f'plugin {ep.name!r} (entry point {GROUP}: {ep.name} = {ep.value})'
    try:
        cls = ep.load()
    except Exception as exc:  # whatever its import raises, the user gets one line naming it
        text = str(exc).strip().splitlines()
        raise PluginError(f'{where} cannot be loaded: {type(exc).__name__}'
                          + (f': {text[0]}' if text else '')) from None
    problem = interface_problem(cls)
    if problem:
        raise PluginError(f'{where}: {problem}')
    return cls  # type: ignore[no-any-return]


def interface_problem(cls: Any) -> str:
    """What keeps ``cls`` from being a :class:`~hsv_ros.control.base.Controller` ('' if nothing)."""
    from hsv_ros import jit

    if not inspect.isclass(cls):
        return f'is not a class but {type(cls).__name__}'
    internals = getattr(cls, 'INTERNALS', None)
    if not isinstance(internals, tuple) or not all(isinstance(n, str) and n for n in internals):
        return 'INTERNALS must be a tuple of signal names'
    if len(set(internals)) != len(internals):
        return 'INTERNALS names a signal twice'
    if len(internals) > MAX_INTERNALS or any(len(n) > MAX_NAME_LENGTH for n in internals):
        return (f'INTERNALS must be at most {MAX_INTERNALS} names of at most {MAX_NAME_LENGTH} characters '
                '(a larger /hsv/controller/internals message is refused by the suite\'s receivers)')
    gains = getattr(cls, 'RUNTIME_GAINS', None)
    if not isinstance(gains, tuple) or not all(isinstance(n, str) for n in gains):
        return 'RUNTIME_GAINS must be a tuple of parameter names'
    specs = getattr(cls, 'PARAMETERS', ())
    if not isinstance(specs, tuple):
        return 'PARAMETERS must be a tuple of hsv_ros.parameters.ParamSpec'
    for spec in specs:
        problem = spec_problem(spec)
        if problem:
            return f'PARAMETERS: {problem}'
    if len({s.name for s in specs}) != len(specs):
        return 'PARAMETERS declares a name twice'
    own = {s.name: s for s in specs}
    foreign = [g for g in gains if g not in own]
    if foreign:
        return f'RUNTIME_GAINS {foreign} are not among its PARAMETERS'
    fixed = [g for g in gains if own[g].read_only]
    if fixed:
        return f'RUNTIME_GAINS {fixed} are declared read_only in its PARAMETERS'
    missing = [m for m in ('from_config', 'step', 'set_gains', 'reset') if not callable(getattr(cls, m, None))]
    if missing:
        return f'lacks {", ".join(missing)} (the Controller interface, hsv_ros/control/base.py)'
    if issubclass(cls, CompiledController):
        if not isinstance(getattr(cls, 'N_STATE', None), int):
            return 'N_STATE (the length of its state vector) must be an int'
        if set(gains) - set(cls.GAINS):
            return f'RUNTIME_GAINS {sorted(set(gains) - set(cls.GAINS))} have no index in GAINS'
        step = getattr(cls, 'STEP', None)
        if step is None:
            return 'a CompiledController without STEP'
        try:
            compiled = not jit.COMPILED or _compiled_as_control_step(step)
        except TypeError as exc:  # a step that makes heap arrays without jit(heap=True) (hsv_ros.jit.ready)
            return f'STEP: {exc}'
        if not compiled:
            return ('STEP is not compiled with the signature of hsv_ros.jit.CONTROL_STEP: decorate it with '
                    "@jit('void(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])') of hsv_ros.jit")
    return ''


def _compiled_as_control_step(step: Any) -> bool:
    from hsv_ros import jit

    if hasattr(step, 'hsv_signature'):
        step = jit.ready(step)  # compiled for its declared signature (or loaded from the cache), as the engines need it
    jit.activate()
    want = tuple(jit.CONTROL_STEP.signature.args) if hasattr(jit.CONTROL_STEP, 'signature') else None
    return any(tuple(sig.args) == want for sig in getattr(step, 'nopython_signatures', ()))


def _check_controller(name: str) -> None:
    controller_class(name)


def _check_oracle_case(name: str) -> None:
    """``''`` (the run's case) or a known uncertainty case; raises ValueError."""
    if name:
        check_case_name(name)


#: The parameters of the choice of controller, whatever controller it picks (and the run's case, which a
#: controller node cannot see otherwise: only controller oracle reads it).
PARAMETERS = table('controller choice', (
    ParamSpec(name='controller', default=DEFAULT, section=CONTROLLER,
              description='Controller implementation: a name registered in hsv_ros.control.registry (ii: the I&I '
                          'controller of Section 3; ce: the certainty-equivalence baseline; oracle: the same '
                          'backstepping with the true parameters; a plugin\'s name: docs/controllers.md).',
              check=_check_controller),
    ParamSpec(name='adaptation_gain_factor', default=1.0, section=CONTROLLER,
              description='Multiplies every adaptation gain of the controller (I&I: r_V, r_gamma, r_Q; CE: the '
                          'Gamma; a plugin: its ADAPTATION_GAINS): a sweep knob for comparisons, not an addition '
                          '(paper_literal leaves it alone).',
              positive=True),
    ParamSpec(name='oracle_case', default='', section=CONTROLLER,
              description="Controller oracle: the uncertainty case whose true parameters it flies with; '' = the "
                          "run's uncertainty_case (the runners hand the controller node the plant's). Only the "
                          'oracle reads it.',
              check=_check_oracle_case),
))
