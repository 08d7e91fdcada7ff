"""A link: one direction of the network, with one transmitter and one channel model shared by all
of its flows.

As a netem qdisc shapes a whole interface, every topic (flow) of a direction goes through the same
transmitter and channel model: they share its queue, its loss process, its rate limit and, for a
MANET, the radio medium. A packet that finds the channel busy waits in its traffic class's queue
(:mod:`network_emulator.queues`: strict priority, or one FIFO) and is carried when the channel is
free again: a flow above the link's capacity builds a queue, delays the others and is dropped at
its queue's limit. Per flow the link keeps statistics, polices the rate (a flood is cut at the
link, before it reaches the other side) and admits only the senders allowed on the flow; per class
the queue's length, waiting time and drops. The relay (:mod:`network_emulator.relay`) drives both
directions' links, for the emulator node and the batch runner alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from excavator_common import names, topics
from excavator_common.guards import Authority, Source, TokenBucket
from excavator_common.values import OK, Entry, entry
from network_emulator.channels import ChannelModel, deliveries
from network_emulator.manet import ManetChannel
from network_emulator.ns3_engine import EngineChannel
from network_emulator.queues import ClassStatistics, Queued, QueueSpec, TransmitQueue
from network_emulator.statistics import FlowStatistics, flow_entries

CONSOLES = (names.OPERATOR_CONSOLE, names.WEB_CONSOLE)
DEFAULT_SENDERS: dict[str, tuple[str, ...]] = {
    topics.ODOM: (names.PLANT,), topics.JOINT_STATES: (names.PLANT,), topics.ARM_STATUS: (names.ARM_CONTROLLER,),
    topics.BASE_STATUS_NAME: (names.VELOCITY_CONTROLLER,), topics.CMD_VEL: (names.POSITION_CONTROLLER,),
    topics.ESTOP: CONSOLES, topics.ARM_TORQUE_CMD: (names.ARM_CONTROLLER,), topics.ARM_GOAL: CONSOLES,
    topics.ARM_JOG: CONSOLES, topics.BUCKET_WRENCH: (names.PLANT,), topics.CAMERA_IMAGE: (names.CAMERA,),
    topics.CAMERA_INFO: (names.CAMERA,), topics.MISSION_NAME: CONSOLES, topics.CAMERA_FEEDBACK: (names.CAMERA_RECEIVER,),
}
"""Who may send on each flow by default (node names); flows not listed admit any sender."""
DEFAULT_RATE_LIMITS_HZ: dict[str, float] = {
    topics.ODOM: 200.0, topics.JOINT_STATES: 1000.0, topics.ARM_STATUS: 50.0, topics.BASE_STATUS_NAME: 50.0,
    topics.CMD_VEL: 200.0, topics.ESTOP: 50.0, topics.ARM_TORQUE_CMD: 1000.0, topics.ARM_GOAL: 20.0,
    topics.ARM_JOG: 100.0, topics.BUCKET_WRENCH: 200.0, topics.CAMERA_IMAGE: 100.0, topics.CAMERA_INFO: 100.0,
    topics.MISSION_NAME: 20.0, topics.CAMERA_FEEDBACK: 40.0,
}
"""Packets per second a flow may carry by default: ten times the stack's own rate, at least 20/s."""
URGENT: dict[str, Callable[[Any], bool]] = {topics.ESTOP: lambda engage: engage is True}
"""Packets never held or refused for their sender, and policed apart from the rest of their flow:
an e-stop engage. As at the machine, anyone may stop it, and a flood of releases cannot use up the
engages' share of the rate (a flood of engages is cut at the same rate: one engage latches)."""


def is_urgent(flow: str, value: Any) -> bool:
    """Whether the decoded ``value`` on ``flow`` bypasses the rate limit (see :data:`URGENT`)."""
    test = URGENT.get(flow)
    return test is not None and test(value)


