"""Remote position controller: the extended backstepping law (20)-(22) of the reference paper."""

from __future__ import annotations

import math
from dataclasses import dataclass

from excavator_base_control.trajectory import Reference


@dataclass(frozen=True)
class BacksteppingGains:
    """Table 2 gains (dimensionless as used in (21)-(22))."""

    k1: float = 18.2620
    k2: float = 18.75
    k3: float = 9.8229
    k4: float = 26.5370
    k5: float = 1.0164
    k6: float = 2.0028


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def tracking_errors(pose: tuple[float, float, float], ref: Reference) -> tuple[float, float, float]:
    """(e1, e2, e3) of (20): the reference pose error in the base frame [m, m, rad]."""
    x, y, theta = pose
    dx, dy = ref.x - x, ref.y - y
    c, s = math.cos(theta), math.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(ref.theta - theta)


def backstepping_command(pose: tuple[float, float, float], ref: Reference,
                         gains: BacksteppingGains) -> tuple[float, float]:
    """Velocity setpoint (u1 [m/s], u2 [rad/s]) from (21)-(22)."""
    e1, e2, e3 = tracking_errors(pose, ref)
    planar = e1 * e1 + e2 * e2
    u1 = ref.v * math.cos(e3) + gains.k1 * e1 / math.sqrt(gains.k4 + planar)          # (21)
    u2 = (ref.omega + gains.k2 * ref.v * e2 / math.sqrt(gains.k5 + planar)
          + gains.k3 * ref.v * math.sin(e3) / math.sqrt(gains.k6 + e3 * e3))            # (22)
    return u1, u2
