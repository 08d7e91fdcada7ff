"""Recorder node: topics of the run, as received, into a rosbag2 folder (MCAP storage).

    excavator-bag record -o bags/run1 [--topics /a /b] [--regex '^/machine/'] [--exclude REGEX]
                         [--compression zstd] [--max-file-size BYTES] [--max-file-duration S]

Without a topic list or regex every topic is recorded: the stack's own are subscribed at
start-up so that nothing early is missed, any other is picked up by graph discovery. Messages
are stored as the serialized bytes received with the receive time as log time; a topic's
``offered_qos_profiles`` are its publishers' QoS, read when its first message arrives. The
pending MCAP chunk is flushed every 0.5 s, so a recorder killed without warning loses about that
much (``excavator-bag recover`` makes such a bag readable again). A statistics line every
``statistics_period_s`` and at the end gives the messages per topic and any the middleware
reported lost before the recorder got them. The bag is closed cleanly on SIGINT and SIGTERM.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from excavator_bags.format import BagError, qos
from excavator_bags.scene import Scene
from excavator_bags.writer import BagWriter
from excavator_batch.config import load_stack_config, scene_of
from excavator_common import names, topics
from excavator_common.cli import description, split_ros_args
from excavator_common.params import ParameterFileError
from excavator_ros.qos import LATCHED_STATE
from excavator_ros.runtime import PRIORITY_RECORDING, StartupError, exit_process, message_class, spin_node

# A deep reliable queue: a recorder starved of CPU for a few seconds still loses nothing. A
# reliable reader does not match best-effort writers, so topics with one are read best-effort.
RECORDER_QUEUE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
BEST_EFFORT_QUEUE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                               reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


def offered_qos(profile: QoSProfile) -> Any:
    """A publisher's rclpy QoS as a rosbag2 ``offered_qos_profiles`` entry. Discovery does not
    carry the history depth, so it is stored as 0 (unknown), as rosbag2 does."""
    return qos(reliable=profile.reliability != ReliabilityPolicy.BEST_EFFORT,
               transient_local=profile.durability == DurabilityPolicy.TRANSIENT_LOCAL,
               depth=int(profile.depth))


@dataclass
class _Reader:
    """Whether one subscription's messages are recorded."""

    active: bool = True


