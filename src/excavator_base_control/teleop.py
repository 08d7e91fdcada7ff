"""Live driving: an operator's held velocity request turned into ramped, limited commands.

Hold-to-drive with a deadman: a request holds for ``deadman_s`` after it arrived (a console sends
one every 50 ms while a key is held, and an explicit zero on release); after that the target is
zero. The output speeds up at most at ``accel_m_s2`` / ``turn_accel_rad_s2`` and slows down at
``brake_m_s2`` / ``brake_turn_rad_s2`` (the machine's own slew limit, 1 m/s^2 by default, then
sets how fast the base really stops), within ``max_speed_m_s`` / ``max_turn_rate_rad_s``. So a
base at full speed is commanded to stop within 0.2 s + 0.1 s of the last request, whatever
happened to the console.
"""

from __future__ import annotations

from dataclasses import dataclass

from excavator_common.params import require_positive


@dataclass(frozen=True)
class DriveSettings:
    """Limits of live driving [m/s, rad/s, m/s^2, rad/s^2, s]."""

    deadman_s: float = 0.2
    max_speed_m_s: float = 0.3
    max_turn_rate_rad_s: float = 0.8
    accel_m_s2: float = 1.0
    turn_accel_rad_s2: float = 3.0
    brake_m_s2: float = 3.0
    brake_turn_rad_s2: float = 8.0

    def __post_init__(self) -> None:
        require_positive(self, "deadman_s", "max_speed_m_s", "max_turn_rate_rad_s", "accel_m_s2", "turn_accel_rad_s2",
                         "brake_m_s2", "brake_turn_rad_s2")


def _toward(current: float, target: float, speed_up: float, slow_down: float) -> float:
    """One ramp step from ``current`` toward ``target``: ``slow_down`` while the magnitude falls."""
    step = slow_down if abs(target) < abs(current) or target * current < 0 else speed_up
    return min(current + step, target) if target > current else max(current - step, target)


class Teleop:
    """The drive state of the remote side: the latest request and the ramped output."""

    def __init__(self, settings: DriveSettings) -> None:
        self.settings = settings
        self._request: tuple[float, float, float] | None = None      # (received [s], v, omega)
        self._output = (0.0, 0.0)
        self._last_s: float | None = None

    def request(self, now_s: float, v: float, omega: float) -> None:
        """An operator's request (clamped to the limits), valid for ``deadman_s``."""
        s = self.settings
        self._request = (now_s, max(-s.max_speed_m_s, min(s.max_speed_m_s, v)),
                         max(-s.max_turn_rate_rad_s, min(s.max_turn_rate_rad_s, omega)))

    def release(self) -> None:
        """Drop the request at once (a mission took over, an e-stop): the output ramps to zero."""
        self._request = None

    def target(self, now_s: float) -> tuple[float, float]:
        """What the operator asks for now: the request while the deadman holds, else zero."""
        if self._request is None or now_s - self._request[0] > self.settings.deadman_s:
            return 0.0, 0.0
        return self._request[1], self._request[2]

    @property
    def active(self) -> bool:
        """Whether driving is under way: a request holds, or the base is still ramping down."""
        return self._request is not None or self._output != (0.0, 0.0)

    def command(self, now_s: float) -> tuple[float, float]:
        """The command at ``now_s`` [m/s, rad/s]: the output ramped toward the target."""
        # At most two state periods per step: the first command after a pause does not jump.
        dt = 0.0 if self._last_s is None else min(0.1, max(0.0, now_s - self._last_s))
        self._last_s = now_s
        v_target, w_target = self.target(now_s)
        if self._request is not None and now_s - self._request[0] > self.settings.deadman_s:
            self._request = None
        s = self.settings
        v = _toward(self._output[0], v_target, s.accel_m_s2 * dt, s.brake_m_s2 * dt)
        w = _toward(self._output[1], w_target, s.turn_accel_rad_s2 * dt, s.brake_turn_rad_s2 * dt)
        self._output = (v, w)
        return v, w
