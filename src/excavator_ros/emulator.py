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
from collections.abc import Callable
from dataclasses import dataclass, replace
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
from network_emulator.config import link_specs, make_links, queue_spec
from network_emulator.factory import DIRECTIONS, make_channels
from network_emulator.link import link_entries
from network_emulator.manet import ManetChannel
from network_emulator.manet import warm_up as warm_up_manet
from network_emulator.ns3_engine import EngineChannel
from network_emulator.ns3_live import LAG_WARN_S, Ns3RealTime
from network_emulator.relay import Packet, Relay, Route

RELEASE_SWITCH_INTERVAL_S = 0.0002


@dataclass
class Outlet:
    """Where one route's packets are released: its receiving side's publisher (bound once the
    topic's type is known)."""

    route: Route
    publisher: Publisher | None = None


class ReleaseScheduler(threading.Thread):
    """Publishes queued packets at their release times (``time.monotonic`` seconds), and runs the
    relay's queues when a queued packet's turn comes (:meth:`serve_at`). A packet due already when
    nothing is queued or being published ahead of it (an ``ideal`` channel, a delay the emulator's
    own processing has used up) is published by the thread that forwards it, without waking this
    one: the same order, one thread hand-off less."""

    def __init__(self, lock: threading.Lock, serve: Callable[[float], float | None] = lambda now: None) -> None:
        super().__init__(name="packet-release", daemon=True)
        self.scheduling = "starting"
        self._stats_lock = lock
        self._serve = serve
        self._cv = threading.Condition()
        self._heap: list[tuple[float, int, Outlet, bytes, float]] = []
        self._seq = itertools.count()
        self._running = True
        self._publishing = False              # a popped packet is being published
        self._service_s: float | None = None  # when the relay's queues next need serving

    def push(self, release_s: float, outlet: Outlet, data: bytes, received_s: float) -> bool:
        """Queue a packet; False (not queued) if it is due and the caller may publish it at once, in
        order (:meth:`release_now`)."""
        with self._cv:
            if self._running and not self._heap and not self._publishing and release_s <= time.monotonic():
                return False
            heapq.heappush(self._heap, (release_s, next(self._seq), outlet, data, received_s))
            self._cv.notify()
            return True

    def serve_at(self, due_s: float | None) -> None:
        """Wake at ``due_s`` (monotonic) to serve the relay's queues (None: nothing waits)."""
        with self._cv:
            self._service_s = due_s
            self._cv.notify()

    @staticmethod
    def publish(release_s: float, outlet: Outlet, data: bytes, received_s: float) -> tuple[float, float]:
        """Publish a packet; returns its delay since it was received and its lateness [s]."""
        late = time.monotonic() - release_s
        assert outlet.publisher is not None
        outlet.publisher.publish(data)
        return time.monotonic() - received_s, late

    @classmethod
    def release_now(cls, release_s: float, outlet: Outlet, data: bytes, received_s: float) -> None:
        """Publish a packet :meth:`push` left to its caller, who holds the statistics lock."""
        route = outlet.route
        route.link.delivered(route.flow, *cls.publish(release_s, outlet, data, received_s))

    def stop(self, timeout_s: float = 1.0) -> int:
        """Stop releasing; returns how many packets were still queued. A packet being published
        is counted before this returns (within ``timeout_s``), so final statistics include it."""
        with self._cv:
            self._running = False
            self._cv.notify_all()
            self._cv.wait_for(lambda: not self._publishing, timeout_s)
            return len(self._heap)

    def _due(self) -> float | None:
        heads = [t for t in ((self._heap[0][0] if self._heap else None), self._service_s) if t is not None]
        return min(heads) if heads else None

    def run(self) -> None:
        self.scheduling = realtime_thread(PRIORITY_RELEASE)
        while True:
            with self._cv:
                while self._running and ((due := self._due()) is None or due > time.monotonic()):
                    self._cv.wait(None if due is None else due - time.monotonic())
                if not self._running:
                    return
                serving = self._service_s is not None and self._service_s <= time.monotonic()
                if serving:
                    service_s, self._service_s = self._service_s, None
                else:
                    release_s, _, outlet, data, received_s = heapq.heappop(self._heap)
                    self._publishing = True
            if serving:
                with self._stats_lock:        # the relay's queues: releases come back through push
                    after = self._serve(max(time.monotonic(), service_s or 0.0))
                with self._cv:
                    if after is not None and (self._service_s is None or after < self._service_s):
                        self._service_s = after
                continue
            # Published first, counted after: the lock is the statistics', not the publisher's
            # (while this thread publishes, ``_publishing`` keeps every other release waiting).
            delay_s, late_s = self.publish(release_s, outlet, data, received_s)
            with self._stats_lock:
                outlet.route.link.delivered(outlet.route.flow, delay_s, late_s)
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
        self.relay = Relay(self.links["uplink"], self.links["downlink"], self._released)
        self.outlets = {topic: Outlet(route) for topic, route in self.relay.routes.items()}
        for direction in DIRECTIONS:
            spec = self.specs[direction]
            self.get_logger().info(f"{direction}: {list(spec.topics)} over {spec.channel.get('model', 'ideal')} "
                                   f"{spec.channel}, {spec.queue.scheduling} queues")
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._t0 = time.monotonic()
        self._realtime_mode = realtime_mode()
        self._scheduler = ReleaseScheduler(self._lock, self._serve)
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
        self.held: HeldForSender[tuple[Outlet, Packet]] = HeldForSender(
            self, lambda held, source: self._forward(*held, source))
        self.refusals = Refusals(log_sink(self), names.NETWORK_EMULATOR)
        self._bind_discovered_topics()

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Live reconfiguration of a direction's channel (``uplink.channel.*``, ``downlink.channel.*``)
        and queueing (``<direction>.scheduling``, ``.classes.*``, ``.queue_limits.*``): everything is
        built first, and a bad value is refused with the reason while the previous link keeps running."""
        channels = {d: dict(spec.channel) for d, spec in self.specs.items()}
        queueing: dict[str, dict[str, Any]] = {d: {} for d in DIRECTIONS}
        for param in params:
            direction, _, rest = param.name.partition(".")
            if direction in channels and rest.startswith("channel."):
                channels[direction][rest[len("channel."):]] = param.value
            elif direction in channels and (rest == "scheduling" or rest.startswith(("classes.", "queue_limits."))):
                queueing[direction][param.name] = param.value
            else:
                return SetParametersResult(successful=False, reason=(
                    f"{param.name} cannot change while running; only <direction>.channel.*, .scheduling, .classes.* "
                    "and .queue_limits.* can (direction uplink or downlink)"))
        queues = {}
        for direction, changes in queueing.items():
            if changes:
                q = self.specs[direction].queue
                flat = {f"{direction}.scheduling": q.scheduling,
                        **{f"{direction}.classes.{k}": v for k, v in q.classes.items()},
                        **{f"{direction}.queue_limits.{k}": v for k, v in q.limits.items()}, **changes}
                try:
                    queues[direction] = queue_spec(flat, direction, f"node {names.NETWORK_EMULATOR}")
                except ParameterFileError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                unknown = sorted(set(queues[direction].classes) - set(self.specs[direction].topics))
                if unknown:
                    return SetParametersResult(successful=False, reason=(
                        f"{direction}.classes names {unknown}, which are not among {direction}.topics"))
        changed = [d for d in DIRECTIONS if channels[d] != self.specs[d].channel]
        if changed and (self.engine is not None or any(channels[d].get("model") == "ns3" for d in changed)):
            return SetParametersResult(successful=False, reason=(
                "the live ns3 engine is chosen, with its parameters, when the emulator starts (ns-3 takes 10-20 s "
                "to start and runs one simulation per process); restart the emulator with the new parameters"))
        try:
            built = dict(zip(DIRECTIONS, make_channels(channels["uplink"], channels["downlink"]))) if changed else {}
        except ChannelConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        shared = any(getattr(c, "network", None) is not None for c in built.values())
        if any(isinstance(c, ManetChannel) for c in built.values()):
            self._warm_up_manet()         # compiled before the swap (at once when cached), not on a packet
        with self._lock:
            for direction in DIRECTIONS if shared else changed:
                self.links[direction].channel = built[direction]
            for direction, spec in queues.items():
                self.links[direction].set_queue(spec)
        for direction in changed:
            self.specs[direction] = replace(self.specs[direction], channel=channels[direction])
            self.get_logger().info(f"{direction} channel reconfigured: {channels[direction]}")
        for direction, spec in queues.items():
            self.specs[direction] = replace(self.specs[direction], queue=spec)
            self.get_logger().info(f"{direction} queueing reconfigured: {spec}")
        return SetParametersResult(successful=True)

    def _warm_up_manet(self) -> None:
        """Load (or, the first time on an installation, compile) the MANET model's packet core."""
        started = time.monotonic()
        warm_up_manet()
        took = time.monotonic() - started
        if took > 2.0:
            self.get_logger().info(f"the MANET model's packet core compiled in {took:.0f} s (cached from now on)")

    def _bind_discovered_topics(self) -> None:
        """Bind routes: the stack's own topics at once (known types), others once discovered."""
        pending = [o for o in self.outlets.values() if o.publisher is None]
        if not pending:
            return
        graph = dict(self.get_topic_names_and_types())
        for outlet in pending:
            route = outlet.route
            type_name = topics.KNOWN_TYPES.get(route.source) or next(iter(graph.get(route.source) or []), None)
            if type_name is None:
                continue
            publishers = self.get_publishers_info_by_topic(route.source)
            latched = route.source in topics.LATCHED_TOPICS or (bool(publishers) and all(
                p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers))
            self._bind(outlet, type_name, qos.LATCHED_STATE if latched else qos.stream())

    def _bind(self, outlet: Outlet, type_name: str, profile: Any) -> None:
        cls = message_class(type_name)
        route = outlet.route
        outlet.publisher = self.create_publisher(cls, route.destination, profile)
        holder: list[Any] = []

        def source() -> tuple[list[str], int]:
            return publisher_names(self, holder[0]), holder[0].get_publisher_count()

        holder.append(self.create_subscription(cls, route.source, lambda data: self._on_packet(
            outlet, cast(bytes, data), source), profile, raw=True))
        self.get_logger().info(f"forwarding {route.source} -> {route.destination} ({type_name})")

    def _on_packet(self, outlet: Outlet, data: bytes, query: SourceQuery) -> None:
        """Police first (a flood costs no graph query), then hold a packet whose sender the graph
        cannot name yet, then the relay (sender check, queue, channel)."""
        route = outlet.route
        packet = Packet(route.source, time.monotonic() - self._t0, data)
        urgent = self.relay.urgent(route, packet)
        with self._lock:
            refused = self.relay.police(now_ns(self), route, urgent)
        if refused is not None:
            self.refusals(now_ns(self), refused[0], f"{route.source}: {refused[1]}")
            return
        source = Source(query)
        if self.relay.needs_sender(route, urgent) and not source.settled:
            self.held.hold(route.source, (outlet, packet), query)
            return
        self._forward(outlet, packet, source, urgent)

    def _forward(self, outlet: Outlet, packet: Packet, source: Source, urgent: bool = False) -> None:
        with self._lock:
            refused = self.relay.forward(time.monotonic() - self._t0, outlet.route, packet, source, urgent)
            due = self.relay.next_service_s()
        self._scheduler.serve_at(None if due is None else self._t0 + due)
        if refused is not None:
            self.refusals(now_ns(self), refused[0], f"{outlet.route.source}: {refused[1]}")

    def _released(self, route: Route, packet: Packet, arrival_s: float) -> None:
        """A copy the channel delivers at ``arrival_s`` [s since start] (with the statistics lock held:
        here, in the release thread's service, or by the ns-3 pump)."""
        outlet, release_s, received_s = self.outlets[route.source], self._t0 + arrival_s, self._t0 + packet.received_s
        if not self._scheduler.push(release_s, outlet, packet.data, received_s):
            self._scheduler.release_now(release_s, outlet, packet.data, received_s)

    def _serve(self, now_s: float) -> float | None:
        """The relay's queues at ``now_s`` (monotonic), under the statistics lock; the next service time."""
        self.relay.serve(now_s - self._t0)
        due = self.relay.next_service_s()
        return None if due is None else self._t0 + due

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
            copies = [(link.direction, link.queue.spec.scheduling, link.statistics())
                      for link in (self.links["uplink"], self.links["downlink"])]
            engine = (self._engine_entry(self.engine),) if self.engine is not None else ()
        entries = tuple(e for direction, scheduling, (flows, classes) in copies
                        for e in link_entries(direction, scheduling, flows, classes)) + engine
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
