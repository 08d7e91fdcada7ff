"""Conversions between standard ROS messages and the plain tuples the cores use.

Shared by the ROS nodes and the batch runner, so both write the very same messages. Every
``*_from_*`` function validates what it reads and raises :class:`MessageError` naming the
problem; nodes log it and keep their previous state.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, Iterable, Sequence

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from excavator_common.topics import WHEEL_JOINTS

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"


class MessageError(ValueError):
    """A received message is malformed or carries non-finite values."""


def to_stamp(t_ns: int) -> Time:
    """``builtin_interfaces/Time`` from integer nanoseconds."""
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def stamp_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def require_plausible_stamp(what: str, sample_ns: int, now_ns: int, max_age_s: float = 5.0,
                            max_lead_s: float = 0.5) -> None:
    """Refuse a sample stamped more than ``max_lead_s`` ahead of the local clock or older than
    ``max_age_s`` (clocks of the two sides must agree within the lead, e.g. by NTP or PTP)."""
    skew_s = (sample_ns - now_ns) / 1e9
    if skew_s > max_lead_s or skew_s < -max_age_s:
        raise MessageError(f"{what} stamped {skew_s:+.3f} s from the local clock (accepted: -{max_age_s} .. "
                           f"+{max_lead_s} s); are the clocks of the two sides synchronised?")


def require_finite(what: str, values: Iterable[float]) -> None:
    for v in values:
        if not math.isfinite(v):
            raise MessageError(f"{what} contains a non-finite value ({v!r})")


def odometry(t_ns: int, pose: Sequence[float], v: float, omega: float,
             frame_id: str = ODOM_FRAME, child_frame_id: str = BASE_FRAME) -> Odometry:
    """Base pose (x, y, theta) and body velocity as ``nav_msgs/Odometry``."""
    msg = Odometry()
    msg.header.stamp = to_stamp(t_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(pose[0])
    msg.pose.pose.position.y = float(pose[1])
    msg.pose.pose.orientation.z = math.sin(pose[2] / 2.0)
    msg.pose.pose.orientation.w = math.cos(pose[2] / 2.0)
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(omega)
    return msg


def pose_from_odometry(msg: Odometry) -> tuple[float, float, float]:
    """(x, y, theta) from ``nav_msgs/Odometry`` (planar: yaw from the quaternion)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    require_finite("odometry pose", (p.x, p.y, q.x, q.y, q.z, q.w))
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if norm < 1e-6:
        raise MessageError("odometry orientation is a zero quaternion")
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return p.x, p.y, yaw


def twist_stamped(t_ns: int, v: float, omega: float, frame_id: str = BASE_FRAME) -> TwistStamped:
    """Velocity setpoint (u1, u2) as ``geometry_msgs/TwistStamped``."""
    msg = TwistStamped()
    msg.header.stamp = to_stamp(t_ns)
    msg.header.frame_id = frame_id
    msg.twist.linear.x = float(v)
    msg.twist.angular.z = float(omega)
    return msg


def setpoint_from_twist(msg: TwistStamped, max_speed_m_s: float,
                        max_turn_rate_rad_s: float) -> tuple[float, float]:
    """(v, w) from ``TwistStamped``, refused if non-finite or beyond the given magnitudes."""
    v, w = msg.twist.linear.x, msg.twist.angular.z
    require_finite("velocity command", (v, w, msg.twist.linear.y, msg.twist.linear.z,
                                         msg.twist.angular.x, msg.twist.angular.y))
    if abs(v) > max_speed_m_s or abs(w) > max_turn_rate_rad_s:
        raise MessageError(f"velocity command ({v:.3g} m/s, {w:.3g} rad/s) exceeds the limits "
                           f"({max_speed_m_s} m/s, {max_turn_rate_rad_s} rad/s)")
    return v, w


