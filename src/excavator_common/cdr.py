"""Direct little-endian CDR for the stack's high-rate messages, byte for byte as rosbags.

rosbags builds a message object per nested field, sizes it and then packs it (10-20 us a message
here), and builds them again when it reads; the samples, commands, statuses and transforms the
stack sends a hundred times a second are packed here instead, field by field into one buffer,
with the alignment and zeroed padding of rosbags' serializer, so the bytes are the same (asserted
against rosbags in the tests); the fixed-layout ones (odometry, twists, joint states, transforms)
into a template of their layout, where only the stamps and doubles are packed per message.
:class:`CdrReader` reads well-formed little-endian messages of the same types with rosbags'
checks (string lengths and terminators, sequence bounds); anything it does not read (big-endian,
truncated, a bad string) raises :class:`Unreadable`, and the caller hands the bytes to rosbags,
which decides, so a message decodes here exactly as it would there.
Other types go through rosbags.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from functools import lru_cache

from excavator_common.values import NS

_ENCAPSULATION = b"\x00\x01\x00\x00"          # CDR little-endian, no options
_ZEROS = bytes(8)
_U32 = struct.Struct("<I")
_I8 = struct.Struct("<b")
_STAMP = struct.Struct("<iI")
_COVARIANCE = bytes(36 * 8)                   # 36 zero float64


class Unreadable(Exception):
    """Bytes this reader does not read (the caller decodes them with rosbags, which decides)."""


@lru_cache(maxsize=1024)
def _string(text: str) -> bytes:
    """A string's CDR bytes: uint32 length with the terminating NUL, the UTF-8 bytes, NUL."""
    data = text.encode()
    return _U32.pack(len(data) + 1) + data + b"\x00"


class CdrWriter:
    """Appends CDR fields to a buffer; alignment counts from the end of the encapsulation header."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(_ENCAPSULATION)

    def align(self, size: int) -> None:
        pad = (4 - len(self.buf)) % size
        if pad:
            self.buf += _ZEROS[:pad]

    def stamp(self, t_ns: int) -> None:
        """builtin_interfaces/Time (int32 sec, uint32 nanosec), 4-aligned."""
        self.align(4)
        self.buf += _STAMP.pack(t_ns // NS, t_ns % NS)

    def string(self, text: str) -> None:
        """A string (4-aligned length, then the text and its NUL)."""
        self.align(4)
        self.buf += _string(text)

    def header(self, t_ns: int, frame_id: str) -> None:
        """std_msgs/Header."""
        self.stamp(t_ns)
        self.buf += _string(frame_id)

    def byte(self, value: int) -> None:
        """A ``byte`` field (int8, as rosbags packs it)."""
        self.buf += _I8.pack(value)

    def count(self, n: int) -> None:
        """A sequence's length (uint32)."""
        self.align(4)
        self.buf += _U32.pack(n)

    def doubles(self, values: Sequence[float]) -> None:
        """Consecutive float64 fields (8-aligned)."""
        self.align(8)
        self.buf += struct.pack(f"<{len(values)}d", *values)

    def zero_covariance(self) -> None:
        """A float64[36] of zeros."""
        self.align(8)
        self.buf += _COVARIANCE

    def finish(self) -> bytes:
        """The message's bytes."""
        return bytes(self.buf)


# The fixed-layout types below are packed into a template: the message's bytes for its strings and
# sequence lengths, written once per layout by CdrWriter with zeros where the stamps and doubles go,
# which are then packed in place (about 1-2 us a message instead of 8-12 us field by field).
@lru_cache(maxsize=64)
def _doubles(n: int) -> struct.Struct:
    return struct.Struct(f"<{n}d")


def _header_slot(w: CdrWriter, frame_id: str) -> int:
    """Write a std_msgs/Header with a zero stamp; where the stamp is."""
    w.align(4)
    at = len(w.buf)
    w.header(0, frame_id)
    return at


def _doubles_slot(w: CdrWriter, n: int) -> int:
    """Write ``n`` zero doubles (8-aligned); where they are."""
    w.align(8)
    at = len(w.buf)
    w.doubles((0.0,) * n)
    return at


