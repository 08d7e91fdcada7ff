"""QoS profiles, named for what they carry.

On the local host everything is reliable: the network emulator is the only place where
packets are lost, so a recording tells exactly what the network model did. With reliable
KEEP_LAST, a writer drops the oldest unacknowledged sample when its history is full, so the
depth bounds how long a busy reader (the recorder) may stall without losing anything: the
depths below give a 100 Hz stream several seconds.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SENSOR_STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
COMMAND_STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
LATCHED_STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
