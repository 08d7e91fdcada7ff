"""Machine-side wheel actuation: torque commands apply on arrival; without them, brake.

The velocity loop runs at the machine and sends a torque command on every 10 ms wheel sample.
If those stop (the loop process died or hangs), the wheel drives must not keep their last
torque: after ``timeout_s`` without a command the actuator brakes each wheel with a torque
opposing its rate, ``-gain * omega``, saturated at the actuator limit, until commands return.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class BrakeSettings:
    """Wheel torque watchdog and brake law at the machine."""

    timeout_s: float = 0.1              # ten wheel periods without a torque command
    gain_nms_rad: float = 0.05          # brake torque per wheel rate [N m s/rad]: stops 0.3 m/s in about 0.5 s

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"wheel brake setting {name} must be finite and > 0, got {value!r}")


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
