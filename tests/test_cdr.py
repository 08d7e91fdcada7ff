"""The direct CDR encoders and readers against rosbags, the reference they must equal.

Encoders: the same bytes as rosbags' serializer for any values. Readers: on rclpy's bytes, and on
those bytes damaged (bits flipped, cut short, lengths rewritten, slack added), a reader either
leaves the bytes to rosbags (raises one of :data:`cdr.UNREADABLE`) or reads exactly what rosbags
reads, never accepting what rosbags refuses.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from excavator_common import cdr, codec
from excavator_common.codec import STORE, deserialize, header, serialize, stamp_ns

_T = STORE.types
SETTINGS = settings(max_examples=200, deadline=None)

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
texts = st.text(max_size=12)
stamps = st.integers(0, (2**31 - 1) * 1_000_000_000 + 999_999_999)
double_lists = st.lists(floats, max_size=5)


def same(a: Any, b: Any) -> bool:
    """Equality that treats NaN as equal to NaN, through sequences."""
    if isinstance(a, float) or isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, (tuple, list)) or hasattr(a, "__len__") and not isinstance(a, str):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return bool(a == b)


def vector3(values: Any) -> Any:
    return _T["geometry_msgs/msg/Vector3"](*values)


# -- encoders ------------------------------------------------------------------------------------

@SETTINGS
@given(stamps, texts, texts, st.lists(floats, min_size=7, max_size=7), st.lists(floats, min_size=6, max_size=6))
def test_odometry_bytes_equal_rosbags(t_ns, frame, child, pose, twist):
    msg = _T["nav_msgs/msg/Odometry"](
        header=header(t_ns, frame), child_frame_id=child,
        pose=_T["geometry_msgs/msg/PoseWithCovariance"](
            pose=_T["geometry_msgs/msg/Pose"](position=_T["geometry_msgs/msg/Point"](*pose[:3]),
                                             orientation=_T["geometry_msgs/msg/Quaternion"](*pose[3:])),
            covariance=codec.np.zeros(36)),
        twist=_T["geometry_msgs/msg/TwistWithCovariance"](
            twist=_T["geometry_msgs/msg/Twist"](linear=vector3(twist[:3]), angular=vector3(twist[3:])),
            covariance=codec.np.zeros(36)))
    assert cdr.odometry(t_ns, frame, child, pose, twist) == serialize(msg, "nav_msgs/msg/Odometry")


@SETTINGS
@given(stamps, texts, st.lists(texts, max_size=4), double_lists, double_lists, double_lists)
def test_joint_state_bytes_equal_rosbags(t_ns, frame, names, position, velocity, effort):
    msg = _T["sensor_msgs/msg/JointState"](header=header(t_ns, frame), name=names,
                                          position=codec.np.array(position, dtype=float),
                                          velocity=codec.np.array(velocity, dtype=float),
                                          effort=codec.np.array(effort, dtype=float))
    assert cdr.joint_state(t_ns, frame, names, position, velocity, effort) == \
        serialize(msg, "sensor_msgs/msg/JointState")


@SETTINGS
@given(stamps, texts, st.lists(floats, min_size=6, max_size=6))
def test_twist_stamped_bytes_equal_rosbags(t_ns, frame, twist):
    msg = _T["geometry_msgs/msg/TwistStamped"](header=header(t_ns, frame), twist=_T["geometry_msgs/msg/Twist"](
        linear=vector3(twist[:3]), angular=vector3(twist[3:])))
    assert cdr.twist_stamped(t_ns, frame, twist) == serialize(msg, "geometry_msgs/msg/TwistStamped")


@SETTINGS
@given(stamps, texts, st.lists(floats, min_size=6, max_size=6))
def test_wrench_stamped_bytes_equal_rosbags(t_ns, frame, wrench):
    msg = _T["geometry_msgs/msg/WrenchStamped"](header=header(t_ns, frame), wrench=_T["geometry_msgs/msg/Wrench"](
        force=vector3(wrench[:3]), torque=vector3(wrench[3:])))
    assert cdr.twist_stamped(t_ns, frame, wrench) == serialize(msg, "geometry_msgs/msg/WrenchStamped")


@SETTINGS
@given(stamps, texts, texts, st.binary(max_size=300))
def test_compressed_image_bytes_equal_rosbags(t_ns, frame, image_format, data):
    msg = _T["sensor_msgs/msg/CompressedImage"](header=header(t_ns, frame), format=image_format,
                                                data=codec.np.frombuffer(data, dtype=codec.np.uint8))
    assert cdr.compressed_image(t_ns, frame, image_format, data) == serialize(msg, "sensor_msgs/msg/CompressedImage")


@SETTINGS
@given(stamps, texts, st.lists(st.tuples(st.integers(-128, 127), texts, texts, texts,
                                         st.lists(st.tuples(texts, texts), max_size=3)), max_size=3))
def test_diagnostic_array_bytes_equal_rosbags(t_ns, frame, statuses):
    msg = _T["diagnostic_msgs/msg/DiagnosticArray"](header=header(t_ns, frame), status=[
        _T["diagnostic_msgs/msg/DiagnosticStatus"](level=level, name=name, message=message, hardware_id=hw,
                                                  values=[_T["diagnostic_msgs/msg/KeyValue"](key=k, value=v)
                                                          for k, v in values])
        for level, name, message, hw, values in statuses])
    assert cdr.diagnostic_array(t_ns, frame, statuses) == serialize(msg, "diagnostic_msgs/msg/DiagnosticArray")


@SETTINGS
@given(st.lists(st.tuples(stamps, texts, texts, st.lists(floats, min_size=7, max_size=7)), max_size=4))
def test_tf_message_bytes_equal_rosbags(transforms):
    msg = _T["tf2_msgs/msg/TFMessage"](transforms=[
        _T["geometry_msgs/msg/TransformStamped"](
            header=header(t_ns, parent), child_frame_id=child,
            transform=_T["geometry_msgs/msg/Transform"](translation=vector3(pose[:3]),
                                                       rotation=_T["geometry_msgs/msg/Quaternion"](*pose[3:])))
        for t_ns, parent, child, pose in transforms])
    assert cdr.tf_message(transforms) == serialize(msg, "tf2_msgs/msg/TFMessage")


@SETTINGS
@given(st.lists(st.tuples(stamps, texts, texts, st.integers(-2**31, 2**31 - 1), st.integers(0, 12), st.integers(0, 3),
                          st.lists(floats, min_size=7, max_size=7), st.lists(floats, min_size=3, max_size=3),
                          st.lists(st.floats(width=32), min_size=4, max_size=4),
                          st.lists(st.tuples(floats, floats, floats), max_size=3)), max_size=3))
def test_marker_array_bytes_equal_rosbags(markers):
    point, nothing = _T["geometry_msgs/msg/Point"], codec.np.zeros(0, dtype=codec.np.uint8)
    msg = _T["visualization_msgs/msg/MarkerArray"](markers=[
        _T["visualization_msgs/msg/Marker"](
            header=header(t_ns, frame), ns=ns, id=marker_id, type=kind, action=action,
            pose=_T["geometry_msgs/msg/Pose"](position=point(*pose[:3]),
                                             orientation=_T["geometry_msgs/msg/Quaternion"](*pose[3:])),
            scale=vector3(scale), color=_T["std_msgs/msg/ColorRGBA"](*rgba), lifetime=codec.stamp(0),
            frame_locked=False, points=[point(*pt) for pt in points], colors=[], texture_resource="",
            texture=_T["sensor_msgs/msg/CompressedImage"](header=header(0), format="", data=nothing),
            uv_coordinates=[], text="", mesh_resource="",
            mesh_file=_T["visualization_msgs/msg/MeshFile"](filename="", data=nothing),
            mesh_use_embedded_materials=False)
        for t_ns, frame, ns, marker_id, kind, action, pose, scale, rgba, points in markers])
    assert cdr.marker_array(markers) == serialize(msg, "visualization_msgs/msg/MarkerArray")


# -- readers ---------------------------------------------------------------------------------------

def _odometry_fields(m: Any) -> Any:
    p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    return (stamp_ns(m.header.stamp), m.header.frame_id, m.child_frame_id, (p.x, p.y, p.z, q.x, q.y, q.z, q.w),
            (tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z))


def _twist_fields(m: Any) -> Any:
    tw = m.twist
    return (stamp_ns(m.header.stamp), m.header.frame_id,
            (tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z))


def _joint_fields(m: Any) -> Any:
    return (stamp_ns(m.header.stamp), m.header.frame_id, list(m.name), tuple(m.position), tuple(m.velocity),
            tuple(m.effort))


def _image_fields(m: Any) -> Any:
    return stamp_ns(m.header.stamp), m.header.frame_id, m.format, bytes(m.data)


READERS: dict[str, tuple[Callable[[bytes], Any], Callable[[Any], Any]]] = {
    "nav_msgs/msg/Odometry": (cdr.read_odometry, _odometry_fields),
    "sensor_msgs/msg/CompressedImage": (cdr.read_compressed_image, _image_fields),
    "geometry_msgs/msg/TwistStamped": (cdr.read_twist_stamped, _twist_fields),
    "sensor_msgs/msg/JointState": (cdr.read_joint_state, _joint_fields),
}


def _messages(typename: str) -> st.SearchStrategy[bytes]:
    """CDR bytes of a message of ``typename`` as the encoders make them (equal to rosbags')."""
    if typename == "nav_msgs/msg/Odometry":
        return st.builds(cdr.odometry, stamps, texts, texts, st.lists(floats, min_size=7, max_size=7),
                         st.lists(floats, min_size=6, max_size=6))
    if typename == "geometry_msgs/msg/TwistStamped":
        return st.builds(cdr.twist_stamped, stamps, texts, st.lists(floats, min_size=6, max_size=6))
    if typename == "sensor_msgs/msg/CompressedImage":
        return st.builds(cdr.compressed_image, stamps, texts, texts, st.binary(max_size=200))
    return st.builds(cdr.joint_state, stamps, texts, st.lists(texts, max_size=4), double_lists, double_lists,
                     double_lists)


@st.composite
def damaged(draw: Any, typename: str) -> bytes:
    """A message's bytes, intact or damaged in one of the ways a link or an attacker might."""
    data = bytearray(draw(_messages(typename)))
    how = draw(st.sampled_from(["intact", "flip", "cut", "slack", "length", "big-endian"]))
    if how == "flip":
        for _ in range(draw(st.integers(1, 4))):
            data[draw(st.integers(0, len(data) - 1))] ^= 1 << draw(st.integers(0, 7))
    elif how == "cut":
        data = data[:draw(st.integers(0, len(data) - 1))]
    elif how == "slack":
        data += bytes(draw(st.integers(1, 40)))
    elif how == "length":                    # a uint32 anywhere rewritten (string or sequence lengths)
        at = draw(st.integers(4, max(4, len(data) - 4))) & ~3
        struct.pack_into("<I", data, at, draw(st.sampled_from([0, 1, 2, 5, 100, 2**31, 2**32 - 1])))
    elif how == "big-endian":
        data[1] = 0
    return bytes(data)


@pytest.mark.parametrize("typename", sorted(READERS))
def test_readers_read_what_rosbags_reads_or_leave_it_to_rosbags(typename):
    read, fields = READERS[typename]
    outcomes = {"read": 0, "left": 0}

    @settings(max_examples=600, deadline=None)
    @given(damaged(typename))
    def check(data: bytes) -> None:
        try:
            ours = read(data)
        except cdr.UNREADABLE:
            outcomes["left"] += 1
            return
        outcomes["read"] += 1
        theirs = fields(deserialize(data, typename))   # raises if rosbags refuses what we read
        assert same(ours, theirs), (ours, theirs)

    check()
    assert outcomes["read"] > 100 and outcomes["left"] > 30, outcomes


def test_codecs_decode_through_rosbags_what_the_readers_leave():
    """Big-endian CDR (valid, but not what the readers read) still decodes, through rosbags."""
    value = codec.PoseSample(1_700_000_000_123_456_789, 1.5, -2.0, 0.25, 0.5, -0.1)
    little = codec.encode("/machine/odom", value)
    msg = deserialize(little, "nav_msgs/msg/Odometry")
    big = bytes(STORE.serialize_cdr(msg, "nav_msgs/msg/Odometry", little_endian=False))
    with pytest.raises(cdr.UNREADABLE):
        cdr.read_odometry(big)
    decoded = codec.decode("/machine/odom", big)
    assert decoded.stamp_ns == value.stamp_ns and (decoded.x, decoded.y) == (1.5, -2.0)
    assert math.isclose(decoded.theta, 0.25)
