"""Direct CDR encoding of the batch runner's high-rate messages.

The batch runner writes tens of thousands of ``JointState``, ``Odometry`` and ``TwistStamped``
messages per simulated minute; building rclpy message objects and serializing them costs about
35 us each, more than the physics. These encoders write the same bytes (little-endian CDR with
the ROS 2 encapsulation header) directly, with zeroed alignment padding: rclpy leaves padding
bytes uninitialised, so only these encoders make batch bags reproducible bit for bit. The tests
decode every encoder's output with rclpy and compare it with the message the nodes build.
"""

from __future__ import annotations

import math
import struct
from typing import Sequence

_HEADER = b"\x00\x01\x00\x00"  # CDR_LE encapsulation, options 0
_ZERO_COV = bytes(36 * 8)


class _Encoder:
    """Appends CDR primitives with alignment relative to the end of the encapsulation header."""

    __slots__ = ("parts", "size")

    def __init__(self) -> None:
        self.parts: list[bytes] = [_HEADER]
        self.size = 0

    def _align(self, n: int) -> None:
        pad = -self.size % n
        if pad:
            self.parts.append(bytes(pad))
            self.size += pad

    def raw(self, data: bytes, align: int) -> None:
        self._align(align)
        self.parts.append(data)
        self.size += len(data)

    def string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self.raw(struct.pack("<I", len(data)), 4)
        self.parts.append(data)
        self.size += len(data)

    def header(self, t_ns: int, frame_id: str) -> None:
        self.raw(struct.pack("<iI", t_ns // 1_000_000_000, t_ns % 1_000_000_000), 4)
        self.string(frame_id)

    def doubles(self, values: Sequence[float]) -> None:
        self.raw(struct.pack(f"<{len(values)}d", *values), 8)

    def double_sequence(self, values: Sequence[float]) -> None:
        self.raw(struct.pack("<I", len(values)), 4)
        if values:
            self.doubles(values)

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def path(t_ns: int, points: Sequence[Sequence[float]], frame_id: str) -> bytes:
    """``nav_msgs/Path`` of (x, y) or (x, y, theta) points, as :func:`messages.path` builds it."""
    enc = _Encoder()
    enc.header(t_ns, frame_id)
    enc.raw(struct.pack("<I", len(points)), 4)
    for point in points:
        enc.header(t_ns, frame_id)
        half = (point[2] if len(point) > 2 else 0.0) / 2.0
        enc.doubles((point[0], point[1], 0.0, 0.0, 0.0, math.sin(half), math.cos(half)))
    return enc.bytes()


def diagnostics(t_ns: int, statuses: Sequence[tuple[str, int, str, dict[str, object]]]) -> bytes:
    """``diagnostic_msgs/DiagnosticArray``, as :func:`messages.diagnostics` builds it."""
    enc = _Encoder()
    enc.header(t_ns, "")
    enc.raw(struct.pack("<I", len(statuses)), 4)
    for name, level, message, values in statuses:
        enc.raw(bytes([level]), 1)
        enc.string(name)
        enc.string(message)
        enc.string("")
        enc.raw(struct.pack("<I", len(values)), 4)
        for key, value in values.items():
            enc.string(key)
            enc.string(str(value))
    return enc.bytes()


def joint_state(t_ns: int, names: Sequence[str], position: Sequence[float] = (),
                velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
    """``sensor_msgs/JointState`` with an empty frame id."""
    enc = _Encoder()
    enc.header(t_ns, "")
    enc.raw(struct.pack("<I", len(names)), 4)
    for name in names:
        enc.string(name)
    enc.double_sequence(position)
    enc.double_sequence(velocity)
    enc.double_sequence(effort)
    return enc.bytes()


def odometry(t_ns: int, pose: Sequence[float], v: float, omega: float,
             frame_id: str, child_frame_id: str) -> bytes:
    """Planar ``nav_msgs/Odometry`` (zero covariances), as :func:`messages.odometry` builds it."""
    enc = _Encoder()
    enc.header(t_ns, frame_id)
    enc.string(child_frame_id)
    half = pose[2] / 2.0
    enc.doubles((pose[0], pose[1], 0.0, 0.0, 0.0, math.sin(half), math.cos(half)))
    enc.raw(_ZERO_COV, 8)
    enc.doubles((v, 0.0, 0.0, 0.0, 0.0, omega))
    enc.raw(_ZERO_COV, 8)
    return enc.bytes()


def twist_stamped(t_ns: int, v: float, omega: float, frame_id: str) -> bytes:
    """Planar ``geometry_msgs/TwistStamped``."""
    enc = _Encoder()
    enc.header(t_ns, frame_id)
    enc.doubles((v, 0.0, 0.0, 0.0, 0.0, omega))
    return enc.bytes()
