"""QoS profiles, named for what they carry.

``EXCAVATOR_LINK_QOS=reliable`` (the default, for one host): everything is reliable, so the
network emulator is the only place where packets are lost and a recording tells exactly what
the network model did. With reliable KEEP_LAST, a writer drops the oldest unacknowledged sample
when its history is full, so the depth bounds how long a busy reader (the recorder) may stall
without losing anything: the depths below give a 100 Hz stream several seconds.

``EXCAVATOR_LINK_QOS=wireless`` (sides on different hosts over a radio link): the sensor and
command streams are best-effort with shallow queues, since a reliable stream over a lossy link
stalls behind retransmissions of samples that are stale by the time they arrive; the control
loops already tolerate loss (event-driven controller, machine watchdog). Latched state (missions,
goals, the planned path) stays reliable: rare messages that must arrive.
"""

from __future__ import annotations

import os

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LINK_QOS_MODES = ("reliable", "wireless")
LINK_QOS = os.environ.get("EXCAVATOR_LINK_QOS", "reliable")
if LINK_QOS not in LINK_QOS_MODES:
    raise ValueError(f"EXCAVATOR_LINK_QOS must be one of {list(LINK_QOS_MODES)}, got {LINK_QOS!r}")


def _stream() -> QoSProfile:
    if LINK_QOS == "wireless":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


SENSOR_STREAM = _stream()
COMMAND_STREAM = _stream()
LATCHED_STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
