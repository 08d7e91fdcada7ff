"""The remote side's base control: missions in, one backstepping command per state packet out.

:class:`PositionControllerSide` checks what it receives where it is applied: missions from the
operator's consoles only, at most ``mission.max_waypoints`` finite waypoints inside the workspace
(a path with more poses than the codec accepts is refused before it is decoded); state samples
finite and plausibly stamped. A refused mission is reported on the mission status topic with the
reason. Commands are stamped with the sample they answer, so the machine can refuse stale ones.

A mission without waypoints cancels the running one. Live driving
(:mod:`excavator_base_control.teleop`): a console's held drive requests replace the mission's
command in the answer to each state packet, through the same path to the machine. A drive
request that moves ends a running mission (it is aborted, "operator took over: driving"); a
mission, or an e-stop engage, ends driving.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from excavator_base_control.backstepping import BacksteppingGains
from excavator_base_control.mission import MissionError as InvalidMission
from excavator_base_control.mission import Workspace, validate_waypoints
from excavator_base_control.position_controller import (
    FINISHED,
    MissionError,
    MissionSettings,
    MissionState,
    MissionStatus,
    PositionController,
)
from excavator_base_control.teleop import DriveSettings, Teleop
from excavator_base_control.trajectory import MotionLimits, TrajectoryError, WaypointTrajectory
from excavator_common import names, topics
from excavator_common.guards import Authority, Log, SampleAcceptance, Source, age_refusal, bounded, no_log
from excavator_common.values import NS, OK, WARN, Drive, Entry, PathValue, PoseSample, Status, VelocityCommand, entry
from excavator_sides.stepper import Port, Stepper

STATUS_PERIOD_NS = NS // 4      # mission status while a mission runs (and on every change)
PLANNED_PATH_STRIDE = 10        # every tenth point of the sampled trajectory, and the last


@dataclass(frozen=True)
class OperatorAuthority:
    """Which nodes may send missions, and the machine's state packets and status, to the remote side."""

    console_publishers: tuple[str, ...] = (names.OPERATOR_CONSOLE, names.WEB_CONSOLE)
    state_publishers: tuple[str, ...] = (names.NETWORK_EMULATOR,)


@dataclass(frozen=True)
class PositionControllerConfig:
    gains: BacksteppingGains = field(default_factory=BacksteppingGains)
    limits: MotionLimits = field(default_factory=MotionLimits)
    mission: MissionSettings = field(default_factory=MissionSettings)
    workspace: Workspace = field(default_factory=Workspace)
    samples: SampleAcceptance = field(default_factory=SampleAcceptance)
    authority: OperatorAuthority = field(default_factory=OperatorAuthority)
    drive: DriveSettings = field(default_factory=DriveSettings)


def mission_status_entry(status: MissionStatus, mission_stamp_ns: int, counts: dict[str, int],
                         last_refusal: str = "", driving: bool = False) -> Entry:
    """The mission's status line; ``mission_stamp_ns`` (the mission message's stamp) lets the sender
    recognise the status of its own mission; ``last_refusal`` says why the last refused input was."""
    level = WARN if status.state in (MissionState.ABORTED, MissionState.REFUSED, MissionState.PAUSED) else OK
    return entry("mission", level, status.message or status.state.value, {
        "mission_id": status.mission_id, "mission_stamp_ns": mission_stamp_ns, "state": status.state.value,
        "progress": f"{status.progress:.3f}", "position_error_m": f"{status.position_error_m:.4f}",
        "driving": int(driving), **counts,
        **({"last_refusal": last_refusal} if last_refusal else {})})


