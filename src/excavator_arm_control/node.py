"""Arm controller node: CTC (23) or the robust law (24)-(35), one command per joint sample.

Placement ``remote`` (default) subscribes to the remote-side joint states, so feedback crosses
the network; ``machine`` runs next to the plant and only operator goals cross the network.
Malformed joint states are refused (one log line per burst) and no command is sent for them:
the machine keeps applying the last one until its own watchdog takes over.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from excavator_arm_control.computed_torque import ComputedTorqueController, CtcGains
from excavator_arm_control.robust import RobustController, RobustGains
from excavator_arm_control.tracking import ArmTracking, GoalState
from excavator_arm_control.trajectory import ArmTrajectoryError, JointLimits
from excavator_common import messages as m
from excavator_common import topics
from excavator_common.qos import COMMAND_STREAM, LATCHED_STATE, SENSOR_STREAM
from excavator_common.ros import NS, BurstLogger, StartupError, declare_dataclass, now_ns, spin_node
from excavator_plant.arm_model import ArmModel, ArmParams, warm_up

NODE_NAME = "arm_controller"


class ArmControllerNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        kind = self.declare_parameter("controller", "rc").value
        placement = self.declare_parameter("placement", "remote").value
        reference_time = self.declare_parameter("reference_time", "stamp").value
        if kind not in ("ctc", "rc") or placement not in ("remote", "machine") or \
                reference_time not in ("stamp", "arrival"):
            raise StartupError(f"controller must be ctc|rc, placement remote|machine and reference_time "
                               f"stamp|arrival; got {kind!r}, {placement!r}, {reference_time!r}")
        warm_up()  # compile the arm core before the first joint state arrives
        nominal = declare_dataclass(self, ArmParams, "arm").with_payload(0.0)  # the payload is unknown
        law = ComputedTorqueController(ArmModel(nominal), declare_dataclass(self, CtcGains, "ctc")) \
            if kind == "ctc" else RobustController(nominal, declare_dataclass(self, RobustGains, "rc"))
        self.tracking = ArmTracking(law, declare_dataclass(self, JointLimits, "limits"), reference_time)
        ns = topics.REMOTE_NS if placement == "remote" else topics.MACHINE_NS
        self._cmd_pub = self.create_publisher(JointState, f"{ns}/{topics.ARM_TORQUE_CMD}", COMMAND_STREAM)
        self._ref_pub = self.create_publisher(JointState, f"{ns}/{topics.ARM_REFERENCE}", SENSOR_STREAM)
        self._status_pub = self.create_publisher(DiagnosticArray, f"{ns}/{topics.ARM_STATUS}", LATCHED_STATE)
        self.create_subscription(JointState, f"{ns}/{topics.JOINT_STATES}", self._on_state, SENSOR_STREAM)
        self.create_subscription(JointTrajectory, f"{ns}/{topics.ARM_GOAL}", self._on_goal, LATCHED_STATE)
        self._reject_state = BurstLogger(self, "joint state")
        self._started_ns = now_ns(self)
        self._goal_stamp_ns = 0
        self._pending: JointTrajectory | None = None
        self._next_status_ns = 0
        self._publish_status(self._started_ns)
        self.get_logger().info(f"arm controller ready: {kind.upper()} at the {placement} side, "
                               f"reference at the sample {reference_time}")

    def _publish_status(self, t_ns: int) -> None:
        st = self.tracking.status
        self._status_pub.publish(m.diagnostics(t_ns, [(
            "arm", 0 if st.state is not GoalState.REFUSED else 1, st.message or st.state.value,
            {"goal_id": st.goal_id, "goal_stamp_ns": self._goal_stamp_ns, "state": st.state.value,
             "progress": f"{st.progress:.3f}", "max_joint_error_rad": f"{st.max_joint_error_rad:.5f}"})]))

    def _on_goal(self, msg: JointTrajectory) -> None:
        if m.stamp_ns(msg.header.stamp) < self._started_ns:
            self.get_logger().warning("ignoring an arm goal sent before this controller started")
            return
        if self.tracking.q is None:
            self._pending = msg
            return
        self._start_goal(msg, now_ns(self))

    def _start_goal(self, msg: JointTrajectory, t_ns: int) -> None:
        self._goal_stamp_ns = m.stamp_ns(msg.header.stamp)
        try:
            key_poses = m.key_poses_from_trajectory(msg, topics.ARM_JOINTS)
            trajectory = self.tracking.start_goal(t_ns / NS, key_poses)
        except (m.MessageError, ArmTrajectoryError) as exc:
            self.get_logger().error(f"arm goal refused: {exc}")
            self.tracking.refuse(str(exc))
        else:
            self.get_logger().info(f"arm goal {self.tracking.status.goal_id}: {len(key_poses)} key poses "
                                   f"over {trajectory.duration_s:.1f} s")
        self._publish_status(t_ns)

    def _on_state(self, msg: JointState) -> None:
        t_ns = now_ns(self)
        sample_ns = m.stamp_ns(msg.header.stamp)
        try:
            q, dq = m.joint_sample(msg, topics.ARM_JOINTS)
            m.require_plausible_stamp("joint state", sample_ns, t_ns)
        except m.MessageError as exc:
            self._reject_state(exc)
            return
        if self._pending is not None:
            self.tracking.q = q
            self._start_goal(self._pending, t_ns)
            self._pending = None
        before = self.tracking.status.state
        tau, ref = self.tracking.on_state(sample_ns / NS, q, dq, t_ns / NS)
        self._cmd_pub.publish(m.joint_state(sample_ns, topics.ARM_JOINTS, effort=tau))
        self._ref_pub.publish(m.joint_state(sample_ns, topics.ARM_JOINTS, ref.q, ref.dq))
        state = self.tracking.status.state
        if state is not before or (state is GoalState.RUNNING and t_ns >= self._next_status_ns):
            self._next_status_ns = t_ns + NS // 2
            self._publish_status(t_ns)
            if state is GoalState.DONE:
                self.get_logger().info(f"arm goal {self.tracking.status.goal_id} done")


def main(args: list[str] | None = None) -> int:
    return spin_node(ArmControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
