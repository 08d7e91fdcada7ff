"""Clock-driven sampling: sensor sample instants on exact multiples of a period."""

from __future__ import annotations

import math
from dataclasses import dataclass


class SamplingError(ValueError):
    """Raised for a non-positive or non-finite sampling setting."""


@dataclass(frozen=True)
class PlantSettings:
    """Plant integration and sampling (Table 3: base pose every 0.05 s; joints every 10 ms)."""

    integration_step_s: float = 0.005
    pose_period_s: float = 0.05
    wheel_period_s: float = 0.01
    initial_x_m: float = 0.0
    initial_y_m: float = 0.0
    initial_theta_rad: float = 0.0
    start_delay_s: float = 0.5      # grace after start-up (or after the subscribers matched)
    wait_for_subscribers: int = 0   # sample only once this many subscribers matched the pose topic...
    start_timeout_s: float = 10.0   # ...or this long after start-up, whichever comes first

    def __post_init__(self) -> None:
        for name in ("start_delay_s", "start_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise SamplingError(f"plant setting {name} must be finite and >= 0, got {value!r}")
        if self.wait_for_subscribers < 0:
            raise SamplingError(f"plant setting wait_for_subscribers must be >= 0, got {self.wait_for_subscribers!r}")
        for name in ("integration_step_s", "pose_period_s", "wheel_period_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise SamplingError(f"plant setting {name} must be finite and > 0, got {value!r}")
        for name in ("initial_x_m", "initial_y_m", "initial_theta_rad"):
            if not math.isfinite(getattr(self, name)):
                raise SamplingError(f"plant setting {name} must be finite")


class SampleClock:
    """Sample instants ``t0 + k * period`` in integer nanoseconds (no drift, no jitter)."""

    def __init__(self, period_s: float, t0_ns: int) -> None:
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise SamplingError(f"sample period must be finite and > 0, got {period_s!r}")
        self.period_ns = round(period_s * 1e9)
        self.next_ns = t0_ns
        """The next sample instant not yet taken (integers: ``t0 + k * period`` exactly)."""

    def take(self) -> int:
        """Consume and return the next sample instant."""
        t = self.next_ns
        self.next_ns = t + self.period_ns
        return t
