"""Batch run of the networked base mission on one deterministic discrete-event clock.

The same cores as the distributed stack, driven by events instead of processes:

* clock-driven sampling at the machine: wheel states every 10 ms (the velocity PI loop runs on
  each), base pose every 0.05 s (sent on the uplink);
* network delivery events from the channel models;
* event-driven controller: a backstepping command on each state packet that arrives remotely;
* event-driven actuator: the velocity setpoint changes when a control packet arrives.

Machine-local and remote-local hops take no time here (about 1 ms each in the distributed
stack). Every message the distributed stack would publish is written, with the same topic names
and types, to an optional bag. The same configuration and seeds give the same bag, bit for bit.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from excavator_base_control.position_controller import (MissionState, MissionStatus, PositionController,
                                                        mission_status_entry)
from excavator_base_control.supervisor import CommandSupervisor, base_status_entry
from excavator_base_control.trajectory import Trajectory
from excavator_base_control.velocity_pi import VelocityPI
from excavator_bags.bag import BagWriter
from excavator_batch.config import StackConfig
from excavator_common import cdr
from excavator_common.messages import BASE_FRAME, ODOM_FRAME
from excavator_common import topics
from excavator_plant.base_model import BasePlant
from excavator_plant.sampling import SampleClock
from network_emulator.channels import ChannelModel, deliveries, make_channel
from network_emulator.statistics import FlowStatistics, flow_status_entry

NS = 1_000_000_000
ODOMETRY = "nav_msgs/msg/Odometry"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
JOINT_STATE = "sensor_msgs/msg/JointState"
PATH = "nav_msgs/msg/Path"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"


def _ns(t_s: float) -> int:
    return round(t_s * NS)


@dataclass
class BatchResult:
    """Outcome of one batch run."""

    status: MissionStatus
    simulated_s: float
    position_errors_m: list[float] = field(default_factory=list)
    flows: dict[str, FlowStatistics] = field(default_factory=dict)
    bag_path: Path | None = None
    path: list[tuple[float, float, float]] = field(default_factory=list)        # machine (t, x, y) [s, m]
    reference: list[tuple[float, float, float]] = field(default_factory=list)   # remote (t, x_ref, y_ref)

    @property
    def mean_error_m(self) -> float:
        return sum(self.position_errors_m) / len(self.position_errors_m) if self.position_errors_m else math.nan

    @property
    def max_error_m(self) -> float:
        return max(self.position_errors_m, default=math.nan)


class _EventQueue:
    """Events ordered by (time, insertion order): deterministic for equal times."""

    def __init__(self) -> None:
        self._heap: list[tuple[int, int, Callable[..., None], tuple[Any, ...]]] = []
        self._seq = itertools.count()

    def at(self, t_ns: int, fn: Callable[..., None], *args: Any) -> None:
        heapq.heappush(self._heap, (t_ns, next(self._seq), fn, args))

    def pop(self) -> tuple[int, Callable[..., None], tuple[Any, ...]]:
        t_ns, _, fn, args = heapq.heappop(self._heap)
        return t_ns, fn, args

    def __bool__(self) -> bool:
        return bool(self._heap)


class BaseMissionRun:
    """One batch run; call :meth:`run`."""

    def __init__(self, config: StackConfig, *, waypoints: Sequence[tuple[float, float]] | None = None,
                 trajectory: Trajectory | None = None, bag_path: Path | None = None,
                 mission_start_s: float = 1.0, tail_s: float = 1.0, max_duration_s: float = 600.0,
                 downlink_outage: tuple[float, float] | None = None) -> None:
        if (waypoints is None) == (trajectory is None):
            raise ValueError("give exactly one of waypoints or trajectory")
        self.config = config
        self.waypoints = waypoints
        self.trajectory = trajectory
        self.bag_path = bag_path
        self.mission_start_s = mission_start_s
        self.tail_s = tail_s
        self.max_duration_s = max_duration_s
        self.downlink_outage = downlink_outage
        s = config.plant
        self.plant = BasePlant(config.base, step_s=s.integration_step_s,
                               initial_pose=(s.initial_x_m, s.initial_y_m, s.initial_theta_rad))
        self.pi = VelocityPI(config.velocity_gains, config.velocity_loop.torque_limit_nm)
        self.supervisor = CommandSupervisor(config.velocity_loop.watchdog_timeout_s, config.velocity_loop.resume_policy)
        self.controller = PositionController(config.backstepping, config.limits, config.mission)
        self.channels: dict[str, ChannelModel] = {}
        self.flows: dict[str, FlowStatistics] = {}
        networks: dict[object, object] = {}        # one radio network shared by all manet channels
        for direction, link in (("uplink", config.uplink), ("downlink", config.downlink)):
            for name in link.topics:
                self.channels[name] = make_channel(link.channel, direction, networks)
                self.flows[name] = FlowStatistics()
        self.queue = _EventQueue()
        self.errors: list[float] = []
        self.path: list[tuple[float, float, float]] = []
        self.reference: list[tuple[float, float, float]] = []
        self._bag: BagWriter | None = None
        self._end_ns: int | None = None
        self._last_status: MissionStatus | None = None
        self._next_status_ns = 0
        self._mission_stamp_ns = 0

    # -- output -------------------------------------------------------------------------------
    def _emit(self, topic: str, msgtype: str, data: bytes, t_ns: int) -> None:
        if self._bag is not None:
            self._bag.write(topic, msgtype, t_ns, data)

    def _emit_status(self, t_ns: int) -> None:
        status = self.controller.status
        if status == self._last_status:
            return
        self._last_status = status
        self._emit(topics.MISSION_STATUS, DIAGNOSTICS,
                   cdr.diagnostics(t_ns, [mission_status_entry(status, self._mission_stamp_ns)]), t_ns)

    # -- network -----------------------------------------------------------------------------
    def _send(self, name: str, t_ns: int, data: bytes, payload: Any,
              deliver: Callable[[int, bytes, Any], None]) -> None:
        flow = self.flows[name]
        flow.on_sent()
        copies = deliveries(self.channels[name], t_ns / NS, len(data))
        if name in topics.DOWNLINK and self.downlink_outage is not None:
            start, end = self.downlink_outage
            if start <= t_ns / NS < end:
                copies = []
        if not copies:
            flow.on_dropped()
            return
        for copy, arrival_s in enumerate(copies):
            if copy:
                flow.on_duplicated()
            self.queue.at(max(t_ns, _ns(arrival_s)), self._deliver, name, t_ns, data, payload, deliver)

    def _deliver(self, t_ns: int, name: str, sent_ns: int, data: bytes, payload: Any,
                 deliver: Callable[[int, bytes, Any], None]) -> None:
        self.flows[name].on_delivered((t_ns - sent_ns) / NS)
        deliver(t_ns, data, payload)

    def _statistics(self, t_ns: int) -> None:
        self._emit(topics.NETWORK_STATISTICS, DIAGNOSTICS, cdr.diagnostics(t_ns, [
            flow_status_entry(name, "uplink" if name in self.config.uplink.topics else "downlink", flow)
            for name, flow in self.flows.items()]), t_ns)
        self.queue.at(t_ns + _ns(self.config.statistics_period_s), self._statistics)

    # -- machine side --------------------------------------------------------------------------
    def _wheel_sample(self, t_ns: int, clock: SampleClock) -> None:
        self.plant.advance_to(t_ns / NS)
        x = self.plant.state
        self._emit(topics.WHEEL_STATES, JOINT_STATE,
                   cdr.joint_state(t_ns, topics.WHEEL_JOINTS, x[3:5], x[5:7], self.plant.torque), t_ns)
        v, w = self.plant.body_velocity
        v_ref, w_ref = self.supervisor.setpoint(t_ns / NS)
        tau = self.pi.update(v_ref, w_ref, v, w, self.config.plant.wheel_period_s)
        self._emit(topics.WHEEL_TORQUE_CMD, JOINT_STATE,
                   cdr.joint_state(t_ns, topics.WHEEL_JOINTS, effort=tau), t_ns)
        self.plant.apply_torque(*tau)
        if t_ns >= self._next_status_ns:
            self._next_status_ns += _ns(self.config.velocity_loop.status_period_s)
            state = self.supervisor.state(t_ns / NS)
            data = cdr.diagnostics(t_ns, [base_status_entry(state, (v_ref, w_ref), (v, w))])
            self._emit(topics.BASE_STATUS, DIAGNOSTICS, data, t_ns)
            if topics.BASE_STATUS_NAME in self.channels:
                self._send(topics.BASE_STATUS_NAME, t_ns, data, state.value, self._machine_state_arrives)
        clock.take()
        self.queue.at(clock.next_ns, self._wheel_sample, clock)

    def _pose_sample(self, t_ns: int, clock: SampleClock) -> None:
        self.plant.advance_to(t_ns / NS)
        pose = self.plant.pose
        self.path.append((t_ns / NS, pose[0], pose[1]))
        data = cdr.odometry(t_ns, pose, *self.plant.body_velocity, ODOM_FRAME, BASE_FRAME)
        self._emit(topics.machine(topics.ODOM), ODOMETRY, data, t_ns)
        self._send(topics.ODOM, t_ns, data, (t_ns, pose), self._state_arrives)
        clock.take()
        if self._end_ns is None or clock.next_ns <= self._end_ns:
            self.queue.at(clock.next_ns, self._pose_sample, clock)

    def _command_arrives(self, t_ns: int, data: bytes, setpoint: tuple[float, float]) -> None:
        self._emit(topics.machine(topics.CMD_VEL), TWIST_STAMPED, data, t_ns)
        self.supervisor.on_command(t_ns / NS, *setpoint)

    # -- remote side ---------------------------------------------------------------------------
    def _machine_state_arrives(self, t_ns: int, data: bytes, state: str) -> None:
        self._emit(topics.remote(topics.BASE_STATUS_NAME), DIAGNOSTICS, data, t_ns)
        self.controller.on_machine_state(state)
        self._emit_status(t_ns)

    def _state_arrives(self, t_ns: int, data: bytes, sample: tuple[int, tuple[float, float, float]]) -> None:
        self._emit(topics.remote(topics.ODOM), ODOMETRY, data, t_ns)
        sample_ns, pose = sample
        cmd = self.controller.on_state(sample_ns / NS, pose, t_ns / NS)
        out = cdr.twist_stamped(sample_ns, cmd.v, cmd.omega, BASE_FRAME)
        self._emit(topics.remote(topics.CMD_VEL), TWIST_STAMPED, out, t_ns)
        if cmd.reference is not None:
            ref = cmd.reference
            self.errors.append(math.hypot(ref.x - pose[0], ref.y - pose[1]))
            self.reference.append((sample_ns / NS, ref.x, ref.y))
            self._emit(topics.BASE_REFERENCE, ODOMETRY, cdr.odometry(
                sample_ns, (ref.x, ref.y, ref.theta), ref.v, ref.omega, ODOM_FRAME, BASE_FRAME), t_ns)
        self._emit_status(t_ns)
        if self.controller.status.state is MissionState.DONE and self._end_ns is None:
            self._end_ns = t_ns + _ns(self.tail_s)
        self._send(topics.CMD_VEL, t_ns, out, (cmd.v, cmd.omega), self._command_arrives)

    def _start_mission(self, t_ns: int) -> None:
        now = t_ns / NS
        self._mission_stamp_ns = t_ns
        if self.trajectory is not None:
            self.controller.start(now, self.trajectory)
            planned: list[tuple[float, float, float]] = []
        else:
            assert self.waypoints is not None
            self._emit(topics.MISSION, PATH, cdr.path(t_ns, self.waypoints, ODOM_FRAME), t_ns)
            planned = self.controller.start_waypoint_mission(now, self.waypoints).path()
        if planned:
            self._emit(topics.PLANNED_PATH, PATH, cdr.path(t_ns, planned[::10] + planned[-1:], ODOM_FRAME), t_ns)
        self._emit_status(t_ns)

    # -- run ---------------------------------------------------------------------------------
    def run(self) -> BatchResult:
        """Run until the mission is done (plus ``tail_s``) or ``max_duration_s``."""
        s = self.config.plant
        if self.bag_path is not None:
            self._bag = BagWriter(self.bag_path)
            self._bag.open()
        try:
            wheel, pose = SampleClock(s.wheel_period_s, 0), SampleClock(s.pose_period_s, 0)
            self.queue.at(pose.next_ns, self._pose_sample, pose)
            self.queue.at(wheel.next_ns, self._wheel_sample, wheel)
            self.queue.at(_ns(self.mission_start_s), self._start_mission)
            self.queue.at(0, self._statistics)
            limit_ns = _ns(self.max_duration_s)
            t_ns = 0
            while self.queue:
                t_ns, fn, args = self.queue.pop()
                if t_ns > limit_ns or (self._end_ns is not None and t_ns > self._end_ns):
                    break
                fn(t_ns, *args)
            self._statistics(t_ns)
        finally:
            if self._bag is not None:
                self._bag.close()
        return BatchResult(self.controller.status, t_ns / NS, self.errors, self.flows, self.bag_path,
                           self.path, self.reference)
