"""Event-driven remote position controller: one backstepping command per state packet.

The controller computes only when a state packet arrives. It compares the measured pose with the
reference at the measurement's own sample time (its stamp) by default, so network delay does not
show up as a spurious along-track error; ``reference_time="arrival"`` uses the arrival time
instead, for comparison. Between missions it answers every state packet with a zero command,
which keeps the machine's watchdog fed while the remote side is alive.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Literal, Sequence

from excavator_base_control.backstepping import BacksteppingGains, backstepping_command
from excavator_base_control.trajectory import MotionLimits, Reference, Trajectory, WaypointTrajectory

ReferenceTime = Literal["stamp", "arrival"]


class MissionState(enum.Enum):
    IDLE = "idle"
    RUNNING = "running"
    DONE = "done"
    ABORTED = "aborted"
    REFUSED = "refused"


@dataclass(frozen=True)
class MissionStatus:
    """What the operator sees of the current mission."""

    mission_id: int
    state: MissionState
    progress: float          # elapsed / planned duration, 0..1
    position_error_m: float  # at the last state packet (nan before the first)
    message: str = ""


@dataclass(frozen=True)
class Command:
    """One control packet: the velocity setpoint and the reference it was computed against."""

    v: float
    omega: float
    reference: Reference | None


@dataclass(frozen=True)
class MissionSettings:
    """When a mission counts as done, and which time the reference is evaluated at."""

    goal_tolerance_m: float = 0.02
    settle_timeout_s: float = 5.0
    reference_time: ReferenceTime = "stamp"
    comm_loss_abort_s: float = 0.5   # a gap in state packets this long aborts the mission (0 = never)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.comm_loss_abort_s) and self.comm_loss_abort_s >= 0.0):
            raise ValueError(f"comm_loss_abort_s must be finite and >= 0, got {self.comm_loss_abort_s!r}")
        if not (math.isfinite(self.goal_tolerance_m) and self.goal_tolerance_m > 0.0):
            raise ValueError(f"goal_tolerance_m must be finite and > 0, got {self.goal_tolerance_m!r}")
        if not (math.isfinite(self.settle_timeout_s) and self.settle_timeout_s >= 0.0):
            raise ValueError(f"settle_timeout_s must be finite and >= 0, got {self.settle_timeout_s!r}")
        if self.reference_time not in ("stamp", "arrival"):
            raise ValueError(f"reference_time must be 'stamp' or 'arrival', got {self.reference_time!r}")


MACHINE_STOP_STATES = frozenset({"estop", "unauthorized", "awaiting_enable"})


class MissionError(RuntimeError):
    """Raised when a mission cannot start (for example, no state received yet)."""


class PositionController:
    """Backstepping (20)-(22) tracking a trajectory that starts when the mission is accepted."""

    def __init__(self, gains: BacksteppingGains, limits: MotionLimits,
                 settings: MissionSettings = MissionSettings()) -> None:
        self.gains = gains
        self.limits = limits
        self.settings = settings
        self.pose: tuple[float, float, float] | None = None
        self.trajectory: Trajectory | None = None
        self._start_s = 0.0
        self._last_arrival_s: float | None = None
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
        trajectory = WaypointTrajectory(self.pose, waypoints, limits or self.limits)
        self.start(now_s, trajectory)
        return trajectory

    def start(self, now_s: float, trajectory: Trajectory) -> None:
        """Track ``trajectory`` with its time origin at ``now_s``."""
        self.trajectory = trajectory
        self._start_s = now_s
        self._status = MissionStatus(self._status.mission_id + 1, MissionState.RUNNING, 0.0,
                                     self._status.position_error_m)

    def refuse(self, reason: str) -> None:
        """Record that a mission could not start; the previous one (if any) is stopped."""
        self.trajectory = None
        self._status = MissionStatus(self._status.mission_id + 1, MissionState.REFUSED, 0.0,
                                     self._status.position_error_m, reason)

    def on_machine_state(self, state: str) -> None:
        """The machine's supervision state (``/remote/base_status``): a running mission is aborted
        when the machine has stopped and waits for the operator, since it would resume far behind
        its reference. A communication-loss stop aborts only when ``comm_loss_abort_s`` > 0 (with
        automatic resume the mission rides through outages)."""
        if self._status.state is MissionState.RUNNING and (
                state in MACHINE_STOP_STATES or (state == "comm_lost" and self.settings.comm_loss_abort_s > 0.0)):
            self.abort(f"the machine stopped ({state}); send the mission again after releasing it")

    def abort(self, reason: str) -> None:
        """Stop tracking; the next commands are zero."""
        if self._status.state is MissionState.RUNNING:
            self._status = MissionStatus(self._status.mission_id, MissionState.ABORTED,
                                         self._status.progress, self._status.position_error_m, reason)
        self.trajectory = None

    def on_state(self, sample_time_s: float, pose: tuple[float, float, float],
                 arrival_time_s: float) -> Command:
        """A state packet arrived: return the command to send back (event-driven controller).

        After a gap of ``comm_loss_abort_s`` the machine has stopped on its watchdog, so the
        mission is aborted rather than resumed far behind its reference."""
        self.pose = pose
        gap = None if self._last_arrival_s is None else arrival_time_s - self._last_arrival_s
        self._last_arrival_s = arrival_time_s
        limit = self.settings.comm_loss_abort_s
        if limit > 0.0 and gap is not None and gap > limit and self._status.state is MissionState.RUNNING:
            self.abort(f"communication lost for {gap:.2f} s: the machine stopped; send the mission again "
                       "after releasing it")
        if self.trajectory is None or self._status.state is not MissionState.RUNNING:
            return Command(0.0, 0.0, None)
        t_ref = sample_time_s if self.settings.reference_time == "stamp" else arrival_time_s
        elapsed = t_ref - self._start_s
        ref = self.trajectory.sample(elapsed)
        error = math.hypot(ref.x - pose[0], ref.y - pose[1])
        duration = self.trajectory.duration_s
        progress = min(1.0, max(0.0, elapsed / duration)) if duration > 0 else 1.0
        state, message = MissionState.RUNNING, ""
        if elapsed >= duration and error <= self.settings.goal_tolerance_m:
            state, message = MissionState.DONE, "goal reached"
        elif elapsed >= duration + self.settings.settle_timeout_s:
            state, message = MissionState.DONE, f"settle timeout, final error {error:.3f} m"
        self._status = MissionStatus(self._status.mission_id, state, progress, error, message)
        if state is MissionState.DONE:
            self.trajectory = None
        v, omega = backstepping_command(pose, ref, self.gains)
        return Command(v, omega, ref)


def mission_status_entry(status: MissionStatus, mission_stamp_ns: int) -> tuple[str, int, str, dict[str, object]]:
    """One ``DiagnosticStatus`` entry (name, level, message, values) for the operator.

    ``mission_stamp_ns`` is the header stamp of the mission message, so that the sender can
    recognise the status of its own mission.
    """
    level = 1 if status.state in (MissionState.ABORTED, MissionState.REFUSED) else 0
    return "mission", level, status.message or status.state.value, {
        "mission_id": status.mission_id, "mission_stamp_ns": mission_stamp_ns, "state": status.state.value,
        "progress": f"{status.progress:.3f}", "position_error_m": f"{status.position_error_m:.4f}"}
