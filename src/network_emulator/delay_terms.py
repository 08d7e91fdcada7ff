"""Where a packet's one-way delay goes: the delay of each delivered packet split into terms from
its events at the nodes' MACs and PHYs, for the fast MANET model and the ns-3 engine alike.

An event is (kind, node, t [s], peer): the packet handed to ``node``'s MAC (``EVENT_QUEUED``), a
transmission attempt of it beginning at ``node`` towards ``peer`` (``EVENT_ATTEMPT``), its
reception by ``node``'s MAC (``EVENT_RECEIVED``) or its drop by the MAC (``EVENT_DROPPED``). The
time from the send to the first reception at the destination is cut at every event, and each
piece is named by the events at its two ends:

* ``route``: sent, waiting for a route (DSR's send buffer during route discovery) until first
  handed to a MAC;
* ``queue``: handed to a MAC, waiting while that node transmits frames that were ahead of it
  (the flows' own packets, DSR's control packets, another's retries): up to the end of the last
  frame the node began in the meantime;
* ``access``: the rest of the wait for the first attempt (DIFS, back-off, deferring to other
  nodes' transmissions);
* ``retry``: from one attempt to the next at the same node (the failed frame, the ACK timeout,
  the back-off, deferring meanwhile);
* ``air``: from the attempt that got through to its reception (the frame's air time);
* ``relay``: received by a relay until handed to its MAC again;
* ``maintenance``: anything after the MAC gave up or dropped it (DSR's re-sends of the hop).

The terms add up to the MAC-to-MAC delay; ``hops`` counts the receptions on the way. A packet
that never reaches the destination is counted by where it was last (:data:`LOSSES`): never handed
to a MAC (no route, or dropped above the MAC), given up at the source's MAC, or at a relay's; one
that reaches it later than ``lost_after_s`` (3 s) is lost as the traces' figures count it, "too
late" (e.g. held in DSR's send buffer through a long outage).

:func:`shared_air` asks a different question of ns-3's events: how often an attempt shares the air
with another frame, and what that costs its reception against the fading-only rule the fast model
applies to every attempt (whose medium never carries two frames at once).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import gammaincc

from network_emulator.manet import CONTROLLER, MACHINE, ManetNetwork, ManetParams
from network_emulator.manet_core import (
    ACK_BYTES,
    ADDRESS_BYTES,
    DSR_FIXED_BYTES,
    EVENT_ATTEMPT,
    EVENT_DROPPED,
    EVENT_QUEUED,
    EVENT_RECEIVED,
    IP_UDP_BYTES,
    LLC_BYTES,
    MAC_BYTES,
    PLCP_S,
)

EVENT_DECODED = 5
"""The ns-3 engine's event for a PHY that decoded a reference packet's frame (at any node)."""
OVERLAPS = ("nothing else", "another node's frame", "the addressee's own frame")
"""What else is on the air while an attempt's frame is (:func:`shared_air`)."""
OTHER_FRAMES = ("the same round trip's", "another packet's", "an ACK", "DSR's own")
"""Whose the other frame is: a frame of the same state packet or of its answer (a relay forwarding
it, the controller answering it, while a sender still retries), of another reference packet, an
ACK, or a route request, reply or error."""
TERMS = ("route", "queue", "access", "retry", "air", "relay", "maintenance")
LOSSES = ("never at a MAC", "at the source", "at a relay", "too late")
EVENT_OTHER_FRAME = 4
"""The ns-3 engine's event for a frame that is not a reference packet (route discovery, DSR's
own packets, ACKs): see :class:`network_emulator.ns3_engine.Ns3Run`; its PHY's decodes, drops and
their reasons are kinds 5-7, which the terms leave out."""

Event = tuple[int, int, float, int]
"""(kind, node, t [s], peer)."""


@dataclass(frozen=True)
class PacketTerms:
    """One delivered packet: its one-way delay [s] (send to reception at the destination's MAC),
    the terms (:data:`TERMS`, seconds each) and the hops it took."""

    delay_s: float
    terms: tuple[float, ...]
    hops: int


