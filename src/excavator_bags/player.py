"""Bag playback: republish a bag's messages with their original timing.

:func:`select` and :class:`Timeline` are the plain core (which messages, and when each is due on
the wall clock); :class:`Player` publishes them with rclpy, each topic with the QoS recorded in
the bag, optionally publishing ``/clock`` for nodes with ``use_sim_time``.
"""

from __future__ import annotations

import re
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Iterator, Sequence

from excavator_bags.bag import BagError, BagReader, RawMessage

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


def wait_until(deadline: float, on_idle: Callable[[], float | None] = lambda: None) -> None:
    """Sleep until ``time.monotonic()`` reaches ``deadline``; the last 0.5 ms spins for precision.
    ``on_idle`` runs while waiting and may return an earlier wake-up time (e.g. the next /clock)."""
    while True:
        now = time.monotonic()
        if now >= deadline:
            return
        wake = on_idle()
        target = min(deadline, wake) if wake is not None else deadline
        if target - now > 0.0006:
            time.sleep(target - now - 0.0005)
        elif target >= deadline:
            while time.monotonic() < deadline:
                pass
            return


class Player:
    """Publishes a bag through an rclpy node; :meth:`play` returns the number of messages sent."""

    def __init__(self, node: Any, reader: BagReader, selection: Selection, *, clock_hz: float = 0.0,
                 progress: Callable[[str], None] | None = None) -> None:
        from excavator_common.messages import message_class
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        self.node = node
        self.reader = reader
        self.selection = selection
        self.progress = progress
        info = reader.info()
        self.bag_start_ns, self.bag_end_ns = info.start_ns, info.end_ns
        self.publishers: dict[str, Any] = {}
        self.skipped: dict[str, str] = {}
        for topic in info.topics:
            if not selection.wants(topic.name):
                continue
            try:
                cls = message_class(topic.msgtype)
            except (ImportError, AttributeError, ValueError):
                self.skipped[topic.name] = f"type {topic.msgtype} is not installed"
                continue
            offered = topic.offered_qos[0] if topic.offered_qos else None
            profile = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=max(offered.depth if offered else 10, 10),
                reliability=ReliabilityPolicy.BEST_EFFORT if offered and offered.reliability.name == "BEST_EFFORT"
                else ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if offered and offered.durability.name == "TRANSIENT_LOCAL"
                else DurabilityPolicy.VOLATILE)
            self.publishers[topic.name] = node.create_publisher(cls, selection.name(topic.name), profile)
        self.sent = 0
        self.clock_pub = None
        self.clock_period_s = 1.0 / clock_hz if clock_hz > 0.0 else 0.0
        if clock_hz > 0.0:
            from rosgraph_msgs.msg import Clock
            # as rosbag2 and rclpy's time source: best effort, the latest sample only
            self.clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(
                depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def wait_for_subscribers(self, count: int, timeout_s: float) -> bool:
        """Wait until every publisher has at least ``count`` matched subscriptions."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() >= count for p in self.publishers.values()):
                return True
            time.sleep(0.05)
        return False

    def play(self, *, rate: float = 1.0, start_offset_s: float = 0.0, duration_s: float | None = None,
             loop: bool = False) -> int:
        if start_offset_s < 0.0 or (duration_s is not None and duration_s < 0.0):
            raise BagError("start offset and duration must be >= 0 s")
        timeline = Timeline(self.bag_start_ns + round(start_offset_s * NS), rate,
                            None if duration_s is None else round(duration_s * NS))
        self.sent = 0
        span_s = max(self.bag_end_ns - timeline.start_ns, 0) / NS
        if duration_s is not None:
            span_s = min(span_s, duration_s)
        while True:
            began = time.monotonic()
            next_clock = [began]
            last_progress = [0.0]

            def idle() -> float | None:
                now = time.monotonic()
                if self.clock_pub is not None and now >= next_clock[0]:
                    self._publish_clock(timeline.bag_time_ns(now - began))
                    next_clock[0] += self.clock_period_s
                if self.progress is not None and now - last_progress[0] > 0.5:
                    last_progress[0] = now
                    self.progress(f"[playing] {min((now - began) * rate, span_s):8.2f} / {span_s:.2f} s bag time, "
                                  f"{self.sent} messages, rate {rate:g}")
                return next_clock[0] if self.clock_pub is not None else None

            for due, message in due_messages(self.reader.messages(set(self.publishers)), timeline):
                wait_until(began + due, idle)
                self.publishers[message.topic].publish(message.data)
                self.sent += 1
            if not loop:
                return self.sent

    def wait_for_all_acked(self, timeout_s: float = 2.0) -> None:
        """Give reliable subscribers the last messages before the publishers go away
        (``timeout_s`` in all)."""
        from rclpy.duration import Duration
        deadline = time.monotonic() + timeout_s
        for publisher in self.publishers.values():
            remaining = deadline - time.monotonic()
            if remaining > 0.0:
                publisher.wait_for_all_acked(Duration(seconds=remaining))

    def _publish_clock(self, t_ns: int) -> None:
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock
        assert self.clock_pub is not None
        self.clock_pub.publish(Clock(clock=Time(sec=t_ns // NS, nanosec=t_ns % NS)))


def main(options: Any) -> int:
    """``excavator-bag play`` (arguments parsed in :mod:`excavator_bags.cli`)."""
    import signal

    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    reader = BagReader(options.bag)
    selection = Selection(frozenset(options.topics), options.regex, options.exclude, parse_remaps(options.remap))
    # Ctrl-C and SIGTERM raise KeyboardInterrupt here, with the context still valid for a clean stop.
    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    node = Node("bag_player")
    player: Player | None = None
    interactive = sys.stderr.isatty()
    try:
        player = Player(node, reader, selection, clock_hz=options.clock,
                        progress=(lambda line: print("\r" + line, end="", file=sys.stderr, flush=True))
                        if interactive else None)
        for topic, why in player.skipped.items():
            print(f"not playing {topic}: {why}", file=sys.stderr)
        if not player.publishers:
            raise BagError(f"nothing to play: no topic of {options.bag} matches the selection")
        if options.wait_for_subscribers and not player.wait_for_subscribers(options.wait_for_subscribers, 10.0):
            print(f"warning: not every topic has {options.wait_for_subscribers} subscriber(s) after 10 s; "
                  "playing anyway", file=sys.stderr)
        time.sleep(options.delay)
        started = time.monotonic()
        sent = player.play(rate=options.rate, start_offset_s=options.start_offset, duration_s=options.duration,
                           loop=options.loop)
        print(f"{chr(13) if interactive else ''}played {sent} messages on {len(player.publishers)} topics in "
              f"{time.monotonic() - started:.2f} s", file=sys.stderr)
    except KeyboardInterrupt:
        print(f"\nstopped: {player.sent if player else 0} messages played", file=sys.stderr)
    finally:
        if player is not None:
            player.wait_for_all_acked()
        for problem in reader.problems:
            print(f"warning: {problem}", file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
