"""Machine-side arm actuation: torque commands apply on arrival; without them, hold position.

The hold fallback stands for the machine's own valves closing: a local PD law with gravity
compensation (payload-free model) around the pose where commands stopped. It is active before
the first command and whenever no command has arrived for ``timeout_s``; commands take over
again as soon as they return.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from excavator_common.params import require_non_negative, require_positive
from excavator_plant.arm_model import ArmModel

WAITING, RUNNING, HOLDING = "waiting", "running", "comm_lost"
"""Actuator states: no command yet (holding), following commands, commands stopped (holding)."""


@dataclass(frozen=True)
class HoldSettings:
    """Watchdog, command acceptance and hold-position law at the machine.

    A torque command older than ``max_command_age_s`` (the age of the joint sample it answers) or
    stamped more than ``max_command_lead_s`` ahead of the machine's clock is refused. Stiffness is
    chosen so that the largest payload (M_max, unknown to the gravity compensation) sags each joint
    by about 0.02 rad at most; damping is critical for each joint's own inertia.
    """

    timeout_s: float = 0.1              # ten control periods without a command
    max_command_age_s: float = 0.05     # five control periods
    max_command_lead_s: float = 0.01
    boom_kp_nm_rad: float = 5.0e6
    stick_kp_nm_rad: float = 2.0e6
    bucket_kp_nm_rad: float = 4.0e5
    boom_kd_nms_rad: float = 1.2e6
    stick_kd_nms_rad: float = 2.1e5
    bucket_kd_nms_rad: float = 2.5e4

    def __post_init__(self) -> None:
        require_positive(self, "timeout_s", "max_command_age_s", "boom_kp_nm_rad", "stick_kp_nm_rad",
                         "bucket_kp_nm_rad", "boom_kd_nms_rad", "stick_kd_nms_rad", "bucket_kd_nms_rad")
        require_non_negative(self, "max_command_lead_s")


class ArmActuator:
    """Chooses the joint torques: the last remote command, or the local hold law."""

    def __init__(self, nominal: ArmModel, settings: HoldSettings = HoldSettings()) -> None:
        self.nominal = nominal
        self.settings = settings
        self._command: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._last_command_s: float | None = None
        self._hold_q: np.ndarray | None = None
        self._kp = np.array([settings.boom_kp_nm_rad, settings.stick_kp_nm_rad, settings.bucket_kp_nm_rad])
        self._kd = np.array([settings.boom_kd_nms_rad, settings.stick_kd_nms_rad, settings.bucket_kd_nms_rad])

    def on_command(self, now_s: float, tau: Sequence[float]) -> None:
        self._last_command_s = now_s
        self._command = (float(tau[0]), float(tau[1]), float(tau[2]))
        self._hold_q = None

    def state(self, now_s: float) -> str:
        if self._last_command_s is None:
            return WAITING
        return RUNNING if now_s - self._last_command_s <= self.settings.timeout_s else HOLDING

    def torque(self, now_s: float, q: Sequence[float], dq: Sequence[float]) -> tuple[float, float, float]:
        """Torques to apply at ``now_s`` for the measured state."""
        if self.state(now_s) == RUNNING:
            return self._command
        if self._hold_q is None:
            self._hold_q = np.asarray(q, dtype=float)
        tau = self.nominal.gravity(q) - self._kp * (np.asarray(q) - self._hold_q) - self._kd * np.asarray(dq)
        return float(tau[0]), float(tau[1]), float(tau[2])
