"""Network emulator node: the only place where packets between the two sides are delayed or lost.

For every link topic it subscribes to the sending side's copy as serialized bytes (any message
type, discovered from the graph), asks the direction's channel model when (or whether) the
packet arrives, and republishes the same bytes on the receiving side's copy at that time. A
dedicated scheduling thread releases packets at their delivery times; per-topic statistics are
published on ``/network/statistics`` periodically and once more at shutdown.
"""

from __future__ import annotations

import heapq
import itertools
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, QoSProfile

from excavator_common import messages as m
from excavator_common import names, topics
from excavator_common.qos import COMMAND_STREAM, LATCHED_STATE
from excavator_common.ros import StartupError, now_ns, spin_node
from network_emulator.channels import ChannelConfigError, ChannelModel, deliveries, make_channel
from network_emulator.statistics import FlowStatistics, flow_status_entry


@dataclass
class Forwarder:
    """One link topic in one direction."""

    name: str
    direction: str
    source: str
    destination: str
    channel: ChannelModel
    stats: FlowStatistics = field(default_factory=FlowStatistics)
    publisher: Publisher | None = None


RELEASE_SWITCH_INTERVAL_S = 0.0002


class ReleaseScheduler(threading.Thread):
    """Publishes queued packets at their release times (``time.monotonic`` seconds)."""

    def __init__(self, lock: threading.Lock) -> None:
        super().__init__(name="packet-release", daemon=True)
        self._stats_lock = lock
        self._cv = threading.Condition()
        self._heap: list[tuple[float, int, Forwarder, bytes, float]] = []
        self._seq = itertools.count()
        self._running = True

    def push(self, release_s: float, forwarder: Forwarder, data: bytes, received_s: float) -> None:
        with self._cv:
            heapq.heappush(self._heap, (release_s, next(self._seq), forwarder, data, received_s))
            self._cv.notify()

    def stop(self) -> int:
        """Stop releasing; returns how many packets were still queued."""
        with self._cv:
            self._running = False
            self._cv.notify()
            return len(self._heap)

    def run(self) -> None:
        while True:
            with self._cv:
                while self._running and (not self._heap or self._heap[0][0] > time.monotonic()):
                    timeout = self._heap[0][0] - time.monotonic() if self._heap else None
                    self._cv.wait(timeout)
                if not self._running:
                    return
                release_s, _, forwarder, data, received_s = heapq.heappop(self._heap)
            late = time.monotonic() - release_s
            assert forwarder.publisher is not None
            forwarder.publisher.publish(data)
            with self._stats_lock:
                forwarder.stats.on_delivered(time.monotonic() - received_s)
                forwarder.stats.on_released_late(late)


