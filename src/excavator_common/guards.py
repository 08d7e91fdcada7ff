"""Guards every receiver applies: command age, sender authority, rate, and bounded refusal logs.

All of them are pure functions of what the receiver knows: its own clock, the message, and (for
authority) the publishers the ROS graph lists for the topic. See SECURITY.md for what the
authority check does and does not protect against.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from excavator_common.codec import brief
from excavator_common.params import require_positive
from excavator_common.values import NS

Log = Callable[[int, str], None]
"""A log sink: (level as in :mod:`logging`, text)."""

MAX_LINE = 300   # characters of one refusal's detail; the rest is cut and counted
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"   # what the graph lists before a participant's node names arrive
SETTLE_TIMEOUT_S = 2.0                 # how long a receiver waits for an unsettled source to settle


def no_log(level: int, text: str) -> None:
    """A sink that drops everything (batch runs, tests)."""


def bounded(text: str, limit: int = MAX_LINE) -> str:
    """``text`` cut to ``limit`` characters, saying how many were dropped."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text) - limit} more characters)"


class Refusals:
    """Counts refused inputs by reason and logs them throttled: at most one line per reason per
    ``period_s`` (on the receiver's own clock), each saying how many were refused in between."""

    def __init__(self, log: Log = no_log, what: str = "input", period_s: float = 1.0) -> None:
        self.log = log
        self.what = what
        self.period_ns = round(period_s * NS)
        self.counts: dict[str, int] = {}
        self._last_ns: dict[str, int] = {}
        self._quiet: dict[str, int] = {}

    def __call__(self, now_ns: int, reason: str, detail: str) -> None:
        self.counts[reason] = self.counts.get(reason, 0) + 1
        last = self._last_ns.get(reason)
        if last is not None and now_ns - last < self.period_ns:
            self._quiet[reason] = self._quiet.get(reason, 0) + 1
            return
        quiet = self._quiet.pop(reason, 0)
        more = f" ({quiet} more refused as {reason} since the last line)" if quiet else ""
        self.log(logging.ERROR, f"refused {self.what} ({reason}): {bounded(detail)}{more}")
        self._last_ns[reason] = now_ns

    def summary(self) -> dict[str, int]:
        """``{refused_<reason>: count}`` for status messages."""
        return {f"refused_{reason}": n for reason, n in sorted(self.counts.items())}


# What a receiver asks the ROS graph for a topic: (publishers' node names, matched publishers).
SourceQuery = Callable[[], tuple[Sequence[str], int]]


class Source:
    """Who published a message, as far as the receiver can tell: the node names the ROS graph lists
    as publishers of the topic, and how many publishers the subscription is matched with. Asked
    lazily (the graph query costs about 0.1 ms), and only by receivers that check authority."""

    def __init__(self, query: SourceQuery) -> None:
        self._query = query
        self._answer: tuple[tuple[str, ...], int] | None = None
        self.verdicts: dict[Authority, str | None] = {}   # Authority.refusal of this answer, once each

    @classmethod
    def fixed(cls, *publishers: str) -> Source:
        """A source whose publishers are known (the batch runner's: every sender is the stack's own)."""
        return cls(lambda: (publishers, len(publishers)))

    def _get(self) -> tuple[tuple[str, ...], int]:
        if self._answer is None:
            names, matched = self._query()
            self._answer = (tuple(names), int(matched))
        return self._answer

    @property
    def publishers(self) -> tuple[str, ...]:
        return self._get()[0]

    @property
    def matched(self) -> int:
        return self._get()[1]

    @property
    def settled(self) -> bool:
        """Whether the graph names every publisher of the topic: some are listed, none is still
        unnamed, and the subscription is matched with no more than are listed. A receiver may wait
        (briefly) for an unsettled source to settle before it decides."""
        names, matched = self._get()
        return bool(names) and not any(n.startswith(UNKNOWN_NODE) for n in names) and matched <= len(names)


@dataclass(frozen=True)
class Authority:
    """Which nodes may send on a topic: deny while any publisher is not one of them, or is one the
    graph cannot name (yet), while the subscription is matched with more publishers than the graph
    lists, or when the graph lists none. Checked on every message, so the first message of a new
    sender is refused too."""

    allowed: frozenset[str]

    @classmethod
    def of(cls, names: Iterable[str]) -> Authority:
        return cls(frozenset(names))

    def refusal(self, source: Source) -> str | None:
        """None if the message may be applied, else why not (decided once per source: its answer
        does not change)."""
        try:
            return source.verdicts[self]
        except KeyError:
            verdict = source.verdicts[self] = self._refusal(source)
            return verdict

    def _refusal(self, source: Source) -> str | None:
        if not source.publishers:
            return "the ROS graph lists no publisher of the topic (yet)"
        foreign = [p for p in source.publishers if p not in self.allowed]
        if foreign:
            return f"publisher(s) {brief(sorted(set(foreign)))} not allowed (allowed: {sorted(self.allowed)})"
        unnamed = source.matched - len(source.publishers)
        if unnamed > 0:
            return f"{unnamed} matched publisher(s) the ROS graph does not list yet"
        return None

    def intruders(self, source: Source) -> tuple[str, ...]:
        """The publishers behind a refusal, for status reports."""
        foreign = tuple(sorted({p for p in source.publishers if p not in self.allowed}))
        return foreign or ("(unknown)",)


def age_refusal(now_ns: int, stamp_ns: int, max_age_s: float, max_lead_s: float) -> tuple[str, str] | None:
    """(reason, detail) if a command stamped ``stamp_ns`` must not be applied at ``now_ns``: older
    than ``max_age_s`` or ahead of the clock by more than ``max_lead_s``; None if it is fresh."""
    age_s = (now_ns - stamp_ns) / NS
    if age_s > max_age_s:
        return "stale", f"answers a sample {age_s:.3f} s old (limit {max_age_s} s)"
    if -age_s > max_lead_s:
        return "future", f"stamped {-age_s:.3f} s ahead of this clock (tolerance {max_lead_s} s)"
    return None


@dataclass(frozen=True)
class SampleAcceptance:
    """Joint samples stamped more than ``max_age_s`` behind or ``max_lead_s`` ahead of this clock are
    refused (at the remote side the two clocks must agree within the lead, e.g. by NTP or PTP)."""

    max_age_s: float = 5.0
    max_lead_s: float = 0.5

    def __post_init__(self) -> None:
        require_positive(self, "max_age_s", "max_lead_s")


class TokenBucket:
    """At most ``rate_hz`` events per second on average, bursts of ``burst``: flood protection."""

    def __init__(self, rate_hz: float, burst: float) -> None:
        if not (rate_hz > 0.0 and burst >= 1.0):
            raise ValueError(f"a rate limit needs rate_hz > 0 and burst >= 1, got {rate_hz!r}, {burst!r}")
        self.rate_hz = rate_hz
        self.burst = burst
        self._tokens = burst
        self._last_ns: int | None = None

    def take(self, now_ns: int) -> bool:
        """Whether one more event may pass at ``now_ns``."""
        if self._last_ns is not None:
            self._tokens = min(self.burst, self._tokens + (now_ns - self._last_ns) / NS * self.rate_hz)
        self._last_ns = now_ns
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False
