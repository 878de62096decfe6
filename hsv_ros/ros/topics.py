"""The topics of the suite, each defined once: name, message type, QoS and signal names (DESIGN.md).

Every node, runner, recorder, replay, benchmark and test takes a topic from
:data:`TOPICS` (or the constants below); the names of topics and signals come from
the core's :mod:`hsv_ros.signals`, this module adds what only ROS needs. docs/interface.md is the
contract a node of another make keeps, written from this module (and :mod:`hsv_ros.ros.auth`).
"""
from __future__ import annotations

from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hsv_ros import signals

#: History of every sample stream (/clock included), writers and readers alike. In lock-step
#: the plant waits for the controller only, so a recorder may fall behind the run; a RELIABLE
#: writer drops a sample a slow reader has not acknowledged once ``DEPTH`` newer ones are
#: queued. 10000 samples are 3.7 s of a three-process lock-step run (0.37 ms a period),
#: 100 s of a free run, for about 5 MB more per process (measured). KEEP_ALL is no way out:
#: with Fast DDS a full writer history makes ``publish`` block 100 ms and then fail.
DEPTH = 10000

#: Lock-step and recording: every sample matters.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: Setpoints: the latest one counts, and a late joiner should see it (what a suite publisher offers).
SETPOINT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The second setpoint subscription: matches VOLATILE publishers (``ros2 topic pub``), which
#: a TRANSIENT_LOCAL subscription never does; a VOLATILE one gets no kept sample.
SETPOINT_VOLATILE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                               reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: /clock as the plant publishes it, as deep as the rest so that a recording holds every tick
#: (rclpy's sim-time subscription is BEST_EFFORT depth 1 and matches it too).
CLOCK_QOS = RELIABLE

#: What the recorder subscribes with: every sample of a lock-step run must arrive.
RECORDING = RELIABLE

#: What a SIL run's collector subscribes with: it keeps up even when a free run bursts.
COLLECTING = RELIABLE

#: What an observer that must never hold the run back subscribes with (the Foxglove bridge): a
#: RELIABLE writer does not wait for a BEST_EFFORT reader, and never resends to it.
OBSERVING = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)

#: /diagnostics, as ``diagnostic_updater`` publishes it (RELIABLE, VOLATILE), a little deeper.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                             reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: The latest sample only (what the plant keeps of the reference for its outcome line).
LATEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

JOINT_STATE = 'sensor_msgs/msg/JointState'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
STRING_TYPE = 'std_msgs/msg/String'
DIAGNOSTIC_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
PARAMETER_EVENT_TYPE = 'rcl_interfaces/msg/ParameterEvent'


@dataclass(frozen=True)
class Topic:
    """One topic of the interface contract.

    :ivar qos: what its publisher offers (and its subscribers in the suite ask for).
    :ivar signals: names of the values a JointState topic carries, in publication order
        (empty for ``/clock``, and for the internals, whose names the controller declares).
    """

    name: str
    type_name: str
    qos: QoSProfile
    signals: tuple[str, ...] = ()


CLOCK = Topic(signals.TOPIC_CLOCK, CLOCK_TYPE, CLOCK_QOS)
#: Faults the plant was told at run time, each with the stamp from which it acts (one line of
#: ``name:=value`` pairs, :mod:`hsv_ros.environment`); every one is kept for a late joiner.
FAULTS = Topic('/hsv/faults', STRING_TYPE, QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                                      reliability=ReliabilityPolicy.RELIABLE,
                                                      durability=DurabilityPolicy.TRANSIENT_LOCAL))
STATE = Topic(signals.TOPIC_STATE, JOINT_STATE, RELIABLE, signals.STATE)
#: The truth behind ``/hsv/state`` when the plant's sensor model is on (:mod:`hsv_ros.sensors`); not
#: published otherwise.
STATE_TRUE = Topic(signals.TOPIC_STATE_TRUE, JOINT_STATE, RELIABLE, signals.STATE)
#: The navigation node's estimate at the stamp of the state it filtered, with its diagnostics
#: (:mod:`hsv_ros.navigation`): published only when ``navigation`` is not ``none``; then reference and
#: controller read it instead of ``/hsv/state`` (its first nine signals are ``/hsv/state``'s).
NAVIGATION = Topic(signals.TOPIC_NAVIGATION, JOINT_STATE, RELIABLE, signals.NAVIGATION)
REFERENCE = Topic(signals.TOPIC_REFERENCE, JOINT_STATE, RELIABLE, signals.REFERENCE)
COMMAND = Topic(signals.TOPIC_COMMAND, JOINT_STATE, RELIABLE, signals.COMMAND)
#: Its signal names are the controller's (:attr:`hsv_ros.control.base.Controller.INTERNALS`).
INTERNALS = Topic(signals.TOPIC_INTERNALS, JOINT_STATE, RELIABLE)
SETPOINT = Topic(signals.TOPIC_SETPOINT, JOINT_STATE, SETPOINT_QOS, signals.SETPOINT)
#: Every accepted run-time parameter change of a suite node, as data
#: (:mod:`hsv_ros.ros.parameter_changes`): ``stamp`` is the simulation time from which it
#: acts, ``node`` the node, ``changed_parameters`` the new values. Not periodic: one
#: message per change, from any of the three suite nodes.
PARAMETER_CHANGES = Topic('/hsv/parameter_changes', PARAMETER_EVENT_TYPE, RELIABLE)

#: Every node's health once a second (:mod:`hsv_ros.ros.diagnostics`); stamped on the node's clock,
#: not in the control period: not a signal topic.
DIAGNOSTICS = Topic('/diagnostics', DIAGNOSTIC_TYPE, DIAGNOSTICS_QOS)

#: Every topic by name, in the publication order within one control period (DESIGN.md "Stepping"),
#: then the non-periodic ones; what the recorder records and the Foxglove bridge serves by default.
TOPICS: dict[str, Topic] = {t.name: t for t in (CLOCK, STATE, STATE_TRUE, NAVIGATION, REFERENCE, COMMAND, INTERNALS,
                                                SETPOINT, PARAMETER_CHANGES, DIAGNOSTICS, FAULTS)}

#: Topics that carry no sample per period (events; /hsv/faults messages have no stamp).
EVENTS = frozenset({SETPOINT.name, FAULTS.name, PARAMETER_CHANGES.name, DIAGNOSTICS.name})
#: Periodic topics a run may lack: the truth is published only when the plant's sensor model is on, the
#: estimate only with the navigation node, and a controller's internals are its own business (one of another
#: make need not publish any: docs/interface.md).
OPTIONAL = frozenset({STATE_TRUE.name, NAVIGATION.name, INTERNALS.name})

#: The recorder's word to the plant that it has matched the suite's publishers of every topic it
#: records (:func:`hsv_ros.ros.graph.announcement`): not a sample stream, so neither recorded nor
#: replayed (not in :data:`TOPICS`); kept for a plant that starts later, the latest word only.
READY = Topic('/hsv/recorder/ready', STRING_TYPE, SETPOINT_QOS)
#: What the plant reads READY with: the history of a keyless topic is one queue for all its writers, so at
#: depth 1 a later word of anybody's (garbage, or forged) would replace the recorder's before it is read.
READY_READER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