class Airtime:
    """Every node's transmissions as (start, end) [s], sorted: what a queued frame waits behind."""

    def __init__(self, frames: Iterable[tuple[int, float, float]]) -> None:
        by_node: dict[int, list[tuple[float, float]]] = {}
        for node, start, end in frames:
            by_node.setdefault(node, []).append((start, end))
        self._frames = {n: np.asarray(sorted(v)) for n, v in by_node.items()}

    def busy_until(self, node: int, after_s: float, before_s: float, own: frozenset[float] = frozenset()) -> float:
        """The end of the last frame ``node`` began in (``after_s``, ``before_s``), not counting
        those that began at the times ``own`` (a packet's own attempts), or ``after_s``."""
        frames = self._frames.get(node)
        if frames is None:
            return after_s
        first, last = np.searchsorted(frames[:, 0], after_s, "right"), np.searchsorted(frames[:, 0], before_s, "left")
        end = after_s
        for start, stop in frames[first:last]:
            if float(start) not in own:
                end = max(end, float(stop))
        return end


def frame_airtime_s(size_bytes: int, rate_bps: float) -> float:
    """Air time of an 802.11b frame of ``size_bytes`` (MAC header and FCS included) [s]."""
    return PLCP_S + size_bytes * 8 / rate_bps


def reference_frame_bytes(payload_bytes: int = 98, hops: int = 2) -> int:
    """A reference packet's data frame as the MAC sends it: payload, UDP/IP, DSR's source route,
    LLC, MAC header and FCS [bytes]."""
    return payload_bytes + IP_UDP_BYTES + DSR_FIXED_BYTES + ADDRESS_BYTES * (hops + 1) + LLC_BYTES + MAC_BYTES


def where_lost(events: Sequence[Event], source: int, destination: int) -> int | None:
    """Where a packet with ``events`` was lost, as an index into :data:`LOSSES`; None if it arrived."""
    if any(e[0] == EVENT_RECEIVED and e[1] == destination for e in events):
        return None
    if not any(e[0] == EVENT_QUEUED for e in events):
        return 0
    return 2 if any(e[0] == EVENT_RECEIVED and e[1] != source for e in events) else 1


def packet_terms(sent_s: float, events: Sequence[Event], destination: int, airtime: Airtime) -> PacketTerms | None:
    """The terms of one packet sent at ``sent_s`` with ``events`` (time order); None when no MAC
    delivered it to ``destination``."""
    chain: list[Event] = []
    for event in events:
        chain.append(event)
        if event[0] == EVENT_RECEIVED and event[1] == destination:
            break
    else:
        return None
    terms = dict.fromkeys(TERMS, 0.0)
    own = frozenset(e[2] for e in chain if e[0] == EVENT_ATTEMPT)
    given_up = False
    previous: Event = (-1, -1, sent_s, -1)
    for event in chain:
        kind, node, t = event[0], event[1], event[2]
        span = max(0.0, t - previous[2])
        before = previous[0]
        if kind == EVENT_DROPPED or before == EVENT_DROPPED:
            given_up = True
        if given_up and kind != EVENT_RECEIVED:
            terms["maintenance"] += span
        elif before == -1:
            terms["route"] += span
        elif before == EVENT_QUEUED and kind == EVENT_ATTEMPT:
            ahead = min(t, airtime.busy_until(node, previous[2], t, own)) - previous[2]
            terms["queue"] += ahead
            terms["access"] += span - ahead
        elif before == EVENT_ATTEMPT and kind == EVENT_ATTEMPT:
            terms["retry"] += span
        elif before == EVENT_ATTEMPT and kind == EVENT_RECEIVED:
            terms["air"] += span
        elif before == EVENT_RECEIVED and kind == EVENT_QUEUED:
            terms["relay"] += span
        elif before == EVENT_ATTEMPT and kind == EVENT_QUEUED:     # the MAC gave up; DSR sends it again
            given_up = True
            terms["maintenance"] += span
        else:                                                    # e.g. a retry after the ACK was lost
            terms["retry"] += span
        if kind == EVENT_RECEIVED:
            given_up = False
        previous = event
    hops = sum(1 for e in chain if e[0] == EVENT_RECEIVED)
    return PacketTerms(chain[-1][2] - sent_s, tuple(terms[name] for name in TERMS), hops)


@dataclass(frozen=True)
class Breakdown:
    """One run's state packets: the terms of those delivered, and where the others were lost
    (a count per :data:`LOSSES`)."""

    delivered: list[PacketTerms]
    lost: list[int]


@dataclass(frozen=True)
class TermFigures:
    """Pooled terms of delivered packets: the one-way delay's median and p95 [ms], each term's
    mean over all packets and over the slowest 5 % [ms], the hops' mean, the packets; the lost
    packets' share [%] by where they were lost (:data:`LOSSES`), of all sent."""

    packets: int
    delay_ms: tuple[float, float]
    mean_ms: tuple[float, ...]
    tail_ms: tuple[float, ...]
    hops: float
    lost_pct: tuple[float, ...]