class PositionControllerSide(Stepper):
    """Backstepping (20)-(22) on every arriving state packet, tracking operator missions."""

    node_name = names.POSITION_CONTROLLER

    def __init__(self, config: PositionControllerConfig, log: Log = no_log, started_ns: int = 0) -> None:
        super().__init__(log)
        self.config = config
        self.controller = PositionController(config.gains, config.limits, config.mission)
        self.console_authority = Authority.of(config.authority.console_publishers)
        self.state_authority = Authority.of(config.authority.state_publishers)
        self.started_ns = started_ns
        self.mission_stamp_ns = 0
        self.last_refusal = ""
        self._pending: PathValue | None = None
        self._published: MissionStatus | None = None
        self._next_status_ns = 0
        self._replans = 0
        self.teleop = Teleop(config.drive)
        self._driving = False
        self.inputs = (Port(topics.remote(topics.ODOM), self.on_state, authority=True, max_rate_hz=400.0),
                       Port(topics.MISSION, self.on_mission, authority=True, max_rate_hz=10.0),
                       Port(topics.DRIVE, self.on_drive, authority=True, max_rate_hz=100.0),
                       Port(topics.remote(topics.ESTOP), self.on_estop, max_rate_hz=50.0),   # the machine latches it
                       Port(topics.remote(topics.BASE_STATUS_NAME), self.on_machine_status, authority=True,
                            max_rate_hz=100.0))
        self.outputs = (topics.remote(topics.CMD_VEL), topics.BASE_REFERENCE, topics.MISSION_STATUS,
                        topics.PLANNED_PATH)

    # -- status --------------------------------------------------------------------------------------
    def publish_status(self, now_ns: int) -> None:
        status = self.controller.status
        self.emit(topics.MISSION_STATUS, Status(now_ns, (mission_status_entry(
            status, self.mission_stamp_ns, self.refusals.summary(), self.last_refusal, self._driving),)))
        previous = self._published
        if previous is None or (status.state, status.message) != (previous.state, previous.message):
            self.info(f"mission {status.mission_id}: {status.state.value} {status.message}")
        self._published = status
        self._next_status_ns = now_ns + STATUS_PERIOD_NS

    def _status_due(self, now_ns: int) -> bool:
        status, previous = self.controller.status, self._published
        if previous is None or (status.mission_id, status.state, status.message) != \
                (previous.mission_id, previous.state, previous.message):
            return True
        return status.state is MissionState.RUNNING and now_ns >= self._next_status_ns

    def start(self, now_ns: int) -> None:
        """Announce the controller (its latched status tells the console it is up)."""
        self.publish_status(now_ns)

    def _planned_path(self, now_ns: int, trajectory: WaypointTrajectory) -> None:
        path = trajectory.path()
        self.emit(topics.PLANNED_PATH, PathValue(now_ns, tuple(path[::PLANNED_PATH_STRIDE] + path[-1:])))

    # -- missions ------------------------------------------------------------------------------------
    def on_malformed(self, now_ns: int, topic: str, reason: str, kind: str = "malformed") -> None:
        """A mission that cannot even be decoded (too many poses, garbage) is refused on the status,
        and whatever runs keeps running: its sender is unknown, so it may not stop the mission."""
        super().on_malformed(now_ns, topic, reason, kind)
        if topic == topics.MISSION:
            self.last_refusal = bounded(f"mission message refused ({kind}): {reason}")
            self.publish_status(now_ns)

    def _refuse(self, now_ns: int, reason: str) -> None:
        self.error(f"mission refused: {reason}")
        self.controller.refuse(reason)
        self.publish_status(now_ns)

    def on_mission(self, now_ns: int, mission: PathValue, source: Source) -> None:
        reason = self.console_authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"mission: {reason}")
            self.last_refusal = bounded(f"mission refused (unauthorized): {reason}")
            self.publish_status(now_ns)
            return
        if mission.stamp_ns < self.started_ns:
            self.warning("ignoring a mission sent before this controller started; send it again to run it")
            return
        if not mission.points:                  # an empty mission cancels the one under way
            self._pending = None
            if self.controller.status.state in (MissionState.RUNNING, MissionState.PAUSED):
                self.controller.abort("cancelled by the operator")
                self.publish_status(now_ns)
            return
        if self.controller.pose is None:
            self.info("mission received before the first state packet: it starts when the machine reports its pose")
            self._pending = mission
            return
        self._start_mission(now_ns, mission)

    def _start_mission(self, now_ns: int, mission: PathValue) -> None:
        self.mission_stamp_ns = mission.stamp_ns
        if self.teleop.active:
            self.info("a mission ends live driving")
            self.teleop.release()
        try:
            waypoints = validate_waypoints([p[:2] for p in mission.points], self.config.workspace, source="mission",
                                           max_waypoints=self.config.mission.max_waypoints)
            trajectory = self.controller.start_waypoint_mission(now_ns / NS, waypoints)
        except (InvalidMission, MissionError, TrajectoryError) as exc:
            self._refuse(now_ns, str(exc))
            return
        self.info(f"mission {self.controller.status.mission_id}: {len(waypoints)} waypoints, "
                  f"{trajectory.length_m:.2f} m in {trajectory.duration_s:.1f} s")
        self._replans = self.controller.replans
        self._planned_path(now_ns, trajectory)
        self.publish_status(now_ns)

    def on_estop(self, now_ns: int, engage: bool, source: Source) -> None:
        """An operator e-stop engage (from anyone: stopping is always allowed) aborts the mission."""
        if engage:
            self.teleop.release()
        if engage and self.controller.status.state in (MissionState.RUNNING, MissionState.PAUSED):
            self.controller.abort("operator e-stop")
            self.publish_status(now_ns)

    def on_drive(self, now_ns: int, drive: Drive, source: Source) -> None:
        """A console's live driving request; one that moves ends a running mission."""
        reason = self.console_authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"drive request: {reason}")
            return
        if not (math.isfinite(drive.v) and math.isfinite(drive.omega)):
            self.refusals(now_ns, "malformed", f"drive request ({drive.v!r}, {drive.omega!r}) is not finite")
            return
        # A request older than the deadman would be ignored anyway; the consoles share this clock.
        stale = age_refusal(now_ns, drive.stamp_ns, self.config.drive.deadman_s, self.config.samples.max_lead_s)
        if stale is not None:
            self.refusals(now_ns, stale[0], f"drive request {stale[1]}")
            return
        moving = drive.v != 0.0 or drive.omega != 0.0
        if moving and self.controller.status.state in (MissionState.RUNNING, MissionState.PAUSED):
            self.controller.abort("operator took over: driving")
            self.publish_status(now_ns)
        if moving or self.teleop.active:
            self.teleop.request(now_ns / NS, drive.v, drive.omega)

    def on_machine_status(self, now_ns: int, status: Status, source: Source) -> None:
        reason = self.state_authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"machine status: {reason}")
            return
        state = status.values("base").get("state")
        if state is None:
            return
        self.controller.on_machine_state(now_ns / NS, state)
        if self._status_due(now_ns):
            self.publish_status(now_ns)

    # -- state packets ---------------------------------------------------------------------------------
    def on_state(self, now_ns: int, sample: PoseSample, source: Source) -> None:
        """A state packet: the command answering it, stamped with the sample's own stamp."""
        reason = self.state_authority.refusal(source)
        if reason is not None:
            self.refusals(now_ns, "unauthorized", f"state packet: {reason}")
            return
        pose = (sample.x, sample.y, sample.theta)
        if not all(math.isfinite(v) for v in pose):
            self.refusals(now_ns, "malformed", f"state packet pose {pose!r} is not finite")
            return
        s = self.config.samples
        stale = age_refusal(now_ns, sample.stamp_ns, s.max_age_s, s.max_lead_s)
        if stale is not None:
            self.refusals(now_ns, stale[0], f"state packet {stale[1]}; are the clocks of the two sides synchronised?")
            return
        if self._pending is not None:
            self.controller.pose = pose
            pending, self._pending = self._pending, None
            self._start_mission(now_ns, pending)
        cmd = self.controller.on_state(sample.stamp_ns / NS, pose, now_ns / NS)
        driving = self.teleop.active
        if driving:
            v, omega = self.teleop.command(now_ns / NS)
            self.emit(topics.remote(topics.CMD_VEL), VelocityCommand(sample.stamp_ns, v, omega))
        else:
            self.emit(topics.remote(topics.CMD_VEL), VelocityCommand(sample.stamp_ns, cmd.v, cmd.omega))
        if driving != self._driving:
            self._driving = driving
            self.info("live driving" if driving else "live driving ended: the base is stopped")
            self.publish_status(now_ns)
        ref = cmd.reference
        if ref is not None:
            self.emit(topics.BASE_REFERENCE, PoseSample(sample.stamp_ns, ref.x, ref.y, ref.theta, ref.v, ref.omega))
        if self.controller.replans != self._replans and isinstance(self.controller.trajectory, WaypointTrajectory):
            self._replans = self.controller.replans
            self._planned_path(now_ns, self.controller.trajectory)
        if self._status_due(now_ns):
            self.publish_status(now_ns)

    @property
    def finished(self) -> bool:
        return self.controller.status.state in FINISHED

    def describe(self) -> str:
        return (f"waiting for state packets and missions (limits {self.config.limits.max_speed_m_s} m/s, "
                f"missions only from {sorted(self.console_authority.allowed)})")
