"""Per-flow packet statistics: sent, delivered, dropped and one-way delay percentiles."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class FlowStatistics:
    """Counters of one forwarded topic; delays kept for the last ``window`` deliveries."""

    window: int = 10_000
    sent: int = 0
    delivered: int = 0
    dropped: int = 0
    duplicated: int = 0
    _delays_s: deque[float] = field(default_factory=deque, repr=False)
    _late_s: deque[float] = field(default_factory=deque, repr=False)

    def on_sent(self) -> None:
        self.sent += 1

    def on_dropped(self) -> None:
        self.dropped += 1

    def on_duplicated(self) -> None:
        self.duplicated += 1

    def on_delivered(self, delay_s: float) -> None:
        self.delivered += 1
        self._delays_s.append(delay_s)
        if len(self._delays_s) > self.window:
            self._delays_s.popleft()

    def on_released_late(self, late_s: float) -> None:
        """Achieved minus scheduled release time of one packet (emulator precision)."""
        self._late_s.append(late_s)
        if len(self._late_s) > self.window:
            self._late_s.popleft()

    def delays_s(self) -> list[float]:
        """One-way delays [s] of the last ``window`` delivered packets, oldest first."""
        return list(self._delays_s)

    @property
    def in_flight(self) -> int:
        return self.sent + self.duplicated - self.delivered - self.dropped

    def summary(self) -> dict[str, object]:
        """Counters and delay percentiles [ms] as a flat dict (for diagnostics and reports)."""
        values: dict[str, object] = {"sent": self.sent, "delivered": self.delivered,
                                     "dropped": self.dropped, "duplicated": self.duplicated,
                                     "in_flight": self.in_flight}
        if self._delays_s:
            d = np.asarray(self._delays_s) * 1e3
            p50, p95, p99 = np.percentile(d, [50, 95, 99])
            values.update(delay_p50_ms=f"{p50:.3f}", delay_p95_ms=f"{p95:.3f}",
                          delay_p99_ms=f"{p99:.3f}", delay_max_ms=f"{d.max():.3f}")
        if self._late_s:
            late = np.asarray(self._late_s) * 1e3
            l50, l99 = np.percentile(late, [50, 99])
            values.update(release_late_p50_ms=f"{l50:.3f}", release_late_p99_ms=f"{l99:.3f}",
                          release_late_max_ms=f"{late.max():.3f}")
        return values


def flow_status_entry(topic: str, direction: str, flow: FlowStatistics) -> tuple[str, int, str, dict[str, object]]:
    """One ``DiagnosticStatus`` entry (name, level, message, values) for a forwarded topic."""
    return f"link {topic}", 0, direction, flow.summary()
