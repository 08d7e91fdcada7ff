"""The network emulator's rule, once: both directions' links and what happens to every packet.

A packet published on a link topic's sending side (``/machine/odom`` on the uplink, ``/remote/...``
on the downlink) goes through, in this order: the flow's rate limit (:meth:`Relay.police`; a flood
costs nothing more), its sender's check (:meth:`Relay.forward`; an e-stop engage is exempt from
both), the machine's radio node placed where an odometry packet says the base is (over a radio
network that follows the base), its traffic class's queue at the direction's transmitter, and the
channel model, which decides every copy's arrival. The relay hands each arrival to the ``deliver``
callback it was built with; the runner releases the packet on the receiving side's topic then:
the emulator node from its release thread, the batch runner from its event queue. A runner calls
:meth:`Relay.serve` at :meth:`Relay.next_service_s`, when a queued packet's turn comes.

A packet is what the runner has of it: the serialized bytes (the node), the value (the batch
runner), or both; the relay decodes or encodes only when a rule needs it (the e-stop's value, the
odometry's position, the size for a channel that depends on it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from excavator_common import codec, topics
from excavator_common.guards import Source
from network_emulator.link import URGENT, Link, is_urgent

NS = 1_000_000_000


@dataclass(frozen=True)
class Route:
    """One flow of one link: the topic it is taken from and the one it is released on."""

    link: Link
    flow: str
    source: str
    destination: str


class Packet:
    """One message crossing the link: its bytes, its value, or both (each made from the other on
    first use), and when it entered [s, on the relay's clock]."""

    __slots__ = ("topic", "_data", "_value", "received_s")

    def __init__(self, topic: str, received_s: float, data: bytes | None = None, value: Any = None) -> None:
        self.topic = topic
        self.received_s = received_s
        self._data = data
        self._value = value

    @property
    def data(self) -> bytes:
        if self._data is None:
            self._data = codec.encode(self.topic, self._value)
        return self._data

    @property
    def value(self) -> Any:
        """The decoded value (raises :class:`~excavator_common.codec.MessageError` for bad bytes)."""
        if self._value is None:
            self._value = codec.decode(self.topic, self.data)
        return self._value


Deliver = Callable[[Route, Packet, float], None]
"""What the relay calls for every copy a channel delivers: (route, packet, arrival time [s])."""


class Relay:
    """Both links of the network and the routes of their flows; see the module's text."""

    def __init__(self, uplink: Link, downlink: Link, deliver: Deliver) -> None:
        self.links = (uplink, downlink)
        self.deliver = deliver
        self.routes: dict[str, Route] = {}
        for link in self.links:
            src, dst = (topics.machine, topics.remote) if link.direction == "uplink" else (topics.remote, topics.machine)
            for flow in link.flows:
                self.routes[src(flow)] = Route(link, flow, src(flow), dst(flow))

    def urgent(self, route: Route, packet: Packet) -> bool:
        """Whether the packet bypasses the rate limit and the sender check (an e-stop engage); a
        packet that cannot be decoded is not (its receiver refuses it)."""
        if route.flow not in URGENT:
            return False
        try:
            return is_urgent(route.flow, packet.value)
        except codec.MessageError:
            return False

    def police(self, now_ns: int, route: Route, urgent: bool) -> tuple[str, str] | None:
        """The flow's rate limit, first since it costs nothing: None, or (``policed``, why)."""
        return route.link.police(now_ns, route.flow, urgent)

    def needs_sender(self, route: Route, urgent: bool) -> bool:
        """Whether :meth:`forward` asks who sent the packet (a runner may hold it until the graph can say)."""
        return route.link.needs_sender(route.flow, urgent)

    def forward(self, now_s: float, route: Route, packet: Packet, source: Source,
                urgent: bool = False) -> tuple[str, str] | None:
        """The sender's check, then into the network: None, or (``unauthorized``, why)."""
        link = route.link
        refused = link.authorize(route.flow, source, urgent)
        if refused is not None:
            return refused
        if link.carries_machine_position(route.flow):
            try:
                pose = packet.value
            except codec.MessageError:
                pose = None                   # its receiver refuses it; the radio node stays where it was
            if pose is not None:
                link.place_machine(now_s, pose.x, pose.y)
        size = len(packet.data) if link.channel.needs_size else 0
        link.submit(now_s, route.flow, size, lambda arrival_s: self.deliver(route, packet, arrival_s))
        return None

    def admit(self, now_ns: int, route: Route, packet: Packet, source: Source) -> tuple[str, str] | None:
        """:meth:`police` and :meth:`forward` at once (a runner that knows every sender: the batch runner)."""
        urgent = self.urgent(route, packet)
        return self.police(now_ns, route, urgent) or self.forward(now_ns / NS, route, packet, source, urgent)

    def next_service_s(self) -> float | None:
        """When a queued packet's turn comes next, on either link (None: nothing waits)."""
        starts = [s for s in (link.next_start_s() for link in self.links) if s is not None]
        return min(starts) if starts else None

    def serve(self, now_s: float) -> None:
        """Carry every queued packet whose turn has come by ``now_s`` [s]."""
        for link in self.links:
            link.serve(now_s)

    def delivered(self, route: Route, delay_s: float, late_s: float | None = None) -> None:
        """A copy left the network ``delay_s`` after it entered (released ``late_s`` after it was due)."""
        route.link.delivered(route.flow, delay_s, late_s)
