"""Plant node: the excavator base integrated in real time at the machine.

Samples are clock-driven on exact multiples of their periods (pose every 0.05 s, wheel states
every 10 ms) and stamped with their sample instant; the plant is integrated with fixed substeps
up to each sample instant, however late the timer fires. Wheel torque commands apply on arrival
(zero-order hold, saturated); malformed or non-finite commands are logged and ignored.
"""

from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState

from excavator_common import messages as m
from excavator_common import names, topics
from excavator_common.qos import COMMAND_STREAM, SENSOR_STREAM
from excavator_common.ros import NS, BurstLogger, declare_dataclass, now_ns, spin_node
from excavator_plant.base_model import BaseParams, BasePlant
from excavator_plant.sampling import PlantSettings, SampleClock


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
        self._pose_clock: SampleClock | None = None
        self._wheel_clock: SampleClock | None = None
        self._odom_pub = self.create_publisher(m.Odometry, topics.machine(topics.ODOM), SENSOR_STREAM)
        self._wheel_pub = self.create_publisher(JointState, topics.WHEEL_STATES, SENSOR_STREAM)
        self.create_subscription(JointState, topics.WHEEL_TORQUE_CMD, self._on_torque, COMMAND_STREAM)
        self._reject = BurstLogger(self, "wheel torque command")
        self.create_timer(tick, self._tick)
        if settings.wait_for_subscribers:
            self.get_logger().info(f"waiting for {settings.wait_for_subscribers} subscriber(s) of "
                                   f"{self._odom_pub.topic_name} (at most {settings.start_timeout_s} s)")

    def _start_sampling(self, t_now_ns: int) -> None:
        """Start both sample clocks on the next whole second after the grace period."""
        s = self.settings
        first = ((t_now_ns + round(s.start_delay_s * NS)) // NS + 1) * NS
        self._pose_clock = SampleClock(s.pose_period_s, first)
        self._wheel_clock = SampleClock(s.wheel_period_s, first)
        matched = self._odom_pub.get_subscription_count()
        log = self.get_logger().info if matched >= s.wait_for_subscribers else self.get_logger().warning
        log(f"base plant running ({matched} subscriber(s) of the pose): pose every {s.pose_period_s} s, "
            f"wheels every {s.wheel_period_s} s, RK4 step {s.integration_step_s} s")

    def _plant_time(self, t_ns: int) -> float:
        return (t_ns - self._t0_ns) / NS

    def _publish_due_samples(self, t_now_ns: int) -> None:
        if self._pose_clock is None or self._wheel_clock is None:
            return
        while True:
            t_pose, t_wheel = self._pose_clock.next_ns, self._wheel_clock.next_ns
            t_next = min(t_pose, t_wheel)
            if t_next > t_now_ns:
                return
            self.plant.advance_to(self._plant_time(t_next))
            if t_wheel == t_next:
                x = self.plant.state
                self._wheel_pub.publish(m.joint_state(self._wheel_clock.take(), topics.WHEEL_JOINTS,
                                                      x[3:5], x[5:7], self.plant.torque))
            if t_pose == t_next:
                self._odom_pub.publish(m.odometry(self._pose_clock.take(), self.plant.pose,
                                                  *self.plant.body_velocity))

    def _tick(self) -> None:
        t = now_ns(self)
        if self._pose_clock is None and (
                self._odom_pub.get_subscription_count() >= self.settings.wait_for_subscribers
                or t - self._t0_ns >= self.settings.start_timeout_s * NS):
            self._start_sampling(t)
        self._publish_due_samples(t)

    def _on_torque(self, msg: JointState) -> None:
        try:
            tau = m.wheel_torques_from_msg(msg)
        except m.MessageError as exc:
            self._reject(exc)
            return
        t = now_ns(self)
        self._publish_due_samples(t)
        self.plant.advance_to(self._plant_time(t))
        self.plant.apply_torque(*tau)


def main(args: list[str] | None = None) -> int:
    return spin_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