class _Fragmented:
    """A packet larger than the channel's frames: its fragments' sizes [bytes], how many have gone,
    the latest arrival, whether one was lost; delivered once all have arrived."""

    __slots__ = ("pieces", "sent", "arrival_s", "lost", "deliver")

    def __init__(self, size_bytes: int, fragment_bytes: int, deliver: Callable[[float], None]) -> None:
        n = -(-size_bytes // fragment_bytes)
        self.pieces = [fragment_bytes] * (n - 1) + [size_bytes - fragment_bytes * (n - 1)]
        self.sent = 0
        self.arrival_s = -math.inf
        self.lost = False
        self.deliver = deliver


class Link:
    """One direction (``uplink``: machine to remote, ``downlink``: remote to machine).

    A channel whose frames carry at most ``fragment_bytes`` (the MANET model's MTU) gets a larger
    packet as fragments, one at a time from the packet's place in its class's queue, so that a
    packet of a higher class goes between two fragments of a video frame, as 802.11e's queues
    take IP fragments; the packet is delivered when its last fragment arrives, lost with any.
    """

    def __init__(self, direction: str, channel: ChannelModel, flows: Sequence[str], *,
                 rate_limits_hz: Mapping[str, float] | None = None,
                 senders: Mapping[str, Sequence[str]] | None = None, queue: QueueSpec = QueueSpec()) -> None:
        self.direction = direction
        self.channel = channel
        self.flows = {flow: FlowStatistics() for flow in flows}
        self.queue = TransmitQueue(queue)
        self._classes = {flow: queue.class_of(flow) for flow in flows}
        self._free_s = -math.inf            # when the channel may take the next packet
        self._fragment_bytes: int = getattr(channel, "fragment_bytes", 0)
        limits = DEFAULT_RATE_LIMITS_HZ | dict(rate_limits_hz or {})
        self._buckets = {f: TokenBucket(limits[f], max(5.0, limits[f] / 2.0)) for f in flows if limits.get(f, 0.0) > 0}
        self._urgent_buckets = {f: TokenBucket(limits[f], max(5.0, limits[f] / 2.0)) for f in self._buckets if f in URGENT}
        allowed = DEFAULT_SENDERS | {f: tuple(v) for f, v in (senders or {}).items()}
        self.senders = {f: Authority.of(allowed[f]) for f in flows if f in allowed and allowed[f]}

    def admit(self, now_ns: int, flow: str, source: Source, urgent: bool = False) -> tuple[str, str] | None:
        """None if a packet on ``flow`` may enter the channel, else (``policed`` or ``unauthorized``,
        why); counted either way: :meth:`police`, then :meth:`authorize`."""
        return self.police(now_ns, flow, urgent) or self.authorize(flow, source, urgent)

    def police(self, now_ns: int, flow: str, urgent: bool = False) -> tuple[str, str] | None:
        """The rate limit, checked first since it costs nothing: an ``urgent`` packet
        (:func:`is_urgent`) has an allowance of its own."""
        bucket = (self._urgent_buckets if urgent else self._buckets).get(flow)
        if bucket is not None and not bucket.take(now_ns):
            self.flows[flow].on_policed()
            return "policed", f"more than {bucket.rate_hz:g} packets/s on {flow}"
        return None

    def needs_sender(self, flow: str, urgent: bool = False) -> bool:
        """Whether :meth:`authorize` asks ``source`` who sent a packet on ``flow``."""
        return not urgent and flow in self.senders

    def authorize(self, flow: str, source: Source, urgent: bool = False) -> tuple[str, str] | None:
        """The sender check (none for an ``urgent`` packet)."""
        authority = self.senders.get(flow) if self.needs_sender(flow, urgent) else None
        reason = authority.refusal(source) if authority is not None else None
        if reason is not None:
            self.flows[flow].on_refused()
            return "unauthorized", reason
        return None

    def submit(self, now_s: float, flow: str, size_bytes: int, deliver: Callable[[float], None]) -> None:
        """Hand one admitted packet to the transmitter at ``now_s`` [s]: carried at once when nothing
        waits and the channel is free, else queued in its class (and carried by :meth:`serve`);
        ``deliver(arrival_s)`` for every copy the channel delivers. A channel co-simulated in ns-3
        queues the packet itself, in its access category, and counts the loss when it gives up."""
        stats = self.flows[flow]
        stats.on_sent(size_bytes)
        if isinstance(self.channel, EngineChannel):
            self.channel.submit(now_s, size_bytes, deliver, stats.on_dropped, self._classes[flow])
            return
        self.serve(now_s)
        item: tuple[int, Callable[[float], None]] | _Fragmented = (size_bytes, deliver)
        if 0 < self._fragment_bytes < size_bytes:
            item = _Fragmented(size_bytes, self._fragment_bytes, deliver)
        if not len(self.queue) and self._free_s <= now_s:
            cls = self.queue.stats[self._classes[flow]]
            cls.queued += 1
            cls.on_waited(0.0)
            if isinstance(item, _Fragmented):
                self._carry_fragment(Queued(flow, self._classes[flow], now_s, item), now_s)
            else:
                self._carry(flow, now_s, size_bytes, deliver)
            return
        self._push(now_s, flow, item)

    def _push(self, now_s: float, flow: str, item: Any) -> None:
        dropped = self.queue.push(now_s, flow, item)
        if dropped is not None:
            self.flows[dropped.flow].on_dropped()

    def set_queue(self, spec: QueueSpec) -> None:
        """Queue by ``spec`` from now on; the packets waiting move to their new queues, in order."""
        waiting = sorted(self.queue.entries(), key=lambda e: e.since_s)
        stats = self.queue.stats
        self.queue = TransmitQueue(spec)
        self.queue.stats = stats
        self._classes = {flow: spec.class_of(flow) for flow in self.flows}
        for queued in waiting:
            self._push(queued.since_s, queued.flow, queued.item)

    def next_start_s(self) -> float | None:
        """When the transmitter next takes a queued packet (None: nothing waits)."""
        return self.queue.next_start_s(self._free_s)

    def serve(self, now_s: float) -> None:
        """Carry every queued packet whose turn comes by ``now_s`` [s], in its turn."""
        while True:
            start = self.queue.next_start_s(self._free_s)
            if start is None or start > now_s:
                return
            popped = self.queue.pop(self._free_s)
            assert popped is not None
            entry, start = popped
            if isinstance(entry.item, _Fragmented):
                self._carry_fragment(entry, start)
            else:
                self._carry(entry.flow, start, *entry.item)

    def _carry_fragment(self, entry: Queued, start_s: float) -> None:
        """The next fragment of a fragmented packet; the packet back at its queue's head if more remain."""
        packet: _Fragmented = entry.item
        copies = deliveries(self.channel, start_s, packet.pieces[packet.sent])
        self._free_s = self.channel.free_after(start_s)
        packet.sent += 1
        if copies:
            packet.arrival_s = max(packet.arrival_s, copies[0])
        else:
            packet.lost = True
        if packet.sent < len(packet.pieces):
            self.queue.resume(entry)
        elif packet.lost:
            self.flows[entry.flow].on_dropped()
        else:
            packet.deliver(packet.arrival_s)

    def _carry(self, flow: str, start_s: float, size_bytes: int, deliver: Callable[[float], None]) -> None:
        copies = deliveries(self.channel, start_s, size_bytes)
        self._free_s = self.channel.free_after(start_s)
        stats = self.flows[flow]
        if not copies:
            stats.on_dropped()
        for _ in copies[1:]:
            stats.on_duplicated()
        for arrival_s in copies:
            deliver(arrival_s)

    def _base_follower(self) -> ManetChannel | EngineChannel | None:
        """The channel, if it is a radio network whose machine node follows the simulated base."""
        channel = self.channel
        return channel if isinstance(channel, (ManetChannel, EngineChannel)) and channel.follows_base else None

    def carries_machine_position(self, flow: str) -> bool:
        """Whether a packet on ``flow`` tells where the machine's radio node is: the odometry, over
        a radio network with ``machine_follows_base`` (the caller then :meth:`place_machine` s)."""
        return flow == topics.ODOM and self._base_follower() is not None

    def place_machine(self, now_s: float, x_m: float, y_m: float) -> None:
        """Put the machine's radio node where the simulated base is at ``now_s`` [s] (odometry
        position [m]); a position that is not finite is ignored: the node stays where it was."""
        channel = self._base_follower()
        if channel is not None and math.isfinite(x_m) and math.isfinite(y_m):
            channel.place_machine(now_s, x_m, y_m)

    def delivered(self, flow: str, delay_s: float, late_s: float | None = None) -> None:
        """A copy of a packet left the link ``delay_s`` after it entered (``late_s`` after it was due)."""
        stats = self.flows[flow]
        stats.on_delivered(delay_s)
        if late_s is not None:
            stats.on_released_late(late_s)

    def entries(self) -> list[Entry]:
        """Status lines, one per flow and one per traffic class, for /network/statistics."""
        return link_entries(self.direction, self.queue.spec.scheduling, *self.statistics())

    def statistics(self) -> tuple[dict[str, FlowStatistics], dict[str, ClassStatistics]]:
        """A copy of every flow's and every class's statistics, for :func:`link_entries` away from a lock."""
        return ({flow: stats.copy() for flow, stats in self.flows.items()},
                {name: stats.copy() for name, stats in self.queue.stats.items()})


def link_entries(direction: str, scheduling: str, flows: Mapping[str, FlowStatistics],
                 classes: Mapping[str, ClassStatistics]) -> list[Entry]:
    """Status lines of one direction: each flow's, then each traffic class's queue."""
    return flow_entries(direction, flows) + [entry(f"class {direction} {name}", OK, scheduling, stats.summary())
                                             for name, stats in classes.items() if stats.queued or stats.dropped]