def term_figures(runs: Sequence[Breakdown]) -> TermFigures:
    packets = [p for run in runs for p in run.delivered]
    lost = [sum(run.lost[k] for run in runs) for k in range(len(LOSSES))]
    sent = len(packets) + sum(lost)
    lost_pct = tuple(100.0 * n / sent if sent else math.nan for n in lost)
    if not packets:
        nan = (math.nan,) * len(TERMS)
        return TermFigures(0, (math.nan, math.nan), nan, nan, math.nan, lost_pct)
    delays = np.asarray([p.delay_s for p in packets]) * 1e3
    terms = np.asarray([p.terms for p in packets]) * 1e3
    p95 = float(np.percentile(delays, 95))
    tail = terms[delays >= p95]
    return TermFigures(len(packets), (float(np.median(delays)), p95), tuple(terms.mean(axis=0).tolist()),
                       tuple(tail.mean(axis=0).tolist()), float(np.mean([p.hops for p in packets])), lost_pct)


def _breakdown(sends: Sequence[tuple[float, Sequence[Event]]], airtime: Airtime, lost_after_s: float) -> Breakdown:
    delivered, lost = [], [0] * len(LOSSES)
    for sent, events in sends:
        terms = packet_terms(sent, events, CONTROLLER, airtime)
        if terms is not None and terms.delay_s > lost_after_s:
            lost[LOSSES.index("too late")] += 1
        elif terms is not None:
            delivered.append(terms)
        else:
            lost[where_lost(events, MACHINE, CONTROLLER) or 0] += 1
    return Breakdown(delivered, lost)


def ns3_terms(events: Sequence[tuple[int, int, int, int, float, int]], sends: Sequence[float],
              data_rate_bps: float, payload_bytes: int = 98, lost_after_s: float = 3.0) -> Breakdown:
    """The state packets' breakdown in one ns-3 run (``Ns3Run.events`` and the state packets' send
    times, by sequence number)."""
    frames = []
    per_packet: dict[int, list[Event]] = {}
    reference_s = frame_airtime_s(reference_frame_bytes(payload_bytes), data_rate_bps)
    for seq, answer, kind, node, t, peer in events:
        if kind == EVENT_OTHER_FRAME:
            if answer != ACK_BYTES:          # an ACK is the exchange's own (as in the fast model), not a frame ahead
                rate = 1e6 if peer < 0 else data_rate_bps       # broadcasts at 1 Mbps
                frames.append((node, t, t + frame_airtime_s(answer, rate)))
            continue
        if kind > EVENT_DROPPED:             # the PHY's decodes and drops (overheard ones too): not the path
            continue
        if kind == EVENT_ATTEMPT:
            frames.append((node, t, t + reference_s))
        if answer == 0:
            per_packet.setdefault(seq, []).append((kind, node, t, peer))
    return _breakdown([(sent, per_packet.get(seq, [])) for seq, sent in enumerate(sends)], Airtime(frames),
                      lost_after_s)


def fast_terms(network: ManetNetwork, *, packets: int = 2400, period_s: float = 0.05, start_s: float = 1.0,
               size_bytes: int = 98) -> Breakdown:
    """The reference protocol through the fast model (as :func:`~network_emulator.traces.record_trace`)
    and the breakdown of its state packets."""
    network.keep_events()
    rate = network.params.data_rate_mbps * 1e6
    reference_s = frame_airtime_s(reference_frame_bytes(size_bytes), rate)
    state: list[tuple[float, list[Event]]] = []
    frames = []
    for seq in range(packets):
        sent = start_s + seq * period_s
        arrived = network.send(MACHINE, CONTROLLER, sent, size_bytes)
        events = sorted(network.last_events(), key=lambda e: e[2])
        state.append((sent, events))
        frames += [(n, t, t + reference_s) for k, n, t, _ in events if k == EVENT_ATTEMPT]
        if arrived is not None:
            network.send(CONTROLLER, MACHINE, arrived, size_bytes)
            frames += [(n, t, t + reference_s) for k, n, t, _ in network.last_events() if k == EVENT_ATTEMPT]
    return _breakdown(state, Airtime(frames), network.params.lost_after_s)


