"""Property-based bad input: every subscriber of every node fed generated malformed messages.

NaN, inf and huge values, arrays of the wrong length, empty, unknown or repeated joint names,
stamps far in the future or the past, in any order mixed with good messages. No callback may
raise, no state may turn non-finite or leave its bounds, good messages after bad ones are still
followed, and a burst of bad messages gives one log line, not one per message.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from excavator_common import messages as m
from excavator_common import topics
from excavator_common.ros import BurstLogger, now_ns

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
NS = 1_000_000_000

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                   st.sampled_from([0.0, -0.0, 1e300, -1e300, 1e-300, math.nan, math.inf, -math.inf]))
small_floats = st.floats(-3.0, 3.0)
names = st.sampled_from([*topics.ARM_JOINTS, *topics.WHEEL_JOINTS, "", "boom", "wheel", "ünïcode", "x" * 300])
name_lists = st.one_of(st.lists(names, max_size=6), st.just(list(topics.ARM_JOINTS)),
                       st.just(list(topics.WHEEL_JOINTS)), st.just([topics.ARM_JOINTS[0]] * 3))
arrays = st.lists(floats, max_size=6)


@st.composite
def stamps(draw, node_now_ns: int | None = None):
    """A stamp near now, far in the future, far in the past, or zero."""
    base = node_now_ns if node_now_ns is not None else 1_700_000_000 * NS
    offset_s = draw(st.one_of(st.floats(-0.2, 0.2), st.floats(-1e6, 1e6), st.sampled_from([-1e9, 1e8])))
    t = max(0, min(int(base + offset_s * NS), (2**31 - 1) * NS))
    return Time(sec=t // NS, nanosec=t % NS)


@st.composite
def joint_states(draw):
    msg = JointState(name=draw(name_lists), position=draw(arrays), velocity=draw(arrays), effort=draw(arrays))
    msg.header.stamp = draw(stamps())
    return msg


@st.composite
def odometries(draw):
    msg = Odometry()
    msg.header.stamp = draw(stamps())
    p = msg.pose.pose
    p.position.x, p.position.y = draw(floats), draw(floats)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (draw(floats) for _ in range(4))
    msg.twist.twist.linear.x = draw(floats)
    return msg


@st.composite
def twists(draw):
    msg = TwistStamped()
    msg.header.stamp = draw(stamps())
    msg.twist.linear.x, msg.twist.angular.z = draw(floats), draw(floats)
    msg.twist.linear.y = draw(floats)
    return msg


@st.composite
def paths(draw):
    msg = Path()
    msg.header.stamp = draw(stamps())
    for _ in range(draw(st.integers(0, 5))):
        pose = PoseStamped()
        pose.pose.position.x, pose.pose.position.y = draw(st.one_of(floats, small_floats)), draw(floats)
        msg.poses.append(pose)
    return msg


@st.composite
def trajectories(draw):
    msg = JointTrajectory(joint_names=draw(name_lists))
    msg.header.stamp = draw(stamps())
    for _ in range(draw(st.integers(0, 4))):
        point = JointTrajectoryPoint(positions=draw(arrays))
        point.time_from_start.sec = draw(st.integers(-5, 100))
        msg.points.append(point)
    return msg


@pytest.fixture(scope="module")
def ros_context():
    import os
    import random
    os.environ["ROS_DOMAIN_ID"] = str(random.randint(101, 200))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rclpy.init()
    yield
    rclpy.try_shutdown()


def _fresh(msg, node):
    """The same message stamped now (a good sample, as far as timing goes)."""
    msg.header.stamp = m.to_stamp(now_ns(node))
    return msg


@pytest.fixture(scope="module")
def nodes(ros_context):
    """``nodes("plant")``: the node under test, built once per module in this process."""
    from excavator_arm_control.node import ArmControllerNode
    from excavator_base_control.position_node import PositionControllerNode
    from excavator_base_control.velocity_node import VelocityControllerNode
    from excavator_plant.node import PlantNode
    from operator_console.console import Operator
    classes = {"plant": PlantNode, "velocity": VelocityControllerNode, "position": PositionControllerNode,
               "arm": ArmControllerNode, "console": Operator}
    made: dict[str, object] = {}

    def get(name: str) -> object:
        if name not in made:
            made[name] = classes[name]()
        return made[name]
    yield get
    for node in made.values():
        getattr(node, "node", node).destroy_node()      # the console wraps its node


@pytest.fixture(scope="module")
def plant(nodes):
    return nodes("plant")


@pytest.fixture(scope="module")
def velocity(nodes):
    return nodes("velocity")


@pytest.fixture(scope="module")
def position(nodes):
    return nodes("position")


@pytest.fixture(scope="module")
def arm(nodes):
    return nodes("arm")


@FUZZ
@given(st.lists(st.one_of(joint_states(), st.builds(lambda: m.joint_state(0, topics.WHEEL_JOINTS, effort=(0.5, -0.5)))),
                min_size=1, max_size=8),
       st.lists(joint_states(), min_size=1, max_size=4))
def test_plant_torque_subscribers(plant, wheel_msgs, arm_msgs):
    for msg in wheel_msgs:
        plant._on_torque(msg)
    for msg in arm_msgs:
        plant._on_arm_torque(msg)
    assert np.isfinite(plant.plant.state).all() and np.isfinite(plant.plant.torque).all()
    assert all(abs(t) <= plant.plant.params.torque_limit_nm for t in plant.plant.torque)
    assert np.isfinite(plant.arm.q).all() and np.isfinite(plant.arm.torque).all()
    plant._on_torque(m.joint_state(0, topics.WHEEL_JOINTS, effort=(0.25, 0.125)))   # a good one still counts
    assert tuple(plant.plant.torque) == (0.25, 0.125)


@FUZZ
@given(st.lists(st.one_of(twists(), joint_states(), st.builds(Bool, data=st.booleans())), min_size=1, max_size=8))
def test_velocity_controller_subscribers(velocity, msgs):
    for msg in msgs:
        if isinstance(msg, TwistStamped):
            velocity._on_command(msg)
        elif isinstance(msg, JointState):
            velocity._on_wheels(msg)
        else:
            velocity._on_estop(msg)
    now = now_ns(velocity) / NS
    v, w = velocity.supervisor.setpoint(now)
    assert math.isfinite(v) and math.isfinite(w)
    assert abs(v) <= velocity.loop.max_speed_m_s and abs(w) <= velocity.loop.max_turn_rate_rad_s
    assert math.isfinite(velocity.pi.integral_v) and math.isfinite(velocity.pi.integral_w)
    velocity._on_estop(Bool(data=False))
    velocity._on_command(m.twist_stamped(now_ns(velocity), 0.1, 0.2))          # a good one still counts
    assert velocity.supervisor._setpoint == (0.1, 0.2)


@FUZZ
@given(st.lists(st.one_of(odometries(), paths(), st.builds(Bool, data=st.booleans())), min_size=1, max_size=6))
def test_position_controller_subscribers(position, msgs):
    for msg in msgs:
        if isinstance(msg, Odometry):
            position._on_state(msg)
        elif isinstance(msg, Path):
            position._on_mission(_fresh(msg, position) if msg.poses and math.isfinite(msg.poses[0].pose.position.x)
                                 else msg)
        else:
            position._on_estop(msg)
    pose = position.controller.pose
    assert pose is None or all(math.isfinite(c) for c in pose)
    good = _fresh(m.odometry(0, (0.5, 0.25, 0.1), 0.0, 0.0), position)
    position._on_state(good)
    assert position.controller.pose == pytest.approx((0.5, 0.25, 0.1))


@FUZZ
@given(st.lists(st.one_of(joint_states(), trajectories()), min_size=1, max_size=6))
def test_arm_controller_subscribers(arm, msgs):
    for msg in msgs:
        if isinstance(msg, JointState):
            arm._on_state(msg)
        else:
            arm._on_goal(_fresh(msg, arm))
    q = arm.tracking.q
    assert q is None or all(math.isfinite(v) for v in q)
    good = _fresh(m.joint_state(0, topics.ARM_JOINTS, (0.9, -2.1, 0.0), (0.0, 0.0, 0.0)), arm)
    arm._on_state(good)
    assert arm.tracking.q == pytest.approx((0.9, -2.1, 0.0))


def test_a_burst_of_bad_messages_gives_one_log_line():
    lines: list[str] = []

    class Logger:
        def error(self, text: str) -> None:
            lines.append(text)

    class FakeNode:
        def get_logger(self) -> Logger:
            return Logger()

    log = BurstLogger(FakeNode(), "velocity command", quiet_period_s=5.0)   # type: ignore[arg-type]
    for i in range(500):
        log(f"bad value {i}")
    assert len(lines) == 1 and "bad value 0" in lines[0]


@st.composite
def diagnostic_arrays(draw):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    msg = DiagnosticArray()
    msg.header.stamp = draw(stamps())
    for _ in range(draw(st.integers(0, 3))):
        status = DiagnosticStatus(name=draw(st.sampled_from(["base", "mission", "arm", "", "x"])),
                                  message=draw(st.text(max_size=20)))
        keys = st.sampled_from(["state", "progress", "position_error_m", "mission_id", "mission_stamp_ns",
                                "goal_stamp_ns", "v_ref_m_s", "", "junk"])
        values = st.one_of(st.sampled_from(["running", "comm_lost", "estop", "awaiting_enable", "unauthorized",
                                            "done", "nan", "inf", "-1", ""]), st.text(max_size=12))
        status.values = [KeyValue(key=draw(keys), value=draw(values)) for _ in range(draw(st.integers(0, 5)))]
        msg.status.append(status)
    return msg


@FUZZ
@given(st.lists(diagnostic_arrays(), min_size=1, max_size=6))
def test_status_subscribers_of_the_remote_side_and_the_console(position, nodes, msgs):
    from operator_console.console import progress_line
    operator = nodes("console")
    for msg in msgs:
        position._on_machine_status(msg)
        operator._on_status(msg)
        operator._on_arm_status(msg)
        assert isinstance(progress_line(operator.status), str)
    assert position.controller.status.state.value in ("idle", "running", "done", "aborted", "refused")
