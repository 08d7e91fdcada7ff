"""Network emulator node: the only place where packets between the two sides are delayed or lost.

For every flow of its two links it subscribes to the sending side's copy of the topic as
serialized bytes (any message type, discovered from the graph), lets the link admit the packet
(rate limit, allowed senders) and decide when it arrives or that it is lost, and republishes the
same bytes on the receiving side's copy at that time. A dedicated thread releases packets at
their delivery times, under real-time scheduling where the process may have it (the
``release thread`` line of the statistics says which); per-flow statistics go to
``/network/statistics`` periodically and once more at shutdown. A direction's channel can be
changed while running (``<direction>.channel.*`` parameters): the new channel is built first,
and a bad value is refused with the reason while the previous channel keeps running.

With ``model: ns3`` the packets go through the real ns-3 in real time
(:mod:`network_emulator.ns3_live`): each enters ns-3 as a UDP packet of its serialized size and
is released when ns-3 delivers it; a thread hands out ns-3's reports, and how far ns-3 lags the
wall clock is a line of ``/network/statistics`` (WARN, and a log line, when it cannot keep up).
"""

from __future__ import annotations

import heapq
import itertools
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, cast

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy

from excavator_common import codec, names, topics
from excavator_common.cli import node_command_line
from excavator_common.guards import Refusals, Source, SourceQuery
from excavator_common.params import ParameterFileError
from excavator_common.values import ERROR, OK, WARN, Entry, Status, entry, for_diagnostics
from excavator_ros import qos
from excavator_ros.held import HeldForSender
from excavator_ros.runtime import (
    PRIORITY_FORWARDING,
    PRIORITY_RELEASE,
    StartupError,
    exit_process,
    log_sink,
    message_class,
    now_ns,
    publisher_names,
    realtime_mode,
    realtime_thread,
    spin_node,
)
from network_emulator.channels import ChannelConfigError
from network_emulator.config import LinkSpec, link_specs, make_links
from network_emulator.factory import DIRECTIONS, make_channels
from network_emulator.link import URGENT, Link, is_urgent
from network_emulator.manet import ManetChannel
from network_emulator.manet import warm_up as warm_up_manet
from network_emulator.ns3_engine import EngineChannel
from network_emulator.ns3_live import LAG_WARN_S, Ns3RealTime
from network_emulator.statistics import flow_entries

RELEASE_SWITCH_INTERVAL_S = 0.0002


@dataclass
class Flow:
    """One topic of one link: where packets come from and where they are released."""

    link: Link
    name: str
    source: str
    destination: str
    publisher: Publisher | None = None


class ReleaseScheduler(threading.Thread):
    """Publishes queued packets at their release times (``time.monotonic`` seconds). A packet due
    already when nothing is queued or being published ahead of it (an ``ideal`` channel, a delay
    the emulator's own processing has used up) is published by the thread that forwards it,
    without waking this one: the same order, one thread hand-off less."""

    def __init__(self, lock: threading.Lock) -> None:
        super().__init__(name="packet-release", daemon=True)
        self.scheduling = "starting"
        self._stats_lock = lock
        self._cv = threading.Condition()
        self._heap: list[tuple[float, int, Flow, bytes, float]] = []
        self._seq = itertools.count()
        self._running = True
        self._publishing = False              # a popped packet is being published

    def push(self, release_s: float, flow: Flow, data: bytes, received_s: float) -> bool:
        """Queue a packet; False (not queued) if it is due and the caller may publish it at once, in
        order (:meth:`release_now`)."""
        with self._cv:
            if self._running and not self._heap and not self._publishing and release_s <= time.monotonic():
                return False
            heapq.heappush(self._heap, (release_s, next(self._seq), flow, data, received_s))
            self._cv.notify()
            return True

    @staticmethod
    def publish(release_s: float, flow: Flow, data: bytes, received_s: float) -> tuple[float, float]:
        """Publish a packet; returns its delay since it was received and its lateness [s]."""
        late = time.monotonic() - release_s
        assert flow.publisher is not None
        flow.publisher.publish(data)
        return time.monotonic() - received_s, late

    @classmethod
    def release_now(cls, release_s: float, flow: Flow, data: bytes, received_s: float) -> None:
        """Publish a packet :meth:`push` left to its caller, who holds the statistics lock."""
        flow.link.delivered(flow.name, *cls.publish(release_s, flow, data, received_s))

    def stop(self, timeout_s: float = 1.0) -> int:
        """Stop releasing; returns how many packets were still queued. A packet being published
        is counted before this returns (within ``timeout_s``), so final statistics include it."""
        with self._cv:
            self._running = False
            self._cv.notify_all()
            self._cv.wait_for(lambda: not self._publishing, timeout_s)
            return len(self._heap)

    def run(self) -> None:
        self.scheduling = realtime_thread(PRIORITY_RELEASE)
        while True:
            with self._cv:
                while self._running and (not self._heap or self._heap[0][0] > time.monotonic()):
                    timeout = self._heap[0][0] - time.monotonic() if self._heap else None
                    self._cv.wait(timeout)
                if not self._running:
                    return
                release_s, _, flow, data, received_s = heapq.heappop(self._heap)
                self._publishing = True
            # Published first, counted after: the lock is the statistics', not the publisher's
            # (while this thread publishes, ``_publishing`` keeps every other release waiting).
            delay_s, late_s = self.publish(release_s, flow, data, received_s)
            with self._stats_lock:
                flow.link.delivered(flow.name, delay_s, late_s)
            with self._cv:
                self._publishing = False
                self._cv.notify_all()


