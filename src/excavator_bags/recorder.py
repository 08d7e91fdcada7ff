"""Recorder node: every topic of the run, as received, into a rosbag2 folder (MCAP storage).

Topics known to the stack are subscribed at start-up so that nothing early is missed; any other
topic is picked up by graph discovery. Messages are stored as the serialized bytes received,
with the receive time as log time and the publishers' QoS in ``metadata.yaml``. The bag is
closed cleanly on SIGINT and SIGTERM.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from excavator_bags.bag import BagError, BagWriter, qos
from excavator_common import names, topics
from excavator_common.messages import message_class
from excavator_common.qos import LATCHED_STATE

# A deep reliable queue: a recorder starved of CPU for a few seconds still loses nothing.
RECORDER_QUEUE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
from excavator_common.ros import StartupError, spin_node


class RecorderNode(Node):
    drain_s = 2.0  # at shutdown, keep writing what is already queued for up to this long

    def __init__(self, bag_path: Path) -> None:
        super().__init__(names.RECORDER)
        self.exclude = re.compile(self.declare_parameter("exclude_regex", "^/parameter_events$").value)
        period = self.declare_parameter("discovery_period_s", 0.5).value
        try:
            self.bag = BagWriter(bag_path)
            self.bag.open()
        except (BagError, OSError) as exc:
            raise StartupError(str(exc)) from exc
        self._subscribed: set[str] = set()
        self._started = time.monotonic()
        for topic, type_name in topics.KNOWN_TYPES.items():
            self._subscribe(topic, type_name, latched=topic in topics.LATCHED_TOPICS)
        self.create_timer(period, self._discover)
        self.get_logger().info(f"recording to {bag_path}")

    def _subscribe(self, topic: str, type_name: str, *, latched: bool) -> None:
        profile: QoSProfile = LATCHED_STATE if latched else RECORDER_QUEUE
        try:
            cls = message_class(type_name)
            self.bag.add_topic(topic, type_name, [qos(reliable=True, transient_local=latched,
                                                      depth=profile.depth)])
        except (BagError, ImportError, AttributeError) as exc:
            self.get_logger().warning(f"not recording {topic}: {exc}")
            self._subscribed.add(topic)
            return
        self.create_subscription(cls, topic, lambda data, t=topic, n=type_name: self._write(t, n, data),
                                 profile, raw=True)
        self._subscribed.add(topic)

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subscribed or self.exclude.search(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            latched = bool(publishers) and all(
                p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL and
                p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
            self._subscribe(topic, types[0], latched=latched)

    @property
    def handled_messages(self) -> int:
        return sum(self.bag.counts.values())

    def _write(self, topic: str, type_name: str, data: Any) -> None:
        self.bag.write(topic, type_name, self.get_clock().now().nanoseconds, bytes(data))

    def close(self) -> None:
        self.bag.close()
        total = sum(self.bag.counts.values())
        per_topic = ", ".join(f"{t} {n}" for t, n in sorted(self.bag.counts.items()) if n)
        self.get_logger().info(f"bag closed: {self.bag.path} ({total} messages; {per_topic})")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    own = argv[1:len(argv) - len(ros_args)]
    parser = argparse.ArgumentParser(prog="excavator-record", description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="bag folder to create (default: bags/run-YYYYmmdd-HHMMSS)")
    options = parser.parse_args(own)
    output = options.output or Path("bags") / time.strftime("run-%Y%m%d-%H%M%S")
    return spin_node(lambda: RecorderNode(output), [argv[0], *ros_args])


if __name__ == "__main__":
    raise SystemExit(main())
