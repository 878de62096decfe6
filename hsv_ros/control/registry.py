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
from importlib import metadata
from typing import Any

from hsv_ros.control.base import CompiledController, Controller
from hsv_ros.control.ce import CEController
from hsv_ros.control.controller import IIController
from hsv_ros.control.oracle import OracleController

#: The entry point group through which installed packages register controllers.
GROUP = 'hsv_ros.controllers'

#: The most internals a controller may publish, and the longest name: the message then stays below the
#: size any suite receiver takes (``hsv_ros.ros.inputs``: 64 names, 4096 bytes; tests/test_plugins.py).
MAX_INTERNALS, MAX_NAME_LENGTH = 64, 32

_CONTROLLERS: dict[str, type[Controller]] = {'ii': IIController, 'ce': CEController, 'oracle': OracleController}
_plugins: dict[str, metadata.EntryPoint] | None = None


class PluginError(ValueError):
    """A controller plugin that cannot be used; the message names it and its entry point."""


def register(name: str, cls: type[Controller]) -> None:
    """Make ``cls`` available as ``controller: <name>`` (a test's or a script's own controller).

    :raises ValueError: ``name`` taken by another class.
    :raises PluginError: ``cls`` lacks the interface.
    """
    if _CONTROLLERS.get(name, cls) is not cls:
        raise ValueError(f'controller {name!r} is already registered ({_CONTROLLERS[name].__name__})')
    problem = interface_problem(cls)
    if problem:
        raise PluginError(f'controller {name!r} ({cls.__qualname__}): {problem}')
    _CONTROLLERS[name] = cls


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
    from hsv_ros.parameters import CONTROLLER, SPEC_BY_NAME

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
    foreign = [g for g in gains if getattr(SPEC_BY_NAME.get(g), 'section', None) != CONTROLLER]
    if foreign:
        return f'RUNTIME_GAINS {foreign} are not parameters of {CONTROLLER} (hsv_ros/parameters.py)'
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
