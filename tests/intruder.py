"""An intruder for fault tests: a real rclpy node on the suite's domain that publishes on suite topics.

It is what any other process on the domain could be: a node named ``intruder`` that
builds its messages with rclpy (message objects, its own publishers), watches a
suite topic and strikes when a chosen stamp goes by.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from hsv_ros import signals

NAME = 'intruder'


class Intruder:
    """When ``trigger`` carries stamp ``at_ns``, publish ``values`` (named ``names``) on ``topic``.

    :param stamp_ns: stamp of the forged message (default ``at_ns``).
    :param msg: a ready message to publish instead (any type: ``msg_type`` is its class).
    :param action: called instead of publishing (to kill or restart a node, say).
    :ivar sent: how many times it struck.
    """

    def __init__(self, context: Any, *, topic: str, at_ns: int, names: Sequence[str] = (),
                 values: Sequence[float] = (), stamp_ns: int | None = None, trigger: str = signals.TOPIC_STATE,
                 msg: Any = None, action: Callable[[], None] | None = None) -> None:
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from hsv_ros.ros import topics
        from hsv_ros.ros.messages import joint_state

        self.node = Node(NAME, context=context)
        self.sent = 0
        self._at_ns = at_ns
        self._action = action
        self._msg = msg if msg is not None else joint_state(at_ns if stamp_ns is None else stamp_ns, names, values)
        self._pub = self.node.create_publisher(type(self._msg), topic, topics.RELIABLE) if action is None else None
        self.node.create_subscription(JointState, trigger, self._on_trigger, topics.RELIABLE)

    def _on_trigger(self, msg: Any) -> None:
        from hsv_ros.ros.messages import stamp_ns

        if self.sent or stamp_ns(msg.header.stamp) != self._at_ns:
            return
        self.sent += 1
        if self._action is not None:
            self._action()
        else:
            assert self._pub is not None
            self._pub.publish(self._msg)


def factory(made: list[Intruder], **kwargs: Any) -> Callable[[Any], Any]:
    """``(context) -> Node`` for ``hsv_sil.inproc.run_inproc``'s ``extra_nodes``; the intruder lands in ``made``."""
    def make(context: Any) -> Any:
        made.append(Intruder(context, **kwargs))
        return made[-1].node
    return make
