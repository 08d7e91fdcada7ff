"""The stack's one message encoder and decoder: values to and from CDR bytes.

Every node publishes the bytes :meth:`Codec.encode` makes and decodes what it receives with
:meth:`Codec.decode`; the batch runner writes the same bytes into its bags. The high-rate types
go through :mod:`excavator_common.cdr` (byte for byte as rosbags, which decides whatever that
reader leaves), the others through rosbags; alignment padding is zeroed, so the same values give
the same bytes (batch bags are reproducible bit for bit). Decoding is bounded: a message larger than its type's limit
(:data:`excavator_common.topics.MAX_BYTES`), or a path or trajectory with more points than its
limit, is refused from its length alone, before anything is decoded. Decoding checks structure
(joint names present and not repeated, array lengths consistent); what the numbers mean (finite,
within limits, fresh) is for the receiving stepper to check.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from typing import Any, Generic, Protocol, TypeVar

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from excavator_common import cdr
from excavator_common import topics as t
from excavator_common.values import (
    NS,
    ArmGoal,
    ArmJog,
    CameraModel,
    Drive,
    ImageFrame,
    JointSample,
    PathValue,
    PoseSample,
    Status,
    TorqueCommand,
    VelocityCommand,
    Wrench,
)

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
CAMERA_FRAME = "camera_optical"
IMAGE_FORMATS = ("jpeg",)     # what CompressedImage receivers accept (image_transport's compressed names)
MAX_IMAGE_PX = 4096           # a camera model wider or taller than this is refused
MAX_PATH_POINTS = 2000        # a mission or planned path with more poses is refused before decoding
MAX_TRAJECTORY_POINTS = 200   # an arm goal with more key poses is refused before decoding

STORE: Typestore = get_typestore(Stores.ROS2_JAZZY)
_T = STORE.types
Time, Header = _T["builtin_interfaces/msg/Time"], _T["std_msgs/msg/Header"]
V = TypeVar("V")
F = TypeVar("F")


class MessageError(ValueError):
    """A received message is malformed or too large; the text is short, whatever the message held."""

    kind = "malformed"


class OversizedMessage(MessageError):
    """A message larger than its type's limit, or with more points than accepted (refused unread)."""

    kind = "oversized"


def brief(items: Sequence[Any], n: int = 4) -> str:
    """At most ``n`` items of a sequence, and how many more there were (for bounded log lines)."""
    shown = ", ".join(repr(x)[:40] for x in list(items[:n]))
    return f"[{shown}{f', ... ({len(items) - n} more)' if len(items) > n else ''}]"


def serialize(msg: Any, typename: str) -> bytes:
    """CDR bytes (little-endian, zeroed padding) of a rosbags message object."""
    return bytes(STORE.serialize_cdr(msg, typename))


def deserialize(data: bytes | memoryview, typename: str) -> Any:
    """A rosbags message object from CDR bytes. Bytes after the end of the message are ignored, as
    rclpy does: its serializer leaves slack there (tens of bytes for messages with empty arrays),
    which rosbags' own strict check refuses."""
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise MessageError(f"{typename}: not a CDR message (bad encapsulation header)")
    msgdef = STORE.get_msgdef(typename)
    func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
    try:
        msg, pos = func(memoryview(data)[4:], 0, msgdef.cls, STORE)
    except Exception as exc:
        raise MessageError(f"{typename}: malformed ({str(exc)[:80] or type(exc).__name__})") from exc
    return msg


