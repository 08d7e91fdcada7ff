"""Velocity controller node, at the machine: the PI loop (14)-(19) on every wheel sample.

The setpoint changes when a control packet arrives (event-driven actuator); the loop itself runs
locally on the 100 Hz wheel samples. The supervisor (see ``supervisor.py``) stops the base
(setpoint zero) when commands stop arriving, on a latched e-stop, and while a publisher other
than ``authority.allowed_publishers`` appears on the machine's command topics.
"""

from __future__ import annotations

from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from excavator_base_control.supervisor import CommandSupervisor, SupervisorState, base_status_entry
from excavator_base_control.velocity_pi import VelocityGains, VelocityLoopSettings, VelocityPI
from excavator_common import messages as m
from excavator_common import names, topics
from excavator_common.qos import COMMAND_STREAM, SENSOR_STREAM
from excavator_common.ros import NS, BurstLogger, CommandAuthority, declare_dataclass, now_ns, spin_node
from diagnostic_msgs.msg import DiagnosticArray
from excavator_plant.base_model import BaseParams, body_velocity


class VelocityControllerNode(Node):
    def __init__(self) -> None:
        super().__init__(names.VELOCITY_CONTROLLER)
        self.base = declare_dataclass(self, BaseParams, "base")
        gains = declare_dataclass(self, VelocityGains, "gains")
        self.loop = declare_dataclass(self, VelocityLoopSettings, "loop")
        self.pi = VelocityPI(gains, self.loop.torque_limit_nm)
        self.supervisor = CommandSupervisor(self.loop.watchdog_timeout_s, self.loop.resume_policy)
        self._torque_pub = self.create_publisher(JointState, topics.WHEEL_TORQUE_CMD, COMMAND_STREAM)
        self._status_pub = self.create_publisher(DiagnosticArray, topics.BASE_STATUS, COMMAND_STREAM)
        self.create_subscription(JointState, topics.WHEEL_STATES, self._on_wheels, SENSOR_STREAM)
        self.create_subscription(TwistStamped, topics.machine(topics.CMD_VEL), self._on_command, COMMAND_STREAM)
        self.create_subscription(Bool, topics.machine(topics.ESTOP), self._on_estop, COMMAND_STREAM)
        allowed = self.declare_parameter("authority.allowed_publishers", [names.NETWORK_EMULATOR]).value
        self.authority = CommandAuthority(self, [topics.machine(topics.CMD_VEL), topics.machine(topics.ESTOP)],
                                          list(allowed), self.supervisor.on_authority,
                                          self.declare_parameter("authority.check_period_s", 0.2).value)
        self._reject_wheels = BurstLogger(self, "wheel state")
        self._reject_command = BurstLogger(self, "velocity command")
        self._last_sample_ns: int | None = None
        self._state = SupervisorState.WAITING
        self._next_status_ns = 0
        self.get_logger().info(f"velocity loop ready: watchdog {self.loop.watchdog_timeout_s} s, resume "
                               f"{self.loop.resume_policy}, torque limit {self.loop.torque_limit_nm} N m, "
                               f"commands only from {list(allowed)}")

    def _on_command(self, msg: TwistStamped) -> None:
        try:
            v, w = m.setpoint_from_twist(msg, self.loop.max_speed_m_s, self.loop.max_turn_rate_rad_s)
        except m.MessageError as exc:
            self._reject_command(exc)
            return
        self.supervisor.on_command(now_ns(self) / NS, v, w)

    def _on_estop(self, msg: Bool) -> None:
        if msg.data and not self.supervisor.estop_latched:
            self.get_logger().warning("e-stop ENGAGED: base stopped until released")
        elif not msg.data and self.supervisor.state(now_ns(self) / NS) in (
                SupervisorState.ESTOP, SupervisorState.AWAITING_ENABLE, SupervisorState.COMM_LOST):
            self.get_logger().warning("released by the operator")
        self.supervisor.on_estop(bool(msg.data))

    def _on_wheels(self, msg: JointState) -> None:
        try:
            rates = dict(zip(msg.name, msg.velocity))
            w_right, w_left = rates[topics.WHEEL_JOINTS[0]], rates[topics.WHEEL_JOINTS[1]]
            m.require_finite("wheel rates", (w_right, w_left))
        except (KeyError, m.MessageError) as exc:
            self._reject_wheels(f"missing or non-finite wheel rate ({exc})")
            return
        sample_ns = m.stamp_ns(msg.header.stamp)
        dt = self.loop.nominal_period_s if self._last_sample_ns is None else \
            min(max((sample_ns - self._last_sample_ns) / NS, 0.0), 0.1)
        self._last_sample_ns = sample_ns
        now_s = now_ns(self) / NS
        state = self.supervisor.state(now_s)
        if state is not self._state:
            self._report_transition(state)
        v_ref, w_ref = self.supervisor.setpoint(now_s)
        v, w = body_velocity(w_right, w_left, self.base)
        tau = self.pi.update(v_ref, w_ref, v, w, dt)
        self._torque_pub.publish(m.joint_state(sample_ns, topics.WHEEL_JOINTS, effort=tau))
        if sample_ns >= self._next_status_ns or state is not self._state:
            self._next_status_ns = sample_ns + round(self.loop.status_period_s * NS)
            self._status_pub.publish(m.diagnostics(sample_ns, [base_status_entry(state, (v_ref, w_ref), (v, w))]))
        self._state = state

    def _report_transition(self, state: SupervisorState) -> None:
        log = self.get_logger()
        if state is SupervisorState.COMM_LOST:
            log.error(f"watchdog: no control packet for {self.supervisor.timeout_s} s, stopping the base")
        elif state is SupervisorState.AWAITING_ENABLE:
            log.warning("control packets are back; the base stays stopped until the operator releases it "
                        "(excavator-console release)")
        elif state is SupervisorState.UNAUTHORIZED:
            log.error(f"commands refused: unexpected publisher(s) {', '.join(self.supervisor.intruders)}")
        elif state is SupervisorState.RUNNING and self._state is SupervisorState.COMM_LOST:
            log.info("control packets are back: resuming (automatic resume)")
        elif state is SupervisorState.RUNNING:
            log.info("following remote commands")


def main(args: list[str] | None = None) -> int:
    return spin_node(VelocityControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
