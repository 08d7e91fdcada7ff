"""Bag playback over ROS: republish a bag's messages with their original timing, each topic with
the QoS recorded in the bag, optionally publishing ``/clock`` for nodes with ``use_sim_time``."""

from __future__ import annotations

import signal
import sys
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from excavator_bags.format import BagError
from excavator_bags.info import bag_info
from excavator_bags.playback import NS, Selection, Timeline, due_messages, parse_remaps, wait_until
from excavator_bags.reader import BagReader
from excavator_common.stats import percentiles
from excavator_ros.runtime import PRIORITY_PLAYBACK, StartupError, message_class, realtime_mode, realtime_thread

LATENESS_KEPT = 100_000   # lateness figures kept for the summary (a long loop keeps the latest)


class Player:
    """Publishes a bag through an rclpy node; :meth:`play` returns the number of messages sent."""

    def __init__(self, node: Any, reader: BagReader, selection: Selection, *, clock_hz: float = 0.0,
                 progress: Callable[[str], None] | None = None) -> None:
        self.node = node
        self.reader = reader
        self.selection = selection
        self.progress = progress
        info = bag_info(reader)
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
        self.lateness_s: deque[float] = deque(maxlen=LATENESS_KEPT)   # of the latest messages played
        self.clock_pub = None
        self.clock_period_s = 1.0 / clock_hz if clock_hz > 0.0 else 0.0
        if clock_hz > 0.0:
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
        self.lateness_s.clear()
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
                self.lateness_s.append(wait_until(began + due, idle))
                self.publishers[message.topic].publish(message.data)
                self.sent += 1
            if not loop:
                return self.sent

    def timing(self) -> str:
        """How late the messages went out against their due times (the latest
        :data:`LATENESS_KEPT`), for the summary line."""
        if not self.lateness_s:
            return "no message played"
        late = percentiles(self.lateness_s, (50, 99))
        return f"published late by p50 {late['p50'] * 1e3:.2f} ms, p99 {late['p99'] * 1e3:.2f} ms, " \
               f"max {late['max'] * 1e3:.2f} ms"

    def wait_for_all_acked(self, timeout_s: float = 2.0) -> None:
        """Give reliable subscribers the last messages before the publishers go away
        (``timeout_s`` in all)."""
        deadline = time.monotonic() + timeout_s
        for publisher in self.publishers.values():
            remaining = deadline - time.monotonic()
            if remaining > 0.0:
                publisher.wait_for_all_acked(Duration(seconds=remaining))

    def _publish_clock(self, t_ns: int) -> None:
        assert self.clock_pub is not None
        self.clock_pub.publish(Clock(clock=Time(sec=t_ns // NS, nanosec=t_ns % NS)))


def main(options: Any) -> int:
    """``excavator-bag play`` (arguments parsed in :mod:`excavator_ros.bag_cli`)."""
    reader = BagReader(options.bag)
    selection = Selection(frozenset(options.topics), options.regex, options.exclude, parse_remaps(options.remap))
    try:
        realtime_mode()
    except StartupError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # Ctrl-C and SIGTERM raise KeyboardInterrupt here, with the context still valid for a clean stop.
    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    node = Node("bag_player")
    # This thread alone (the middleware's threads exist already): it sleeps until each message is
    # due, so a busy machine delays it by a scheduler tick instead of a time slice.
    scheduling = realtime_thread(PRIORITY_PLAYBACK)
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
              f"{time.monotonic() - started:.2f} s ({scheduling}); {player.timing()}", file=sys.stderr)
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
