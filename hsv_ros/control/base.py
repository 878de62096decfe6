"""The controller interface: what the controller node, the direct engine and replay verification use.

As rosplane separates its ``controller_base`` (topics, parameters) from the
algorithms behind one ``control(input, output)``, the suite's shells (the node,
:func:`hsv_ros.simulation.simulate`) own the stepping, and a controller only
turns ``(state, reference)`` at ``t_k`` into a command plus named internals:

- it is built from the configuration (:meth:`Controller.from_config`), with every
  estimate at zero, and :meth:`Controller.reset` brings it back there;
- :attr:`Controller.INTERNALS` names what it publishes on
  ``/hsv/controller/internals``, in order: the schema of that topic, of the direct
  engine's trace and of a SIL run's collector;
- :attr:`Controller.RUNTIME_GAINS` names the parameters :meth:`Controller.set_gains`
  may change while it runs.

Implementations register a name in :mod:`hsv_ros.control.registry`; the parameter
``controller`` picks one.

A controller is *compiled* when it also provides :attr:`CompiledController.STEP`,
one function of the signature :data:`hsv_ros.jit.CONTROL_STEP`,
``STEP(x, p, y, ref, cmd, internals)``, over contiguous float64 vectors: its state
``x`` (``N_STATE`` numbers, zero at the start, advanced in place), its parameters
``p`` (gains and whatever it precomputes; a runtime gain is an entry of ``p``,
:attr:`CompiledController.GAINS`), the state ``y`` and reference ``ref`` in the
signal order of ``/hsv/state`` and ``/hsv/reference``, and the outputs ``cmd``
(``[delta_e_cmd, beta_cmd]``) and ``internals`` (in :attr:`INTERNALS` order).
:class:`CompiledController` turns such a function into a :class:`Controller`; the
direct engine and the batch engine then fly it inside their compiled loop
(:mod:`hsv_ros.simulation`), the node calls the same function once a period, and
all of them give the same bits. A controller with only a Python ``step`` flies
the same engines interpreted, one Python call a period.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple, Protocol

import numpy as np

from hsv_ros.jit import ready
from hsv_ros.parameters import ParamSpec
from hsv_ros.plant import PlantState
from hsv_ros.reference import Reference

if TYPE_CHECKING:
    from hsv_ros.parameters import Values


class ActuatorCommand(NamedTuple):
    """What a controller publishes on ``/hsv/actuator_cmd`` (before actuator limits; a named tuple, as
    :class:`~hsv_ros.plant.PlantState`)."""

    t: float
    delta_e_cmd: float
    beta_cmd: float


class ControlOutput(Protocol):
    """One step's result: the command and the internals' values."""

    @property
    def command(self) -> ActuatorCommand: ...

    def internal_values(self) -> Sequence[float]:
        """The internals' values in the order of the controller's :attr:`Controller.INTERNALS`."""
        ...


class Controller(Protocol):
    """A control law stepped at the control rate (see the module docstring)."""

    INTERNALS: ClassVar[tuple[str, ...]]
    RUNTIME_GAINS: ClassVar[tuple[str, ...]]

    @classmethod
    def from_config(cls, config: Any) -> Controller:  # Any: a plugin may name hsv_ros.configuration.Config
        """A controller with the configured gains, at the control period, every estimate at zero."""
        ...

    def step(self, s: PlantState, ref: Reference) -> ControlOutput:
        """The command at ``t_k`` from the state and reference at ``t_k``; then advance."""
        ...

    def set_gains(self, **gains: float) -> None:
        """Change gains of :attr:`RUNTIME_GAINS` mid-run; raises ValueError for any other name."""
        ...

    def reset(self) -> None:
        """Back to the state :meth:`from_config` built: every estimate and filter at zero."""
        ...


class StepOutput(NamedTuple):
    """One step of a compiled controller: the command and a copy of its internals."""

    command: ActuatorCommand
    values: np.ndarray

    def internal_values(self) -> list[float]:
        return self.values.tolist()  # type: ignore[no-any-return]


def _positive(value: float) -> float:
    if not value > 0:
        raise ValueError(f'must be > 0, got {value}')
    return value


class CompiledController:
    """A :class:`Controller` whose law is one compiled function (see the module docstring).

    Subclasses set :attr:`STEP`, :attr:`N_STATE`, :attr:`INTERNALS`, :attr:`GAINS` and
    build their parameter vector; this class keeps ``x`` and ``p`` and steps them.
    """

    INTERNALS: ClassVar[tuple[str, ...]]
    #: Runtime gains by their index in ``p``.
    GAINS: ClassVar[dict[str, int]] = {}
    RUNTIME_GAINS: ClassVar[tuple[str, ...]] = ()
    #: Its own parameters (:mod:`hsv_ros.parameters`): the runtime gains among them, each checked by its spec.
    PARAMETERS: ClassVar[tuple[ParamSpec, ...]] = ()
    N_STATE: ClassVar[int]
    #: ``STEP(x, p, y, ref, cmd, internals)`` of the signature :data:`hsv_ros.jit.CONTROL_STEP`.
    STEP: ClassVar[Callable[..., None]]

    def __init__(self, p: np.ndarray) -> None:
        self.p = np.ascontiguousarray(p, dtype=float)
        self.x = np.zeros(self.N_STATE)
        self._cmd = np.zeros(2)
        self._internals = np.zeros(len(self.INTERNALS))
        self._step = ready(type(self).STEP)  # compiled (or loaded) now, not at the first period of a node

    @classmethod
    def from_config(cls, config: Values) -> Any:
        raise NotImplementedError

    def reset(self) -> None:
        """Every estimate and filter back to zero (the gains stay)."""
        self.x[:] = 0.0

    def set_gains(self, **gains: float) -> None:
        """Change gains of :attr:`RUNTIME_GAINS` mid-run; the state is kept.

        :raises ValueError: for a name outside :attr:`RUNTIME_GAINS` or a value its spec refuses.
        """
        bad = set(gains) - set(self.RUNTIME_GAINS)
        if bad:
            raise ValueError(f'not a runtime gain: {sorted(bad)}')
        specs = {s.name: s for s in self.PARAMETERS}
        for name, value in gains.items():
            try:
                self.p[self.GAINS[name]] = specs[name].validate(value) if name in specs else _positive(value)
            except ValueError as exc:
                raise ValueError(f'{name} {exc}') from None

    def gain(self, name: str) -> float:
        """The value of a runtime gain now."""
        return float(self.p[self.GAINS[name]])

    def step(self, s: PlantState, ref: Reference) -> StepOutput:
        """The command at ``t_k`` from the state and reference at ``t_k`` (:attr:`STEP`); then advance."""
        self._step(self.x, self.p, s.array(), ref.array(), self._cmd, self._internals)
        return StepOutput(ActuatorCommand(s.t, float(self._cmd[0]), float(self._cmd[1])), self._internals.copy())