class NetworkEmulatorNode(Node):
    def __init__(self) -> None:
        super().__init__(names.NETWORK_EMULATOR, allow_undeclared_parameters=True,
                         automatically_declare_parameters_from_overrides=True)
        self._lock = threading.Lock()
        self.forwarders: list[Forwarder] = []
        self._networks: dict[object, object] = {}   # manet networks shared by the topics of both directions
        self._specs = {d: {k: p.value for k, p in self.get_parameters_by_prefix(f"{d}.channel").items()}
                       for d in ("uplink", "downlink")}
        for direction, default_topics, src, dst in (("uplink", topics.UPLINK, topics.machine, topics.remote),
                                                    ("downlink", topics.DOWNLINK, topics.remote, topics.machine)):
            names_ = self._param(f"{direction}.topics", list(default_topics))
            spec = self._specs[direction]
            for name in names_:
                try:
                    channel = make_channel(spec, direction, self._networks)
                except ChannelConfigError as exc:
                    raise StartupError(f"{direction}.channel: {exc}") from exc
                self.forwarders.append(Forwarder(name, direction, src(name), dst(name), channel))
            self.get_logger().info(f"{direction}: {list(names_)} over {spec.get('model', 'ideal')} {spec}")
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._t0 = time.monotonic()
        self._scheduler = ReleaseScheduler(self._lock)
        self._scheduler.start()
        self._stats_pub = self.create_publisher(DiagnosticArray, topics.NETWORK_STATISTICS, COMMAND_STREAM)
        self.create_timer(self._param("statistics_period_s", 1.0), self._publish_statistics)
        self.create_timer(0.2, self._bind_discovered_topics)
        self._bind_discovered_topics()

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Live reconfiguration of a direction's channel (``uplink.channel.*``, ``downlink.channel.*``).

        The new channel is built before anything changes; a bad value is rejected with the
        reason and the previous channel keeps running. Other parameters need a restart.
        """
        specs = {d: dict(spec) for d, spec in self._specs.items()}
        for param in params:
            direction, _, rest = param.name.partition(".channel.")
            if direction not in specs or not rest:
                return SetParametersResult(successful=False, reason=f"{param.name} cannot change while running; "
                                                                    "only uplink.channel.* and downlink.channel.* can")
            specs[direction][rest] = param.value
        changed = [d for d in specs if specs[d] != self._specs[d]]
        networks = dict(self._networks)
        try:
            channels = {fw.name: make_channel(specs[fw.direction], fw.direction, networks)
                        for fw in self.forwarders if fw.direction in changed}
        except ChannelConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        with self._lock:
            for fw in self.forwarders:
                if fw.name in channels:
                    fw.channel = channels[fw.name]
            self._networks = networks
        for direction in changed:
            self._specs[direction] = specs[direction]
            self.get_logger().info(f"{direction} channel reconfigured: {specs[direction]}")
        return SetParametersResult(successful=True)

    def _param(self, name: str, default: Any) -> Any:
        return self.get_parameter(name).value if self.has_parameter(name) else default

    def _bind_discovered_topics(self) -> None:
        """Bind link topics: the stack's own at once (known types), others once discovered."""
        pending = [f for f in self.forwarders if f.publisher is None]
        if not pending:
            return
        graph = dict(self.get_topic_names_and_types())
        for fw in pending:
            known = topics.KNOWN_TYPES.get(fw.source)
            discovered = graph.get(fw.source)
            if known is None and not discovered:
                continue
            publishers = self.get_publishers_info_by_topic(fw.source)
            latched = fw.source in topics.LATCHED_TOPICS or (bool(publishers) and all(
                p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers))
            self._bind(fw, known or discovered[0], LATCHED_STATE if latched else COMMAND_STREAM)

    def _bind(self, fw: Forwarder, type_name: str, qos: QoSProfile) -> None:
        cls = m.message_class(type_name)
        fw.publisher = self.create_publisher(cls, fw.destination, qos)
        self.create_subscription(cls, fw.source, lambda data, fw=fw: self._on_packet(fw, data), qos, raw=True)
        self.get_logger().info(f"forwarding {fw.source} -> {fw.destination} ({type_name})")

    def _on_packet(self, fw: Forwarder, data: bytes) -> None:
        received = time.monotonic()
        with self._lock:
            fw.stats.on_sent()
            copies = deliveries(fw.channel, received - self._t0, len(data))
            if not copies:
                fw.stats.on_dropped()
                return
            for _ in copies[1:]:
                fw.stats.on_duplicated()
        for delivery in copies:
            self._scheduler.push(self._t0 + delivery, fw, data, received)

    def _publish_statistics(self) -> None:
        with self._lock:
            entries = [flow_status_entry(fw.name, fw.direction, fw.stats) for fw in self.forwarders]
        self._stats_pub.publish(m.diagnostics(now_ns(self), entries))

    def close(self) -> None:
        """Stop releasing packets and publish the final statistics."""
        queued = self._scheduler.stop()
        self._publish_statistics()
        self.get_logger().info(f"stopped; {queued} packet(s) still in flight were discarded")


def main(args: list[str] | None = None) -> int:
    # The release thread must get the interpreter promptly when a packet is due, not after the
    # default 5 ms switch interval of a busy subscription thread.
    sys.setswitchinterval(RELEASE_SWITCH_INTERVAL_S)
    return spin_node(NetworkEmulatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
