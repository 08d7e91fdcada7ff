"""The one codec: its bytes are what rclpy builds, rclpy's bytes decode, and bad input is refused
from its size before anything is decoded, with a short message."""

from __future__ import annotations

import math
import random
import time

import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from excavator_common import codec, topics
from excavator_common.values import ArmGoal, JointSample, PathValue, PoseSample, Status, TorqueCommand, VelocityCommand

NS = 1_000_000_000


def _time(t_ns: int) -> Time:
    return Time(sec=t_ns // NS, nanosec=t_ns % NS)


@pytest.mark.parametrize("seed", range(10))
def test_encoded_messages_are_what_rclpy_reads(seed):
    rng = random.Random(seed)
    t = rng.randrange(0, 2 ** 41)
    x, y, th = rng.uniform(-9, 9), rng.uniform(-9, 9), rng.uniform(-3, 3)
    odom = deserialize_message(codec.encode(topics.machine(topics.ODOM), PoseSample(t, x, y, th, 0.3, -0.2)), Odometry)
    assert (odom.header.stamp.sec, odom.header.stamp.nanosec) == (t // NS, t % NS)
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert odom.pose.pose.position.x == x and odom.pose.pose.position.y == y
    assert math.atan2(odom.pose.pose.orientation.z, odom.pose.pose.orientation.w) * 2 == pytest.approx(th)
    assert (odom.twist.twist.linear.x, odom.twist.twist.angular.z) == (0.3, -0.2)
    q = tuple(rng.uniform(-1, 1) for _ in range(3))
    js = deserialize_message(codec.encode(topics.machine(topics.JOINT_STATES), JointSample(t, q, q, q)), JointState)
    assert list(js.name) == list(topics.ARM_JOINTS) and tuple(js.position) == q and tuple(js.effort) == q
    cmd = deserialize_message(codec.encode(topics.WHEEL_TORQUE_CMD, TorqueCommand(t, q[:2])), JointState)
    assert tuple(cmd.effort) == q[:2] and not cmd.position and not cmd.velocity
    tw = deserialize_message(codec.encode(topics.remote(topics.CMD_VEL), VelocityCommand(t, x, y)), TwistStamped)
    assert (tw.twist.linear.x, tw.twist.angular.z) == (x, y)
    points = tuple((rng.uniform(-5, 5), rng.uniform(-5, 5), 0.0) for _ in range(rng.randrange(0, 5)))
    path = deserialize_message(codec.encode(topics.MISSION, PathValue(t, points)), Path)
    assert [(p.pose.position.x, p.pose.position.y) for p in path.poses] == [p[:2] for p in points]


def test_rclpy_messages_decode_whatever_the_joint_order():
    msg = JointState(name=["left_wheel_joint", "x", "right_wheel_joint"], effort=[1.0, 9.0, 2.0])
    msg.header.stamp = _time(5 * NS + 7)
    assert codec.decode(topics.WHEEL_TORQUE_CMD, serialize_message(msg)) == TorqueCommand(5 * NS + 7, (2.0, 1.0))
    goal = JointTrajectory(joint_names=["stick_joint", "boom_joint", "bucket_joint"],
                           points=[JointTrajectoryPoint(positions=[1.0, 2.0, 3.0])])
    goal.points[0].time_from_start.sec = 4
    assert codec.decode(topics.remote(topics.ARM_GOAL), serialize_message(goal)).key_poses == ((4.0, (2.0, 1.0, 3.0)),)


def test_same_values_give_the_same_bytes():
    value = PoseSample(123456789012, 1.0, 2.0, 0.5, 0.3, -0.2)
    a = codec.encode(topics.machine(topics.ODOM), value)
    assert a == codec.encode(topics.machine(topics.ODOM), value)
    assert a[21:24] == b"\x00\x00\x00"  # padding after the 'odom' frame id is zeroed


def test_round_trips():
    for topic, value in ((topics.BASE_STATUS, Status(13, (("base", 2, "estop", (("state", "estop"),)),))),
                         (topics.remote(topics.ARM_GOAL), ArmGoal(12, ((1.0, (0.1, 0.2, 0.3)),)))):
        assert codec.decode(topic, codec.encode(topic, value)) == value


def test_oversized_input_is_refused_before_decoding():
    path = Path(poses=[PoseStamped() for _ in range(200_000)])
    data = serialize_message(path)
    started = time.perf_counter()
    with pytest.raises(codec.MessageError, match="200000 poses, more than the 2000 accepted"):
        codec.decode(topics.MISSION, data)
    assert time.perf_counter() - started < 0.01, "the pose count must be read before decoding"
    big = serialize_message(JointState(name=[f"j{i}" for i in range(100_000)]))
    with pytest.raises(codec.MessageError, match=r"of \d+ bytes exceeds the 4096-byte limit") as err:
        codec.decode(topics.WHEEL_TORQUE_CMD, big)
    assert len(str(err.value)) < 120


@pytest.mark.parametrize("data, reason", [
    (b"", "not a CDR message"), (b"\x00\x01\x00\x00", "malformed"), (b"\x00\x01\x00\x00" + b"\xff" * 30, "malformed"),
])
def test_garbage_is_refused_with_a_short_reason(data, reason):
    with pytest.raises(codec.MessageError, match=reason) as err:
        codec.decode(topics.WHEEL_TORQUE_CMD, data)
    assert len(str(err.value)) < 160


def test_structural_problems_are_named():
    def js(**kw):
        return serialize_message(JointState(**kw))
    with pytest.raises(codec.MessageError, match="lacks joint"):
        codec.decode(topics.WHEEL_TORQUE_CMD, js(name=["right_wheel_joint"], effort=[0.5]))
    with pytest.raises(codec.MessageError, match="2 names but 1 effort"):
        codec.decode(topics.WHEEL_TORQUE_CMD, js(name=list(topics.WHEEL_JOINTS), effort=[0.5]))
    with pytest.raises(codec.MessageError, match="repeats joint names"):
        codec.decode(topics.WHEEL_TORQUE_CMD, js(name=["right_wheel_joint"] * 2, effort=[0.5, 0.5]))
    with pytest.raises(codec.MessageError, match="no effort values"):
        codec.decode(topics.WHEEL_TORQUE_CMD, js(name=list(topics.WHEEL_JOINTS), position=[0.0, 0.0]))
    twist = TwistStamped()
    twist.twist.linear.y = 1.0
    with pytest.raises(codec.MessageError, match="planar base cannot follow"):
        codec.decode(topics.machine(topics.CMD_VEL), serialize_message(twist))
