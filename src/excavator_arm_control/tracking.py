"""Event-driven arm tracking: one torque command per joint-state sample, CTC or robust law.

Between goals the controller holds the last reference pose (at start-up, the first measured
pose), so the machine's arm watchdog stays fed while the controller is alive. A goal's key poses
are timed from the moment it is accepted; the measured pose at that moment is prepended as the
first key pose, so motion always starts from where the arm is.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from excavator_arm_control.trajectory import ArmReference, JointLimits, QuinticTrajectory


class ArmLaw(Protocol):
    def torque(self, q: Sequence[float], dq: Sequence[float], ref: ArmReference) -> np.ndarray: ...


class GoalState(enum.Enum):
    IDLE = "idle"
    RUNNING = "running"
    DONE = "done"
    REFUSED = "refused"


@dataclass(frozen=True)
class GoalStatus:
    goal_id: int
    state: GoalState
    progress: float
    max_joint_error_rad: float      # largest joint error at the last sample
    message: str = ""


class ArmTracking:
    """Tracks operator goals with ``law``; reference evaluated at the sample stamp by default."""

    def __init__(self, law: ArmLaw, limits: JointLimits,
                 reference_time: Literal["stamp", "arrival"] = "stamp", settle_s: float = 0.5) -> None:
        self.law = law
        self.limits = limits
        self.reference_time = reference_time
        self.settle_s = settle_s
        self.q: tuple[float, ...] | None = None
        self.trajectory: QuinticTrajectory | None = None
        self._start_s = 0.0
        self.status = GoalStatus(0, GoalState.IDLE, 0.0, math.nan)

    def start_goal(self, now_s: float, key_poses: Sequence[tuple[float, Sequence[float]]]) -> QuinticTrajectory:
        """Accept key poses ``(seconds from now, q)``; raises ArmTrajectoryError if invalid."""
        if self.q is None:
            raise RuntimeError("no joint state has arrived yet")
        trajectory = QuinticTrajectory([(0.0, self.q), *key_poses], self.limits)
        self.trajectory, self._start_s = trajectory, now_s
        self.status = GoalStatus(self.status.goal_id + 1, GoalState.RUNNING, 0.0, self.status.max_joint_error_rad)
        return trajectory

    def reference_at(self, sample_s: float) -> ArmReference | None:
        """The reference the current trajectory holds for a sample taken at ``sample_s`` [s]."""
        if self.trajectory is None:
            return None
        return self.trajectory.sample(sample_s - self._start_s)

    def refuse(self, reason: str) -> None:
        self.status = GoalStatus(self.status.goal_id + 1, GoalState.REFUSED, 0.0, self.status.max_joint_error_rad, reason)

    def on_state(self, sample_s: float, q: Sequence[float], dq: Sequence[float],
                 arrival_s: float) -> tuple[np.ndarray, ArmReference]:
        """A joint-state packet arrived: the torque command to send back and its reference."""
        self.q = tuple(q)
        if self.trajectory is None:
            self.trajectory, self._start_s = QuinticTrajectory([(0.0, self.q), (1.0, self.q)]), sample_s
        t = (sample_s if self.reference_time == "stamp" else arrival_s) - self._start_s
        ref = self.trajectory.sample(t)
        error = float(np.max(np.abs(np.subtract(q, ref.q))))
        st = self.status
        if st.state is GoalState.RUNNING:
            duration = self.trajectory.duration_s
            if t >= duration + self.settle_s:
                self.status = GoalStatus(st.goal_id, GoalState.DONE, 1.0, error, "goal reached")
            else:
                self.status = GoalStatus(st.goal_id, GoalState.RUNNING, min(1.0, max(0.0, t / duration)), error)
        return self.law.torque(q, dq, ref), ref
