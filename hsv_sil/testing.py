"""Integration tests for users: spin the node suite in your test, with your controller or your nodes.

A pytest plugin (entry point ``pytest11``, name ``hsv_ros``): installing hsv_ros makes its
fixtures available to every test session, with no import and no ``conftest.py``
(docs/testing.md):

- ``hsv_domain``: a ROS domain id leased for the test (no other hsv run on the machine
  takes it while the test runs, :mod:`hsv_ros.ros.domain`);
- ``hsv_sil``: flies the lock-step node suite (plant, reference, controller) in the
  test's process on that domain, on real DDS, with the test's own nodes spun on the same
  executor, and returns a :class:`SilResult`: the run record, its metrics and verdict;
- ``hsv_direct``: the same run through the direct engine (no ROS), for comparison.

Assertion helpers, each failing with a message that says which metric or sample:
:func:`assert_converged`, :func:`assert_within`, :func:`assert_equal_to_direct` (and
:func:`assert_records_equal` for any two records).

Why here and not in ``hsv_ros.testing``: spinning the suite is orchestration
(``hsv_sil``), and the layer contract (``.importlinter``) keeps the core ``hsv_ros``
from importing it. The plugin module imports nothing heavy: rclpy and the nodes
load when a fixture first flies, so the plugin costs a session nothing otherwise.
"""
from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from rclpy.node import Node

    from hsv_ros.configuration import Config
    from hsv_ros.run_record import RunRecord

#: What a node factory gets: ``factory(context=ctx)`` (a Node subclass whose ``__init__`` takes
#: ``**kwargs`` is one).
NodeFactory = Callable[..., 'Node']


@dataclass
class SilResult:
    """One run flown for a test.

    :ivar record: every sample of state, reference, command and internals (``record[topic]``).
    :ivar config: the run's configuration.
    :ivar metrics: :func:`hsv_ros.metrics.compute` of the run (peaks, final errors, saturation times).
    :ivar nodes: the test's own nodes, in the order given (destroyed after the run; what they kept stays).
    """

    record: RunRecord
    config: Config
    metrics: dict[str, Any]
    nodes: list[Any] = field(default_factory=list)

    @property
    def verdict(self) -> dict[str, bool]:
        """``completed``, ``tracking_converged`` and ``converged`` (:func:`hsv_ros.metrics.verdict`)."""
        return {k: bool(self.metrics[k]) for k in ('completed', 'tracking_converged', 'converged')}

    @property
    def converged(self) -> bool:
        return bool(self.metrics['converged'])


def _controller_values(values: Mapping[str, Any], controller: str | type | None, duration: float | None
                       ) -> dict[str, Any]:
    out = dict(values)
    if controller is not None:
        if not isinstance(controller, str):
            from hsv_ros.control.registry import register
            register(controller.__name__, controller)
            controller = controller.__name__
        out['controller'] = controller
    if duration is not None:
        out['duration'] = duration
    return out


def fly_suite(values: Mapping[str, Any] | None = None, *, nodes: Iterable[NodeFactory] = (),
              controller: str | type | None = None, duration: float | None = None,
              domain_id: int | None = None, replace: Iterable[str] = ()) -> SilResult:
    """Fly the lock-step node suite in this process (:func:`hsv_sil.inproc.run_inproc`).

    :param values: parameter values over the defaults (``hsv_ros/parameters.py``).
    :param nodes: factories of further nodes, each called as ``factory(context=ctx)``; they spin on the
        suite's executor and are created before the plant, which waits for their endpoints to match.
    :param controller: a registered controller's name, or a controller class (registered under its
        class name for this process).
    :param replace: roles (``'controller'``, ``'reference'``: :data:`hsv_sil.external.ROLES`) the suite leaves
        to a node of ``nodes`` that takes the role's name (``cli_args=['--ros-args', '-r',
        '__node:=hsv_controller_node']``) and keeps the contract of docs/interface.md.
    :param duration: simulated seconds (the parameter ``duration``).
    :param domain_id: the ROS domain (default: a free one, leased for the run).
    :raises ConfigError: a bad parameter value.
    """
    from hsv_ros import metrics
    from hsv_ros.configuration import Config
    from hsv_sil.inproc import run_inproc

    config = Config.of(_controller_values(values or {}, controller, duration))
    made: list[Any] = []

    def wrap(factory: NodeFactory) -> Callable[[Any], Node]:
        def make(context: Any) -> Node:
            made.append(factory(context=context))
            return made[-1]
        return make

    from hsv_sil.external import ROLES

    unknown = sorted(set(replace) - set(ROLES))
    if unknown:
        raise ValueError(f'replace: no role {unknown[0]!r} (roles: {", ".join(ROLES)})')
    record = run_inproc(config, domain_id=domain_id, extra_nodes=[wrap(f) for f in nodes],
                        external=dict.fromkeys((ROLES[role] for role in replace), None))
    return SilResult(record, config, metrics.compute(record, config), made)


