"""Local velocity loop at the machine: the PI controllers (14)-(19) of the reference paper.

The paper's Table 1 calls them PD; equations (16)-(17) are PI. The loop is discrete (forward
Euler integral) at the machine's wheel-sample period, with wheel torque limits and
conditional-integration anti-windup: an integration step is skipped whenever the resulting
wheel torque would be clipped, so the integral never winds up against the actuator limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class VelocityGains:
    """Table 1 gains (torques in N m per m/s and per rad/s)."""

    kp_v: float = 6.48
    ki_v: float = 56.9098
    kp_w: float = 2.05
    ki_w: float = 8.4803


@dataclass(frozen=True)
class VelocityLoopSettings:
    """Machine-side loop settings: actuator limit, watchdog and command acceptance bounds."""

    torque_limit_nm: float = 2.0
    watchdog_timeout_s: float = 0.5
    max_speed_m_s: float = 2.0           # commands beyond these are refused as malformed
    max_turn_rate_rad_s: float = 5.0
    status_period_s: float = 0.1
    nominal_period_s: float = 0.01       # loop period assumed for the first wheel sample
    resume_policy: str = "operator"      # after a communication-loss stop: 'operator' or 'automatic'

    def __post_init__(self) -> None:
        if self.resume_policy not in ("operator", "automatic"):
            raise ValueError(f"velocity loop setting resume_policy must be 'operator' or 'automatic', "
                             f"got {self.resume_policy!r}")
        for name in ("torque_limit_nm", "watchdog_timeout_s", "max_speed_m_s",
                     "max_turn_rate_rad_s", "status_period_s", "nominal_period_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"velocity loop setting {name} must be finite and > 0, got {value!r}")


class VelocityPI:
    """PI velocity loop, (14)-(19): (v_ref, w_ref, v, w) -> (tau_R, tau_L)."""

    def __init__(self, gains: VelocityGains, torque_limit_nm: float) -> None:
        if not (math.isfinite(torque_limit_nm) and torque_limit_nm > 0.0):
            raise ValueError(f"torque_limit_nm must be finite and > 0, got {torque_limit_nm!r}")
        self.gains = gains
        self.torque_limit_nm = torque_limit_nm
        self.integral_v = 0.0   # integral of e_v [m]
        self.integral_w = 0.0   # integral of e_w [rad]

    def reset(self) -> None:
        """Clear both integrators."""
        self.integral_v = 0.0
        self.integral_w = 0.0

    def _torques(self, e_v: float, e_w: float, i_v: float, i_w: float) -> tuple[float, float]:
        g = self.gains
        u_v = g.kp_v * e_v + g.ki_v * i_v                    # (16)
        u_w = g.kp_w * e_w + g.ki_w * i_w                    # (17)
        return 0.5 * u_v + 0.5 * u_w, 0.5 * u_v - 0.5 * u_w  # (18), (19)

    def update(self, v_ref: float, w_ref: float, v: float, w: float, dt_s: float) -> tuple[float, float]:
        """One loop period of ``dt_s`` [s]; returns saturated (tau_R, tau_L) [N m]."""
        e_v = v_ref - v                                      # (14)
        e_w = w_ref - w                                      # (15)
        i_v = self.integral_v + e_v * dt_s
        i_w = self.integral_w + e_w * dt_s
        tau_r, tau_l = self._torques(e_v, e_w, i_v, i_w)
        lim = self.torque_limit_nm
        if abs(tau_r) <= lim and abs(tau_l) <= lim:
            self.integral_v, self.integral_w = i_v, i_w
        else:
            tau_r, tau_l = self._torques(e_v, e_w, self.integral_v, self.integral_w)
        return max(-lim, min(lim, tau_r)), max(-lim, min(lim, tau_l))