def stamp(t_ns: int) -> Any:
    return Time(sec=t_ns // NS, nanosec=t_ns % NS)


def stamp_ns(time: Any) -> int:
    return int(time.sec) * NS + int(time.nanosec)


def header(t_ns: int, frame_id: str = "") -> Any:
    return Header(stamp=stamp(t_ns), frame_id=frame_id)


def yaw(q: Any) -> float:
    """Planar yaw [rad] of a quaternion message (not normalised)."""
    return yaw_of(q.x, q.y, q.z, q.w)


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """Planar yaw [rad] of the quaternion (qx, qy, qz, qw) (not normalised)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


class Codec(Protocol[V]):
    """Encodes one kind of value as one message type, and decodes it back."""

    typename: str

    def encode(self, value: V) -> bytes: ...

    def decode(self, data: bytes | memoryview) -> V: ...

    def example(self) -> V:
        """A value of this codec's kind (for warming it up)."""
        ...


class _Bounded(Generic[V]):
    """Shared size check: refuse what is larger than the type's limit before decoding."""

    typename: str

    def _check_size(self, data: bytes | memoryview) -> None:
        limit = t.MAX_BYTES[self.typename]
        if len(data) > limit:
            raise OversizedMessage(f"{self.typename} of {len(data)} bytes exceeds the {limit}-byte limit")

    def _message(self, data: bytes | memoryview) -> Any:
        self._check_size(data)
        return deserialize(data, self.typename)

    def _fields(self, data: bytes | memoryview, read: Callable[[bytes | memoryview], F],
                fields: Callable[[Any], F]) -> F:
        """The message's fields as :mod:`~excavator_common.cdr` ``read`` gives them, or, for bytes it
        leaves to rosbags, as ``fields`` takes them from rosbags' message (which may refuse it)."""
        self._check_size(data)
        try:
            return read(data)
        except cdr.UNREADABLE:
            return fields(deserialize(data, self.typename))


# -- nav_msgs/Odometry --------------------------------------------------------------------------------

_Pose = _T["geometry_msgs/msg/Pose"]
_Point, _Quaternion = _T["geometry_msgs/msg/Point"], _T["geometry_msgs/msg/Quaternion"]


def _quaternion(theta: float) -> Any:
    return _Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2.0), w=math.cos(theta / 2.0))


def _vector(v: Any) -> tuple[float, float, float]:
    return v.x, v.y, v.z


def _twist_of(tw: Any) -> tuple[float, ...]:
    return _vector(tw.linear) + _vector(tw.angular)


def _odometry_fields(msg: Any) -> tuple[int, str, str, tuple[float, ...], tuple[float, ...]]:
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return (stamp_ns(msg.header.stamp), msg.header.frame_id, msg.child_frame_id, _vector(p) + (q.x, q.y, q.z, q.w),
            _twist_of(msg.twist.twist))