@dataclass(frozen=True)
class SharedAir:
    """ns-3's attempts of one hop length, by what else was on the air (:data:`OVERLAPS`): the
    attempts, how many the addressee decoded, how many the fading-only rule expects it to (the sum
    of each attempt's probability), and the attempts that met each kind of other frame
    (:data:`OTHER_FRAMES`; an attempt may meet several)."""

    attempts: tuple[int, ...]
    decoded: tuple[int, ...]
    expected: tuple[float, ...]
    met: tuple[int, ...]


def reception_probability(params: ManetParams, distance_m: float) -> float:
    """The chance that one frame over ``distance_m`` reaches its receiver's sensitivity under the
    model's radio (log-distance path loss, fading drawn per frame), alone on the air."""
    mean_dbm = params.tx_power_dbm - params.reference_loss_db - 10.0 * params.path_loss_exponent * math.log10(
        max(distance_m, 1.0))
    if params.fading == "none":
        return float(mean_dbm >= params.sensitivity_dbm)
    ratio = 10.0 ** ((params.sensitivity_dbm - mean_dbm) / 10.0)
    m = 1.0 if params.fading == "rayleigh" else params.nakagami_m
    return float(gammaincc(m, m * ratio))   # a gamma power gain of mean 1 (shape m) reaching the ratio


def shared_air(events: Sequence[tuple[int, int, int, int, float, int]],
               position: Callable[[int, float], tuple[float, float]], params: ManetParams,
               span_m: tuple[float, float] = (40.0, 90.0)) -> SharedAir:
    """ns-3's attempts (``Ns3Run.events``) of reference frames over hops ``span_m`` long [m] (at
    the attempt; ``position(node, t)`` [m]), each classed by the frames of other nodes on the air
    over its own (a reference frame as long as the route the nodes that sent it make; broadcasts
    at 1 Mbps) and counted as decoded when its addressee's PHY decoded that packet's frame as it
    ended."""
    rate = params.data_rate_mbps * 1e6
    senders: dict[tuple[int, int], set[int]] = {}
    for seq, answer, kind, node, _, _ in events:
        if kind == EVENT_ATTEMPT:
            senders.setdefault((seq, answer), set()).add(node)

    def airtime(seq: int, answer: int) -> float:   # its route as long as the nodes that sent it make it
        hops = len(senders[(seq, answer)])
        return frame_airtime_s(reference_frame_bytes(params.payload_bytes or 98, hops), rate)

    frames: list[tuple[float, float, int, int]] = []      # (start, end, node, OTHER_FRAMES index or -1 - seq)
    decodes: dict[tuple[int, int, int], list[float]] = {}
    for seq, answer, kind, node, t, peer in events:
        if kind == EVENT_ATTEMPT:
            frames.append((t, t + airtime(seq, answer), node, -1 - seq))
        elif kind == EVENT_OTHER_FRAME:
            frames.append((t, t + frame_airtime_s(answer, rate if peer >= 0 else 1e6), node, 2 if seq < 0 else 3))
        elif kind == EVENT_DECODED:
            decodes.setdefault((seq, answer, node), []).append(t)
    frames.sort()
    starts = [f[0] for f in frames]
    longest = max((f[1] - f[0] for f in frames), default=0.0)
    attempts, decoded, met = [0] * len(OVERLAPS), [0] * len(OVERLAPS), [0] * len(OTHER_FRAMES)
    expected = [0.0] * len(OVERLAPS)
    for seq, answer, kind, node, t, peer in events:
        if kind != EVENT_ATTEMPT:
            continue
        (xa, ya), (xb, yb) = position(node, t), position(peer, t)
        distance = math.hypot(xa - xb, ya - yb)
        if not span_m[0] <= distance < span_m[1]:
            continue
        end = t + airtime(seq, answer)
        others = [f for f in frames[bisect.bisect_left(starts, t - longest):bisect.bisect_left(starts, end)]
                  if f[2] != node and f[1] > t]
        overlap = 0 if not others else 2 if any(f[2] == peer for f in others) else 1
        attempts[overlap] += 1
        expected[overlap] += reception_probability(params, distance)
        decoded[overlap] += any(t < d <= end + 60e-6 for d in decodes.get((seq, answer, peer), ()))
        for k in {f[3] if f[3] >= 0 else 0 if -1 - f[3] == seq else 1 for f in others}:
            met[k] += 1
    return SharedAir(tuple(attempts), tuple(decoded), tuple(expected), tuple(met))
