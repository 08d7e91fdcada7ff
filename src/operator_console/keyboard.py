"""Driving from a terminal with teleop_twist_keyboard's keys (``excavator-console drive``).

::

    u  i  o      i / , : forward / back, j / l : turn left / right, u o m . : both
    j  k  l      k (or any other key): stop
    m  ,  .      q / z : all speeds +/- 10 %, w / x : speed only, e / c : turn rate only
    r / f, t / g, y / h : boom, stick, bucket + / - (arm jog)

A key held is motion: a terminal repeats a held key (after a delay of about 0.5 s), so the last
key holds for ``HOLD_S`` after it was read; when no key comes, the request falls to zero and the
remote side's ramps stop the base (its deadman stops it if this program dies). The speeds start
at the operator core's normal fraction of the configured limits and never exceed the limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from operator_console.core import ConsoleConfig

HOLD_S = 0.6
MOVES = {"i": (1, 0), "o": (1, -1), "j": (0, 1), "l": (0, -1), "u": (1, 1), ",": (-1, 0), ".": (-1, 1),
         "m": (-1, -1)}
SPEEDS = {"q": (1.1, 1.1), "z": (0.9, 0.9), "w": (1.1, 1.0), "x": (0.9, 1.0), "e": (1.0, 1.1), "c": (1.0, 0.9)}
JOGS = {"r": (0, 1), "f": (0, -1), "t": (1, 1), "g": (1, -1), "y": (2, 1), "h": (2, -1)}
HELP = __doc__.split("::")[1].split("A key held")[0].rstrip() if __doc__ else ""


@dataclass
class KeyboardTeleop:
    """The request the keys make: speed [m/s], turn rate [rad/s] and joint rates [rad/s]."""

    speed_m_s: float
    turn_rad_s: float
    jog_rad_s: float
    max_speed_m_s: float
    max_turn_rad_s: float
    _move: tuple[int, int] = (0, 0)
    _jog: tuple[int, int] | None = None
    _last_key_s: float = field(default=-1e9)

    @classmethod
    def for_config(cls, config: ConsoleConfig) -> KeyboardTeleop:
        """Keys at the normal fraction of the configured limits, adjustable up to the limits."""
        d, fraction = config.drive, config.operator.normal_fraction
        return cls(fraction * d.max_speed_m_s, fraction * d.max_turn_rate_rad_s,
                   fraction * config.jog.max_rate_rad_s, d.max_speed_m_s, d.max_turn_rate_rad_s)

    def press(self, key: str, now_s: float) -> None:
        """A key read from the terminal at ``now_s``."""
        self._last_key_s = now_s
        if key in SPEEDS:
            a, b = SPEEDS[key]
            self.speed_m_s = min(self.max_speed_m_s, self.speed_m_s * a)
            self.turn_rad_s = min(self.max_turn_rad_s, self.turn_rad_s * b)
            return
        self._move, self._jog = MOVES.get(key, (0, 0)), JOGS.get(key)

    def request(self, now_s: float) -> tuple[float, float, tuple[float, float, float]]:
        """(v, omega, joint rates) now: the last key's while it holds, else zero."""
        if now_s - self._last_key_s > HOLD_S:
            self._move, self._jog = (0, 0), None
        rates = [0.0, 0.0, 0.0]
        if self._jog is not None:
            rates[self._jog[0]] = self._jog[1] * self.jog_rad_s
        return self._move[0] * self.speed_m_s, self._move[1] * self.turn_rad_s, (rates[0], rates[1], rates[2])
