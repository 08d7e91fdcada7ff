"""Machine-side command supervision: communication watchdog and latched e-stop.

The velocity loop asks the supervisor which setpoint to track. Commands that stop arriving for
longer than ``timeout_s`` stop the base (setpoint zero) until commands return; an e-stop stops
the base and stays latched until it is explicitly released, whatever commands arrive meanwhile.
"""

from __future__ import annotations

import enum
import math


class SupervisorState(enum.Enum):
    """Why the base is (or is not) following remote commands."""

    WAITING = "waiting"          # no command received yet
    RUNNING = "running"          # following the last command
    COMM_LOST = "comm_lost"      # watchdog expired: stopped until commands return
    ESTOP = "estop"              # latched e-stop: stopped until released


class CommandSupervisor:
    """Holds the last remote setpoint and decides what the velocity loop tracks."""

    def __init__(self, timeout_s: float = 0.5) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise ValueError(f"watchdog timeout must be finite and > 0, got {timeout_s!r}")
        self.timeout_s = timeout_s
        self.estop_latched = False
        self._setpoint = (0.0, 0.0)
        self._last_command_s: float | None = None

    def on_command(self, now_s: float, v: float, omega: float) -> None:
        """A control packet arrived at ``now_s`` (event-driven actuator: it applies at once)."""
        self._setpoint = (v, omega)
        self._last_command_s = now_s

    def on_estop(self, engage: bool) -> None:
        """Engage (True) or deliberately release (False) the e-stop latch."""
        self.estop_latched = engage

    def state(self, now_s: float) -> SupervisorState:
        """The supervision state at ``now_s``."""
        if self.estop_latched:
            return SupervisorState.ESTOP
        if self._last_command_s is None:
            return SupervisorState.WAITING
        if now_s - self._last_command_s > self.timeout_s:
            return SupervisorState.COMM_LOST
        return SupervisorState.RUNNING

    def setpoint(self, now_s: float) -> tuple[float, float]:
        """(v_ref [m/s], w_ref [rad/s]) to track at ``now_s``: zero unless RUNNING."""
        return self._setpoint if self.state(now_s) is SupervisorState.RUNNING else (0.0, 0.0)


def base_status_entry(state: SupervisorState, setpoint: tuple[float, float],
                      measured: tuple[float, float]) -> tuple[str, int, str, dict[str, object]]:
    """One ``DiagnosticStatus`` entry (name, level, message, values) for the machine's status."""
    level = 0 if state in (SupervisorState.RUNNING, SupervisorState.WAITING) else 1
    return "base", level, state.value, {
        "state": state.value, "v_ref_m_s": f"{setpoint[0]:.4f}", "w_ref_rad_s": f"{setpoint[1]:.4f}",
        "v_m_s": f"{measured[0]:.4f}", "w_rad_s": f"{measured[1]:.4f}"}
