"""The controller interface: a second controller, defined and registered here, flies through the engines.

Nothing outside this file knows :class:`PitchHold`: the ``controller`` parameter picks
it, the direct engine and the in-process node suite step it through
:class:`hsv_ros.control.base.Controller`, and the internals' schema is its own.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import pytest

from hsv_ros import components, signals
from hsv_ros.configuration import Config
from hsv_ros.control import ActuatorCommand, IIController
from hsv_ros.control.registry import register
from hsv_ros.parameters import ConfigError, ParamSpec
from hsv_ros.plant import PlantState
from hsv_ros.reference import Reference
from hsv_ros.simulation import simulate
from hsv_sil.testing import SilResult, assert_equal_to_direct

VALUES = {'controller': 'pitch_hold', 'duration': 2.0}


@dataclass(frozen=True)
class HoldOutput:
    command: ActuatorCommand
    values: list[float]

    def internal_values(self) -> Sequence[float]:
        return self.values


class PitchHold:
    """Holds the pitch angle at zero with a PD elevator law and a fixed throttle; counts its steps."""

    INTERNALS: ClassVar[tuple[str, ...]] = ('theta_err', 'steps')
    PARAMETERS: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec(name='toy_k_theta', default=0.25, description='Toy pitch hold: elevator rad per rad of pitch.',
                  positive=True, read_only=False),
    )
    RUNTIME_GAINS: ClassVar[tuple[str, ...]] = ('toy_k_theta',)
    BETA = 0.2

    def __init__(self, k_theta: float) -> None:
        self.k_theta = k_theta
        self.reset()

    @classmethod
    def from_config(cls, config: Config) -> PitchHold:
        return cls(config.toy_k_theta)

    def step(self, s: PlantState, ref: Reference) -> HoldOutput:
        self.steps += 1
        delta_e = -self.k_theta * s.theta - 0.5 * s.Q
        return HoldOutput(ActuatorCommand(s.t, delta_e, self.BETA), [s.theta, float(self.steps)])

    def set_gains(self, **gains: float) -> None:
        if set(gains) - set(self.RUNTIME_GAINS):
            raise ValueError(f'not a runtime gain: {sorted(gains)}')
        self.k_theta = gains.get('toy_k_theta', self.k_theta)

    def reset(self) -> None:
        self.steps = 0


register('pitch_hold', PitchHold)


def test_the_controller_parameter_picks_a_registered_controller() -> None:
    assert isinstance(components.make_controller(Config()), IIController)
    assert isinstance(components.make_controller(Config.of(VALUES)), PitchHold)
    with pytest.raises(ConfigError, match=r"controller must be a registered controller .*got 'nonsense'"):
        Config.of({'controller': 'nonsense'})


def test_the_direct_engine_flies_it_with_its_own_internals() -> None:
    record = simulate(VALUES)
    internals, commands, states = (record[t] for t in (signals.TOPIC_INTERNALS, signals.TOPIC_COMMAND,
                                                        signals.TOPIC_STATE))
    assert internals.names == PitchHold.INTERNALS and len(internals) == 200 and not record.meta['diverged']
    assert list(internals['steps']) == [float(k + 1) for k in range(200)]
    expected = [-0.25 * theta - 0.5 * Q for theta, Q in zip(states['theta'], states['Q'])]
    assert list(commands['delta_e_cmd']) == expected and set(commands['beta_cmd']) == {PitchHold.BETA}


def test_reset_brings_a_controller_back_to_its_start() -> None:
    s = PlantState(0.0, 4590.3, 33528.0, 0.0, 0.01, 0.0, 0.01, 0.0, 0.2, 0.0)
    r = Reference(0.0, 4600.0, 0.5, 33600.0, 1.0, 1e-4, 0.0)
    for cls, config in ((IIController, Config()), (PitchHold, Config.of(VALUES))):
        fresh, used = cls.from_config(config), cls.from_config(config)
        for _ in range(5):
            used.step(s, r)
        used.reset()
        assert list(used.step(s, r).internal_values()) == list(fresh.step(s, r).internal_values()), cls


@pytest.mark.ros
def test_the_in_process_suite_flies_it_bit_for_bit(hsv_sil: Callable[..., SilResult]) -> None:
    """Through the testing API (docs/testing.md), as a user's test would."""
    result = hsv_sil(VALUES)
    assert_equal_to_direct(result)
    assert result.record[signals.TOPIC_INTERNALS].names == PitchHold.INTERNALS


def test_the_figures_come_from_the_controllers_own_internals(tmp_path: Path) -> None:
    """``hsv plot``'s code names no controller's internals: a run of this toy draws its own."""
    from hsv_ros import plots

    source = Path(plots.__file__).read_text()
    assert not [n for n in IIController.INTERNALS if f"'{n}'" in source or f'"{n}"' in source]
    runs = {'pitch_hold': simulate(VALUES), 'ii': simulate({'duration': 2.0})}
    for draw in (plots.fig2, plots.internals):  # fig1 and fig3 draw states only
        assert draw(runs, tmp_path / 'fig.png').stat().st_size > 20_000
    assert [name for name, _, _ in plots.commanded(simulate({'duration': 0.1}))] == ['gamma', 'theta', 'Q']


@pytest.mark.ros
def test_replay_verifies_it_against_its_recording(tmp_path: Path) -> None:
    from hsv_ros.ros.run_bag import run_metadata, write_run
    from hsv_sil.verify import verify_controller

    path = tmp_path / 'pitch_hold.mcap'
    write_run(simulate(VALUES), path, run_metadata(VALUES, 'direct', 'test'))
    result = verify_controller(path)
    assert result.ok and result.steps == 200
    assert not verify_controller(path, {'toy_k_theta': 0.3}).ok
