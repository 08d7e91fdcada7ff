"""Event-driven remote position controller: one backstepping command per state packet.

The controller computes only when a state packet arrives. It compares the measured pose with the
reference at the measurement's own sample time (its stamp) by default, so network delay does not
show up as a spurious along-track error; ``reference_time="arrival"`` uses the arrival time
instead, for comparison. Between missions it answers every state packet with a zero command,
which keeps the machine's watchdog fed while the remote side is alive. Commands never exceed the
mission's speed and turn-rate limits; trajectories are timed a little inside them
(``command_headroom``) so that the controller's corrections fit.

When the machine stops during a mission (a gap in state packets, or the machine reporting that
it stopped), the reference must not run on without it: with ``comm_loss_abort_s`` > 0 the
mission is aborted; with 0 (experiments over networks with outages, automatic resume at the
machine) it is paused, answered with zero commands, and once packets flow again for
``retime_settle_s`` it is re-planned from where the machine is through the waypoints it had not
reached, so the base never sprints to catch up. The same holds when the machine falls behind
for a reason the remote side cannot see (commands lost on the way down while states still come
up): a position error above ``max_tracking_error_m`` re-plans the mission from the machine's
pose (with ``comm_loss_abort_s`` 0) or aborts it.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from excavator_base_control.backstepping import BacksteppingGains, backstepping_command
from excavator_base_control.trajectory import MotionLimits, Reference, Trajectory, TrajectoryError, WaypointTrajectory
from excavator_common.params import require_choice, require_non_negative, require_positive


class MissionState(enum.Enum):
    IDLE = "idle"
    RUNNING = "running"
    PAUSED = "paused"        # the machine stopped: waiting for packets to flow again, then re-planned
    DONE = "done"
    ABORTED = "aborted"
    REFUSED = "refused"


FINISHED = frozenset({MissionState.DONE, MissionState.ABORTED, MissionState.REFUSED})


@dataclass(frozen=True)
class MissionStatus:
    """What the operator sees of the current mission."""

    mission_id: int
    state: MissionState
    progress: float          # elapsed / planned duration of the current plan, 0..1
    position_error_m: float  # at the last state packet (nan before the first)
    message: str = ""


@dataclass(frozen=True)
class Command:
    """One control packet: the velocity setpoint and the reference it was computed against."""

    v: float
    omega: float
    reference: Reference | None


ZERO = Command(0.0, 0.0, None)


@dataclass(frozen=True)
class MissionSettings:
    """When a mission counts as done, which time the reference is evaluated at, and what an
    interruption does (see the module docstring)."""

    goal_tolerance_m: float = 0.02
    settle_timeout_s: float = 5.0
    reference_time: str = "stamp"
    comm_loss_abort_s: float = 0.5   # a gap in state packets this long aborts the mission (0 = pause and re-plan)
    retime_gap_s: float = 0.5        # with comm_loss_abort_s 0: a gap this long pauses the mission...
    retime_settle_s: float = 0.5     # ...which is re-planned once packets have flowed this long again
    max_waypoints: int = 200
    command_headroom: float = 0.05   # trajectories are timed within (1 - this) x the limits: room for corrections
    max_tracking_error_m: float = 0.25  # a larger error re-plans (comm_loss_abort_s 0) or aborts; 0 = never

    def __post_init__(self) -> None:
        require_positive(self, "goal_tolerance_m", "retime_gap_s", "max_waypoints")
        require_non_negative(self, "comm_loss_abort_s", "settle_timeout_s", "retime_settle_s", "command_headroom",
                             "max_tracking_error_m")
        require_choice(self, "reference_time", ("stamp", "arrival"))
        if self.command_headroom >= 1.0:
            raise ValueError(f"command_headroom must be below 1, got {self.command_headroom!r}")


MACHINE_STOP_STATES = frozenset({"estop", "unauthorized", "awaiting_enable"})


class MissionError(RuntimeError):
    """Raised when a mission cannot start (for example, no state received yet)."""


def clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


class PositionController:
    """Backstepping (20)-(22) tracking a trajectory that starts when the mission is accepted."""

    def __init__(self, gains: BacksteppingGains, limits: MotionLimits,
                 settings: MissionSettings = MissionSettings()) -> None:
        self.gains = gains
        self.limits = limits
        self.settings = settings
        scale = 1.0 - settings.command_headroom
        self.planning_limits = MotionLimits(limits.max_speed_m_s * scale, limits.max_turn_rate_rad_s * scale,
                                            limits.max_accel_m_s2 * scale)
        self.pose: tuple[float, float, float] | None = None
        self.trajectory: Trajectory | None = None
        self.replans = 0
        self._start_s = 0.0
        self._elapsed_s = 0.0                 # trajectory time of the last state packet
        self._last_arrival_s: float | None = None
        self._paused_since_s = 0.0
        self._machine_stopped = False
        self._status = MissionStatus(0, MissionState.IDLE, 0.0, math.nan)

    @property
    def status(self) -> MissionStatus:
        return self._status

    def start_waypoint_mission(self, now_s: float, waypoints: Sequence[tuple[float, float]],
                               limits: MotionLimits | None = None) -> WaypointTrajectory:
        """Plan from the latest measured pose through ``waypoints`` and start at ``now_s``."""
        if self.pose is None:
            raise MissionError("no state packet has arrived from the machine yet; "
                               "is the machine side running and the network up?")
        trajectory = WaypointTrajectory(self.pose, waypoints, limits or self.planning_limits)
        self.start(now_s, trajectory)
        return trajectory

    def start(self, now_s: float, trajectory: Trajectory) -> None:
        """Track ``trajectory`` with its time origin at ``now_s``."""
        self.trajectory = trajectory
        self._start_s = now_s
        self._elapsed_s = 0.0
        self._machine_stopped = False
        self._status = MissionStatus(self._status.mission_id + 1, MissionState.RUNNING, 0.0,
                                     self._status.position_error_m)

    def refuse(self, reason: str) -> None:
        """Record that a mission could not start; the previous one (if any) is stopped."""
        self.trajectory = None
        self._status = MissionStatus(self._status.mission_id + 1, MissionState.REFUSED, 0.0,
                                     self._status.position_error_m, reason)

    def abort(self, reason: str) -> None:
        """Stop tracking; the next commands are zero."""
        if self._status.state in (MissionState.RUNNING, MissionState.PAUSED):
            self._status = MissionStatus(self._status.mission_id, MissionState.ABORTED,
                                         self._status.progress, self._status.position_error_m, reason)
        self.trajectory = None

    def _pause(self, now_s: float, reason: str) -> None:
        if self._status.state is MissionState.RUNNING and not isinstance(self.trajectory, WaypointTrajectory):
            self.abort(f"{reason}; this trajectory cannot be re-planned")
            return
        if self._status.state is MissionState.RUNNING:
            self._status = MissionStatus(self._status.mission_id, MissionState.PAUSED, self._status.progress,
                                         self._status.position_error_m, f"{reason}; re-planning when packets flow")
        self._paused_since_s = now_s

    def on_machine_state(self, now_s: float, state: str) -> None:
        """The machine's supervision state (``/remote/base_status``). A running mission is aborted when
        the machine has stopped and waits for the operator; a communication-loss stop aborts it when
        ``comm_loss_abort_s`` > 0 and pauses it otherwise (the machine resumes by itself)."""
        active = self._status.state in (MissionState.RUNNING, MissionState.PAUSED)
        if active and state in MACHINE_STOP_STATES:
            self.abort(f"the machine stopped ({state}); send the mission again after releasing it")
        elif active and state == "comm_lost":
            if self.settings.comm_loss_abort_s > 0.0:
                self.abort("the machine stopped (comm_lost); send the mission again after releasing it")
            else:
                self._machine_stopped = True
                self._pause(now_s, "the machine stopped on its watchdog")
        elif state == "running":
            self._machine_stopped = False

    def _replan(self, now_s: float) -> None:
        assert isinstance(self.trajectory, WaypointTrajectory) and self.pose is not None
        remaining = self.trajectory.remaining_waypoints(self._elapsed_s) or self.trajectory.waypoints[-1:]
        if math.hypot(remaining[-1][0] - self.pose[0], remaining[-1][1] - self.pose[1]) <= \
                self.settings.goal_tolerance_m and len(remaining) == 1:
            self._status = MissionStatus(self._status.mission_id, MissionState.DONE, 1.0,
                                         self._status.position_error_m, "goal reached")
            self.trajectory = None
            return
        try:
            trajectory = WaypointTrajectory(self.pose, remaining, self.planning_limits)
        except TrajectoryError as exc:
            self.abort(f"cannot re-plan from the machine's pose: {exc}")
            return
        self.trajectory, self._start_s, self._elapsed_s = trajectory, now_s, 0.0
        self.replans += 1
        self._status = MissionStatus(self._status.mission_id, MissionState.RUNNING, 0.0,
                                     self._status.position_error_m,
                                     f"re-planned from the machine's pose: {len(remaining)} waypoint(s) left")

    def _fell_behind(self, sample_time_s: float, pose: tuple[float, float, float], arrival_time_s: float,
                     error: float) -> Command:
        """The machine is further from its reference than ``max_tracking_error_m``: re-plan from its
        pose (pause-and-re-plan mode, waypoint missions), else abort rather than sprint after it."""
        reason = f"the machine is {error:.2f} m from its reference (limit {self.settings.max_tracking_error_m} m)"
        if self.settings.comm_loss_abort_s > 0.0 or not isinstance(self.trajectory, WaypointTrajectory):
            self.abort(f"{reason}; send the mission again")
            return ZERO
        self._replan(arrival_time_s)
        if self._status.state is not MissionState.RUNNING:
            return ZERO
        return self.on_state(sample_time_s, pose, arrival_time_s)

    def on_state(self, sample_time_s: float, pose: tuple[float, float, float],
                 arrival_time_s: float) -> Command:
        """A state packet arrived: return the command to send back (event-driven controller)."""
        self.pose = pose
        gap = None if self._last_arrival_s is None else arrival_time_s - self._last_arrival_s
        self._last_arrival_s = arrival_time_s
        s = self.settings
        if gap is not None and self._status.state in (MissionState.RUNNING, MissionState.PAUSED):
            if 0.0 < s.comm_loss_abort_s < gap:
                self.abort(f"communication lost for {gap:.2f} s: the machine stopped; send the mission again "
                           "after releasing it")
            elif s.comm_loss_abort_s == 0.0 and gap > s.retime_gap_s:
                self._pause(arrival_time_s, f"communication lost for {gap:.2f} s")
        if self._status.state is MissionState.PAUSED:
            if self._machine_stopped or arrival_time_s - self._paused_since_s < s.retime_settle_s:
                return ZERO
            self._replan(arrival_time_s)
        if self.trajectory is None or self._status.state is not MissionState.RUNNING:
            return ZERO
        t_ref = sample_time_s if s.reference_time == "stamp" else arrival_time_s
        elapsed = t_ref - self._start_s
        self._elapsed_s = max(self._elapsed_s, elapsed)
        ref = self.trajectory.sample(elapsed)
        error = math.hypot(ref.x - pose[0], ref.y - pose[1])
        if 0.0 < s.max_tracking_error_m < error:
            return self._fell_behind(sample_time_s, pose, arrival_time_s, error)
        duration = self.trajectory.duration_s
        progress = min(1.0, max(0.0, elapsed / duration)) if duration > 0 else 1.0
        state, message = MissionState.RUNNING, self._status.message
        if elapsed >= duration and error <= s.goal_tolerance_m:
            state, message = MissionState.DONE, "goal reached"
        elif elapsed >= duration + s.settle_timeout_s:
            state, message = MissionState.DONE, f"settle timeout, final error {error:.3f} m"
        self._status = MissionStatus(self._status.mission_id, state, progress, error, message)
        if state is MissionState.DONE:
            self.trajectory = None
        v, omega = backstepping_command(pose, ref, self.gains)
        return Command(clamp(v, self.limits.max_speed_m_s), clamp(omega, self.limits.max_turn_rate_rad_s), ref)
