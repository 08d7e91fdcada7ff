"""QoS profiles, named for what they carry, and the choice of profile for every topic.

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

from excavator_common import topics

LINK_QOS_MODES = ("reliable", "wireless")
LATCHED_STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


class LinkQosError(ValueError):
    """``EXCAVATOR_LINK_QOS`` names no known mode."""


def link_qos_mode() -> str:
    """The QoS mode of the streams, from ``EXCAVATOR_LINK_QOS`` (checked when a node starts)."""
    mode = os.environ.get("EXCAVATOR_LINK_QOS", "reliable")
    if mode not in LINK_QOS_MODES:
        raise LinkQosError(f"EXCAVATOR_LINK_QOS must be one of {list(LINK_QOS_MODES)}, got {mode!r}")
    return mode


def stream() -> QoSProfile:
    """Sensor samples and commands."""
    if link_qos_mode() == "wireless":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def for_topic(topic: str) -> QoSProfile:
    """The profile the stack uses on ``topic``: latched for state that late joiners need."""
    return LATCHED_STATE if topic in topics.LATCHED_TOPICS else stream()
