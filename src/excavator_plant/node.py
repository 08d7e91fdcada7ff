"""Plant node: the excavator base and arm integrated in real time at the machine.

Samples are clock-driven on exact multiples of their periods (base pose every 0.05 s, wheel and
arm joint states every 10 ms) and stamped with their sample instant; the models are integrated
with fixed substeps up to each sample instant, however late the timer fires. Wheel and arm torque
commands apply on arrival (zero-order hold, saturated); malformed or non-finite commands are
logged and ignored. Without arm commands the arm holds its pose, without wheel torque commands
the wheels brake (machine-side fallbacks).
"""

from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState

from excavator_common import messages as m
from excavator_common import names, topics
from excavator_common.qos import COMMAND_STREAM, SENSOR_STREAM
from excavator_common.ros import NS, BurstLogger, declare_dataclass, now_ns, spin_node
from diagnostic_msgs.msg import DiagnosticArray

from excavator_base_control.supervisor import SupervisorState
from excavator_plant.arm_actuator import ArmActuator, HoldSettings
from excavator_plant.arm_model import ArmModel, ArmModelError, ArmParams, SoilParams, warm_up
from excavator_plant.arm_plant import ArmActuatorLimits, ArmPlant, ArmPlantSettings
from excavator_plant.base_model import BaseParams, BasePlant
from excavator_plant.sampling import PlantSettings, SampleClock
from excavator_plant.wheel_actuator import BrakeSettings, WheelActuator


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__(names.PLANT)
        params = declare_dataclass(self, BaseParams, "base")
        settings = declare_dataclass(self, PlantSettings, "plant")
        tick = self.declare_parameter("tick_period_s", 0.002).value
        self.settings = settings
        self._t0_ns = now_ns(self)
        self.plant = BasePlant(params, step_s=settings.integration_step_s,
                               initial_pose=(settings.initial_x_m, settings.initial_y_m,
                                             settings.initial_theta_rad))
        self.wheels = WheelActuator(declare_dataclass(self, BrakeSettings, "wheel_brake"), params.torque_limit_nm)
        self._braking = False
        warm_up()  # compile the arm core before anything is sampled
        arm_params = declare_dataclass(self, ArmParams, "arm")
        self.arm_settings = declare_dataclass(self, ArmPlantSettings, "arm_plant")
        self.arm = ArmPlant(ArmModel(arm_params), declare_dataclass(self, SoilParams, "soil"),
                            step_s=self.arm_settings.integration_step_s,
                            limits=declare_dataclass(self, ArmActuatorLimits, "arm_limits"),
                            q0=self.arm_settings.initial_q)
        self.arm_actuator = ArmActuator(ArmModel(arm_params.with_payload(0.0)),
                                        declare_dataclass(self, HoldSettings, "arm_hold"))
        self._pose_clock: SampleClock | None = None
        self._wheel_clock: SampleClock | None = None
        self._arm_clock: SampleClock | None = None
        self._arm_state = SupervisorState.WAITING
        self._next_arm_status_ns = 0
        self._odom_pub = self.create_publisher(m.Odometry, topics.machine(topics.ODOM), SENSOR_STREAM)
        self._wheel_pub = self.create_publisher(JointState, topics.WHEEL_STATES, SENSOR_STREAM)
        self._joint_pub = self.create_publisher(JointState, topics.machine(topics.JOINT_STATES), SENSOR_STREAM)
        self._arm_status_pub = self.create_publisher(DiagnosticArray, topics.ARM_HOLD_STATUS, COMMAND_STREAM)
        self.create_subscription(JointState, topics.WHEEL_TORQUE_CMD, self._on_torque, COMMAND_STREAM)
        self.create_subscription(JointState, topics.machine(topics.ARM_TORQUE_CMD), self._on_arm_torque,
                                 COMMAND_STREAM)
        self._reject = BurstLogger(self, "wheel torque command")
        self._reject_arm = BurstLogger(self, "arm torque command")
        self.create_timer(tick, self._tick)
        if settings.wait_for_subscribers:
            self.get_logger().info(f"waiting for {settings.wait_for_subscribers} subscriber(s) of "
                                   f"{self._odom_pub.topic_name} (at most {settings.start_timeout_s} s)")

    def _start_sampling(self, t_now_ns: int) -> None:
        """Start both sample clocks on the next whole second after the grace period."""
        s = self.settings
        first = ((t_now_ns + round(s.start_delay_s * NS)) // NS + 1) * NS
        # Plant time starts at the first sample: nothing is integrated while nothing is sampled or
        # actuated (the arm would otherwise fall under gravity while the node waits).
        self._t0_ns = first
        self._pose_clock = SampleClock(s.pose_period_s, first)
        self._wheel_clock = SampleClock(s.wheel_period_s, first)
        self._arm_clock = SampleClock(self.arm_settings.sample_period_s, first)
        matched = self._odom_pub.get_subscription_count()
        log = self.get_logger().info if matched >= s.wait_for_subscribers else self.get_logger().warning
        log(f"base plant running ({matched} subscriber(s) of the pose): pose every {s.pose_period_s} s, "
            f"wheels every {s.wheel_period_s} s, RK4 step {s.integration_step_s} s")

    def _plant_time(self, t_ns: int) -> float:
        return (t_ns - self._t0_ns) / NS

    def _publish_due_samples(self, t_now_ns: int) -> None:
        if self._pose_clock is None or self._wheel_clock is None or self._arm_clock is None:
            return
        while True:
            t_pose, t_wheel, t_arm = self._pose_clock.next_ns, self._wheel_clock.next_ns, self._arm_clock.next_ns
            t_next = min(t_pose, t_wheel, t_arm)
            if t_next > t_now_ns:
                return
            if t_wheel == t_next or t_pose == t_next:
                self.plant.advance_to(self._plant_time(t_next))
            if t_wheel == t_next:
                x = self.plant.state
                self._wheel_pub.publish(m.joint_state(self._wheel_clock.take(), topics.WHEEL_JOINTS,
                                                      x[3:5], x[5:7], self.plant.torque))
                self._wheel_actuation(t_next, (float(x[5]), float(x[6])))
            if t_pose == t_next:
                self._odom_pub.publish(m.odometry(self._pose_clock.take(), self.plant.pose,
                                                  *self.plant.body_velocity))
            if t_arm == t_next:
                self._arm_sample(self._arm_clock.take())

    def _arm_sample(self, t_ns: int) -> None:
        """Clock-driven joint sample; the actuator re-evaluates its torque (hold law or command)."""
        self.arm.advance_to(self._plant_time(t_ns))
        q, dq = self.arm.q, self.arm.dq
        self._joint_pub.publish(m.joint_state(t_ns, topics.ARM_JOINTS, q, dq, self.arm.torque))
        now_s = t_ns / NS
        self.arm.apply_torque(self.arm_actuator.torque(now_s, q, dq))
        state = self.arm_actuator.state(now_s)
        if state is not self._arm_state:
            if state is SupervisorState.COMM_LOST:
                self.get_logger().error(f"arm watchdog: no torque command for {self.arm_actuator.settings.timeout_s} s, "
                                        "holding position")
            elif self._arm_state is SupervisorState.COMM_LOST:
                self.get_logger().info("arm torque commands are back: following them")
        if state is not self._arm_state or t_ns >= self._next_arm_status_ns:
            self._next_arm_status_ns = t_ns + round(self.arm_settings.status_period_s * NS)
            self._arm_status_pub.publish(m.diagnostics(t_ns, [("arm", 0 if state is SupervisorState.RUNNING else 1,
                                                              state.value, {"state": state.value})]))
        self._arm_state = state

    def _tick(self) -> None:
        t = now_ns(self)
        if self._pose_clock is None and (
                self._odom_pub.get_subscription_count() >= self.settings.wait_for_subscribers
                or t - self._t0_ns >= self.settings.start_timeout_s * NS):
            self._start_sampling(t)
        self._publish_due_samples(t)

    def _wheel_actuation(self, t_ns: int, wheel_rates: tuple[float, float]) -> None:
        """At each wheel sample: keep the commanded torque, or brake once commands stopped."""
        braking = self.wheels.braking(t_ns / NS)
        if braking:
            self.plant.apply_torque(*self.wheels.torque(t_ns / NS, wheel_rates))
        if braking != self._braking:
            if braking:
                self.get_logger().error(f"wheel watchdog: no torque command for {self.wheels.settings.timeout_s} s, "
                                        "braking")
            else:
                self.get_logger().info("wheel torque commands are back: following them")
            self._braking = braking

    def _on_torque(self, msg: JointState) -> None:
        try:
            tau = m.wheel_torques_from_msg(msg)
        except m.MessageError as exc:
            self._reject(exc)
            return
        t = now_ns(self)
        self._publish_due_samples(t)
        self.plant.advance_to(self._plant_time(t))
        self.wheels.on_command(t / NS, tau)
        self.plant.apply_torque(*tau)


    def _on_arm_torque(self, msg: JointState) -> None:
        try:
            tau = m.efforts_by_name(msg, topics.ARM_JOINTS)
        except m.MessageError as exc:
            self._reject_arm(exc)
            return
        t = now_ns(self)
        self._publish_due_samples(t)
        self.arm.advance_to(self._plant_time(t))
        self.arm_actuator.on_command(t / NS, tau)
        try:
            self.arm.apply_torque(self.arm_actuator.torque(t / NS, self.arm.q, self.arm.dq))
        except ArmModelError as exc:
            self._reject_arm(exc)


def main(args: list[str] | None = None) -> int:
    return spin_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
