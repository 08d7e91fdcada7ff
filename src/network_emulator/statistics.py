"""Per-flow packet statistics: sent, delivered, dropped and one-way delay percentiles."""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from excavator_common.stats import percentiles
from excavator_common.values import OK, Entry, entry


@dataclass
class FlowStatistics:
    """Counters of one forwarded topic; delays kept for the last ``window`` deliveries."""

    window: int = 10_000
    sent: int = 0
    bytes: int = 0             # the sizes of the packets sent (where the channel uses sizes; else 0)
    delivered: int = 0
    dropped: int = 0
    duplicated: int = 0
    policed: int = 0           # over the flow's rate limit: not carried (flood protection)
    refused: int = 0           # from a sender not allowed on the flow: not carried
    _delays_s: deque[float] = field(default_factory=deque, repr=False)
    _late_s: deque[float] = field(default_factory=deque, repr=False)

    def on_sent(self, size_bytes: int = 0) -> None:
        self.sent += 1
        self.bytes += size_bytes

    def on_dropped(self) -> None:
        self.dropped += 1

    def on_duplicated(self) -> None:
        self.duplicated += 1

    def on_policed(self) -> None:
        self.policed += 1

    def on_refused(self) -> None:
        self.refused += 1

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

    def copy(self) -> FlowStatistics:
        """An independent copy (counters and delay windows)."""
        return replace(self, _delays_s=self._delays_s.copy(), _late_s=self._late_s.copy())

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
                                     "policed": self.policed, "refused": self.refused,
                                     "in_flight": self.in_flight}
        if self._delays_s:
            p = percentiles(np.fromiter(self._delays_s, float, len(self._delays_s)) * 1e3)
            values.update({f"delay_{k}_ms": f"{v:.3f}" for k, v in p.items()})
        if self._late_s:
            p = percentiles(np.fromiter(self._late_s, float, len(self._late_s)) * 1e3)
            values.update({f"release_late_{k}_ms": f"{p[k]:.3f}" for k in ("p50", "p99", "max")})
        return values


def flow_status_entry(topic: str, direction: str, flow: FlowStatistics) -> Entry:
    """One status line for a forwarded topic."""
    return entry(f"link {topic}", OK, direction, flow.summary())


def flow_entries(direction: str, flows: Mapping[str, FlowStatistics]) -> list[Entry]:
    """Status lines, one per flow of a link, for /network/statistics."""
    return [flow_status_entry(topic, direction, stats) for topic, stats in flows.items()]
