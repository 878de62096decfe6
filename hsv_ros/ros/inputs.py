"""Checked input, shared by the nodes: bound, decode, validate, order by stamp; refuse or stop.

A sample goes through, in this order (each step costs about a microsecond):

1. **the same bytes as the last sample taken**: a repeat (the plant asking again);
2. **size**: more than :data:`MAX_MESSAGE_BYTES` bytes or :data:`MAX_NAMES` names is
   more than any suite message has: refused before it is decoded;
3. **its code**, in an authenticated run (the node has the run's key,
   :mod:`hsv_ros.ros.auth`): a sample without one, or with a wrong one, is dropped
   before anything else looks at it, so a forged sample never counts, never moves a
   stamp and never becomes a conflict; the node warns once per publisher of the topic
   (node, GID) and counts the drops by reason (:attr:`InputChecks.refused`);
4. **decoding and validation** (names, lengths, finiteness): refused when bad;
5. **the stamp** (:meth:`Input.classify`): a stamp off the control period's grid (not
   ``k`` periods) is no sample of the run's and is refused, the first one of a run too;
   a new stamp is taken only if it is at most one control period beyond the last one
   taken (the plant publishes every stamp, in order); a stamp going back, or further
   ahead, is refused and never becomes the last one. The first stamp of a run may be any
   on the grid (a node can join a running plant).
6. **a second, different sample for the stamp taken last** is a *conflict*: somebody
   else publishes on the topic, and the node cannot tell which sample is the plant's,
   controller's or reference's own (a message does not say who sent it,
   :mod:`hsv_ros.ros.graph`). The node stops with a reason that names the topic, the
   stamp and the topic's publishers (exit code 1). So does a forged sample of the
   stamp the plant publishes next (+1 period) that a node took before the plant's
   own came: a plausible stamp, and nothing says it is not the plant's.

A refused sample never reaches the core; the node keeps going on its last good input
and says so in a throttled warning.

A state stamped 0 that goes back is a **new run** when a new plant publishes it (an
endpoint GID of ``hsv_plant_node`` on ``/hsv/state`` that was not there when the run
began) or when the current run did not begin at 0, and, in an authenticated run, the
plant that began the run is gone: the node starts again as if it were new
(:meth:`InputChecks._new_run`), and says so once. Any other stamp going back is refused.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.task import Future

from hsv_ros import signals
from hsv_ros.ros import auth, graph
from hsv_ros.ros.messages import JointStateCodec
from hsv_ros.ros.node_params import EXIT_ABORTED, EXIT_OK, declare_authentication
from hsv_ros.ros.throttle import LOG_THROTTLE, Throttled

#: Largest suite message: /hsv/controller/internals, 27 names, is about 700 bytes.
MAX_MESSAGE_BYTES = 4096
MAX_NAMES = 64
#: Consecutive stamps, each one period after the other, that make a stream ahead of the
#: last one taken the stream to follow (a free run whose node fell behind, a gap).
RESYNC = 3

#: What :meth:`Input.classify` says about a stamp.
NEW, SAME, BACK, AHEAD, OFF = 'new', 'same', 'back', 'ahead', 'off'
#: What :meth:`InputChecks._take` says about a sample (else ``None``: refused, or the node stopped).
TAKEN, REPEAT = 'taken', 'repeat'
#: Why a sample was refused (keys of :attr:`InputChecks.refused`, with :data:`~hsv_ros.ros.auth.UNAUTHENTICATED`
#: and :data:`~hsv_ros.ros.auth.BAD_CODE`); a conflict stops the node and is counted too.
TOO_BIG, MALFORMED, STAMP_BACK, STAMP_AHEAD, CONFLICT = 'too big', 'malformed', 'stamp back', 'stamp ahead', 'conflict'
OFF_GRID = 'off grid'
REASONS = (auth.UNAUTHENTICATED, auth.BAD_CODE, TOO_BIG, MALFORMED, OFF_GRID, STAMP_BACK, STAMP_AHEAD, CONFLICT)


class Input:
    """One input topic of a node: the last sample taken and the rule for the next stamp.

    :param topic: the topic.
    :param what: what it carries, for messages (``state``, ``command``, ...).
    :param convert: ``(t, names, values) -> value`` (a :mod:`hsv_ros.signals` conversion).
    :param period_ns: the control period: the largest step from one stamp to the next.
    """

    def __init__(self, topic: str, what: str, convert: Callable[..., Any], period_ns: int) -> None:
        self.topic = topic
        self.what = what
        self.codec = JointStateCodec()
        self.convert = convert
        self.period_ns = period_ns
        self.reset()

    def reset(self) -> None:
        """Forget the run: the next stamp may be any."""
        self.ns = -1  #: stamp of the last sample taken (-1: none yet)
        self.data = b''  #: its bytes
        self.value: Any = None  #: its converted value
        self.origin: int | None = None  #: first stamp taken in this run
        self._ahead: tuple[int, int] | None = None  # (last refused stamp ahead, how many in a row)

    def classify(self, ns: int) -> str:
        """:data:`NEW`, :data:`SAME` (the stamp taken last), :data:`BACK`, :data:`AHEAD`, or :data:`OFF` (not on
        the control period's grid: no stamp of the run)."""
        if ns % self.period_ns:
            return OFF
        last = self.ns
        if ns == last:
            return SAME
        if ns < last:
            return BACK
        if last < 0 or ns <= last + self.period_ns:
            return NEW
        run = 1 if self._ahead is None or ns != self._ahead[0] + self.period_ns else self._ahead[1] + 1
        self._ahead = (ns, run)
        return NEW if run >= RESYNC else AHEAD

    def take(self, ns: int, data: bytes, value: Any) -> None:
        if self.origin is None:
            self.origin = ns
        self.ns, self.data, self.value = ns, data, value
        self._ahead = None


class InputChecks:
    """Mixin for an ``rclpy`` node: checked inputs, refusals counted, conflicts stop the node.

    Call :meth:`_init_checks` in ``__init__`` after ``Node.__init__``.

    :ivar rejected: samples refused (unauthenticated, too big, malformed, stamp going back or too far ahead).
    :ivar refused: the same by reason (:data:`REASONS`), conflicts included (for /diagnostics).
    :ivar auth: the run's key (:class:`~hsv_ros.ros.auth.Authenticator`), ``None`` in an unauthenticated run.
    :ivar finished: completes (``False``) when the node stopped on a conflict.
    :ivar abort_reason: why it stopped, else ``None``.
    :ivar new_runs: times the node started again for a new run of the plant.
    """

    rejected: int = 0

    def _init_checks(self, watched: tuple[str, ...], on_change: graph.Change | None = None) -> None:
        """:param watched: topics whose publishers to watch (:class:`~hsv_ros.ros.graph.GraphWatch`)."""
        self.rejected = 0
        self.refused = dict.fromkeys(REASONS, 0)
        self.auth = declare_authentication(self)  # type: ignore[arg-type]
        self._warnings = Throttled(self.get_logger())  # type: ignore[attr-defined]
        self._named: set[tuple[str, graph.Publisher]] = set()  # publishers named in a warning about codes
        self._looked_at: dict[str, float] = {}  # topic: when its publishers were last looked at for that
        self.new_runs = 0
        self.finished = Future()  # completes when the process may end
        self.over = False  # the run is over for this node: it takes no more input (finished may follow later)
        self.abort_reason: str | None = None
        self.graph = graph.GraphWatch(self, watched, on_change)  # type: ignore[arg-type]
        self._run_plants: set[str] = set()  # GIDs of the plant's state publishers when the run began

    def _reject(self, why: str, reason: str = MALFORMED) -> None:
        self.rejected += 1
        self.refused[reason] += 1
        self._warnings.warning(reason, f'{why}; ignored')

    def _codec(self, topic: str, names: tuple[str, ...]) -> JointStateCodec:
        """The codec of what this node publishes on ``topic``: signed in an authenticated run."""
        return JointStateCodec(names, None if self.auth is None else self.auth.signer(topic))

    def _authentic(self, topic: str, data: bytes, what: str) -> bool:
        """Whether a sample of ``topic`` may count: always without a key, else only with its right code."""
        if self.auth is None:
            return True
        reason = self.auth.check(topic, data)
        if reason is None:
            return True
        self._drop(topic, what, reason)
        return False

    def _drop(self, topic: str, what: str, reason: str) -> None:
        """Count a sample without the run's code and warn once per publisher of the topic (:meth:`_suspect`)."""
        self.rejected += 1
        self.refused[reason] += 1
        self._suspect(topic, what, f'{reason}: not from a node of this run')

    def _suspect(self, topic: str, what: str, why: str) -> None:
        """Warn once per publisher of ``topic`` (node, GID) that a dropped sample may come from it.

        A message does not say who sent it (:mod:`hsv_ros.ros.graph`), so the warning names the
        topic's publishers not named before; the graph is looked at once a second at most.
        """
        now = time.monotonic()
        if now - self._looked_at.get(topic, -LOG_THROTTLE) < LOG_THROTTLE:
            return
        self._looked_at[topic] = now
        new = [p for p in graph.publishers(self, topic) if (topic, p) not in self._named]  # type: ignore[arg-type]
        if not new:
            return
        self._named.update((topic, p) for p in new)
        self.get_logger().warning(  # type: ignore[attr-defined]
            f'dropped a {what} on {topic} ({why}); it comes from one of {", ".join(str(p) for p in new)}')

    def _checked(self, codec: JointStateCodec, data: bytes, convert: Callable[..., Any],
                 what: str, topic: str) -> tuple[int, Any] | None:
        """``(stamp_ns, convert(t, names, values))`` of a serialized sample, or ``None`` once rejected."""
        if len(data) > MAX_MESSAGE_BYTES:
            self._reject(f'bad {what}: {len(data)} bytes, more than a suite message has ({MAX_MESSAGE_BYTES})',
                         TOO_BIG)
            return None
        made = None
        if self.auth is not None:
            signer = self.auth.signer(topic)
            made = signer.made(data)  # a node of this process made it: neither its code nor its bytes need a look
            if made is None and not self._authentic(topic, data, what):
                return None
        try:
            ns, names, values = made or codec.decode(data)
            if len(names) > MAX_NAMES:
                raise ValueError(f'{len(names)} names, more than a suite message has ({MAX_NAMES})')
            return ns, convert(ns * 1e-9, names, values)
        except ValueError as exc:  # SignalError included
            self._reject(f'bad {what} on {topic}: {exc}')
            self._suspect(topic, what, MALFORMED)
            return None

    def _take(self, inp: Input, data: bytes) -> str | None:
        """Check one sample of ``inp``: :data:`TAKEN` (now ``inp``'s last), :data:`REPEAT`, or ``None``."""
        if self.over:
            return None
        if data == inp.data:
            return REPEAT
        checked = self._checked(inp.codec, data, inp.convert, inp.what, inp.topic)
        if checked is None:
            return None
        ns, value = checked
        kind = inp.classify(ns)
        if kind is NEW:
            if inp.origin is None and inp.topic in (signals.TOPIC_STATE, signals.TOPIC_NAVIGATION):
                self._begin_run(ns)
            inp.take(ns, data, value)
            return TAKEN
        if kind is OFF:
            self._reject(f'{inp.what} stamp {ns} ns is off the {inp.period_ns} ns grid of the run', OFF_GRID)
            return None
        if kind is SAME:
            if value == inp.value:
                return REPEAT
            self._conflict(inp.topic, ns)
            return None
        if kind is BACK:
            if ns == 0 and self._is_new_run(inp):
                self._new_run()
                return self._take(inp, data)
            self._reject(f'{inp.what} stamp {ns} ns goes back (last {inp.ns} ns)', STAMP_BACK)
            return None
        self._reject(f'{inp.what} stamp {ns} ns is ahead of what can have been published '
                     f'(last {inp.ns} ns, period {inp.period_ns} ns)', STAMP_AHEAD)
        return None

    def _conflict(self, topic: str, ns: int) -> None:
        """Stop on two different samples of one stamp, naming topic, stamp and publishers."""
        self.refused[CONFLICT] += 1
        self._abort(f'conflict on {topic} at stamp {ns} ns: a second, different message for a stamp '
                    f'already taken; publishers: {graph.describe(self, topic)}')  # type: ignore[arg-type]

    def _abort(self, reason: str) -> None:
        """Stop the node with ``reason``: it answers nothing more, and exits with code 1."""
        if self.over:
            return
        self.over = True
        self.abort_reason = reason
        self.get_logger().error(f'run aborted: {reason}')  # type: ignore[attr-defined]
        self.finished.set_result(False)

    def exit_code(self) -> int:
        """Process exit code: 0, or 1 when the node stopped on a fault."""
        return EXIT_ABORTED if self.abort_reason else EXIT_OK

    # -- runs of the plant ----------------------------------------------------

    def _plant_gids(self) -> set[str]:
        """GIDs of the state publishers that are, or may be (node name not known yet), the plant's."""
        return {p.gid for p in graph.publishers(self, signals.TOPIC_STATE)  # type: ignore[arg-type]
                if graph.is_expected(signals.TOPIC_STATE, p) or graph.unresolved(p)}

    def _begin_run(self, ns: int) -> None:
        self._run_plants = self._plant_gids()
        if ns != 0:
            self.get_logger().warning(  # type: ignore[attr-defined]
                f'first state at t={ns * 1e-9:.3f} s, not 0: joined a running plant')

    def _is_new_run(self, inp: Input) -> bool:
        """A stamp 0 going back starts a new run: from a plant not there when this run began,
        or after a run that did not begin at 0.

        In an authenticated run the sample is the run's own (its code is right), so it may be
        a copy of this run's first state, sent again by another process under the plant's
        name: a new run then also needs every state publisher of the run's beginning gone
        (the old plant ended; a plant asks again until the graph shows it).
        """
        plants = self._plant_gids()
        if self.auth is not None and plants & self._run_plants:
            return False
        return inp.origin != 0 or bool(plants - self._run_plants)

    def _new_run(self) -> None:
        """Start again as new: reset every input and the core (the node's :meth:`_reset`)."""
        self.new_runs += 1
        self.get_logger().info('state stamp back to 0 from a new plant run: starting again')  # type: ignore[attr-defined]
        self._reset()

    def _reset(self) -> None:
        raise NotImplementedError


__all__ = ['AHEAD', 'BACK', 'CONFLICT', 'LOG_THROTTLE', 'MALFORMED', 'MAX_MESSAGE_BYTES', 'MAX_NAMES', 'NEW', 'OFF',
           'OFF_GRID', 'REASONS', 'REPEAT', 'SAME', 'STAMP_AHEAD', 'STAMP_BACK', 'TAKEN', 'TOO_BIG', 'Input',
           'InputChecks']
