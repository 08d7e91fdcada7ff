"""Bag playback without ROS: which messages to play (:class:`Selection`), and when each is due on
the wall clock (:class:`Timeline`); :mod:`excavator_ros.player` publishes them."""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field

from excavator_bags.format import BagError
from excavator_bags.reader import RawMessage

NS = 1_000_000_000


@dataclass(frozen=True)
class Selection:
    """Which topics to play and under which names.

    ``topics`` and ``regex`` select (either matches; both empty = every topic), ``exclude``
    removes, ``remap`` maps recorded names to published ones.
    """

    topics: frozenset[str] = frozenset()
    regex: str = ""
    exclude: str = ""
    remap: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("regex", "exclude"):
            try:
                re.compile(getattr(self, name))
            except re.error as exc:
                raise BagError(f"bad {name} {getattr(self, name)!r}: {exc}") from exc

    def wants(self, topic: str) -> bool:
        if self.exclude and re.search(self.exclude, topic):
            return False
        if not self.topics and not self.regex:
            return True
        return topic in self.topics or bool(self.regex and re.search(self.regex, topic))

    def name(self, topic: str) -> str:
        return self.remap.get(topic, topic)


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """``/from:=/to`` pairs (as ``ros2 bag play --remap``)."""
    out = {}
    for item in items:
        old, sep, new = item.partition(":=")
        if not sep or not old.startswith("/") or not new.startswith("/"):
            raise BagError(f"bad remap {item!r}: write /recorded_topic:=/published_topic")
        out[old] = new
    return out


@dataclass(frozen=True)
class Timeline:
    """Maps bag time to wall time: a message logged at ``t`` is due ``(t - start) / rate`` after
    playback begins; messages before ``start`` or after ``start + duration`` are skipped."""

    start_ns: int
    rate: float = 1.0
    duration_ns: int | None = None

    def __post_init__(self) -> None:
        if not (self.rate > 0.0 and self.rate < float("inf")):
            raise BagError(f"rate must be a positive number, got {self.rate!r}")

    def due_s(self, log_time_ns: int) -> float | None:
        """Seconds after playback begins at which to publish, or None to skip."""
        offset = log_time_ns - self.start_ns
        if offset < 0 or (self.duration_ns is not None and offset > self.duration_ns):
            return None
        return offset / NS / self.rate

    def bag_time_ns(self, elapsed_s: float) -> int:
        """The bag time reached ``elapsed_s`` after playback began (for ``/clock``)."""
        return self.start_ns + round(elapsed_s * self.rate * NS)


def due_messages(messages: Iterable[RawMessage], timeline: Timeline) -> Iterator[tuple[float, RawMessage]]:
    """(due time [s], message) for the messages inside the timeline, in bag order."""
    for message in messages:
        due = timeline.due_s(message.log_time_ns)
        if due is not None:
            yield due, message
        elif timeline.duration_ns is not None and message.log_time_ns > timeline.start_ns + timeline.duration_ns:
            return


def wait_until(deadline: float, on_idle: Callable[[], float | None] = lambda: None) -> float:
    """Sleep until ``time.monotonic()`` reaches ``deadline``; the last 0.5 ms spins for precision.
    ``on_idle`` runs while waiting and may return an earlier wake-up time (e.g. the next /clock).
    Returns how late it returned [s] (0 or more)."""
    while True:
        now = time.monotonic()
        if now >= deadline:
            return now - deadline
        wake = on_idle()
        target = min(deadline, wake) if wake is not None else deadline
        if target - now > 0.0006:
            time.sleep(target - now - 0.0005)
        elif target >= deadline:
            while (now := time.monotonic()) < deadline:
                pass
            return now - deadline
