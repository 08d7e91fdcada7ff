"""Arm trajectories: quintic rest-to-rest segments between key poses, and the default dig cycle.

Each segment is ``q(s) = q0 + (q1 - q0)(10 s^3 - 15 s^4 + 6 s^5)``, ``s = (t - t0)/T``: position,
velocity and acceleration are continuous, with zero velocity and acceleration at every key pose.
Key poses of the dig cycle are given in task space (bucket tip O4 and bucket angle) and solved by
inverse kinematics, so the cycle reads like the job: approach, penetrate, drag, curl, lift, dump.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

from excavator_common.topics import ARM_JOINTS as JOINT_NAMES
from excavator_plant.arm_model import ArmParams


class ArmTrajectoryError(ValueError):
    """A goal or key pose is unreachable, outside the joint limits, non-finite or badly timed."""


@dataclass(frozen=True)
class JointLimits:
    """Joint ranges [rad] (q = boom from horizontal, stick relative to boom, bucket relative to stick)."""

    boom_min_rad: float = -0.6
    boom_max_rad: float = 1.2
    stick_min_rad: float = -2.7
    stick_max_rad: float = -0.3
    bucket_min_rad: float = -2.8
    bucket_max_rad: float = 0.6

    def check(self, q: Sequence[float], where: str) -> None:
        bounds = ((self.boom_min_rad, self.boom_max_rad), (self.stick_min_rad, self.stick_max_rad),
                  (self.bucket_min_rad, self.bucket_max_rad))
        for name, value, (lo, hi) in zip(JOINT_NAMES, q, bounds):
            if not math.isfinite(value):
                raise ArmTrajectoryError(f"{where}: {name} = {value!r} is not finite")
            if not lo <= value <= hi:
                raise ArmTrajectoryError(f"{where}: {name} = {value:.3f} rad is outside its limits "
                                         f"[{lo}, {hi}] rad")


@dataclass(frozen=True)
class ArmReference:
    q: tuple[float, float, float]
    dq: tuple[float, float, float]
    ddq: tuple[float, float, float]


class QuinticTrajectory:
    """Rest-to-rest quintic segments through ``(time_s, q)`` knots, held before and after."""

    def __init__(self, knots: Sequence[tuple[float, Sequence[float]]], limits: JointLimits | None = None) -> None:
        if len(knots) < 2:
            raise ArmTrajectoryError("a trajectory needs at least two key poses (start and goal)")
        for i, (t, q) in enumerate(knots):
            if len(q) != 3:
                raise ArmTrajectoryError(f"key pose {i}: expected 3 joint positions, got {len(q)}")
            if not math.isfinite(t):
                raise ArmTrajectoryError(f"key pose {i}: time {t!r} is not finite")
            if limits is not None:
                limits.check(q, f"key pose {i}")
        times = [t for t, _ in knots]
        for i in range(1, len(times)):
            if times[i] <= times[i - 1]:
                raise ArmTrajectoryError(f"key pose {i}: time {times[i]} s is not after {times[i - 1]} s")
        self._t = times
        self._q = [tuple(float(v) for v in q) for _, q in knots]
        self._last: tuple[float, ArmReference] | None = None   # the controller and its observers ask twice

    @property
    def duration_s(self) -> float:
        return self._t[-1]

    @property
    def knots(self) -> list[tuple[float, tuple[float, ...]]]:
        return list(zip(self._t, self._q))

    def sample(self, t_s: float) -> ArmReference:
        """The reference at ``t_s`` [s] from the start (the last answer is kept)."""
        last = self._last
        if last is not None and last[0] == t_s:
            return last[1]
        ref = self._sample(t_s)
        self._last = (t_s, ref)
        return ref

    def _sample(self, t_s: float) -> ArmReference:
        zero = (0.0, 0.0, 0.0)
        if t_s <= self._t[0]:
            return ArmReference(self._q[0], zero, zero)  # type: ignore[arg-type]
        if t_s >= self._t[-1]:
            return ArmReference(self._q[-1], zero, zero)  # type: ignore[arg-type]
        i = bisect.bisect_right(self._t, t_s) - 1
        span = self._t[i + 1] - self._t[i]
        s = (t_s - self._t[i]) / span
        p = s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
        dp = s * s * (30.0 + s * (-60.0 + 30.0 * s)) / span
        ddp = s * (60.0 + s * (-180.0 + 120.0 * s)) / (span * span)
        q0, q1 = self._q[i], self._q[i + 1]
        dq = [b - a for a, b in zip(q0, q1)]
        return ArmReference(tuple(a + d * p for a, d in zip(q0, dq)),  # type: ignore[arg-type]
                            tuple(d * dp for d in dq), tuple(d * ddp for d in dq))  # type: ignore[arg-type]


def inverse_kinematics(params: ArmParams, tip_x: float, tip_y: float, bucket_angle_rad: float) -> tuple[float, float, float]:
    """Joint angles putting the tip O4 at (x, y) [m] with the bucket (O3->O4) at the given angle.

    The stick is taken elbow-down (th3 < 0), the excavator's configuration.
    """
    ox = tip_x - params.bucket_length_m * math.cos(bucket_angle_rad)
    oy = tip_y - params.bucket_length_m * math.sin(bucket_angle_rad)
    a2, a3 = params.boom_length_m, params.stick_length_m
    c3 = (ox * ox + oy * oy - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    if not -1.0 <= c3 <= 1.0:
        raise ArmTrajectoryError(f"tip ({tip_x}, {tip_y}) m with bucket angle {bucket_angle_rad} rad is out of reach")
    t3 = -math.acos(c3)
    t2 = math.atan2(oy, ox) - math.atan2(a3 * math.sin(t3), a2 + a3 * math.cos(t3))
    return t2, t3, bucket_angle_rad - t2 - t3


# The default dig cycle: (name, seconds to reach it, tip x [m], tip y [m], bucket angle [rad]).
# The ground line of the default soil is at y = -1.5 m: the key poses put the tip 0.3 m deep, and
# joint-space interpolation between them sags the drag to about 0.43 m deep at mid-stroke.
DIG_CYCLE = (
    ("carry", 0.0, 4.5, 0.5, -1.2),
    ("approach", 3.0, 7.0, -1.2, -1.4),
    ("penetrate", 1.5, 6.6, -1.8, -1.6),
    ("drag", 3.0, 4.6, -1.8, -2.2),
    ("curl", 2.0, 4.4, -1.2, -3.0),
    ("lift", 3.0, 4.8, 0.8, -3.2),
    ("dump", 3.0, 6.0, 1.5, -1.2),
)


def dig_cycle_key_poses(params: ArmParams, start_s: float = 1.0) -> list[tuple[float, tuple[float, float, float]]]:
    """Key poses (seconds from the goal's start, q) of the default dig cycle, reaching the carry
    pose at ``start_s``."""
    poses, t = [], start_s
    for _, seconds, x, y, angle in DIG_CYCLE:
        t += seconds
        poses.append((t, inverse_kinematics(params, x, y, angle)))
    return poses


def dig_cycle(params: ArmParams, start_s: float = 1.0, limits: JointLimits = JointLimits()) -> QuinticTrajectory:
    """The default dig cycle, starting at rest in the carry pose, moving from ``start_s``."""
    carry = inverse_kinematics(params, *DIG_CYCLE[0][2:])
    return QuinticTrajectory([(0.0, carry), *dig_cycle_key_poses(params, start_s)], limits)


def validate_key_poses(key_poses: Sequence[tuple[float, Sequence[float]]], limits: JointLimits) -> None:
    """Check an operator goal before the start pose is known: key poses 1..n after time 0."""
    if not key_poses:
        raise ArmTrajectoryError("an arm goal needs at least one key pose")
    if not key_poses[0][0] > 0.0:
        raise ArmTrajectoryError(f"key pose 1: time {key_poses[0][0]} s must be after the start (> 0 s)")
    QuinticTrajectory([(0.0, key_poses[0][1]), *key_poses], limits)
