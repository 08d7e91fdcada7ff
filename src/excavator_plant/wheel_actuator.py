"""Machine-side wheel actuation: torque commands apply on arrival; without them, brake.

The velocity loop runs at the machine and sends a torque command on every 10 ms wheel sample.
If those stop (the loop process died or hangs), the wheel drives must not keep their last
torque: after ``timeout_s`` without a command the actuator brakes each wheel with a torque
opposing its rate, ``-gain * omega``, saturated at the actuator limit, until commands return.
"""

from __future__ import annotations

from dataclasses import dataclass

from excavator_common.params import require_non_negative, require_positive


@dataclass(frozen=True)
class BrakeSettings:
    """Wheel torque watchdog, command acceptance and brake law at the machine."""

    timeout_s: float = 0.1              # ten wheel periods without a torque command
    gain_nms_rad: float = 0.05          # brake torque per wheel rate [N m s/rad]: stops 0.3 m/s in about 0.5 s
    max_command_age_s: float = 0.1      # a torque command answering an older wheel sample is refused
    max_command_lead_s: float = 0.01    # ... and one stamped further ahead of the machine's clock

    def __post_init__(self) -> None:
        require_positive(self, "timeout_s", "gain_nms_rad", "max_command_age_s")
        require_non_negative(self, "max_command_lead_s")


class WheelActuator:
    """Chooses the wheel torques: the last command, or the brake law once commands stop."""

    def __init__(self, settings: BrakeSettings, torque_limit_nm: float) -> None:
        self.settings = settings
        self.torque_limit_nm = torque_limit_nm
        self._command = (0.0, 0.0)
        self._last_command_s: float | None = None

    def on_command(self, now_s: float, tau: tuple[float, float]) -> None:
        self._command = tau
        self._last_command_s = now_s

    def braking(self, now_s: float) -> bool:
        """Whether commands have stopped (after at least one arrived)."""
        return self._last_command_s is not None and now_s - self._last_command_s > self.settings.timeout_s

    def torque(self, now_s: float, wheel_rates: tuple[float, float]) -> tuple[float, float]:
        """(tau_R, tau_L) [N m] to apply at ``now_s`` for the measured wheel rates [rad/s]."""
        if not self.braking(now_s):
            return self._command
        lim = self.torque_limit_nm
        return tuple(min(max(-self.settings.gain_nms_rad * w, -lim), lim) for w in wheel_rates)  # type: ignore[return-value]
