"""Who publishes the suite's topics: the ROS graph watched by node name and endpoint GID.

DDS security is not available with these wheels (ROS2_NOTES.md), so any process on
the domain can publish on a suite topic, and a message carries nothing that says
who sent it: rclpy 7.1.6 (Jazzy) gives a two-argument callback a ``MessageInfo`` of
``source_timestamp``, ``received_timestamp``, ``publication_sequence_number`` and
``reception_sequence_number`` only, with the ``SingleThreadedExecutor``; its
``EventsExecutor`` cannot call one at all (``SystemError: null argument to internal
routine``). ``publisher_gid`` came with rclpy 9.1 (Kilted). So a node cannot take a
sample from one endpoint and ignore another's (``tests/test_faults.py``,
``test_rclpy_says_not_who_sent_a_message``); in an authenticated run the samples say
it themselves, with a code only the run's nodes can make (:mod:`hsv_ros.ros.auth`).
What the graph does say, every node can check: each suite topic has one publishing node
by name (:data:`EXPECTED_PUBLISHER`), and its publishers' endpoint GIDs change only when
a node restarts.

:class:`GraphWatch` polls ``get_publishers_info_by_topic`` on a steady-clock timer
(about 80 us a topic, off the message path): it warns once about every other
publisher of a watched topic (node, GID, type) and tells its owner when the
expected node's publishers change (a peer gone, or a new one: a restart).

:func:`suite_matches` says whether a subscription has matched the suite's publishers
of its topic (the recorder's word to the plant, :func:`announcement`, on
:data:`~hsv_ros.ros.topics.READY`): only a subscriber knows what it has matched. The same word
says, at the end of a lock-step run, that the recorder holds every stamp of it (``held``): the plant
waits for that before it exits, so that its writers are there to send again what the recorder's
middleware dropped.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Protocol

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy

from hsv_ros import signals
from hsv_ros.parameters import CONTROLLER, NAVIGATION, PLANT, REFERENCE
from hsv_ros.ros.spin import quiet_after_shutdown
from hsv_ros.ros.topics import FAULTS, PARAMETER_CHANGES, TOPICS

#: The one node that publishes each suite topic (``/hsv/setpoint`` is anybody's: an operator's).
EXPECTED_PUBLISHER = {
    signals.TOPIC_CLOCK: PLANT,
    signals.TOPIC_STATE: PLANT,
    signals.TOPIC_STATE_TRUE: PLANT,  # only with a sensor model on (topics.OPTIONAL)
    signals.TOPIC_NAVIGATION: NAVIGATION,  # only with the navigation filter on (topics.OPTIONAL)
    signals.TOPIC_REFERENCE: REFERENCE,
    signals.TOPIC_COMMAND: CONTROLLER,
    signals.TOPIC_INTERNALS: CONTROLLER,
}
#: Topics every suite node publishes on its own account (its parameter changes): any of them, nobody else; and
#: the plant's word on the faults it injected.
SUITE_PUBLISHERS = {PARAMETER_CHANGES.name: (PLANT, NAVIGATION, REFERENCE, CONTROLLER), FAULTS.name: (PLANT,)}
WATCH_PERIOD = 0.25  #: s between two looks at the graph (steady clock)
#: What the graph says before it knows an endpoint's node (its name travels separately).
UNKNOWN = '_NODE_NAME_UNKNOWN_'
UNRESOLVED_LOOKS = 8  #: looks at the graph after which a nameless publisher is reported anyway


@dataclass(frozen=True)
class Publisher:
    """One publisher endpoint of a topic, as the graph shows it."""

    node: str  #: fully qualified node name
    gid: str  #: endpoint GID, hex
    type_name: str

    def __str__(self) -> str:
        return f'{self.node} (gid {self.gid}, {self.type_name})'


def publishers(node: Node, topic: str) -> list[Publisher]:
    """The publishers of ``topic`` the graph of ``node`` knows of."""
    out = []
    for info in node.get_publishers_info_by_topic(topic):
        ns = info.node_namespace.rstrip('/')
        out.append(Publisher(f'{ns}/{info.node_name}', bytes(info.endpoint_gid).hex(), info.topic_type))
    return out


def unresolved(pub: Publisher) -> bool:
    """The graph knows the endpoint but not yet its node."""
    return pub.node.endswith(UNKNOWN)


def is_expected(topic: str, pub: Publisher) -> bool:
    """``pub`` is the suite's own publisher of ``topic``: the expected node name, the topic's type."""
    want = EXPECTED_PUBLISHER.get(topic)
    right_type = topic in TOPICS and pub.type_name == TOPICS[topic].type_name
    name = pub.node.rsplit('/', 1)[-1]
    if topic in SUITE_PUBLISHERS:
        return right_type and name in SUITE_PUBLISHERS[topic]
    return right_type and (want is None or name == want)


def has_expected(node: Node, topic: str) -> bool:
    """The graph shows the suite's own publisher of ``topic``."""
    return any(is_expected(topic, p) for p in publishers(node, topic))


def describe(node: Node, topic: str) -> str:
    """The publishers of ``topic`` in one line (for a reason or a warning)."""
    pubs = publishers(node, topic)
    return ', '.join(str(p) + ('' if is_expected(topic, p) else ' [foreign]') for p in pubs) or 'none known'


Change = Callable[[str, set[str], set[str]], None]


