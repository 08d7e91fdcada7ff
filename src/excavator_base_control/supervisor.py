"""Machine-side command supervision: communication watchdog, latched e-stop, resume policy and
command authority.

The velocity loop asks the supervisor which setpoint to track; anything but RUNNING tracks zero.
The stop semantics follow remote-control practice for earth-moving machinery:

* **communication loss** (no accepted command for ``timeout_s``) stops the base. With the
  ``operator`` resume policy (the default) it stays stopped when commands return
  (AWAITING_ENABLE) until the operator deliberately re-enables, by the same release action that
  releases an e-stop; with ``automatic`` (for experiments with outages) it resumes as soon as
  commands return;
* an **e-stop** stops the base and stays latched, whatever commands arrive, until released. An
  engage is latched at once from any sender (anyone may stop the machine); a release that comes
  less than ``release_hold_s`` after the last engage is ignored, so that a burst or a flood of
  engage/release toggles leaves the machine stopped: a deliberate release is a separate, later
  action;
* a command from a **sender that is not authorised** (see SECURITY.md) stops the base and every
  command is refused while such a sender is present; afterwards the base needs a release.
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
    UNAUTHORIZED = "unauthorized"        # an unauthorised sender on a command topic: commands refused


STOPPED_STATES = frozenset({SupervisorState.COMM_LOST, SupervisorState.AWAITING_ENABLE, SupervisorState.ESTOP,
                            SupervisorState.UNAUTHORIZED})


class CommandSupervisor:
    """Holds the last accepted setpoint and decides what the velocity loop tracks."""

    def __init__(self, timeout_s: float = 0.5, resume_policy: str = "operator", release_hold_s: float = 1.0,
                 needs_enable: bool = False) -> None:
        """``needs_enable``: start as after a stop (a restarted loop waits for the operator's release)."""
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise ValueError(f"watchdog timeout must be finite and > 0, got {timeout_s!r}")
        if resume_policy not in RESUME_POLICIES:
            raise ValueError(f"resume_policy must be one of {list(RESUME_POLICIES)}, got {resume_policy!r}")
        self.timeout_s = timeout_s
        self.resume_policy = resume_policy
        self.release_hold_s = release_hold_s
        self.estop_latched = False
        self.intruders: tuple[str, ...] = ()
        self._needs_enable = needs_enable
        self._setpoint = (0.0, 0.0)
        self._last_command_s: float | None = None
        self._last_engage_s = -math.inf

    def on_command(self, now_s: float, v: float, omega: float) -> None:
        """An accepted control packet arrived at ``now_s`` (event-driven actuator: it applies at once)."""
        if self.intruders:
            return                      # nobody's commands count while the source is in doubt
        self._setpoint = (v, omega)
        self._last_command_s = now_s

    def engage(self, now_s: float) -> None:
        """E-stop: latched at once."""
        self.estop_latched = True
        self._last_engage_s = now_s

    def release_too_soon(self, now_s: float) -> bool:
        """Whether a release at ``now_s`` comes within ``release_hold_s`` of the last engage."""
        return now_s - self._last_engage_s < self.release_hold_s

    def release(self, now_s: float) -> bool:
        """A deliberate release: clears the e-stop latch and re-enables after a communication-loss or
        authority stop. Ignored (returns False) within ``release_hold_s`` of the last engage and
        while an unauthorised sender is present."""
        if self.intruders or self.release_too_soon(now_s):
            return False
        self.estop_latched = False
        self._needs_enable = False
        return True

    def on_authority(self, intruders: tuple[str, ...]) -> None:
        """The unauthorised senders now seen on the command topics (empty when all is well)."""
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
