"""Property-based bad input at the nodes: every input port of every node fed generated messages,
serialized as any ROS publisher would send them, and raw garbage, through the node's own receive
path (rate limit, codec, stepper).

NaN, inf and huge values, arrays of the wrong length, empty, unknown or repeated joint names,
stamps far in the future or the past, truncated or random bytes, in any order mixed with good
messages. No callback may raise, no state may turn non-finite or leave its bounds, and good
messages after bad ones are still followed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry, Path
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CompressedImage, JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from excavator_camera.adapt import ReceiverReport
from excavator_common import codec, names, topics
from excavator_common.guards import Source
from excavator_common.values import JointSample, PoseSample, TorqueCommand, VelocityCommand
from excavator_ros.runtime import now_ns
from excavator_sides.camera import report_status
from stack import REPO

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
NS = 1_000_000_000

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                   st.sampled_from([0.0, -0.0, 1e300, -1e300, 1e-300, math.nan, math.inf, -math.inf]))
small_floats = st.floats(-3.0, 3.0)
joint_names = st.sampled_from([*topics.ARM_JOINTS, *topics.WHEEL_JOINTS, "", "boom", "wheel", "ünïcode", "x" * 300])
name_lists = st.one_of(st.lists(joint_names, max_size=6), st.just(list(topics.ARM_JOINTS)),
                       st.just(list(topics.WHEEL_JOINTS)), st.just([topics.ARM_JOINTS[0]] * 3))
arrays = st.lists(floats, max_size=6)
garbage = st.binary(max_size=300)


@st.composite
def stamps(draw):
    """A stamp near now, far in the future, far in the past, or zero."""
    base = 1_700_000_000 * NS
    offset_s = draw(st.one_of(st.floats(-0.2, 0.2), st.floats(-1e6, 1e6), st.sampled_from([-1e9, 1e8])))
    t = max(0, min(int(base + offset_s * NS), (2**31 - 1) * NS))
    return Time(sec=t // NS, nanosec=t % NS)


@st.composite
def joint_states(draw):
    msg = JointState(name=draw(name_lists), position=draw(arrays), velocity=draw(arrays), effort=draw(arrays))
    msg.header.stamp = draw(stamps())
    return serialize_message(msg)


@st.composite
def odometries(draw):
    msg = Odometry()
    msg.header.stamp = draw(stamps())
    p = msg.pose.pose
    p.position.x, p.position.y = draw(floats), draw(floats)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (draw(floats) for _ in range(4))
    msg.twist.twist.linear.x = draw(floats)
    return serialize_message(msg)


@st.composite
def twists(draw):
    msg = TwistStamped()
    msg.header.stamp = draw(stamps())
    msg.twist.linear.x, msg.twist.angular.z = draw(floats), draw(floats)
    msg.twist.linear.y = draw(st.sampled_from([0.0, 1.0, math.nan]))
    return serialize_message(msg)


@st.composite
def paths(draw):
    msg = Path()
    msg.header.stamp = draw(stamps())
    for _ in range(draw(st.integers(0, 5))):
        pose = PoseStamped()
        pose.pose.position.x, pose.pose.position.y = draw(st.one_of(floats, small_floats)), draw(floats)
        msg.poses.append(pose)
    return serialize_message(msg)


@st.composite
def trajectories(draw):
    msg = JointTrajectory(joint_names=draw(name_lists))
    msg.header.stamp = draw(stamps())
    for _ in range(draw(st.integers(0, 4))):
        point = JointTrajectoryPoint(positions=draw(arrays))
        point.time_from_start.sec = draw(st.integers(-5, 100))
        msg.points.append(point)
    return serialize_message(msg)


@st.composite
def diagnostic_arrays(draw):
    msg = DiagnosticArray()
    msg.header.stamp = draw(stamps())
    for _ in range(draw(st.integers(0, 3))):
        status = DiagnosticStatus(name=draw(st.sampled_from(["base", "mission", "arm", "camera_receiver", "", "x"])),
                                  message=draw(st.text(max_size=20)))
        keys = st.sampled_from(["state", "progress", "position_error_m", "mission_id", "mission_stamp_ns",
                                "goal_stamp_ns", "v_ref_m_s", "frames", "bytes", "newest_stamp_ns", "total",
                                "latency_p50_ms", "latency_p95_ms", "", "junk"])
        values = st.one_of(st.sampled_from(["running", "comm_lost", "estop", "awaiting_enable", "unauthorized",
                                            "done", "nan", "inf", "-1", ""]), st.text(max_size=12))
        status.values = [KeyValue(key=draw(keys), value=draw(values)) for _ in range(draw(st.integers(0, 5)))]
        msg.status.append(status)
    return serialize_message(msg)


@st.composite
def images(draw):
    msg = CompressedImage(format=draw(st.sampled_from(["jpeg", "png", "", "x" * 100])),
                          data=draw(st.binary(max_size=2000)))
    msg.header.stamp = draw(stamps())
    return serialize_message(msg)


@pytest.fixture(scope="module")
def ros_context():
    import os
    import random
    os.environ["ROS_DOMAIN_ID"] = str(random.randint(101, 200))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(REPO / "config" / "fastdds.xml")
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def nodes(ros_context):
    """``nodes("plant")``: the node under test, built once per module in this process."""
    from excavator_ros.console import Operator
    from excavator_ros.nodes import CameraNode, CameraReceiverNode, PlantNode, arm_node, position_node, velocity_node
    builders = {"plant": PlantNode, "velocity": velocity_node, "position": position_node, "arm": arm_node,
                "console": Operator, "camera": CameraNode, "camera_receiver": CameraReceiverNode}
    made: dict[str, object] = {}

    def get(name: str) -> object:
        if name not in made:
            made[name] = builders[name]()
        return made[name]
    yield get
    for node in made.values():
        getattr(node, "node", node).destroy_node()      # the console wraps its node


def _port(node, topic):
    return next(p for p in node.stepper.inputs if p.topic == topic)


def _feed(node, topic, data, sender):
    node.receive(_port(node, topic), data, Source.fixed(sender))


@FUZZ
@given(st.lists(st.one_of(joint_states(), garbage), min_size=1, max_size=8),
       st.lists(st.one_of(joint_states(), garbage), min_size=1, max_size=4))
def test_plant_torque_inputs(nodes, wheel_msgs, arm_msgs):
    node = nodes("plant")
    plant = node.plant
    if not plant.started:
        plant.start(now_ns(node) - 2 * NS)
    for data in wheel_msgs:
        _feed(node, topics.WHEEL_TORQUE_CMD, data, names.VELOCITY_CONTROLLER)
    for data in arm_msgs:
        _feed(node, topics.machine(topics.ARM_TORQUE_CMD), data, names.ARM_CONTROLLER)
    node._tick()
    assert np.isfinite(plant.base.state).all() and np.isfinite(plant.base.torque).all()
    assert all(abs(t) <= plant.config.base.torque_limit_nm for t in plant.base.torque)
    assert np.isfinite(plant.arm.q).all() and np.isfinite(plant.arm.torque).all()
    good = codec.encode(topics.WHEEL_TORQUE_CMD, TorqueCommand(now_ns(node), (0.25, 0.125)))
    _feed(node, topics.WHEEL_TORQUE_CMD, good, names.VELOCITY_CONTROLLER)      # a good one still counts
    assert tuple(plant.base.torque) == (0.25, 0.125)


@FUZZ
@given(st.lists(st.one_of(st.tuples(st.just("cmd"), st.one_of(twists(), garbage)),
                          st.tuples(st.just("wheels"), st.one_of(joint_states(), garbage)),
                          st.tuples(st.just("estop"), st.one_of(st.builds(lambda b: serialize_message(Bool(data=b)),
                                                                          st.booleans()), garbage))),
                min_size=1, max_size=8))
def test_velocity_controller_inputs(nodes, msgs):
    node = nodes("velocity")
    loop = node.stepper
    topic = {"cmd": topics.machine(topics.CMD_VEL), "wheels": topics.WHEEL_STATES, "estop": topics.machine(topics.ESTOP)}
    for kind, data in msgs:
        _feed(node, topic[kind], data, names.PLANT if kind == "wheels" else names.NETWORK_EMULATOR)
    now = now_ns(node)
    v, w = loop.supervisor.setpoint(now / NS)
    s = loop.config.loop
    assert math.isfinite(v) and math.isfinite(w) and abs(v) <= s.max_speed_m_s and abs(w) <= s.max_turn_rate_rad_s
    assert math.isfinite(loop.pi.integral_v) and math.isfinite(loop.pi.integral_w)
    loop.supervisor._last_engage_s = -math.inf          # a release long after any engage
    _feed(node, topics.machine(topics.ESTOP), serialize_message(Bool(data=False)), names.NETWORK_EMULATOR)
    good = codec.encode(topics.machine(topics.CMD_VEL), VelocityCommand(now_ns(node), 0.1, 0.2))
    _feed(node, topics.machine(topics.CMD_VEL), good, names.NETWORK_EMULATOR)
    assert loop.supervisor.setpoint(now_ns(node) / NS) == (0.1, 0.2)        # a good one still counts


@FUZZ
@given(st.lists(st.one_of(st.tuples(st.just("odom"), st.one_of(odometries(), garbage)),
                          st.tuples(st.just("mission"), st.one_of(paths(), garbage)),
                          st.tuples(st.just("status"), st.one_of(diagnostic_arrays(), garbage)),
                          st.tuples(st.just("estop"), st.builds(lambda b: serialize_message(Bool(data=b)), st.booleans()))),
                min_size=1, max_size=6))
def test_position_controller_inputs(nodes, msgs):
    node = nodes("position")
    side = node.stepper
    topic = {"odom": topics.remote(topics.ODOM), "mission": topics.MISSION, "estop": topics.remote(topics.ESTOP),
             "status": topics.remote(topics.BASE_STATUS_NAME)}
    for kind, data in msgs:
        _feed(node, topic[kind], data, names.OPERATOR_CONSOLE if kind == "mission" else names.NETWORK_EMULATOR)
    pose = side.controller.pose
    assert pose is None or all(math.isfinite(c) for c in pose)
    good = codec.encode(topics.remote(topics.ODOM), PoseSample(now_ns(node), 0.5, 0.25, 0.1, 0.0, 0.0))
    _feed(node, topics.remote(topics.ODOM), good, names.NETWORK_EMULATOR)
    assert side.controller.pose == pytest.approx((0.5, 0.25, 0.1))
    assert side.controller.status.state.value in ("idle", "running", "paused", "done", "aborted", "refused")


@FUZZ
@given(st.lists(st.one_of(st.tuples(st.just("joints"), st.one_of(joint_states(), garbage)),
                          st.tuples(st.just("goal"), st.one_of(trajectories(), garbage))), min_size=1, max_size=6))
def test_arm_controller_inputs(nodes, msgs):
    node = nodes("arm")
    side = node.stepper
    for kind, data in msgs:
        topic = side.inputs[0].topic if kind == "joints" else side.inputs[1].topic
        _feed(node, topic, data, names.NETWORK_EMULATOR if kind == "joints" else names.OPERATOR_CONSOLE)
    q = side.tracking.q
    assert q is None or all(math.isfinite(v) for v in q)
    good = codec.encode(side.inputs[0].topic, JointSample(now_ns(node), (0.9, -2.1, 0.0), (0.0, 0.0, 0.0), ()))
    _feed(node, side.inputs[0].topic, good, names.NETWORK_EMULATOR)
    assert side.tracking.q == pytest.approx((0.9, -2.1, 0.0))


@FUZZ
@given(st.lists(st.one_of(st.tuples(st.just("odom"), st.one_of(odometries(), garbage)),
                          st.tuples(st.just("joints"), st.one_of(joint_states(), garbage)),
                          st.tuples(st.just("mission"), st.one_of(paths(), garbage))), min_size=1, max_size=8))
def test_camera_inputs(nodes, msgs):
    node = nodes("camera")
    camera = node.camera
    topic = {"odom": topics.machine(topics.ODOM), "joints": topics.machine(topics.JOINT_STATES),
             "mission": topics.machine(topics.MISSION_NAME)}
    for kind, data in msgs:
        _feed(node, topic[kind], data, names.NETWORK_EMULATOR if kind == "mission" else names.PLANT)
    frames = camera.frames
    camera.adapter.start(now_ns(node))                  # no report timeout yet, and at the configured setting:
    camera.adapter.index = 0                            # every instant has a frame
    camera._frames.next_ns = now_ns(node)               # a frame is due: made from whatever was accepted
    node._tick()
    assert camera.frames == frames + (camera._pose is not None)
    good = codec.encode(topics.machine(topics.ODOM), PoseSample(now_ns(node), 0.5, 0.25, 0.1, 0.0, 0.0))
    _feed(node, topics.machine(topics.ODOM), good, names.PLANT)
    assert (camera._pose.x, camera._pose.y) == (0.5, 0.25)


@FUZZ
@given(st.lists(st.one_of(diagnostic_arrays(), garbage), min_size=1, max_size=6),
       st.lists(st.one_of(images(), garbage), min_size=1, max_size=6))
def test_the_cameras_reports_and_the_receivers_frames(nodes, reports, frames):
    """Every message on the camera's report port is taken as a report or refused and counted; the
    receiver survives any frame and still reports, and a good report still counts."""
    camera, receiver = nodes("camera").camera, nodes("camera_receiver")
    taken = camera.reports + sum(camera.refusals.counts.values())
    for data in reports:
        _feed(nodes("camera"), topics.machine(topics.CAMERA_FEEDBACK), data, names.NETWORK_EMULATOR)
    assert camera.reports + sum(camera.refusals.counts.values()) == taken + len(reports)
    assert 0 <= camera.adapter.index < len(camera.adapter.levels)
    before, flooded = camera.reports, camera.refusals.counts.get("flood", 0)
    for data in frames:
        _feed(receiver, topics.remote(topics.CAMERA_IMAGE), data, names.NETWORK_EMULATOR)
    receiver.receiver._next_ns = now_ns(receiver)
    receiver._tick()
    report = codec.encode(topics.machine(topics.CAMERA_FEEDBACK), report_status(
        ReceiverReport(now_ns(receiver), 1, 100, 0.01, 0.02, now_ns(receiver) - 10**7, receiver.receiver.frames)))
    _feed(nodes("camera"), topics.machine(topics.CAMERA_FEEDBACK), report, names.NETWORK_EMULATOR)
    assert camera.reports + camera.refusals.counts.get("flood", 0) == before + flooded + 1   # taken, or over the rate


@FUZZ
@given(st.lists(st.one_of(diagnostic_arrays(), garbage), min_size=1, max_size=6))
def test_console_status_inputs(nodes, msgs):
    from excavator_ros.console import progress_line
    operator = nodes("console")
    for data in msgs:
        for receive in operator.receivers.values():
            receive(data)
        assert isinstance(progress_line(operator.status), str)
