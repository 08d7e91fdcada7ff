"""Machine-side command supervision: communication watchdog, latched e-stop, resume policy and
command authority.

The velocity loop asks the supervisor which setpoint to track; anything but RUNNING tracks zero.
The stop semantics follow remote-control practice for earth-moving machinery:

* **communication loss** (no command for ``timeout_s``) stops the base. With the ``operator``
  resume policy (the default) it stays stopped when commands return (AWAITING_ENABLE) until the
  operator deliberately re-enables, by the same release action that releases an e-stop; with
  ``automatic`` (for experiments with outages) it resumes as soon as commands return;
* an **e-stop** stops the base and stays latched, whatever commands arrive, until released;
* an **unexpected publisher** on a command topic (command authority, see SECURITY.md) stops the
  base and refuses every command while it is present; afterwards the base needs a release.
"""

from __future__ import annotations

import enum
import math

RESUME_POLICIES = ("operator", "automatic")


class SupervisorState(enum.Enum):
    """Why the base is (or is not) following remote commands."""

    WAITING = "waiting"                  # no command received yet
    RUNNING = "running"                  # following the last command
    COMM_LOST = "comm_lost"              # watchdog expired: stopped
    AWAITING_ENABLE = "awaiting_enable"  # commands are back after a stop: waiting for the operator's release
    ESTOP = "estop"                      # latched e-stop: stopped until released
    UNAUTHORIZED = "unauthorized"        # an unexpected publisher on a command topic: commands refused


class CommandSupervisor:
    """Holds the last remote setpoint and decides what the velocity loop tracks."""

    def __init__(self, timeout_s: float = 0.5, resume_policy: str = "operator") -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise ValueError(f"watchdog timeout must be finite and > 0, got {timeout_s!r}")
        if resume_policy not in RESUME_POLICIES:
            raise ValueError(f"resume_policy must be one of {list(RESUME_POLICIES)}, got {resume_policy!r}")
        self.timeout_s = timeout_s
        self.resume_policy = resume_policy
        self.estop_latched = False
        self.intruders: tuple[str, ...] = ()
        self._needs_enable = False
        self._setpoint = (0.0, 0.0)
        self._last_command_s: float | None = None

    def on_command(self, now_s: float, v: float, omega: float) -> None:
        """A control packet arrived at ``now_s`` (event-driven actuator: it applies at once)."""
        if self.intruders:
            return                      # nobody's commands count while the source is in doubt
        self._setpoint = (v, omega)
        self._last_command_s = now_s

    def on_estop(self, engage: bool) -> None:
        """Engage (True) or deliberately release (False): a release also re-enables the base after
        a communication-loss or authority stop. Refused while an unexpected publisher is present."""
        if engage:
            self.estop_latched = True
        elif not self.intruders:
            self.estop_latched = False
            self._needs_enable = False

    def on_authority(self, intruders: tuple[str, ...]) -> None:
        """The unexpected publishers now seen on the command topics (empty when all is well)."""
        if intruders:
            self._needs_enable = True
        self.intruders = tuple(intruders)

    def state(self, now_s: float) -> SupervisorState:
        """The supervision state at ``now_s`` (a watchdog expiry is latched when observed)."""
        if self.intruders:
            return SupervisorState.UNAUTHORIZED
        if self.estop_latched:
            return SupervisorState.ESTOP
        if self._last_command_s is None:
            return SupervisorState.AWAITING_ENABLE if self._needs_enable else SupervisorState.WAITING
        if now_s - self._last_command_s > self.timeout_s:
            self._needs_enable = self.resume_policy == "operator"
            return SupervisorState.COMM_LOST
        if self._needs_enable:
            return SupervisorState.AWAITING_ENABLE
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