def fly_direct(values: Mapping[str, Any] | Config | None = None, *, controller: str | type | None = None,
               duration: float | None = None) -> SilResult:
    """The same run through the direct engine (:func:`hsv_ros.simulation.simulate`, no ROS)."""
    from hsv_ros import metrics
    from hsv_ros.configuration import Config
    from hsv_ros.simulation import simulate

    given = values.values() if isinstance(values, Config) else (values or {})
    config = Config.of(_controller_values(given, controller, duration))
    record = simulate(config)
    return SilResult(record, config, metrics.compute(record, config))


def assert_converged(result: SilResult) -> None:
    """The run completed and ends within the convergence bounds of :mod:`hsv_ros.metrics`."""
    m = result.metrics
    if not m['converged']:
        why = m['reason'] or (
            f'final |V - V_c| {m["final_abs_V_error"]:.3g} m/s, |h - h_c| {m["final_abs_h_error"]:.3g} m, '
            f'from the targets |V| {m["final_abs_V_cmd_error"]:.3g} m/s, |h| {m["final_abs_h_cmd_error"]:.3g} m, '
            f'max |alpha| {m["max_abs_alpha_deg"]:.3g} deg')
        raise AssertionError(f'run of {result.config.controller!r} did not converge: {why}')


def assert_within(result: SilResult, **bounds: float) -> None:
    """Every named metric at most its bound: ``assert_within(r, peak_abs_h_error=20.0, max_abs_alpha_deg=6)``.

    :raises AssertionError: naming every metric beyond its bound (and an unknown metric name).
    """
    unknown = sorted(set(bounds) - set(result.metrics))
    if unknown:
        raise AssertionError(f'no such metric: {", ".join(unknown)} (known: {", ".join(sorted(result.metrics))})')
    beyond = [f'{name} = {result.metrics[name]:.6g} > {bound:g}' for name, bound in bounds.items()
              if not (isinstance(result.metrics[name], (int, float)) and result.metrics[name] <= bound)
              or (isinstance(result.metrics[name], float) and math.isnan(result.metrics[name]))]
    if beyond:
        raise AssertionError(f'run of {result.config.controller!r}: ' + '; '.join(beyond))


def assert_equal_to_direct(result: SilResult, direct: SilResult | None = None) -> None:
    """Every sample of state, reference, command and internals (and the navigation filter's estimate, when it flies)
    bit for bit as the direct engine flies it.

    :param direct: the direct engine's run to compare with (default: flown now with the same configuration).
    :raises AssertionError: naming the first topic, signal and sample that differ.
    """
    assert_records_equal(result.record, (direct or fly_direct(result.config)).record, 'the direct engine')


def assert_records_equal(record: RunRecord, other: RunRecord, what: str = 'the other run') -> None:
    """Two runs' records equal bit for bit: the same samples of every signal of every recorded topic (the
    navigation filter's estimate too, when either flew it).

    :raises AssertionError: naming the first topic, signal and sample that differ.
    """
    import numpy as np

    from hsv_ros import signals

    estimated = [signals.TOPIC_NAVIGATION] if signals.TOPIC_NAVIGATION in {*record.topics, *other.topics} else []
    for topic in (signals.TOPIC_STATE, *estimated, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND,
                  signals.TOPIC_INTERNALS):
        a, b = record[topic], other[topic]
        if a.names != b.names or len(a) != len(b) or not np.array_equal(a.t, b.t):
            raise AssertionError(f'{topic}: {len(a)} samples of {a.names} against {what}\'s {len(b)} of {b.names}')
        differ = np.argwhere(a.values.view(np.uint64) != b.values.view(np.uint64))
        if len(differ):
            k, j = differ[0]
            raise AssertionError(f'{topic}: {a.names[j]} at t = {a.t[k]:.6f} s is {a.values[k, j]!r}, '
                                 f'{what}\'s {b.values[k, j]!r} ({len(differ)} values differ)')


# The pytest plugin ------------------------------------------------------------------------------------------


def pytest_configure(config: pytest.Config) -> None:
    # Before anything imports rclpy: the wheels set neither (ROS2_NOTES.md).
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


@pytest.fixture
def hsv_domain() -> Iterator[int]:
    """A ROS domain id leased for this test (``ROS_DOMAIN_ID`` if exported, else a free one)."""
    from hsv_ros.ros.domain import lease

    with lease() as held:
        yield held.domain_id


@pytest.fixture
def hsv_sil(hsv_domain: int) -> Callable[..., SilResult]:
    """:func:`fly_suite` on the test's domain: ``hsv_sil(values, nodes=[...], controller=..., duration=...)``."""

    def fly(values: Mapping[str, Any] | None = None, **kwargs: Any) -> SilResult:
        return fly_suite(values, domain_id=hsv_domain, **kwargs)

    return fly


@pytest.fixture
def hsv_direct() -> Callable[..., SilResult]:
    """:func:`fly_direct`: ``hsv_direct(values, controller=..., duration=...)``."""
    return fly_direct