def joint_state(t_ns: int, names: Sequence[str], position: Sequence[float] = (),
                velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> JointState:
    """``sensor_msgs/JointState`` from sequences (any may be empty)."""
    msg = JointState()
    msg.header.stamp = to_stamp(t_ns)
    msg.name = list(names)
    msg.position = [float(x) for x in position]
    msg.velocity = [float(x) for x in velocity]
    msg.effort = [float(x) for x in effort]
    return msg


def efforts_by_name(msg: JointState, joints: Sequence[str]) -> tuple[float, ...]:
    """Efforts of ``joints`` (in that order) from a ``JointState`` command, validated."""
    if len(msg.effort) != len(msg.name):
        raise MessageError(f"torque command has {len(msg.name)} names but {len(msg.effort)} efforts")
    efforts = dict(zip(msg.name, msg.effort))
    missing = [j for j in joints if j not in efforts]
    if missing:
        raise MessageError(f"torque command lacks joint(s) {missing}; got {list(msg.name)}")
    tau = tuple(efforts[j] for j in joints)
    require_finite("torque command", tau)
    return tau


def wheel_torques_from_msg(msg: JointState) -> tuple[float, float]:
    """(tau_R, tau_L) from a ``JointState`` effort command naming both wheel joints."""
    return efforts_by_name(msg, WHEEL_JOINTS)  # type: ignore[return-value]


def joint_sample(msg: JointState, joints: Sequence[str]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(positions, velocities) of ``joints`` from a ``JointState`` sample, validated."""
    if len(msg.position) != len(msg.name) or len(msg.velocity) != len(msg.name):
        raise MessageError(f"joint state has {len(msg.name)} names, {len(msg.position)} positions and "
                           f"{len(msg.velocity)} velocities")
    index = {name: i for i, name in enumerate(msg.name)}
    missing = [j for j in joints if j not in index]
    if missing:
        raise MessageError(f"joint state lacks joint(s) {missing}; got {list(msg.name)}")
    q = tuple(msg.position[index[j]] for j in joints)
    dq = tuple(msg.velocity[index[j]] for j in joints)
    require_finite("joint state", q + dq)
    return q, dq


def joint_trajectory(t_ns: int, joints: Sequence[str],
                     key_poses: Sequence[tuple[float, Sequence[float]]]) -> JointTrajectory:
    """``trajectory_msgs/JointTrajectory`` of (seconds from start, positions) key poses."""
    msg = JointTrajectory()
    msg.header.stamp = to_stamp(t_ns)
    msg.joint_names = list(joints)
    for t_s, q in key_poses:
        point = JointTrajectoryPoint(positions=[float(v) for v in q])
        ns = round(t_s * 1e9)
        point.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        msg.points.append(point)
    return msg


def key_poses_from_trajectory(msg: JointTrajectory, joints: Sequence[str]) -> list[tuple[float, tuple[float, ...]]]:
    """(seconds from start, positions in ``joints`` order) of a goal; validated for shape and finiteness."""
    if sorted(msg.joint_names) != sorted(joints):
        raise MessageError(f"arm goal names joints {list(msg.joint_names)}; expected {list(joints)}")
    if not msg.points:
        raise MessageError("arm goal has no points")
    order = [list(msg.joint_names).index(j) for j in joints]
    poses = []
    for i, point in enumerate(msg.points, start=1):
        if len(point.positions) != len(joints):
            raise MessageError(f"arm goal point {i} has {len(point.positions)} positions, expected {len(joints)}")
        q = tuple(point.positions[k] for k in order)
        require_finite(f"arm goal point {i}", q)
        poses.append((point.time_from_start.sec + point.time_from_start.nanosec * 1e-9, q))
    return poses


def path(t_ns: int, points: Sequence[Sequence[float]], frame_id: str = ODOM_FRAME) -> Path:
    """``nav_msgs/Path`` of (x, y) or (x, y, theta) points."""
    msg = Path()
    msg.header.stamp = to_stamp(t_ns)
    msg.header.frame_id = frame_id
    for point in points:
        pose = PoseStamped()
        pose.header = msg.header
        pose.pose.position.x = float(point[0])
        pose.pose.position.y = float(point[1])
        theta = float(point[2]) if len(point) > 2 else 0.0
        pose.pose.orientation.z = math.sin(theta / 2.0)
        pose.pose.orientation.w = math.cos(theta / 2.0)
        msg.poses.append(pose)
    return msg


def waypoints_from_path(msg: Path) -> list[tuple[float, float]]:
    """(x, y) waypoints of a ``nav_msgs/Path`` mission."""
    points = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
    if not points:
        raise MessageError("mission path has no poses")
    for i, (x, y) in enumerate(points, start=1):
        if not (math.isfinite(x) and math.isfinite(y)):
            raise MessageError(f"mission waypoint {i} ({x!r}, {y!r}) is not finite")
    return points


def diagnostics(t_ns: int, statuses: Sequence[tuple[str, int, str, dict[str, object]]]) -> DiagnosticArray:
    """``DiagnosticArray`` from (name, level, message, key-values) tuples."""
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(t_ns)
    for name, level, message, values in statuses:
        status = DiagnosticStatus(level=bytes([level]), name=name, message=message)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg.status.append(status)
    return msg


def diagnostic_values(status: DiagnosticStatus) -> dict[str, str]:
    """Key-values of one ``DiagnosticStatus`` as a dict."""
    return {kv.key: kv.value for kv in status.values}


def type_name(msg: object) -> str:
    """The ROS 2 type name of a message instance, e.g. ``nav_msgs/msg/Odometry``."""
    package = type(msg).__module__.split(".")[0]
    return f"{package}/msg/{type(msg).__name__}"


def message_class(type_name: str) -> Any:
    """The rclpy message class of a type name such as ``nav_msgs/msg/Odometry``."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)