def _fill(template: bytes, stamps: Sequence[tuple[int, int]], doubles: Sequence[tuple[int, Sequence[float]]]) -> bytes:
    """``template`` with the stamps [ns] and doubles packed at their offsets."""
    buf = bytearray(template)
    for at, t_ns in stamps:
        _STAMP.pack_into(buf, at, t_ns // NS, t_ns % NS)
    for at, values in doubles:
        if len(values):
            _doubles(len(values)).pack_into(buf, at, *values)
    return bytes(buf)


@lru_cache(maxsize=256)
def _odometry_layout(frame_id: str, child_frame_id: str) -> tuple[bytes, int, int, int]:
    w = CdrWriter()
    stamp = _header_slot(w, frame_id)
    w.string(child_frame_id)
    pose = _doubles_slot(w, 7)
    w.zero_covariance()
    twist = _doubles_slot(w, 6)
    w.zero_covariance()
    return w.finish(), stamp, pose, twist


def odometry(t_ns: int, frame_id: str, child_frame_id: str, pose: Sequence[float], twist: Sequence[float]) -> bytes:
    """nav_msgs/Odometry: ``pose`` (x, y, z, qx, qy, qz, qw), ``twist`` (vx, vy, vz, wx, wy, wz),
    zero covariances."""
    if len(pose) != 7 or len(twist) != 6:
        raise ValueError(f"odometry needs 7 pose and 6 twist values, got {len(pose)} and {len(twist)}")
    template, stamp, pose_at, twist_at = _odometry_layout(frame_id, child_frame_id)
    return _fill(template, ((stamp, t_ns),), ((pose_at, pose), (twist_at, twist)))


@lru_cache(maxsize=256)
def _twist_stamped_layout(frame_id: str) -> tuple[bytes, int, int]:
    w = CdrWriter()
    stamp = _header_slot(w, frame_id)
    twist = _doubles_slot(w, 6)
    return w.finish(), stamp, twist


def twist_stamped(t_ns: int, frame_id: str, twist: Sequence[float]) -> bytes:
    """geometry_msgs/TwistStamped: ``twist`` (vx, vy, vz, wx, wy, wz); also geometry_msgs/WrenchStamped
    (force, torque), whose layout is the same: a header and two Vector3."""
    if len(twist) != 6:
        raise ValueError(f"a twist has 6 values, got {len(twist)}")
    template, stamp, twist_at = _twist_stamped_layout(frame_id)
    return _fill(template, ((stamp, t_ns),), ((twist_at, twist),))


@lru_cache(maxsize=1024)
def _joint_state_layout(frame_id: str, names: tuple[str, ...],
                        sizes: tuple[int, int, int]) -> tuple[bytes, int, tuple[int, ...]]:
    w = CdrWriter()
    stamp = _header_slot(w, frame_id)
    w.count(len(names))
    for name in names:
        w.string(name)
    offsets = []
    for n in sizes:
        w.count(n)
        offsets.append(_doubles_slot(w, n) if n else len(w.buf))
    return w.finish(), stamp, tuple(offsets)


def joint_state(t_ns: int, frame_id: str, names: Sequence[str], position: Sequence[float],
                velocity: Sequence[float], effort: Sequence[float]) -> bytes:
    """sensor_msgs/JointState."""
    template, stamp, (p, v, e) = _joint_state_layout(frame_id, tuple(names), (len(position), len(velocity), len(effort)))
    return _fill(template, ((stamp, t_ns),), ((p, position), (v, velocity), (e, effort)))


@lru_cache(maxsize=256)
def _tf_layout(frames: tuple[tuple[str, str], ...]) -> tuple[bytes, tuple[int, ...], tuple[int, ...]]:
    w = CdrWriter()
    w.count(len(frames))
    stamps, poses = [], []
    for parent, child in frames:
        stamps.append(_header_slot(w, parent))
        w.string(child)
        poses.append(_doubles_slot(w, 7))
    return w.finish(), tuple(stamps), tuple(poses)


def tf_message(transforms: Sequence[tuple[int, str, str, Sequence[float]]]) -> bytes:
    """tf2_msgs/TFMessage of (stamp [ns], parent, child, (tx, ty, tz, qx, qy, qz, qw)) transforms."""
    if any(len(pose) != 7 for _, _, _, pose in transforms):
        raise ValueError("a transform has 7 values (tx, ty, tz, qx, qy, qz, qw)")
    template, stamps, poses = _tf_layout(tuple((parent, child) for _, parent, child, _ in transforms))
    return _fill(template, [(at, t[0]) for at, t in zip(stamps, transforms)],
                 [(at, t[3]) for at, t in zip(poses, transforms)])


def compressed_image(t_ns: int, frame_id: str, image_format: str, data: bytes) -> bytes:
    """sensor_msgs/CompressedImage: header, format, the encoded bytes (uint8[])."""
    w = CdrWriter()
    w.header(t_ns, frame_id)
    w.string(image_format)
    w.count(len(data))
    w.buf += data
    return w.finish()


def diagnostic_array(t_ns: int, frame_id: str,
                     statuses: Sequence[tuple[int, str, str, str, Sequence[tuple[str, str]]]]) -> bytes:
    """diagnostic_msgs/DiagnosticArray of (level, name, message, hardware_id, key-value pairs) statuses."""
    w = CdrWriter()
    w.header(t_ns, frame_id)
    w.count(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        w.byte(level)
        w.string(name)
        w.string(message)
        w.string(hardware_id)
        w.count(len(values))
        for key, value in values:
            w.string(key)
            w.string(value)
    return w.finish()


Marker = tuple[int, str, str, int, int, int, Sequence[float], Sequence[float], Sequence[float],
               Sequence[tuple[float, float, float]]]
"""A marker: (stamp [ns], frame, namespace, id, type, action, pose (x, y, z, qx, qy, qz, qw), scale
(x, y, z), colour (r, g, b, a), points ((x, y, z), ...))."""
_I32X3 = struct.Struct("<3i")
_F32X4 = struct.Struct("<4f")


def marker_array(markers: Sequence[Marker]) -> bytes:
    """visualization_msgs/MarkerArray of :data:`Marker` s; every other field empty (no lifetime, not
    frame-locked, no per-point colours, texture, text or mesh)."""
    w = CdrWriter()
    w.count(len(markers))
    for t_ns, frame_id, ns, marker_id, kind, action, pose, scale, rgba, points in markers:
        if len(pose) != 7 or len(scale) != 3 or len(rgba) != 4 or any(len(pt) != 3 for pt in points):
            raise ValueError("a marker has a 7-value pose, a 3-value scale, 4 colour channels and 3-value points")
        w.header(t_ns, frame_id)
        w.string(ns)
        w.align(4)
        w.buf += _I32X3.pack(marker_id, kind, action)
        w.doubles((*pose, *scale))
        w.buf += _F32X4.pack(*rgba)
        w.stamp(0)                              # lifetime: forever
        w.byte(0)                               # frame_locked
        w.count(len(points))
        if points:
            w.doubles([v for pt in points for v in pt])
        w.count(0)                              # colors
        w.string("")                            # texture_resource
        w.header(0, "")                         # texture: header, format, data
        w.string("")
        w.count(0)
        w.count(0)                              # uv_coordinates
        w.string("")                            # text
        w.string("")                            # mesh_resource
        w.string("")                            # mesh_file: filename, data
        w.count(0)
        w.byte(0)                               # mesh_use_embedded_materials
    return w.finish()


class CdrReader:
    """Reads CDR fields of a little-endian message in order; raises :class:`Unreadable` (or
    ``struct.error`` / ``UnicodeDecodeError``, see :data:`UNREADABLE`) where rosbags might differ."""

    __slots__ = ("data", "pos")

    def __init__(self, data: bytes | memoryview) -> None:
        if len(data) < 4 or data[0] != 0 or data[1] != 1:
            raise Unreadable("not little-endian CDR")
        self.data = data
        self.pos = 4

    def _align(self, size: int) -> None:
        self.pos += (4 - self.pos) % size

    def count(self) -> int:
        """A uint32 (a sequence's length)."""
        self._align(4)
        (n,) = _U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return int(n)

    def stamp_ns(self) -> int:
        """builtin_interfaces/Time as nanoseconds."""
        self._align(4)
        sec, nanosec = _STAMP.unpack_from(self.data, self.pos)
        self.pos += 8
        return int(sec) * NS + int(nanosec)

    def string(self) -> str:
        length = self.count()
        end = self.pos + length
        if length < 1 or end > len(self.data) or self.data[end - 1] != 0:
            raise Unreadable("bad string")
        text = bytes(self.data[self.pos:end - 1]).decode()
        self.pos = end
        return text

    def header(self) -> tuple[int, str]:
        """std_msgs/Header as (stamp [ns], frame_id)."""
        return self.stamp_ns(), self.string()

    def skip_string(self) -> None:
        """Past a string by its length alone, unchecked (counting ahead of a full decode)."""
        length = self.count()
        self.pos += length

    def skip_header(self) -> None:
        """Past a std_msgs/Header, its frame id unchecked."""
        self._align(4)
        self.pos += 8
        self.skip_string()

    def doubles(self, n: int) -> tuple[float, ...]:
        """``n`` consecutive float64 (8-aligned when ``n`` > 0)."""
        if not n:
            return ()
        self._align(8)
        values = struct.unpack_from(f"<{n}d", self.data, self.pos)
        self.pos += 8 * n
        return values

    def double_sequence(self) -> tuple[float, ...]:
        n = self.count()
        if 8 * n > len(self.data) - self.pos:
            raise Unreadable("sequence longer than the message")
        return self.doubles(n)

    def skip_doubles(self, n: int) -> None:
        self._align(8)
        if self.pos + 8 * n > len(self.data):
            raise Unreadable("truncated")
        self.pos += 8 * n


UNREADABLE = (Unreadable, struct.error, UnicodeDecodeError)
"""What the readers below raise for bytes they leave to rosbags."""


def read_odometry(data: bytes | memoryview) -> tuple[int, str, str, tuple[float, ...], tuple[float, ...]]:
    """nav_msgs/Odometry as (stamp [ns], frame_id, child_frame_id, pose (x, y, z, qx, qy, qz, qw),
    twist (vx, vy, vz, wx, wy, wz)); the covariances are skipped."""
    r = CdrReader(data)
    t_ns, frame_id = r.header()
    child = r.string()
    pose = r.doubles(7)
    r.skip_doubles(36)
    twist = r.doubles(6)
    r.skip_doubles(36)
    return t_ns, frame_id, child, pose, twist


def read_compressed_image(data: bytes | memoryview) -> tuple[int, str, str, bytes]:
    """sensor_msgs/CompressedImage as (stamp [ns], frame_id, format, data)."""
    r = CdrReader(data)
    t_ns, frame_id = r.header()
    image_format = r.string()
    n = r.count()
    if n > len(data) - r.pos:
        raise Unreadable("image data longer than the message")
    return t_ns, frame_id, image_format, bytes(data[r.pos:r.pos + n])


def read_twist_stamped(data: bytes | memoryview) -> tuple[int, str, tuple[float, ...]]:
    """geometry_msgs/TwistStamped as (stamp [ns], frame_id, (vx, vy, vz, wx, wy, wz)); also
    geometry_msgs/WrenchStamped (force, torque)."""
    r = CdrReader(data)
    t_ns, frame_id = r.header()
    return t_ns, frame_id, r.doubles(6)


def read_joint_state(data: bytes | memoryview) -> tuple[int, str, list[str], tuple[float, ...],
                                                        tuple[float, ...], tuple[float, ...]]:
    """sensor_msgs/JointState as (stamp [ns], frame_id, names, position, velocity, effort)."""
    r = CdrReader(data)
    t_ns, frame_id = r.header()
    n = r.count()
    if 5 * n > len(data) - r.pos:
        raise Unreadable("more names than the message holds")
    names = [r.string() for _ in range(n)]
    return t_ns, frame_id, names, r.double_sequence(), r.double_sequence(), r.double_sequence()
