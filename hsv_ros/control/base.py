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
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol

from hsv_ros.plant import PlantState
from hsv_ros.reference import Reference

if TYPE_CHECKING:
    from hsv_ros.parameters import Config


@dataclass(frozen=True)
class ActuatorCommand:
    """What a controller publishes on ``/hsv/actuator_cmd`` (before actuator limits)."""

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
    def from_config(cls, config: Config) -> Controller:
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
