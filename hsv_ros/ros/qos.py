"""QoS profiles of the hsv topics."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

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
SETPOINT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The second setpoint subscription: matches VOLATILE publishers (``ros2 topic pub``), which
#: a TRANSIENT_LOCAL subscription never does; a VOLATILE one gets no kept sample.
SETPOINT_VOLATILE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                               reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: /clock as the plant publishes it, as deep as the rest so that a recording holds every tick
#: (rclpy's sim-time subscription is BEST_EFFORT depth 1 and matches it too).
CLOCK = RELIABLE

#: The latest sample only (what the plant keeps of the reference for its outcome line).
LATEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