class NetworkEmulatorNode(Node):
    def __init__(self) -> None:
        super().__init__(names.NETWORK_EMULATOR, allow_undeclared_parameters=True,
                         automatically_declare_parameters_from_overrides=True)
        params = {name: self.get_parameter(name).value for name in self.get_parameters_by_prefix("")}
        try:
            self.specs = dict(zip(DIRECTIONS, link_specs(params, f"node {names.NETWORK_EMULATOR} parameters")))
            self.links = dict(zip(DIRECTIONS, make_links(self.specs["uplink"], self.specs["downlink"])))
        except (ChannelConfigError, ParameterFileError) as exc:
            raise StartupError(str(exc)) from exc
        self._lock = threading.Lock()
        self.flows: list[Flow] = []
        for direction, (src, dst) in (("uplink", (topics.machine, topics.remote)),
                                      ("downlink", (topics.remote, topics.machine))):
            spec = self.specs[direction]
            for name in spec.topics:
                self.flows.append(Flow(self.links[direction], name, src(name), dst(name)))
            self.get_logger().info(f"{direction}: {list(spec.topics)} over {spec.channel.get('model', 'ideal')} "
                                   f"{spec.channel}")
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._t0 = time.monotonic()
        self._realtime_mode = realtime_mode()
        self._scheduler = ReleaseScheduler(self._lock)
        self._scheduler.start()
        self._closing = False
        self._lag_warned = 0.0
        self.engine = next((link.channel.engine for link in self.links.values() if isinstance(
            link.channel, EngineChannel) and isinstance(link.channel.engine, Ns3RealTime)), None)
        if self.engine is not None:
            self.get_logger().info(f"ns-3 runs in real time (set up in {self.engine.setup_s:.1f} s)")
            self._reports = threading.Thread(target=self._pump_engine, args=(self.engine,), name="ns3-reports",
                                             daemon=True)
            self._reports.start()
        codec.warm_up([topics.NETWORK_STATISTICS])
        if any(isinstance(link.channel, ManetChannel) for link in self.links.values()):
            self._warm_up_manet()
        self._stats_pub = self.create_publisher(message_class(topics.DIAGNOSTIC_ARRAY), topics.NETWORK_STATISTICS,
                                                qos.stream())
        self._diagnostics_pub = self.create_publisher(message_class(topics.DIAGNOSTIC_ARRAY), topics.DIAGNOSTICS,
                                                      qos.stream())
        self.create_timer(float(params.get("statistics_period_s", 1.0)), self._publish_statistics)
        self.create_timer(0.2, self._bind_discovered_topics)
        # The latest packet per flow whose sender the graph cannot name yet.
        self.held: HeldForSender[tuple[Flow, bytes]] = HeldForSender(self, lambda held, source: self._forward(*held, source))
        self.refusals = Refusals(log_sink(self), names.NETWORK_EMULATOR)
        self._bind_discovered_topics()

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Live reconfiguration of a direction's channel (``uplink.channel.*``, ``downlink.channel.*``)."""
        channels = {d: dict(spec.channel) for d, spec in self.specs.items()}
        for param in params:
            direction, _, rest = param.name.partition(".channel.")
            if direction not in channels or not rest:
                return SetParametersResult(successful=False, reason=f"{param.name} cannot change while running; "
                                                                    "only uplink.channel.* and downlink.channel.* can")
            channels[direction][rest] = param.value
        changed = [d for d in DIRECTIONS if channels[d] != self.specs[d].channel]
        if changed and (self.engine is not None or any(channels[d].get("model") == "ns3" for d in changed)):
            return SetParametersResult(successful=False, reason=(
                "the live ns3 engine is chosen, with its parameters, when the emulator starts (ns-3 takes 10-20 s "
                "to start and runs one simulation per process); restart the emulator with the new parameters"))
        try:
            built = dict(zip(DIRECTIONS, make_channels(channels["uplink"], channels["downlink"])))
        except ChannelConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        shared = any(getattr(c, "network", None) is not None for c in built.values())
        if any(isinstance(c, ManetChannel) for c in built.values()):
            self._warm_up_manet()         # compiled before the swap (at once when cached), not on a packet
        with self._lock:
            for direction in DIRECTIONS if shared else changed:
                self.links[direction].channel = built[direction]
        for direction in changed:
            self.specs[direction] = LinkSpec(direction, self.specs[direction].topics, channels[direction],
                                             self.specs[direction].rate_limits_hz, self.specs[direction].senders)
            self.get_logger().info(f"{direction} channel reconfigured: {channels[direction]}")
        return SetParametersResult(successful=True)

    def _warm_up_manet(self) -> None:
        """Load (or, the first time on an installation, compile) the MANET model's packet core."""
        started = time.monotonic()
        warm_up_manet()
        took = time.monotonic() - started
        if took > 2.0:
            self.get_logger().info(f"the MANET model's packet core compiled in {took:.0f} s (cached from now on)")

    def _bind_discovered_topics(self) -> None:
        """Bind flows: the stack's own topics at once (known types), others once discovered."""
        pending = [f for f in self.flows if f.publisher is None]
        if not pending:
            return
        graph = dict(self.get_topic_names_and_types())
        for flow in pending:
            type_name = topics.KNOWN_TYPES.get(flow.source) or next(iter(graph.get(flow.source) or []), None)
            if type_name is None:
                continue
            publishers = self.get_publishers_info_by_topic(flow.source)
            latched = flow.source in topics.LATCHED_TOPICS or (bool(publishers) and all(
                p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers))
            self._bind(flow, type_name, qos.LATCHED_STATE if latched else qos.stream())

    def _bind(self, flow: Flow, type_name: str, profile: Any) -> None:
        cls = message_class(type_name)
        flow.publisher = self.create_publisher(cls, flow.destination, profile)
        holder: list[Any] = []

        def source() -> tuple[list[str], int]:
            return publisher_names(self, holder[0]), holder[0].get_publisher_count()

        holder.append(self.create_subscription(cls, flow.source, lambda data: self._on_packet(flow, cast(bytes, data),
                                                                                                source), profile, raw=True))
        self.get_logger().info(f"forwarding {flow.source} -> {flow.destination} ({type_name})")

    def _on_packet(self, flow: Flow, data: bytes, query: SourceQuery) -> None:
        """Police first (a flood costs no graph query), then hold a packet whose sender the graph
        cannot name yet, then the sender check and the channel."""
        urgent = False
        if flow.name in URGENT:
            try:
                urgent = is_urgent(flow.name, codec.decode(flow.source, data))
            except codec.MessageError:
                pass                     # not urgent; the receiver refuses it
        with self._lock:
            refused = flow.link.police(now_ns(self), flow.name, urgent)
        if refused is not None:
            self.refusals(now_ns(self), refused[0], f"{flow.source}: {refused[1]}")
            return
        source = Source(query)
        if flow.link.needs_sender(flow.name, urgent) and not source.settled:
            self.held.hold(flow.source, (flow, data), query)
            return
        self._forward(flow, data, source, urgent)

    def _forward(self, flow: Flow, data: bytes, source: Source, urgent: bool = False) -> None:
        received = time.monotonic()

        def release(arrival_s: float) -> None:    # with the statistics lock held (here, or by the ns-3 pump)
            if not self._scheduler.push(self._t0 + arrival_s, flow, data, received):
                self._scheduler.release_now(self._t0 + arrival_s, flow, data, received)

        with self._lock:
            refused = flow.link.authorize(flow.name, source, urgent)
            if refused is None:
                if flow.link.carries_machine_position(flow.name):
                    self._place_machine(flow, received - self._t0, data)
                flow.link.forward(received - self._t0, flow.name, len(data), release)
        if refused is not None:
            self.refusals(now_ns(self), refused[0], f"{flow.source}: {refused[1]}")

    @staticmethod
    def _place_machine(flow: Flow, now_s: float, data: bytes) -> None:
        """The machine's radio node to the base's position in an odometry packet (one that cannot
        be read leaves it where it was; its receiver refuses it)."""
        try:
            pose = codec.decode(flow.source, data)
        except codec.MessageError:
            return
        flow.link.place_machine(now_s, pose.x, pose.y)

    def _pump_engine(self, engine: Ns3RealTime) -> None:
        """Hand out ns-3's reports (arrivals are released at once)."""
        while engine.pump(self._lock):
            pass
        if not self._closing:
            self.get_logger().error(f"{engine.stopped}; every packet is lost from now on")

    def _engine_entry(self, engine: Ns3RealTime) -> Entry:
        """The status line of the live ns-3 engine: its lag behind the wall clock [ms] since the
        last statistics (WARN above ``LAG_WARN_S``, and a log line at most every 10 s) and the
        distance between the machine's and the remote side's radios [m]."""
        lag = engine.take_lag()
        values: dict[str, object] = {f"lag_{k}_ms": f"{v:.3f}" for k, v in lag.items()}
        values |= {"lag_max_since_start_ms": f"{engine.lag_max_s * 1e3:.3f}", "lag_warn_ms": LAG_WARN_S * 1e3,
                   "in_flight": engine.in_flight, "distance_m": f"{engine.distance_m:.1f}"}
        if self._closing:
            return entry("ns3 engine", OK, "stopped with the emulator", values)
        if engine.stopped is not None:
            return entry("ns3 engine", ERROR, engine.stopped, values)
        if not lag or lag["p99"] <= LAG_WARN_S * 1e3:
            return entry("ns3 engine", OK, "real time", values)
        if time.monotonic() - self._lag_warned > 10.0:
            self._lag_warned = time.monotonic()
            self.get_logger().warning(f"ns-3 lags the wall clock: p99 {lag['p99']:.2f} ms, max {lag['max']:.2f} ms "
                                      "in the last statistics period; its deliveries are late by that much")
        return entry("ns3 engine", WARN, "behind the wall clock", values)

    def _publish_statistics(self) -> None:
        # A copy under the lock (about 0.2 ms a flow); the percentiles outside it (about 2 ms a
        # flow of 10 000 deliveries), where they hold up no packet's release or forwarding.
        with self._lock:
            copies = [(link.direction, link.statistics()) for link in (self.links["uplink"], self.links["downlink"])]
            engine = (self._engine_entry(self.engine),) if self.engine is not None else ()
        entries = tuple(e for direction, flows in copies for e in flow_entries(direction, flows)) + engine
        entries += (entry("release thread", OK, self._scheduler.scheduling, {
            "scheduling": self._scheduler.scheduling, "realtime_mode": self._realtime_mode,
            "switch_interval_ms": f"{sys.getswitchinterval() * 1e3:g}"}),)
        status = Status(now_ns(self), entries)
        self._stats_pub.publish(codec.encode(topics.NETWORK_STATISTICS, status))
        self._diagnostics_pub.publish(codec.encode(topics.DIAGNOSTICS, for_diagnostics(names.NETWORK_EMULATOR, status)))

    def close(self) -> None:
        """Stop releasing packets and publish the final statistics."""
        queued = self._scheduler.stop()
        self._closing = True
        if self.engine is not None:
            self.engine.close()
            self._reports.join(timeout=2.0)       # what ns-3 had not delivered is counted as lost
        self._publish_statistics()
        self.get_logger().info(f"stopped; {queued} packet(s) still in flight were discarded")


def main(args: list[str] | None = None) -> int:
    # The release thread must get the interpreter promptly when a packet is due, not after the
    # default 5 ms switch interval of a busy subscription thread.
    args = node_command_line("excavator-network-emulator", __doc__, None, args, parameters=(
        "its parameters: uplink.topics, uplink.channel.* (model: ideal, netem, manet, ns3, trace, and the model's own), "
        "uplink.rate_limit_hz.FLOW, uplink.senders.FLOW, the same for downlink, statistics_period_s; "
        "uplink.channel.* and downlink.channel.* can change while it runs (excavator-console link)"))
    sys.setswitchinterval(RELEASE_SWITCH_INTERVAL_S)
    # Every other thread is real-time too: one holding the interpreter lock is then not preempted
    # by the machine's ordinary processes while the release thread waits for it.
    return exit_process(spin_node(NetworkEmulatorNode, args, priority=PRIORITY_FORWARDING))


if __name__ == "__main__":
    raise SystemExit(main())
