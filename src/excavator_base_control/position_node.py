"""Position controller node, remote: backstepping (20)-(22) on every arriving state packet.

Event-driven: it computes one command per ``/remote/odom`` packet and sends it at once on
``/remote/cmd_vel`` stamped with the sample it answers. Operator missions (``nav_msgs/Path``)
are planned from the latest measured pose into a timed trajectory; an operator e-stop aborts the
mission.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from std_msgs.msg import Bool

from excavator_base_control.backstepping import BacksteppingGains
from excavator_base_control.position_controller import (MissionError, MissionSettings, PositionController,
                                                        mission_status_entry)
from excavator_base_control.trajectory import MotionLimits, TrajectoryError
from excavator_common import messages as m
from excavator_common import names, topics
from excavator_common.qos import COMMAND_STREAM, LATCHED_STATE, SENSOR_STREAM
from excavator_common.ros import NS, BurstLogger, declare_dataclass, now_ns, spin_node


class PositionControllerNode(Node):
    def __init__(self) -> None:
        super().__init__(names.POSITION_CONTROLLER)
        self.controller = PositionController(declare_dataclass(self, BacksteppingGains, "gains"),
                                             declare_dataclass(self, MotionLimits, "limits"),
                                             declare_dataclass(self, MissionSettings, "mission"))
        self._cmd_pub = self.create_publisher(TwistStamped, topics.remote(topics.CMD_VEL), COMMAND_STREAM)
        self._ref_pub = self.create_publisher(Odometry, topics.BASE_REFERENCE, SENSOR_STREAM)
        self._status_pub = self.create_publisher(DiagnosticArray, topics.MISSION_STATUS, LATCHED_STATE)
        self._path_pub = self.create_publisher(Path, topics.PLANNED_PATH, LATCHED_STATE)
        self.create_subscription(Odometry, topics.remote(topics.ODOM), self._on_state, SENSOR_STREAM)
        self.create_subscription(Path, topics.MISSION, self._on_mission, LATCHED_STATE)
        self.create_subscription(Bool, topics.remote(topics.ESTOP), self._on_estop, COMMAND_STREAM)
        self.create_subscription(DiagnosticArray, topics.remote(topics.BASE_STATUS_NAME), self._on_machine_status,
                                 COMMAND_STREAM)
        self._reject_state = BurstLogger(self, "state packet")
        self._mission_stamp_ns = 0
        self._started_ns = now_ns(self)
        self._pending_mission: Path | None = None
        self._last_status = self.controller.status
        self._publish_status(now_ns(self))
        self.get_logger().info("position controller ready: waiting for state packets and missions")

    def _publish_status(self, t_ns: int) -> None:
        status = self.controller.status
        self._status_pub.publish(m.diagnostics(t_ns, [mission_status_entry(status, self._mission_stamp_ns)]))
        if status.state != self._last_status.state:
            self.get_logger().info(f"mission {status.mission_id}: {status.state.value} {status.message}")
        self._last_status = status

    def _on_state(self, msg: Odometry) -> None:
        t_ns = now_ns(self)
        sample_ns = m.stamp_ns(msg.header.stamp)
        try:
            pose = m.pose_from_odometry(msg)
            m.require_plausible_stamp("state packet", sample_ns, t_ns)
        except m.MessageError as exc:
            self._reject_state(exc)
            return
        if self._pending_mission is not None:
            self.controller.pose = pose
            self._start_mission(self._pending_mission, t_ns)
            self._pending_mission = None
        cmd = self.controller.on_state(sample_ns / NS, pose, t_ns / NS)
        self._cmd_pub.publish(m.twist_stamped(sample_ns, cmd.v, cmd.omega))
        if cmd.reference is not None:
            ref = cmd.reference
            self._ref_pub.publish(m.odometry(sample_ns, (ref.x, ref.y, ref.theta), ref.v, ref.omega))
            self._publish_status(t_ns)
        elif self.controller.status != self._last_status:
            self._publish_status(t_ns)

    def _on_mission(self, msg: Path) -> None:
        if m.stamp_ns(msg.header.stamp) < self._started_ns:
            self.get_logger().warning("ignoring a mission sent before this controller started; "
                                      "send it again to run it")
            return
        if self.controller.pose is None:
            self.get_logger().info("mission received before the first state packet: it starts "
                                   "when the machine reports its pose")
            self._pending_mission = msg
            return
        self._start_mission(msg, now_ns(self))

    def _start_mission(self, msg: Path, t_ns: int) -> None:
        self._mission_stamp_ns = m.stamp_ns(msg.header.stamp)
        try:
            waypoints = m.waypoints_from_path(msg)
            trajectory = self.controller.start_waypoint_mission(t_ns / NS, waypoints)
        except (m.MessageError, MissionError, TrajectoryError) as exc:
            self.get_logger().error(f"mission refused: {exc}")
            self.controller.refuse(str(exc))
            self._publish_status(t_ns)
            return
        self.get_logger().info(f"mission {self.controller.status.mission_id}: {len(waypoints)} waypoints, "
                               f"{trajectory.length_m:.2f} m in {trajectory.duration_s:.1f} s")
        path = trajectory.path()
        self._path_pub.publish(m.path(t_ns, path[::10] + path[-1:]))
        self._publish_status(t_ns)

    def _on_machine_status(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == "base":
                self.controller.on_machine_state(m.diagnostic_values(status).get("state", ""))
                if self.controller.status != self._last_status:
                    self._publish_status(now_ns(self))

    def _on_estop(self, msg: Bool) -> None:
        if msg.data:
            self.controller.abort("operator e-stop")
            self._publish_status(now_ns(self))


def main(args: list[str] | None = None) -> int:
    return spin_node(PositionControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
