"""Traffic classes and the transmit queue of one direction: what waits when the link is full.

Every flow has a class (:data:`DEFAULT_CLASSES`, or ``<direction>.classes.<flow>`` in the link's
configuration), modelled on 802.11e's access categories: ``control`` (e-stop, commands: voice),
``state`` (the machine's samples: video, in 802.11e's names), ``status`` (statuses, goals,
missions: best effort), ``video`` (the camera: background). With ``scheduling: priority`` each
class has a queue of its own with a limit in packets (``<direction>.queue_limits.<class>``), and
the transmitter always takes the oldest packet of the highest class waiting (strict priority); a
full queue drops the packet that came, except the video queue, which drops its oldest frame (a late
frame is worth nothing). ``scheduling: fifo`` is one queue for every flow, tail drop at the sum of
the limits: the comparison without classes.

:class:`TransmitQueue` holds the packets; the link decides when its channel is free to take the
next (:meth:`TransmitQueue.pop`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from excavator_common import topics
from excavator_common.stats import percentiles

CLASSES = ("control", "state", "status", "video")
"""The traffic classes, highest priority first."""
ACCESS_CATEGORIES = {"control": "AC_VO", "state": "AC_VI", "status": "AC_BE", "video": "AC_BK"}
"""The 802.11e access category each class is carried in (ns-3's QoS MAC)."""
DEFAULT_CLASSES: dict[str, str] = {
    topics.ESTOP: "control", topics.CMD_VEL: "control", topics.ARM_TORQUE_CMD: "control", topics.ARM_JOG: "control",
    topics.ODOM: "state", topics.JOINT_STATES: "state", topics.BUCKET_WRENCH: "state",
    topics.BASE_STATUS_NAME: "state",    # the remote side pauses its mission on the machine's stops: state, not status
    topics.ARM_GOAL: "control", topics.ARM_STATUS: "status",
    topics.MISSION_NAME: "status", topics.CAMERA_INFO: "status", topics.CAMERA_FEEDBACK: "status",
    topics.CAMERA_IMAGE: "video",
}
"""Each stack flow's class; a flow not listed is ``status``."""
DEFAULT_LIMITS = {"control": 16, "state": 64, "status": 32, "video": 2}
"""Packets each class's queue holds before it drops."""
DROP_OLDEST = frozenset({"video"})
SCHEDULING = ("priority", "fifo")


class QueueConfigError(ValueError):
    """A class name, a queue limit or a scheduling that does not exist; the text names it."""


@dataclass(frozen=True)
class QueueSpec:
    """One direction's queueing: the scheduling, each flow's class, each class's limit [packets]."""

    scheduling: str = "priority"
    classes: Mapping[str, str] = field(default_factory=dict)
    limits: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.scheduling not in SCHEDULING:
            raise QueueConfigError(f"scheduling must be one of {list(SCHEDULING)}, got {self.scheduling!r}")
        for flow, name in self.classes.items():
            if name not in CLASSES:
                raise QueueConfigError(f"classes.{flow}: {name!r} is not a traffic class; choose one of {list(CLASSES)}")
        for name, limit in self.limits.items():
            if name not in CLASSES:
                raise QueueConfigError(f"queue_limits.{name}: {name!r} is not a traffic class; choose one of "
                                       f"{list(CLASSES)}")
            if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
                raise QueueConfigError(f"queue_limits.{name} must be a whole number of packets >= 1, got {limit!r}")

    def class_of(self, flow: str) -> str:
        return self.classes.get(flow, DEFAULT_CLASSES.get(flow, "status"))

    def limit(self, name: str) -> int:
        return int(self.limits.get(name, DEFAULT_LIMITS[name]))


@dataclass
class ClassStatistics:
    """One class's queue: packets queued, dropped at its limit, the longest it was, and queueing delays."""

    window: int = 10_000
    queued: int = 0
    dropped: int = 0
    longest: int = 0
    length: int = 0
    _delays_s: deque[float] = field(default_factory=deque, repr=False)

    def on_waited(self, delay_s: float) -> None:
        self._delays_s.append(delay_s)
        if len(self._delays_s) > self.window:
            self._delays_s.popleft()

    def copy(self) -> ClassStatistics:
        return ClassStatistics(self.window, self.queued, self.dropped, self.longest, self.length, self._delays_s.copy())

    def summary(self) -> dict[str, object]:
        values: dict[str, object] = {"queued": self.queued, "dropped": self.dropped, "length": self.length,
                                     "longest": self.longest}
        if self._delays_s:
            values |= {f"wait_{k}_ms": f"{v * 1e3:.3f}" for k, v in percentiles(list(self._delays_s), (50, 95)).items()}
        return values


@dataclass
class Queued:
    """A packet waiting: its flow, its class, when it came, and what the link carries it with."""

    flow: str
    cls: str
    since_s: float
    item: Any
    started: bool = False      # some of its fragments have gone (it waits again at the head of its queue)


class TransmitQueue:
    """The packets of one direction waiting for its channel, by class (see the module's text)."""

    def __init__(self, spec: QueueSpec) -> None:
        self.spec = spec
        self.stats = {name: ClassStatistics() for name in CLASSES}
        fifo = spec.scheduling == "fifo"
        self._queues: dict[str, deque[Queued]] = {name: deque() for name in (("fifo",) if fifo else CLASSES)}
        self._limits = {"fifo": sum(spec.limit(c) for c in CLASSES)} if fifo else {c: spec.limit(c) for c in CLASSES}

    def __len__(self) -> int:
        return sum(len(q) for q in self._queues.values())

    def entries(self) -> list[Queued]:
        """Every packet waiting."""
        return [entry for queue in self._queues.values() for entry in queue]

    def push(self, now_s: float, flow: str, item: Any) -> Queued | None:
        """Queue a packet; the one dropped for it (the packet itself, or the oldest video frame), if any."""
        cls = self.spec.class_of(flow)
        key = "fifo" if "fifo" in self._queues else cls
        queue, stats = self._queues[key], self.stats[cls]
        entry = Queued(flow, cls, now_s, item)
        dropped = None
        if len(queue) >= self._limits[key]:
            if key in DROP_OLDEST:
                dropped = queue.popleft()
            else:
                stats.dropped += 1
                return entry
        queue.append(entry)
        stats.queued += 1
        self._lengths()
        if dropped is not None:
            self.stats[dropped.cls].dropped += 1
        return dropped

    def _lengths(self) -> None:
        counts = {c: 0 for c in CLASSES}
        for queue in self._queues.values():
            for entry in queue:
                counts[entry.cls] += 1
        for name, n in counts.items():
            self.stats[name].length = n
            self.stats[name].longest = max(self.stats[name].longest, n)

    def next_start_s(self, free_s: float) -> float | None:
        """When the next transmission starts, the channel being free from ``free_s`` (None: nothing waits)."""
        heads = [q[0].since_s for q in self._queues.values() if q]
        return max(free_s, min(heads)) if heads else None

    def pop(self, free_s: float) -> tuple[Queued, float] | None:
        """The packet that starts next and when: the channel free from ``free_s``, the highest class
        among those waiting by then (None: nothing waits)."""
        start = self.next_start_s(free_s)
        if start is None:
            return None
        queue = next(q for q in self._queues.values() if q and q[0].since_s <= start)
        entry = queue.popleft()
        if not entry.started:
            self.stats[entry.cls].on_waited(start - entry.since_s)
        self._lengths()
        return entry, start

    def resume(self, entry: Queued) -> None:
        """Put a packet whose first fragments have gone back at the head of its queue: its next
        fragment goes when its class's turn comes again (a higher class may go first)."""
        entry.started = True
        self._queues["fifo" if "fifo" in self._queues else entry.cls].appendleft(entry)
        self._lengths()