class RecorderNode(Node):
    drain_s = 2.0  # at shutdown, keep writing what is already queued for up to this long

    def __init__(self, bag: BagWriter, *, topic_list: list[str] | None = None, regex: str = "",
                 exclude: str = "^/parameter_events$") -> None:
        super().__init__(names.RECORDER)
        self.topic_list = set(topic_list or [])
        try:
            self.include = re.compile(regex) if regex else None
            self.exclude = re.compile(exclude) if exclude else None
        except re.error as exc:
            raise StartupError(f"bad topic regex: {exc}") from exc
        period = self.declare_parameter("discovery_period_s", 0.5).value
        statistics_period = self.declare_parameter("statistics_period_s", 10.0).value
        self.bag = bag
        self._subscribed: set[str] = set()
        self._reliable: dict[str, _Reader] = {}   # topic -> its reliable reader (gone once read best-effort)
        self._types: dict[str, str] = {}
        self.lost: dict[str, int] = {}
        self._started = time.monotonic()
        for topic, type_name in topics.KNOWN_TYPES.items():
            if self._wanted(topic):
                self._subscribe(topic, type_name, latched=topic in topics.LATCHED_TOPICS)
        self.create_timer(period, self._discover)
        self.create_timer(BagWriter.flush_period_s, self.bag.flush)
        self.create_timer(statistics_period, lambda: self.get_logger().info(self.statistics()))
        self.get_logger().info(f"recording to {bag.path}")

    def _wanted(self, topic: str) -> bool:
        if self.exclude is not None and self.exclude.search(topic):
            return False
        if not self.topic_list and self.include is None:
            return True
        return topic in self.topic_list or (self.include is not None and bool(self.include.search(topic)))

    def _subscribe(self, topic: str, type_name: str, *, latched: bool, best_effort: bool = False) -> None:
        profile: QoSProfile = BEST_EFFORT_QUEUE if best_effort else LATCHED_STATE if latched else RECORDER_QUEUE
        self._subscribed.add(topic)
        try:
            cls = message_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            self.get_logger().warning(f"not recording {topic}: its type {type_name} is not installed ({exc})")
            return
        self._types[topic] = type_name
        reader = _Reader()

        def lost(info: Any) -> None:
            if reader.active:
                self._on_lost(topic, info)

        def write(data: Any) -> None:
            if reader.active:
                self._write(topic, data)
        events = SubscriptionEventCallbacks(message_lost=lost)
        self.create_subscription(cls, topic, write, profile, raw=True, event_callbacks=events)
        if not best_effort:
            self._reliable[topic] = reader

    def _on_lost(self, topic: str, info: Any) -> None:
        self.lost[topic] = self.lost.get(topic, 0) + int(info.total_count_change)

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if not self._wanted(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            best_effort = any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in publishers)
            reliable = self._reliable.get(topic)
            if topic in self._subscribed and not (best_effort and reliable is not None):
                continue
            if reliable is not None:          # a best-effort publisher appeared: read the topic best-effort
                # Its reliable subscription stays, muted, until the node is destroyed: destroying a
                # subscription while the events executor may still hold one of its events (the
                # incompatible-QoS event the best-effort writer just raised) crashes the executor.
                reliable.active = False
                del self._reliable[topic]
                self.get_logger().info(f"{topic} has a best-effort publisher: recording it best-effort")
            latched = bool(publishers) and all(
                p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL and
                p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
            self._subscribe(topic, types[0], latched=latched, best_effort=best_effort)

    @property
    def handled_messages(self) -> int:
        return sum(self.bag.counts.values())

    def _write(self, topic: str, data: Any) -> None:
        t_ns = self.get_clock().now().nanoseconds
        if not self.bag.has_topic(topic):
            profiles = [offered_qos(p.qos_profile) for p in self.get_publishers_info_by_topic(topic)]
            try:
                self.bag.add_topic(topic, self._types[topic], profiles)
            except BagError as exc:
                self.get_logger().warning(f"not recording {topic}: {exc}")
                self._types.pop(topic)
                return
        self.bag.write(topic, self._types[topic], t_ns, bytes(data))

    def statistics(self) -> str:
        total = sum(self.bag.counts.values())
        elapsed = max(time.monotonic() - self._started, 1e-9)
        per_topic = ", ".join(f"{t} {n}" for t, n in sorted(self.bag.counts.items()) if n)
        missed = sum(self.lost.values())
        missed_text = ", ".join(f"{t} {n}" for t, n in sorted(self.lost.items()) if n) or "none"
        return (f"{total} messages in {elapsed:.0f} s ({total / elapsed:.0f}/s) on {len(self.bag.counts)} topics, "
                f"{len(self.bag.files)} file(s); missed {missed} ({missed_text}); {per_topic}")

    def close(self) -> None:
        self.get_logger().info(f"recording stopped: {self.bag.path}; {self.statistics()}")


def _scene(ros_args: list[str]) -> Scene:
    """The run's 3D scene, with the dimensions and limits of the stack's parameter files (the
    ``--params-file`` arguments); the paper's if there are none or they do not load."""
    files = [ros_args[k + 1] for k, arg in enumerate(ros_args[:-1]) if arg == "--params-file"]
    if not files:
        return Scene()
    try:
        return scene_of(load_stack_config(files))
    except ParameterFileError as exc:
        print(f"warning: the scene uses the paper's dimensions: {exc}", file=sys.stderr)
        return Scene()


def main(argv: list[str] | None = None, prog: str = "excavator-bag record") -> int:
    argv = list(sys.argv if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    parser = argparse.ArgumentParser(prog=prog, description=description(__doc__))
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="bag folder to create (default: bags/run-YYYYmmdd-HHMMSS)")
    parser.add_argument("--topics", nargs="+", default=[], help="record only these topics (and --regex matches)")
    parser.add_argument("--regex", default="", help="record only topics matching this regex (and --topics)")
    parser.add_argument("--exclude", default="^/parameter_events$", help="never record topics matching this regex")
    parser.add_argument("--compression", choices=("none", "zstd"), default="none", help="MCAP chunk compression")
    parser.add_argument("--max-file-size", type=int, default=0, help="start a new file after this many bytes")
    parser.add_argument("--max-file-duration", type=float, default=0.0, help="start a new file after this many seconds")
    parser.add_argument("--if-exists", choices=("fail", "next"), default="fail",
                        help="when the bag folder exists: refuse, or record into BAG.1, BAG.2, ... (after a restart)")
    options = parser.parse_args(own)
    if options.max_file_size < 0 or options.max_file_duration < 0:
        parser.error("--max-file-size and --max-file-duration must be >= 0 (0 = no split)")
    output = options.output or Path("bags") / time.strftime("run-%Y%m%d-%H%M%S")
    if options.if_exists == "next" and output.exists():
        output = next(candidate for n in range(1, 10_000)
                      if not (candidate := output.with_name(f"{output.name}.{n}")).exists())
    try:
        bag = BagWriter(output, compression=options.compression, max_file_bytes=options.max_file_size,
                        max_file_duration_s=options.max_file_duration, scene=_scene(ros_args))
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with bag:   # closed (index, metadata.yaml) after the node has stopped, whatever stopped it
        code = spin_node(lambda: RecorderNode(bag, topic_list=options.topics, regex=options.regex,
                                              exclude=options.exclude), [argv[0], *ros_args],
                          priority=PRIORITY_RECORDING)
    return exit_process(code)


if __name__ == "__main__":
    raise SystemExit(main())