class GraphWatch:
    """Watch the publishers of ``topics`` from ``node``.

    :param on_change: called ``(topic, gone, new)`` with GID sets when the expected
        node's publishers of a topic change after they were first seen.
    :param on_look: called ``(topic, publishers)`` at every look.
    :ivar foreign: every other publisher seen, per topic (each reported once).
    :ivar expected: GIDs of the expected node's publishers in force, per topic.
    """

    def __init__(self, node: Node, topics: Iterable[str], on_change: Change | None = None,
                 on_look: Callable[[str, list[Publisher]], None] | None = None) -> None:
        self.node = node
        self.topics = tuple(topics)
        self.on_change = on_change
        self.on_look = on_look
        self.foreign: dict[str, set[Publisher]] = {t: set() for t in self.topics}
        self.expected: dict[str, set[str]] = {}
        self._nameless: dict[Publisher, int] = {}  # looks for which a publisher had no node name
        self._timer = node.create_timer(WATCH_PERIOD, quiet_after_shutdown(node.context, self.check),
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def check(self) -> None:
        """Look at the graph once: warn about new foreign publishers, report changes of the expected ones."""
        for topic in self.topics:
            pubs = publishers(self.node, topic)
            if self.on_look is not None:
                self.on_look(topic, pubs)
            for pub in pubs:
                if unresolved(pub):
                    self._nameless[pub] = looks = self._nameless.get(pub, 0) + 1
                    if looks < UNRESOLVED_LOOKS:
                        continue
                if not is_expected(topic, pub) and pub not in self.foreign[topic]:
                    self.foreign[topic].add(pub)
                    want = EXPECTED_PUBLISHER.get(topic, 'a suite node')
                    self.node.get_logger().warning(
                        f'foreign publisher on {topic}: {pub}; only {want} '
                        f'({TOPICS[topic].type_name if topic in TOPICS else "?"}) should publish it')
            gids = {p.gid for p in pubs if is_expected(topic, p)}
            before = self.expected.get(topic)
            if before is None:
                if gids:
                    self.expected[topic] = gids
                continue
            if gids != before:
                self.expected[topic] = gids
                if self.on_change is not None:
                    self.on_change(topic, before - gids, gids - before)

    def destroy(self) -> None:
        self.node.destroy_timer(self._timer)


class Matching(Protocol):
    """What :func:`suite_matches` asks of a subscription (rclpy's, :class:`~hsv_ros.ros.take.GidSubscription`)."""

    @property
    def topic_name(self) -> str: ...

    def get_publisher_count(self) -> int: ...


def suite_matches(node: Node, subscription: Matching) -> set[str] | None:
    """GIDs of the expected node's publishers of the subscription's topic, once it has matched them, else ``None``.

    A subscription's match count says how many publishers it has matched, not which:
    it has matched the suite's own when the graph shows the expected node publishing
    the topic and the count reaches every publisher the graph shows that can match it
    (the topic's type, RELIABLE), whatever other publishers there are.
    """
    topic = subscription.topic_name
    want, type_name = EXPECTED_PUBLISHER[topic], TOPICS[topic].type_name
    infos = [i for i in node.get_publishers_info_by_topic(topic)
             if i.topic_type == type_name and i.qos_profile.reliability == ReliabilityPolicy.RELIABLE]
    gids = {bytes(i.endpoint_gid).hex() for i in infos if i.node_name == want}
    return gids if gids and subscription.get_publisher_count() >= len(infos) else None


#: The head of the line of the recorder's word once it holds every stamp of a lock-step run: ``held <steps>``.
HELD = 'held'


def announcement(matches: dict[str, set[str]], held: int | None = None) -> str:
    """The text of a word on :data:`~hsv_ros.ros.topics.READY`: one line ``<topic> <gid> ...`` per topic, then
    ``held <steps>`` once the recorder holds every stamp of a run of ``held`` steps on every periodic topic."""
    lines = [f'{topic} {" ".join(sorted(gids))}' for topic, gids in sorted(matches.items())]
    return '\n'.join(lines + ([f'{HELD} {held}'] if held is not None else []))


def announced(text: str) -> tuple[dict[str, set[str]], int | None]:
    """The matches an :func:`announcement` says, and the steps it says it holds (``None``: not said).

    :raises ValueError: not one: a line without GIDs, a topic of no suite publisher, a GID not hex, a held line
        that is not one positive count.
    """
    matches, held = {}, None
    for line in text.splitlines():
        topic, *gids = line.split() or ['']
        if topic == HELD:
            if len(gids) != 1 or not (gids[0].isascii() and gids[0].isdigit()) or not 0 < int(gids[0]) < 1 << 63:
                raise ValueError(f'{line[:80]!r} is not "{HELD} <steps>"')
            held = int(gids[0])
            continue
        if topic not in EXPECTED_PUBLISHER or not gids or not all(_is_hex(gid) for gid in gids):
            raise ValueError(f'{line[:80]!r} is not "<suite topic> <hex gid> ..."')
        matches[topic] = set(gids)
    return matches, held


def _is_hex(text: str) -> bool:
    try:
        return bool(bytes.fromhex(text))
    except ValueError:
        return False


__all__ = ['EXPECTED_PUBLISHER', 'HELD', 'SUITE_PUBLISHERS', 'UNKNOWN', 'WATCH_PERIOD', 'GraphWatch', 'Matching',
           'Publisher', 'announced', 'announcement', 'describe', 'has_expected', 'is_expected', 'publishers',
           'suite_matches', 'unresolved']
