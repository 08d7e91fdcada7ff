"""Local velocity loop at the machine: the PI controllers (14)-(19) of the reference paper.

The paper's Table 1 calls them PD; equations (16)-(17) are PI. The loop is discrete (forward
Euler integral) at the machine's wheel-sample period, with wheel torque limits and
conditional-integration anti-windup: an integration step is skipped whenever the resulting
wheel torque would be clipped, so the integral never winds up against the actuator limit, and
whenever the caller says the actuator is not applying the loop's torques (the machine's wheel
brake took over, or the loop's commands were refused as stale), so that the loop does not wind
up against a brake and sprint when its commands apply again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from excavator_common.params import require_choice, require_non_negative, require_positive


@dataclass(frozen=True)
class VelocityGains:
    """Table 1 gains (torques in N m per m/s and per rad/s)."""

    kp_v: float = 6.48
    ki_v: float = 56.9098
    kp_w: float = 2.05
    ki_w: float = 8.4803


@dataclass(frozen=True)
class VelocityLoopSettings:
    """Machine-side loop settings: actuator limit, watchdog, command acceptance and the machine's own
    motion limits.

    A command older than ``max_command_age_s`` (its stamp is the machine's own sample it answers, so
    the age is the true round trip) or stamped more than ``max_command_lead_s`` ahead of the
    machine's clock is refused and counts as no command for the watchdog. Setpoints are clamped to
    ``max_speed_m_s`` / ``max_turn_rate_rad_s`` and slewed at ``max_accel_m_s2`` /
    ``max_angular_accel_rad_s2`` whatever the commands say; a stop (e-stop, watchdog) is immediate.
    """

    torque_limit_nm: float = 2.0
    watchdog_timeout_s: float = 0.5
    max_command_age_s: float = 0.5
    max_command_lead_s: float = 0.01
    max_speed_m_s: float = 0.5
    max_turn_rate_rad_s: float = 1.5
    max_accel_m_s2: float = 1.0
    max_angular_accel_rad_s2: float = 3.0
    release_hold_s: float = 1.0          # a release this soon after an e-stop engage is ignored
    status_period_s: float = 0.1
    nominal_period_s: float = 0.01       # loop period assumed for the first wheel sample
    resume_policy: str = "operator"      # after a communication-loss stop: 'operator' or 'automatic'

    def __post_init__(self) -> None:
        require_choice(self, "resume_policy", ("operator", "automatic"))
        require_positive(self, "torque_limit_nm", "watchdog_timeout_s", "max_command_age_s", "max_speed_m_s",
                         "max_turn_rate_rad_s", "max_accel_m_s2", "max_angular_accel_rad_s2", "status_period_s",
                         "nominal_period_s")
        require_non_negative(self, "max_command_lead_s", "release_hold_s")


class SetpointShaper:
    """The machine's own limits on what the velocity loop tracks: (v, w) clamped to the maximum
    speed and turn rate, and slewed by at most the maximum accelerations per loop period."""

    def __init__(self, settings: VelocityLoopSettings) -> None:
        self.settings = settings
        self.v = 0.0
        self.omega = 0.0

    def clamp(self, v: float, omega: float) -> tuple[float, float]:
        s = self.settings
        return (max(-s.max_speed_m_s, min(s.max_speed_m_s, v)),
                max(-s.max_turn_rate_rad_s, min(s.max_turn_rate_rad_s, omega)))

    def restart_from(self, v: float, omega: float) -> None:
        """Bumpless restart: the next setpoints ramp from the measured (v, w) (after a brake)."""
        self.v, self.omega = self.clamp(v, omega)

    def step(self, v_target: float, omega_target: float, dt_s: float, stop: bool) -> tuple[float, float]:
        """The setpoint for this period: toward the clamped target, or zero at once on a stop."""
        if stop:
            self.v = self.omega = 0.0
            return 0.0, 0.0
        s = self.settings
        v_target, omega_target = self.clamp(v_target, omega_target)
        dv, dw = s.max_accel_m_s2 * dt_s, s.max_angular_accel_rad_s2 * dt_s
        self.v += max(-dv, min(dv, v_target - self.v))
        self.omega += max(-dw, min(dw, omega_target - self.omega))
        return self.v, self.omega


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

    def update(self, v_ref: float, w_ref: float, v: float, w: float, dt_s: float,
               integrate: bool = True) -> tuple[float, float]:
        """One loop period of ``dt_s`` [s]; returns saturated (tau_R, tau_L) [N m]. With
        ``integrate`` false the integrators hold (the actuator is not following the loop)."""
        e_v = v_ref - v                                      # (14)
        e_w = w_ref - w                                      # (15)
        i_v = self.integral_v + e_v * dt_s
        i_w = self.integral_w + e_w * dt_s
        tau_r, tau_l = self._torques(e_v, e_w, i_v, i_w)
        lim = self.torque_limit_nm
        if integrate and abs(tau_r) <= lim and abs(tau_l) <= lim:
            self.integral_v, self.integral_w = i_v, i_w
        else:
            tau_r, tau_l = self._torques(e_v, e_w, self.integral_v, self.integral_w)
        return max(-lim, min(lim, tau_r)), max(-lim, min(lim, tau_l))
