"""Time-parameterised references (x_r, y_r, theta_r, v_r, w_r) for the backstepping controller.

Every reference here is feasible for the nonholonomic base: theta_r is the direction of travel,
x_r' = v_r cos theta_r, y_r' = v_r sin theta_r and w_r = theta_r'. The waypoint trajectory is a
C2 cubic spline through the operator's waypoints, leaving along the base's current heading,
timed by a speed profile that respects the speed, turn-rate and acceleration limits and starts
and ends at rest.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.interpolate import CubicSpline


@dataclass(frozen=True)
class Reference:
    """Reference pose and body velocity at one instant; SI units."""

    x: float
    y: float
    theta: float
    v: float
    omega: float


class Trajectory(Protocol):
    """A reference as a function of time since the trajectory's start [s]."""

    @property
    def duration_s(self) -> float: ...

    def sample(self, t_s: float) -> Reference: ...


class TrajectoryError(ValueError):
    """Raised when waypoints or limits cannot make a feasible trajectory."""


@dataclass(frozen=True)
class MotionLimits:
    """Limits for the waypoint trajectory's speed profile."""

    max_speed_m_s: float = 0.3
    max_turn_rate_rad_s: float = 0.8
    max_accel_m_s2: float = 0.3

    def __post_init__(self) -> None:
        for name in ("max_speed_m_s", "max_turn_rate_rad_s", "max_accel_m_s2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise TrajectoryError(f"motion limit {name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class CircleTrajectory:
    """Counter-clockwise circle of ``radius_m`` about ``center`` at constant speed."""

    center: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 1.0
    speed_m_s: float = 0.2
    duration_s: float = 60.0

    def sample(self, t_s: float) -> Reference:
        omega = self.speed_m_s / self.radius_m
        phase = omega * t_s
        return Reference(self.center[0] + self.radius_m * math.sin(phase),
                         self.center[1] - self.radius_m * math.cos(phase),
                         phase, self.speed_m_s, omega)


@dataclass(frozen=True)
class FigureEightTrajectory:
    """Lemniscate x = A sin(W t), y = (A/2) sin(2 W t), period ``period_s``."""

    amplitude_m: float = 1.5
    period_s: float = 60.0
    duration_s: float = 60.0

    def sample(self, t_s: float) -> Reference:
        a, w = self.amplitude_m, 2.0 * math.pi / self.period_s
        dx, dy = a * w * math.cos(w * t_s), a * w * math.cos(2.0 * w * t_s)
        ddx, ddy = -a * w * w * math.sin(w * t_s), -2.0 * a * w * w * math.sin(2.0 * w * t_s)
        speed_sq = dx * dx + dy * dy
        return Reference(a * math.sin(w * t_s), 0.5 * a * math.sin(2.0 * w * t_s),
                         math.atan2(dy, dx), math.sqrt(speed_sq), (dx * ddy - dy * ddx) / speed_sq)


MAX_PATH_LENGTH_M = 10_000.0   # a longer mission is certainly a mistake (and would not fit in memory)


class WaypointTrajectory:
    """Rest-to-rest spline through waypoints from a start pose, timed within ``limits``."""

    def __init__(self, start_pose: tuple[float, float, float],
                 waypoints: Sequence[tuple[float, float]], limits: MotionLimits,
                 *, samples_per_m: float = 100.0) -> None:
        points = [(float(start_pose[0]), float(start_pose[1]))]
        for wx, wy in waypoints:
            if math.hypot(wx - points[-1][0], wy - points[-1][1]) > 1e-3:
                points.append((float(wx), float(wy)))
        if len(points) < 2:
            raise TrajectoryError("the waypoints do not lead anywhere: every waypoint is within "
                                  "1 mm of the previous point")
        xy = np.asarray(points)
        if not np.isfinite(xy).all():
            raise TrajectoryError("a waypoint or the start pose is not a finite number")
        chord = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
        if chord[-1] > MAX_PATH_LENGTH_M:
            raise TrajectoryError(f"the path through the waypoints is {chord[-1]:.0f} m long, more than the "
                                  f"{MAX_PATH_LENGTH_M:.0f} m a mission may cover; split it into missions")
        heading = (math.cos(start_pose[2]), math.sin(start_pose[2]))
        spline = CubicSpline(chord, xy, axis=0, bc_type=((1, heading), (2, (0.0, 0.0))))
        n = max(200, int(chord[-1] * samples_per_m))
        u = np.linspace(0.0, chord[-1], n)
        p, dp, ddp = spline(u), spline(u, 1), spline(u, 2)
        speed_u = np.hypot(dp[:, 0], dp[:, 1])
        if np.any(speed_u < 1e-9):
            raise TrajectoryError("the spline through the waypoints has a cusp; "
                                  "space the waypoints out or remove sharp reversals")
        curvature = (dp[:, 0] * ddp[:, 1] - dp[:, 1] * ddp[:, 0]) / speed_u ** 3
        theta = np.unwrap(np.arctan2(dp[:, 1], dp[:, 0]))
        ds = np.hypot(*np.diff(p, axis=0).T)
        v_cap = np.minimum(limits.max_speed_m_s,
                           limits.max_turn_rate_rad_s / np.maximum(np.abs(curvature), 1e-12))
        v = _speed_profile(v_cap, ds, limits.max_accel_m_s2)
        dt = 2.0 * ds / np.maximum(v[:-1] + v[1:], 1e-12)
        self._t = np.concatenate(([0.0], np.cumsum(dt))).tolist()
        self._x, self._y = p[:, 0].tolist(), p[:, 1].tolist()
        self._theta, self._v = theta.tolist(), v.tolist()
        self._kappa = curvature.tolist()
        self.length_m = float(np.sum(ds))
        self.waypoints = points[1:]
        # When the reference passes each waypoint [s from the start]: what is left after an interruption.
        self.waypoint_times = np.interp(chord[1:], u, self._t).tolist()

    def remaining_waypoints(self, t_s: float) -> list[tuple[float, float]]:
        """The waypoints the reference has not reached by ``t_s`` [s from the start]."""
        return [w for w, t_w in zip(self.waypoints, self.waypoint_times) if t_w > t_s]

    @property
    def duration_s(self) -> float:
        return float(self._t[-1])

    def path(self) -> list[tuple[float, float, float]]:
        """The sampled path as (x, y, theta) for display."""
        return list(zip(self._x, self._y, self._theta))

    def sample(self, t_s: float) -> Reference:
        ts = self._t
        if t_s <= 0.0:
            return Reference(self._x[0], self._y[0], self._theta[0], 0.0, 0.0)
        if t_s >= ts[-1]:
            return Reference(self._x[-1], self._y[-1], self._theta[-1], 0.0, 0.0)
        i = bisect.bisect_right(ts, t_s) - 1
        f = (t_s - ts[i]) / (ts[i + 1] - ts[i])

        def lerp(a: list[float]) -> float:
            return float(a[i] + f * (a[i + 1] - a[i]))
        v = lerp(self._v)
        return Reference(lerp(self._x), lerp(self._y), lerp(self._theta), v, v * lerp(self._kappa))


def _speed_profile(v_cap: np.ndarray, ds: np.ndarray, accel: float) -> np.ndarray:
    """Largest speed under ``v_cap`` reachable from rest and able to stop, |dv/dt| <= accel."""
    v = v_cap.copy()
    v[0] = v[-1] = 0.0
    for i in range(1, len(v)):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * accel * ds[i - 1]))
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * accel * ds[i]))
    return v
