"""Event-driven arm tracking: one torque command per joint-state sample, CTC or robust law.

Between goals the controller holds the last reference pose (at start-up, the first measured
pose), so the machine's arm watchdog stays fed while the controller is alive. A goal's key poses
are timed from the moment it is accepted; the measured pose at that moment is prepended as the
first key pose, so motion always starts from where the arm is.

Jogging (:meth:`ArmTracking.jog`), as an operator moves an excavator with held levers: a
console's joint-rate requests move the reference itself, at most ``max_rate_rad_s`` per joint,
ramped at ``accel_rad_s2`` (and stopped at ``brake_rad_s2``), inside the joint limits; a request
holds for ``deadman_s``, and when none holds the reference comes to rest and the arm holds where
it is. Jogging ends a running goal; a goal ends jogging.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

from excavator_arm_control.trajectory import ArmReference, JointLimits, QuinticTrajectory
from excavator_common.params import require_positive
from excavator_plant.arm_model import Joints


@dataclass(frozen=True)
class JogSettings:
    """Joint-rate jogging [s, rad/s, rad/s^2]; requests older than ``max_age_s`` are refused."""

    deadman_s: float = 0.2
    max_rate_rad_s: float = 0.2
    accel_rad_s2: float = 1.0
    brake_rad_s2: float = 4.0
    max_age_s: float = 0.5

    def __post_init__(self) -> None:
        require_positive(self, "deadman_s", "max_rate_rad_s", "accel_rad_s2", "brake_rad_s2", "max_age_s")


@dataclass
class _Jog:
    """A jog under way: the requested rates and until when they hold, the reference and its rates."""

    target: tuple[float, ...]
    until_s: float
    q: tuple[float, ...]
    dq: tuple[float, ...]
    last_s: float


class ArmLaw(Protocol):
    def torque(self, q: Sequence[float], dq: Sequence[float], ref: ArmReference) -> Joints: ...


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
                 reference_time: Literal["stamp", "arrival"] = "stamp", settle_s: float = 0.5,
                 jog: JogSettings | None = None) -> None:
        self.law = law
        self.limits = limits
        self.reference_time = reference_time
        self.settle_s = settle_s
        self.q: tuple[float, ...] | None = None
        self.trajectory: QuinticTrajectory | None = None
        self._start_s = 0.0
        self.status = GoalStatus(0, GoalState.IDLE, 0.0, math.nan)
        self.jog_settings = jog or JogSettings()
        self._jog: _Jog | None = None

    @property
    def jogging(self) -> bool:
        return self._jog is not None

    def jog(self, now_s: float, rates: Sequence[float]) -> None:
        """A held joint-rate request [rad/s] (clamped), valid for ``deadman_s``; it ends a running goal."""
        if self.q is None:
            return
        s = self.jog_settings
        target = tuple(max(-s.max_rate_rad_s, min(s.max_rate_rad_s, float(r))) for r in rates)
        if self._jog is None:
            if not any(target):
                return
            ref = self.reference_at(now_s)
            start = ref.q if ref is not None else self.q
            self._jog = _Jog(target, now_s + s.deadman_s, tuple(start), (0.0, 0.0, 0.0), now_s)
            self.trajectory = None
            if self.status.state is GoalState.RUNNING:
                self.status = GoalStatus(self.status.goal_id, GoalState.IDLE, self.status.progress,
                                         self.status.max_joint_error_rad, "operator took over: jogging")
        self._jog.target, self._jog.until_s = target, now_s + s.deadman_s

    def _jog_reference(self, t_s: float) -> ArmReference:
        """Advance the jogged reference to ``t_s``; back to holding once it is at rest and no request holds."""
        jog, s = self._jog, self.jog_settings
        assert jog is not None
        dt = min(0.05, max(0.0, t_s - jog.last_s))
        jog.last_s = t_s
        target = jog.target if t_s <= jog.until_s else (0.0, 0.0, 0.0)
        bounds = ((self.limits.boom_min_rad, self.limits.boom_max_rad), (self.limits.stick_min_rad,
                  self.limits.stick_max_rad), (self.limits.bucket_min_rad, self.limits.bucket_max_rad))
        q, dq = [], []
        for qi, vi, wanted, (lo, hi) in zip(jog.q, jog.dq, target, bounds):
            step = (s.brake_rad_s2 if abs(wanted) < abs(vi) or wanted * vi < 0 else s.accel_rad_s2) * dt
            v = min(vi + step, wanted) if wanted > vi else max(vi - step, wanted)
            x = qi + v * dt
            if not lo <= x <= hi:
                x, v = min(max(x, lo), hi), 0.0
            q.append(x)
            dq.append(v)
        jog.q, jog.dq = tuple(q), tuple(dq)
        if t_s > jog.until_s and not any(dq):
            self.trajectory, self._start_s = QuinticTrajectory([(0.0, jog.q), (1.0, jog.q)]), t_s
            self._jog = None
        return ArmReference((q[0], q[1], q[2]), (dq[0], dq[1], dq[2]), (0.0, 0.0, 0.0))

    def start_goal(self, now_s: float, key_poses: Sequence[tuple[float, Sequence[float]]]) -> QuinticTrajectory:
        """Accept key poses ``(seconds from now, q)``; raises ArmTrajectoryError if invalid."""
        if self.q is None:
            raise RuntimeError("no joint state has arrived yet")
        trajectory = QuinticTrajectory([(0.0, self.q), *key_poses], self.limits)
        self._jog = None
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
                 arrival_s: float) -> tuple[Joints, ArmReference]:
        """A joint-state packet arrived: the torque command to send back and its reference."""
        self.q = tuple(q)
        if self._jog is not None:
            ref = self._jog_reference(sample_s if self.reference_time == "stamp" else arrival_s)
            return self.law.torque(q, dq, ref), ref
        if self.trajectory is None:
            self.trajectory, self._start_s = QuinticTrajectory([(0.0, self.q), (1.0, self.q)]), sample_s
        t = (sample_s if self.reference_time == "stamp" else arrival_s) - self._start_s
        ref = self.trajectory.sample(t)
        error = max(abs(a - b) for a, b in zip(q, ref.q))
        st = self.status
        if st.state is GoalState.RUNNING:
            duration = self.trajectory.duration_s
            if t >= duration + self.settle_s:
                self.status = GoalStatus(st.goal_id, GoalState.DONE, 1.0, error, "goal reached")
            else:
                self.status = GoalStatus(st.goal_id, GoalState.RUNNING, min(1.0, max(0.0, t / duration)), error)
        return self.law.torque(q, dq, ref), ref