class OdometryCodec(_Bounded[PoseSample]):
    """:class:`PoseSample` as planar Odometry (zero covariances) in odom -> base_link."""

    typename = t.ODOMETRY

    def example(self) -> PoseSample:
        return PoseSample(0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def encode(self, value: PoseSample) -> bytes:
        half = value.theta / 2.0
        return cdr.odometry(value.stamp_ns, ODOM_FRAME, BASE_FRAME,
                            (float(value.x), float(value.y), 0.0, 0.0, 0.0, math.sin(half), math.cos(half)),
                            (float(value.v), 0.0, 0.0, 0.0, 0.0, float(value.omega)))

    def decode(self, data: bytes | memoryview) -> PoseSample:
        t_ns, _, _, pose, twist = self._fields(data, cdr.read_odometry, _odometry_fields)
        x, y, _, qx, qy, qz, qw = pose
        if math.isfinite(qw) and qx * qx + qy * qy + qz * qz + qw * qw < 1e-12:
            raise MessageError("odometry orientation is a zero quaternion")
        return PoseSample(t_ns, x, y, yaw_of(qx, qy, qz, qw), twist[0], twist[5])


# -- geometry_msgs/TwistStamped -----------------------------------------------------------------------

class TwistCodec(_Bounded[V]):
    """A planar velocity (u1 = linear.x, u2 = angular.z): :class:`VelocityCommand` or :class:`Drive`."""

    typename = t.TWIST_STAMPED

    def __init__(self, kind: type[V]) -> None:
        self.kind = kind

    def example(self) -> V:
        return self.kind(0, 0.0, 0.0)  # type: ignore[call-arg]

    def encode(self, value: V) -> bytes:
        v: Any = value
        return cdr.twist_stamped(v.stamp_ns, BASE_FRAME, (float(v.v), 0.0, 0.0, 0.0, 0.0, float(v.omega)))

    def decode(self, data: bytes | memoryview) -> V:
        t_ns, _, twist = self._fields(data, cdr.read_twist_stamped,
                                      lambda msg: (stamp_ns(msg.header.stamp), msg.header.frame_id,
                                                   _twist_of(msg.twist)))
        vx, vy, vz, wx, wy, wz = twist
        if any(x != 0.0 for x in (vy, vz, wx, wy)):
            raise MessageError("velocity has components a planar base cannot follow (linear.y/z, angular.x/y)")
        return self.kind(t_ns, vx, wz)  # type: ignore[call-arg]


# -- std_msgs/Bool, std_msgs/String -------------------------------------------------------------------

class BoolCodec(_Bounded[bool]):
    typename = t.BOOL
    _cls = _T[t.BOOL]

    def example(self) -> bool:
        return False

    def encode(self, value: bool) -> bytes:
        return serialize(self._cls(data=bool(value)), self.typename)

    def decode(self, data: bytes | memoryview) -> bool:
        return bool(self._message(data).data)


class StringCodec(_Bounded[str]):
    typename = t.STRING
    _cls = _T[t.STRING]

    def example(self) -> str:
        return ""

    def encode(self, value: str) -> bytes:
        return serialize(self._cls(data=value), self.typename)

    def decode(self, data: bytes | memoryview) -> str:
        return str(self._message(data).data)


# -- sensor_msgs/JointState ---------------------------------------------------------------------------

class JointStateCodec(_Bounded[V]):
    """JointState in a fixed joint order: a sample (positions and velocities, efforts optional), a
    torque command (efforts) or a jog request (velocities). Joints may come in any order and others
    may be present; the ones needed must be there, once, with every field the value needs."""

    typename = t.JOINT_STATE

    def __init__(self, kind: type[V], joints: Sequence[str]) -> None:
        if len(set(joints)) != len(joints):
            raise ValueError(f"joint names must be distinct, got {list(joints)}")
        self.kind = kind
        self.joints = tuple(joints)
        self._needed = {TorqueCommand: ("effort",), ArmJog: ("velocity",)}.get(kind, ("position", "velocity"))

    def example(self) -> V:
        zeros = (0.0,) * len(self.joints)
        if self.kind is TorqueCommand:
            return TorqueCommand(0, zeros)  # type: ignore[return-value]
        if self.kind is ArmJog:
            return ArmJog(0, zeros)  # type: ignore[return-value]
        return JointSample(0, zeros, zeros, zeros)  # type: ignore[return-value]

    def encode(self, value: V) -> bytes:
        v: Any = value
        if isinstance(v, TorqueCommand):
            return cdr.joint_state(v.stamp_ns, "", self.joints, (), (), v.torque)
        if isinstance(v, ArmJog):
            return cdr.joint_state(v.stamp_ns, "", self.joints, (), v.rates, ())
        return cdr.joint_state(v.stamp_ns, "", self.joints, v.position, v.velocity, v.effort)

    def decode(self, data: bytes | memoryview) -> V:
        t_ns, _, names, position, velocity, effort = self._fields(
            data, cdr.read_joint_state, lambda msg: (stamp_ns(msg.header.stamp), msg.header.frame_id, list(msg.name),
                                                     msg.position, msg.velocity, msg.effort))
        arrays = {"position": position, "velocity": velocity, "effort": effort}
        n = len(names)
        for field, values in arrays.items():
            if len(values) not in (0, n):
                raise MessageError(f"joint state has {n} names but {len(values)} {field} values")
        order: list[int] | None = None          # None: the joints exactly in this codec's order
        if tuple(names) != self.joints:
            index = {name: i for i, name in enumerate(names)}
            if len(index) != n:
                raise MessageError(f"joint state repeats joint names: {brief(names)}")
            missing = [j for j in self.joints if j not in index]
            if missing:
                raise MessageError(f"joint state lacks joint(s) {missing}; got {brief(names)}")
            order = [index[j] for j in self.joints]

        def pick(field: str) -> tuple[float, ...]:
            values = arrays[field]
            if not len(values):
                return ()
            return tuple(map(float, values)) if order is None else tuple(float(values[i]) for i in order)

        for field in self._needed:
            if not len(arrays[field]):
                raise MessageError(f"joint state has no {field} values")
        if self.kind is TorqueCommand:
            return TorqueCommand(t_ns, pick("effort"))  # type: ignore[return-value]
        if self.kind is ArmJog:
            return ArmJog(t_ns, pick("velocity"))  # type: ignore[return-value]
        return JointSample(t_ns, pick("position"), pick("velocity"), pick("effort"))  # type: ignore[return-value]


# -- diagnostic_msgs/DiagnosticArray ------------------------------------------------------------------

class DiagnosticsCodec(_Bounded[Status]):
    typename = t.DIAGNOSTIC_ARRAY

    def example(self) -> Status:
        return Status(0, (("x", 0, "", (("k", "v"),)),))

    def encode(self, value: Status) -> bytes:
        return cdr.diagnostic_array(value.stamp_ns, "", [(level, name, message, "", values)
                                                         for name, level, message, values in value.entries])

    def decode(self, data: bytes | memoryview) -> Status:
        msg = self._message(data)
        return Status(stamp_ns(msg.header.stamp), tuple(
            (s.name, int(s.level), s.message, tuple((kv.key, kv.value) for kv in s.values)) for s in msg.status))


# -- nav_msgs/Path ------------------------------------------------------------------------------------

_Path, _PoseStamped = _T[t.PATH], _T["geometry_msgs/msg/PoseStamped"]


def _path_poses(data: bytes | memoryview) -> int:
    r = cdr.CdrReader(data)
    r.skip_header()
    return r.count()


def _peek(data: bytes | memoryview, what: str, reader: Any) -> int:
    """A sequence length read from the raw bytes (little-endian CDR only), before decoding."""
    if len(data) < 20 or data[1] != 1:
        return 0     # short, or big-endian: the full decode below decides
    try:
        return int(reader(data))
    except struct.error as exc:
        raise MessageError(f"{what}: truncated message") from exc


class PathCodec(_Bounded[PathValue]):
    """:class:`PathValue` as Path; more than :data:`MAX_PATH_POINTS` poses are refused unread."""

    typename = t.PATH

    def example(self) -> PathValue:
        return PathValue(0, ((0.0, 0.0, 0.0),))

    def encode(self, value: PathValue) -> bytes:
        head = header(value.stamp_ns, ODOM_FRAME)
        poses = [_PoseStamped(header=head, pose=_Pose(position=_Point(x=float(x), y=float(y), z=0.0),
                                                       orientation=_quaternion(theta)))
                 for x, y, theta in value.points]
        return serialize(_Path(header=head, poses=poses), self.typename)

    def decode(self, data: bytes | memoryview) -> PathValue:
        n = _peek(data, "path", _path_poses)   # O(1): before the size check
        if n > MAX_PATH_POINTS:
            raise OversizedMessage(f"path has {n} poses, more than the {MAX_PATH_POINTS} accepted")
        msg = self._message(data)
        return PathValue(stamp_ns(msg.header.stamp), tuple(
            (p.pose.position.x, p.pose.position.y, yaw(p.pose.orientation)) for p in msg.poses))


# -- trajectory_msgs/JointTrajectory ------------------------------------------------------------------

_Trajectory, _TrajectoryPoint = _T[t.JOINT_TRAJECTORY], _T["trajectory_msgs/msg/JointTrajectoryPoint"]
_Duration = _T["builtin_interfaces/msg/Duration"]
_EMPTY = np.zeros(0)


def _trajectory_points(data: bytes | memoryview) -> int:
    r = cdr.CdrReader(data)
    r.skip_header()
    for _ in range(r.count()):               # the joint names
        r.skip_string()
    return r.count()


class TrajectoryCodec(_Bounded[ArmGoal]):
    """:class:`ArmGoal` as JointTrajectory (positions in this joint order; the joints may come in
    any order); more than :data:`MAX_TRAJECTORY_POINTS` points are refused unread."""

    typename = t.JOINT_TRAJECTORY

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = tuple(joints)

    def example(self) -> ArmGoal:
        return ArmGoal(0, ((1.0, (0.0,) * len(self.joints)),))

    def encode(self, value: ArmGoal) -> bytes:
        points = []
        for t_s, q in value.key_poses:
            ns = round(t_s * NS)
            points.append(_TrajectoryPoint(positions=np.array(q, dtype=float), velocities=_EMPTY,
                                           accelerations=_EMPTY, effort=_EMPTY,
                                           time_from_start=_Duration(sec=ns // NS, nanosec=ns % NS)))
        return serialize(_Trajectory(header=header(value.stamp_ns), joint_names=list(self.joints), points=points),
                         self.typename)

    def decode(self, data: bytes | memoryview) -> ArmGoal:
        self._check_size(data)                                           # bounds the walk over the names
        n = _peek(data, "arm goal", _trajectory_points)
        if n > MAX_TRAJECTORY_POINTS:
            raise OversizedMessage(f"arm goal has {n} points, more than the {MAX_TRAJECTORY_POINTS} accepted")
        msg = self._message(data)
        names = list(msg.joint_names)
        if sorted(names) != sorted(self.joints):
            raise MessageError(f"arm goal names joints {brief(names)}; expected {list(self.joints)}")
        order = [names.index(j) for j in self.joints]
        poses = []
        for i, point in enumerate(msg.points, start=1):
            if len(point.positions) != len(self.joints):
                raise MessageError(f"arm goal point {i} has {len(point.positions)} positions, "
                                   f"expected {len(self.joints)}")
            d = point.time_from_start
            poses.append((int(d.sec) + int(d.nanosec) * 1e-9, tuple(float(point.positions[k]) for k in order)))
        return ArmGoal(stamp_ns(msg.header.stamp), tuple(poses))


# -- geometry_msgs/WrenchStamped ---------------------------------------------------------------------

class WrenchCodec(_Bounded[Wrench]):
    """:class:`Wrench` in ``base_link`` (the layout of TwistStamped: a header and two Vector3)."""

    typename = t.WRENCH_STAMPED

    def example(self) -> Wrench:
        return Wrench(0, (0.0, 0.0, 0.0))

    def encode(self, value: Wrench) -> bytes:
        return cdr.twist_stamped(value.stamp_ns, BASE_FRAME, tuple(map(float, (*value.force, *value.torque))))

    def decode(self, data: bytes | memoryview) -> Wrench:
        t_ns, _, six = self._fields(data, cdr.read_twist_stamped,
                                    lambda msg: (stamp_ns(msg.header.stamp), msg.header.frame_id,
                                                 _vector(msg.wrench.force) + _vector(msg.wrench.torque)))
        return Wrench(t_ns, (six[0], six[1], six[2]), (six[3], six[4], six[5]))


# -- sensor_msgs/CompressedImage, sensor_msgs/CameraInfo ----------------------------------------------

class CompressedImageCodec(_Bounded[ImageFrame]):
    """:class:`ImageFrame` in the camera's optical frame; a format other than
    :data:`IMAGE_FORMATS` is refused (what the bytes hold is checked by the receiver)."""

    typename = t.COMPRESSED_IMAGE

    def example(self) -> ImageFrame:
        return ImageFrame(0, "jpeg", b"\xff\xd8\xff\xd9")

    def encode(self, value: ImageFrame) -> bytes:
        return cdr.compressed_image(value.stamp_ns, CAMERA_FRAME, value.format, value.data)

    def decode(self, data: bytes | memoryview) -> ImageFrame:
        t_ns, _, image_format, image = self._fields(
            data, cdr.read_compressed_image,
            lambda msg: (stamp_ns(msg.header.stamp), msg.header.frame_id, msg.format, bytes(msg.data)))
        if image_format not in IMAGE_FORMATS:
            raise MessageError(f"compressed image format {image_format[:20]!r} is not one of {list(IMAGE_FORMATS)}")
        return ImageFrame(t_ns, image_format, image)


_CameraInfo, _RegionOfInterest = _T[t.CAMERA_INFO_TYPE], _T["sensor_msgs/msg/RegionOfInterest"]


class CameraInfoCodec(_Bounded[CameraModel]):
    """:class:`CameraModel` as CameraInfo (plumb_bob with zero distortion, no rectification)."""

    typename = t.CAMERA_INFO_TYPE

    def example(self) -> CameraModel:
        return CameraModel(0, 320, 240, 160.0, 160.0, 160.0, 120.0)

    def encode(self, value: CameraModel) -> bytes:
        v = value
        k = np.array([v.fx, 0.0, v.cx, 0.0, v.fy, v.cy, 0.0, 0.0, 1.0])
        p = np.array([v.fx, 0.0, v.cx, 0.0, 0.0, v.fy, v.cy, 0.0, 0.0, 0.0, 1.0, 0.0])
        msg = _CameraInfo(header=header(v.stamp_ns, CAMERA_FRAME), height=v.height_px, width=v.width_px,
                          distortion_model="plumb_bob", d=np.zeros(5), k=k, r=np.eye(3).ravel(), p=p, binning_x=0,
                          binning_y=0, roi=_RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0,
                                                             do_rectify=False))
        return serialize(msg, self.typename)

    def decode(self, data: bytes | memoryview) -> CameraModel:
        msg = self._message(data)
        width, height = int(msg.width), int(msg.height)
        if not (0 < width <= MAX_IMAGE_PX and 0 < height <= MAX_IMAGE_PX):
            raise MessageError(f"camera info of {width} x {height} px is not within 1..{MAX_IMAGE_PX}")
        if len(msg.k) != 9:
            raise MessageError("camera info has no 3 x 3 camera matrix k")
        return CameraModel(stamp_ns(msg.header.stamp), width, height, float(msg.k[0]), float(msg.k[4]),
                           float(msg.k[2]), float(msg.k[5]))


# -- which codec for which topic -----------------------------------------------------------------------

_ODOM, _STATUS, _PATHS = OdometryCodec(), DiagnosticsCodec(), PathCodec()
_BY_NAME: dict[str, Codec[Any]] = {
    t.ODOM: _ODOM, t.CMD_VEL: TwistCodec(VelocityCommand), t.ESTOP: BoolCodec(),
    t.JOINT_STATES: JointStateCodec(JointSample, t.ARM_JOINTS),
    t.ARM_TORQUE_CMD: JointStateCodec(TorqueCommand, t.ARM_JOINTS),
    t.ARM_REFERENCE: JointStateCodec(JointSample, t.ARM_JOINTS),
    t.ARM_JOG: JointStateCodec(ArmJog, t.ARM_JOINTS), t.ARM_GOAL: TrajectoryCodec(t.ARM_JOINTS),
    t.ARM_STATUS: _STATUS, t.BASE_STATUS_NAME: _STATUS, t.BUCKET_WRENCH: WrenchCodec(),
    t.CAMERA_IMAGE: CompressedImageCodec(), t.CAMERA_INFO: CameraInfoCodec(), t.MISSION_NAME: _PATHS,
    t.CAMERA_FEEDBACK: _STATUS,
}
CODECS: dict[str, Codec[Any]] = {
    **{f"{ns}/{name}": codec for name, codec in _BY_NAME.items() for ns in (t.MACHINE_NS, t.REMOTE_NS)},
    t.WHEEL_STATES: JointStateCodec(JointSample, t.WHEEL_JOINTS),
    t.WHEEL_TORQUE_CMD: JointStateCodec(TorqueCommand, t.WHEEL_JOINTS),
    t.ARM_HOLD_STATUS: _STATUS, t.CAMERA_STATUS: _STATUS, t.PLANNED_PATH: _PATHS, t.DRIVE: TwistCodec(Drive),
    t.MISSION_STATUS: _STATUS, t.BASE_REFERENCE: _ODOM, t.NETWORK_STATISTICS: _STATUS, t.DIAGNOSTICS: _STATUS,
    t.ROBOT_DESCRIPTION: StringCodec(),
}
"""The codec of every topic whose messages the stack encodes or decodes as values."""


def warm_up(topic_names: Sequence[str]) -> None:
    """Encode and decode one message of each topic now: rosbags builds a type's serializer on first
    use (tens of milliseconds), which a node must not pay for in its first control period."""
    for topic in topic_names:
        codec = CODECS[topic]
        codec.decode(codec.encode(codec.example()))


def encode(topic: str, value: Any) -> bytes:
    """CDR bytes of ``value`` as the message type of ``topic``."""
    return CODECS[topic].encode(value)


def decode(topic: str, data: bytes | memoryview) -> Any:
    """The value a message on ``topic`` carries; raises :class:`MessageError` (short text)."""
    return CODECS[topic].decode(data)
