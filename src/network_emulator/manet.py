"""An 802.11b ad hoc network with DSR routing: a per-packet model of the paper's wireless link.

The paper's co-simulation (its Table 3) carries the state and control packets over a mobile ad
hoc network: 13 nodes with random way-point mobility in 174 m x 174 m, IEEE 802.11b DSSS with
CSMA/CA, 15 dBm transmit power, -82 dBm receive sensitivity, DSR source routing and UDP. This
module computes, for every packet, when it arrives or that it is lost, from a discrete-event
model of that network:

* **Radio.** Log-distance path loss ``PL(d) = PL0 + 10 n log10(d)`` (n = 3, PL0 = 40.05 dB at
  1 m: about 79 m range at 15 dBm / -82 dBm), optionally Rayleigh or Nakagami-m fading drawn
  for every frame and receiver. A frame is received when its power reaches the sensitivity; at
  that power the SNR is 11.6 dB over the thermal floor, where the DSSS/CCK error rate of a
  short frame is negligible, so the threshold alone decides.
* **802.11b DCF per hop.** Long PLCP preamble and header (192 us), DIFS (50 us) before access,
  SIFS (10 us) and an ACK at the data rate, an ACK timeout, random back-off from a contention
  window that doubles from 31 to 1023 slots of 20 us after every failed attempt, and a retry
  limit (7 attempts). The first attempt goes a DIFS after the medium is idle without a back-off
  draw, as the reference simulator does (its per-hop floors are exactly DIFS + preamble + frame).
  One shared medium: every exchange reserves the air time of data, SIFS and ACK, so the state and
  control flows (and relays forwarding them) defer to each other; the reply to a state packet
  waits for the ACK the controller's radio is still sending.
* **DSR.** Source routes from route discovery: a route request flooded at the broadcast rate (each
  node rebroadcasts once after a random jitter), answered by the destination for the first copy
  that reaches it (later copies are duplicates, as in ns-3's DSR) with a route reply unicast back
  along the reversed path; a non-propagating request to the neighbours first. As ns-3's default
  link cache, every node keeps the links of the routes it learned (the source from the replies,
  the destination from the requests) and routes over the fewest-hop path of the links it knows. A
  packet without a route waits in the send buffer while discovery retries (request period doubling
  up to a maximum). Discovery is one schedule per destination, which every packet without a route
  joins; its retries carry the first request's id, so the nodes that forwarded that one drop them
  as duplicates, and after ``request_retries`` requests it ends and the next packet starts a new
  one. Route maintenance: when the MAC gives up on a hop (no ACK after the retry limit), the hop
  is retried after the maintenance timeout up to the maintenance retry count; then the link is
  declared broken, a route error removes it from the source's link cache, and a packet that never
  got across is dropped (as the reference simulator's losses in bursts of about five packets per
  break show; relays do not salvage). A frame that waits longer than ``mac_queue_max_delay_s`` for
  the medium is dropped from the MAC queue.
* **Mobility.** Random way-point (uniform start and destinations in the area, uniform speed,
  a pause at the start and after every leg, as ns-3's model), seeded per node so positions do
  not depend on the traffic; the ``fixed`` scenario keeps the machine
  (node 0) and the controller (node 1) standing ``fixed_distance_m`` apart while relays move.
  With ``machine_follows_base`` the machine's node stands where the simulated base is instead
  (:meth:`ManetChannel.place_machine`, from its odometry; :class:`BaseFollower`).

Packets delivered later than ``lost_after_s`` count as lost, as in the reference figures.

Where the model departs from the packet-level reference: route request floods do not occupy the
medium or collide with each other; there are no collisions or interference between data frames
(a transmission defers to every exchange already scheduled); relays never salvage. On the
reference runs' own node movements (tests/test_manet.py) the per-hop floors, the one-hop figures
and the no-fading medians, p95 and loss agree, and the round-trip loss with fading is within a
factor of two at 1, 5.5 and 11 Mbps (2 Mbps: 49 % against 9.9 %); with fading its p95 is shorter
and its losses come in long outages where the reference also loses single packets
(bench/manet_calibration.py and the README say why as far as measured).
"""

from __future__ import annotations

import bisect
import heapq
import json
import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from network_emulator.channels import ChannelConfigError

SLOT_S = 20e-6
SIFS_S = 10e-6
DIFS_S = SIFS_S + 2 * SLOT_S
PLCP_S = 192e-6            # long preamble (144 bits) and PLCP header (48 bits) at 1 Mbps
ACK_BYTES = 14
MAC_BYTES = 24 + 4         # MAC header and FCS
LLC_BYTES = 8
IP_UDP_BYTES = 20 + 8
DSR_FIXED_BYTES = 4 + 8    # DSR fixed header and the source-route option without addresses
DSR_REQUEST_BYTES = 4 + 8  # DSR fixed header and the route request/reply option without addresses
ADDRESS_BYTES = 4
SPEED_OF_LIGHT_MPS = 299_792_458.0
DATA_RATES_MBPS = (1.0, 2.0, 5.5, 11.0)
_FADING = ("none", "rayleigh", "nakagami")
_SCENARIOS = ("mobile", "fixed")
MACHINE, CONTROLLER = 0, 1


@dataclass(frozen=True)
class ManetParams:
    """The network's parameters; defaults are the paper's scenario (Table 3) at 11 Mbps.

    Times in seconds, powers in dBm, distances in metres. ``payload_bytes`` > 0 sends every
    packet with that UDP payload (the paper's 98 bytes); 0 uses each message's own size.
    ``ack_rate_mbps`` 0 sends ACKs at the data rate (802.11b's control-response rule with all
    four rates in the basic set). DSR timers are ns-3's defaults. ``machine_follows_base``: the
    machine's node (0) stands where the simulated base is, its odometry's origin being the
    ``fixed`` scenario's machine end or the area's centre, instead of moving by itself.
    """

    data_rate_mbps: float = 11.0
    scenario: str = "mobile"
    fixed_distance_m: float = 30.0
    nodes: int = 13
    area_m: float = 174.0
    speed_min_mps: float = 0.5
    speed_max_mps: float = 2.0
    pause_s: float = 1.0
    tx_power_dbm: float = 15.0
    sensitivity_dbm: float = -82.0
    path_loss_exponent: float = 3.0
    reference_loss_db: float = 40.05
    fading: str = "none"
    nakagami_m: float = 1.0
    ack_rate_mbps: float = 0.0
    broadcast_rate_mbps: float = 1.0
    retry_limit: int = 7
    cw_min: int = 31
    cw_max: int = 1023
    machine_follows_base: bool = False
    payload_bytes: int = 98
    broadcast_jitter_s: float = 0.01
    nonprop_request_timeout_s: float = 0.03
    request_period_s: float = 0.5
    max_request_period_s: float = 10.0
    request_retries: int = 16
    maintenance_timeout_s: float = 0.1
    maintenance_retries: int = 2
    mac_queue_max_delay_s: float = 0.5
    send_buffer_timeout_s: float = 30.0
    lost_after_s: float = 3.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name, choices in (("data_rate_mbps", DATA_RATES_MBPS), ("ack_rate_mbps", (0.0, *DATA_RATES_MBPS)),
                              ("broadcast_rate_mbps", DATA_RATES_MBPS), ("scenario", _SCENARIOS),
                              ("fading", _FADING)):
            if getattr(self, name) not in choices:
                raise ChannelConfigError(f"manet {name} must be one of {list(choices)}, got {getattr(self, name)!r}"
                                         + (" (0 = the data rate)" if name == "ack_rate_mbps" else ""))
        if self.nodes < 2:
            raise ChannelConfigError(f"manet nodes must be >= 2 (machine and controller), got {self.nodes!r}")
        positive = ("area_m", "speed_min_mps", "speed_max_mps", "path_loss_exponent", "nakagami_m",
                    "request_period_s", "max_request_period_s", "lost_after_s", "send_buffer_timeout_s")
        non_negative = ("fixed_distance_m", "pause_s", "broadcast_jitter_s", "nonprop_request_timeout_s",
                        "maintenance_timeout_s", "mac_queue_max_delay_s")
        for name in positive + non_negative:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)) or value < 0.0 or \
                    (name in positive and value == 0.0):
                bound = "> 0" if name in positive else ">= 0"
                raise ChannelConfigError(f"manet {name} must be finite and {bound}, got {value!r}")
        if self.speed_min_mps > self.speed_max_mps:
            raise ChannelConfigError(f"manet speed_min_mps {self.speed_min_mps} exceeds speed_max_mps "
                                     f"{self.speed_max_mps}")
        if not isinstance(self.machine_follows_base, bool):
            raise ChannelConfigError(f"manet machine_follows_base must be true or false, got "
                                     f"{self.machine_follows_base!r}")
        if self.fixed_distance_m > self.area_m:
            raise ChannelConfigError(f"manet fixed_distance_m {self.fixed_distance_m} does not fit the area "
                                     f"{self.area_m} m")
        if self.retry_limit < 1 or self.request_retries < 1 or self.maintenance_retries < 0 or self.payload_bytes < 0:
            raise ChannelConfigError("manet retry_limit and request_retries must be >= 1, maintenance_retries and "
                                     "payload_bytes >= 0")
        if not (1 <= self.cw_min <= self.cw_max):
            raise ChannelConfigError(f"manet needs 1 <= cw_min <= cw_max, got {self.cw_min}, {self.cw_max}")

    @property
    def range_m(self) -> float:
        """Distance at which the mean received power equals the sensitivity [m]."""
        budget = self.tx_power_dbm - self.sensitivity_dbm - self.reference_loss_db
        return float(10.0 ** (budget / (10.0 * self.path_loss_exponent)))


def paper_scenario(data_rate_mbps: float = 11.0, *, fading: str = "rayleigh", scenario: str = "mobile",
                   seed: int = 0) -> ManetParams:
    """The paper's network (Table 3) at one of 802.11b's data rates."""
    return ManetParams(data_rate_mbps=data_rate_mbps, fading=fading, scenario=scenario, seed=seed)


class RandomWaypoint:
    """Random way-point mobility of one node: move to a uniform destination at a uniform speed,
    pause, repeat. Legs are generated lazily; :meth:`position` is valid for any ``t >= 0``."""

    def __init__(self, params: ManetParams, rng: random.Random, start: tuple[float, float] | None = None) -> None:
        self._p = params
        self._rng = rng
        x0 = start if start is not None else (rng.uniform(0, params.area_m), rng.uniform(0, params.area_m))
        # As ns-3's RandomWaypointMobilityModel, a node pauses at its initial position first.
        self._ends = [params.pause_s]      # leg end times; leg i runs from _ends[i-1] (or 0)
        self._legs: list[tuple[float, float, float, float, float]] = [(0.0, *x0, *x0)]  # (t0, x0, y0, x1, y1)
        self._static = start is not None
        self._leg = 0                      # the leg of the last query (most queries fall in it)
        self._last: tuple[float, tuple[float, float]] = (-1.0, x0)   # (t, position) of the last query

    def _extend(self) -> None:
        t0, _, _, x, y = self._legs[-1]
        t = self._ends[-1]
        if len(self._legs) % 2 == 0:       # a pause
            self._legs.append((t, x, y, x, y))
            self._ends.append(t + self._p.pause_s)
            return
        area = self._p.area_m
        nx, ny = self._rng.uniform(0, area), self._rng.uniform(0, area)
        speed = self._rng.uniform(self._p.speed_min_mps, self._p.speed_max_mps)
        self._legs.append((t, x, y, nx, ny))
        self._ends.append(t + max(math.hypot(nx - x, ny - y) / speed, 1e-9))

    def position(self, t: float) -> tuple[float, float]:
        last_t, last = self._last
        if self._static or t == last_t:
            return last
        ends = self._ends
        while ends[-1] < t:
            self._extend()
        i = self._leg
        if not (ends[i] >= t and (i == 0 or ends[i - 1] < t)):    # the leg bisect_left would find
            i = self._leg = bisect.bisect_left(ends, t)
        t0, x0, y0, x1, y1 = self._legs[i]
        span = ends[i] - t0
        f = 0.0 if span <= 0.0 else min(max((t - t0) / span, 0.0), 1.0)
        position = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
        self._last = (t, position)
        return position


Course = Sequence[tuple[float, float, float, float, float]]
Movements = Sequence[Course]


class Track:
    """A node moving as recorded: (t, x, y, vx, vy) at the start and at every course change
    [s, m, m/s], in time order; between two changes the node moves in a straight line (the
    course changes of ns-3's mobility models, ``ns3_engine.simulate_movements``)."""

    def __init__(self, course: Course) -> None:
        if not course or course[0][0] > 0.0 or any(b[0] < a[0] for a, b in zip(course, course[1:])):
            raise ChannelConfigError("manet movements: every node needs a course starting at t <= 0 in time order")
        self._times = [change[0] for change in course]
        self._course = list(course)

    def position(self, t: float) -> tuple[float, float]:
        t0, x, y, vx, vy = self._course[max(bisect.bisect_right(self._times, t) - 1, 0)]
        return x + vx * (t - t0), y + vy * (t - t0)


class BaseFollower:
    """The machine's node where the simulated base is: at ``origin`` (x, y) [m] plus the base's
    odometry position at the latest :meth:`place` at or before the time asked (at the origin
    before the first)."""

    def __init__(self, origin: tuple[float, float]) -> None:
        self.origin = origin
        self._times: list[float] = []
        self._positions: list[tuple[float, float]] = []

    def place(self, t: float, x_m: float, y_m: float) -> None:
        """The base is at (``x_m``, ``y_m``) in its odometry frame from ``t`` [s] on; placements
        come in time order (an earlier one is refused with ValueError)."""
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            raise ValueError(f"the base's position must be finite, got ({x_m}, {y_m})")
        if self._times and t < self._times[-1]:
            raise ValueError(f"the base placed at {t:.6f} s after {self._times[-1]:.6f} s")
        self._times.append(t)
        self._positions.append((self.origin[0] + x_m, self.origin[1] + y_m))

    def position(self, t: float) -> tuple[float, float]:
        k = bisect.bisect_right(self._times, t) - 1
        return self._positions[k] if k >= 0 else self.origin


def read_movements(path: Path) -> Movements:
    """Node movements from a JSON file: a list of courses, one per node, each a list of
    [t, x, y, vx, vy] rows (as ``ns3_engine.simulate_movements`` gives them)."""
    try:
        courses = json.loads(path.read_text())
        movements = [[(float(t), float(x), float(y), float(vx), float(vy)) for t, x, y, vx, vy in course]
                     for course in courses]
    except (OSError, ValueError, TypeError) as exc:
        raise ChannelConfigError(f"manet movements {path}: not a list of courses of [t, x, y, vx, vy] rows "
                                 f"({exc})") from exc
    for course in movements:
        Track(course)            # the same checks as when a network is built from them
    return movements


def write_movements(movements: Movements, path: Path) -> None:
    """Write node movements as :func:`read_movements` reads them."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([[list(change) for change in course] for course in movements]))


@dataclass
class _Search:
    """A route discovery under way: when its next request goes (once ``abandoned``, when it
    ends), the period after it [s], whether it propagates (the first, non-propagating one, asks
    the neighbours only), the nodes that have heard a propagating request of this discovery and
    how many went."""

    next_at: float
    period: float
    propagate: bool
    heard: set[int] = field(default_factory=set)
    requests: int = 0
    abandoned: bool = False


class _Medium:
    """Air-time reservations [start, end) of the one shared channel, non-overlapping, sorted."""

    def __init__(self) -> None:
        self._starts: list[float] = []
        self._ends: list[float] = []

    def earliest_idle(self, t: float, duration: float) -> float:
        """Earliest time >= ``t`` from which the medium is idle for ``duration`` seconds."""
        i = bisect.bisect_right(self._ends, t)
        x = t
        while i < len(self._starts) and self._starts[i] < x + duration:
            x = max(x, self._ends[i])
            i += 1
        return x

    def reserve(self, start: float, end: float) -> None:
        i = bisect.bisect_left(self._starts, start)
        self._starts.insert(i, start)
        self._ends.insert(i, end)

    def forget_before(self, t: float) -> None:
        i = bisect.bisect_left(self._ends, t)
        if i > 256:
            del self._starts[:i], self._ends[:i]


@dataclass
class _Route:
    path: tuple[int, ...]
    valid_from: float


class ManetNetwork:
    """The whole network; :meth:`send` gives one packet's delivery time or ``None`` (lost).

    The nodes follow their random way-points, or the recorded ``movements`` (one course per node,
    see :class:`Track`), e.g. ns-3's, so that both models see the same geometry.

    Deterministic for a given seed and sequence of calls. Calls need not be in time order (the
    control packet answering a state packet is computed after the next state packet was sent),
    but air time is granted in call order: a packet defers to every exchange computed before it.
    """

    def __init__(self, params: ManetParams, movements: Movements | None = None) -> None:
        self.params = params
        p = params
        self._rng = random.Random(f"manet-{p.seed}")
        centre = p.area_m / 2.0
        fixed = {MACHINE: (centre - p.fixed_distance_m / 2.0, centre),
                 CONTROLLER: (centre + p.fixed_distance_m / 2.0, centre)} if p.scenario == "fixed" else {}
        self._mobility: list[RandomWaypoint | Track | BaseFollower]
        if movements is None:
            self._mobility = [RandomWaypoint(p, random.Random(f"mobility-{p.seed}-{n}"), fixed.get(n))
                              for n in range(p.nodes)]
        elif len(movements) != p.nodes:
            raise ChannelConfigError(f"manet movements: {len(movements)} courses for {p.nodes} nodes")
        else:
            self._mobility = [Track(course) for course in movements]
        self.base: BaseFollower | None = None
        if p.machine_follows_base:
            self.base = BaseFollower(fixed.get(MACHINE, (centre, centre)))
            self._mobility[MACHINE] = self.base
        self._medium = _Medium()
        self._links: dict[int, dict[tuple[int, int], tuple[float, float]]] = {}   # link -> (learned, broken)
        self._versions: dict[int, int] = {}       # changes of each node's link cache
        self._paths: dict[tuple[int, int], tuple[int, float, float, tuple[int, ...] | None]] = {}
        self._searches: dict[tuple[int, int], _Search] = {}
        self._data_bps = p.data_rate_mbps * 1e6
        self._ack_s = PLCP_S + ACK_BYTES * 8 / ((p.ack_rate_mbps or p.data_rate_mbps) * 1e6)
        self._ack_timeout_s = SIFS_S + SLOT_S + self._ack_s
        self._budget_dbm = p.tx_power_dbm - p.reference_loss_db     # mean received power at 1 m
        self._loss_per_decade_db = 10.0 * p.path_loss_exponent
        self._random = self._rng.random

    # -- radio --------------------------------------------------------------------------------
    def distance(self, a: int, b: int, t: float) -> float:
        (xa, ya), (xb, yb) = self._mobility[a].position(t), self._mobility[b].position(t)
        return math.hypot(xa - xb, ya - yb)

    def _received(self, a: int, b: int, t: float) -> bool:
        """Whether one frame from ``a`` reaches ``b`` at time ``t`` (fading drawn per frame)."""
        p = self.params
        mean_dbm = self._budget_dbm - self._loss_per_decade_db * math.log10(max(self.distance(a, b, t), 1.0))
        if p.fading == "none":
            return mean_dbm >= p.sensitivity_dbm
        ratio = 10.0 ** ((p.sensitivity_dbm - mean_dbm) / 10.0)   # needed power / mean power
        if p.fading == "rayleigh":        # an exponential power gain (random.expovariate(1.0), inlined)
            return bool(-math.log(1.0 - self._random()) >= ratio)
        return bool(self._rng.gammavariate(p.nakagami_m, 1.0 / p.nakagami_m) >= ratio)

    # -- MAC ----------------------------------------------------------------------------------
    def _unicast(self, a: int, b: int, t: float, frame_bytes: int) -> tuple[float | None, bool, float]:
        """One 802.11 DCF exchange ``a -> b`` queued at ``t``: (first reception at ``b`` or None,
        whether an ACK came back, time the sender is done with the frame). The receiver may hold
        the frame although every ACK was lost; the sender then sees a failure all the same."""
        p = self.params
        data_s = PLCP_S + frame_bytes * 8 / self._data_bps
        exchange_s = data_s + SIFS_S + self._ack_s
        cw, backoff, ready = p.cw_min, 0, t
        received: float | None = None
        for attempt in range(p.retry_limit):
            wait = DIFS_S + backoff * SLOT_S
            start = self._medium.earliest_idle(ready, wait + exchange_s) + wait
            if attempt == 0 and start - t > p.mac_queue_max_delay_s:
                return None, True, t              # expired in the MAC queue: dropped, the link is fine
            self._medium.reserve(start, start + exchange_s)
            end = start + data_s
            if self._received(a, b, start):
                if received is None:
                    received = end + self.distance(a, b, start) / SPEED_OF_LIGHT_MPS
                if self._received(b, a, end + SIFS_S):
                    return received, True, start + exchange_s
            cw = min(2 * cw + 1, p.cw_max)
            backoff = self._rng.randint(0, cw)
            ready = end + self._ack_timeout_s
        return received, False, ready

    # -- DSR ----------------------------------------------------------------------------------
    def _flood(self, src: int, dst: int, t: float, propagate: bool,
               heard: set[int]) -> list[tuple[tuple[int, ...], float]]:
        """A route request from ``src`` at ``t``: (path, arrival at ``dst``) of the copies the
        destination answers. Every other node rebroadcasts the first copy it hears once, after a
        random jitter. As ns-3's DSR, the destination of a propagating request answers its first
        copy only: it records the request's id (in ``heard``, with the nodes that forwarded it)
        and drops later copies and the discovery's retries as duplicates; a non-propagating
        request (TTL 0) is never recorded, so every one that reaches the destination is answered."""
        p = self.params
        rate_bps = p.broadcast_rate_mbps * 1e6
        heard.add(src)
        copies: list[tuple[tuple[int, ...], float]] = []
        queue: list[tuple[float, int, tuple[int, ...]]] = [(t, src, (src,))]
        while queue:
            when, node, path = heapq.heappop(queue)
            airtime = DIFS_S + PLCP_S + (MAC_BYTES + LLC_BYTES + 20 + DSR_REQUEST_BYTES
                                         + ADDRESS_BYTES * len(path)) * 8 / rate_bps
            arrival = when + airtime
            for other in range(p.nodes):
                if (other in heard and (propagate or other != dst)) or not self._received(node, other, when):
                    continue
                route = path + (other,)
                if other == dst:
                    copies.append((route, arrival))
                    continue
                heard.add(other)
                if propagate:
                    heapq.heappush(queue, (arrival + self._rng.uniform(0.0, p.broadcast_jitter_s), other, route))
        copies.sort(key=lambda copy: copy[1])
        if propagate and copies:
            heard.add(dst)
            return copies[:1]
        return copies

    def _reply(self, route: tuple[int, ...], t: float) -> float | None:
        """The route reply from the route's destination back to its source; arrival or None."""
        frame = MAC_BYTES + LLC_BYTES + 20 + DSR_REQUEST_BYTES + ADDRESS_BYTES * len(route)
        at = t
        back = route[::-1]
        for a, b in zip(back, back[1:]):
            received, _, _ = self._unicast(a, b, at, frame)
            if received is None:
                return None
            at = received
        return at

    def _discover(self, src: int, dst: int, t: float) -> bool:
        """Route discovery for a packet at ``t``: whether a route reply came within the send
        buffer timeout (its links, and the requests' at the destination, are then cached).

        As in DSR, discovery is one schedule of requests per destination, not one per packet: a
        packet that finds no route joins the discovery under way (its requests spaced by the
        doubling request period), and only a route found ends it. So after a few failed requests
        the next one is seconds away, and an outage outlasts the break that caused it.
        """
        p = self.params
        search = self._searches.get((src, dst))
        if search is None or t >= search.next_at:        # none under way, or the last one has ended
            search = self._searches[(src, dst)] = _Search(t, p.request_period_s, False)
        while not search.abandoned and search.next_at - t <= p.send_buffer_timeout_s:
            found = False
            heard = search.heard if search.propagate else set()
            for path, at_dst in self._flood(src, dst, search.next_at, search.propagate, heard):
                self._learn(dst, path[::-1], at_dst)
                replied = self._reply(path, at_dst)
                if replied is not None:
                    self._learn(src, path, replied)
                    found = True
            if found:
                del self._searches[(src, dst)]
                return True
            if not search.propagate:
                search.next_at += p.nonprop_request_timeout_s
                search.propagate = True
            else:
                search.next_at += search.period
                search.period = min(2.0 * search.period, p.max_request_period_s)
                search.requests += 1
                search.abandoned = search.requests >= p.request_retries
        return False

    def _learn(self, node: int, path: tuple[int, ...], t: float) -> None:
        """``node`` adds the links of ``path`` to its link cache at ``t``."""
        cache = self._links.setdefault(node, {})
        for link in zip(path, path[1:]):
            known = cache.get(link)
            if known is None or known[1] <= t or known[0] > t:
                cache[link] = (t, math.inf)
                self._versions[node] = self._versions.get(node, 0) + 1

    def _shortest(self, src: int, dst: int, t: float) -> tuple[int, ...] | None:
        """The fewest-hop path from ``src`` to ``dst`` over the links ``src`` knows at ``t``. The
        usable links change only when the cache does or when ``t`` passes one of their learn or
        break times, so the answer is kept for that long (most packets reuse it)."""
        version = self._versions.get(src, 0)
        kept = self._paths.get((src, dst))
        if kept is not None and kept[0] == version and kept[1] <= t < kept[2]:
            return kept[3]
        usable: dict[int, list[int]] = {}
        next_change = math.inf
        for (a, b), (since, until) in sorted(self._links.get(src, {}).items()):
            if since <= t < until:
                usable.setdefault(a, []).append(b)
                next_change = min(next_change, until)
            elif since > t:
                next_change = min(next_change, since)
        previous = {src: src}
        frontier = [src]
        while frontier and dst not in previous:
            following = []
            for a in frontier:
                for b in usable.get(a, []):
                    if b not in previous:
                        previous[b] = a
                        following.append(b)
            frontier = following
        path: tuple[int, ...] | None = None
        if dst in previous:
            hops = [dst]
            while hops[-1] != src:
                hops.append(previous[hops[-1]])
            path = tuple(reversed(hops))
        self._paths[(src, dst)] = (version, t, next_change, path)
        return path

    def _route(self, src: int, dst: int, t: float) -> _Route | None:
        """The route to use at ``t`` from ``src``'s link cache (now, or as soon as a link it
        has learned makes one), discovering one when the cache holds none."""
        for attempt in range(2):
            cache = self._links.get(src, {})
            for at in [t, *sorted({since for since, until in cache.values() if since > t and until > since})]:
                path = self._shortest(src, dst, at)
                if path is not None:
                    return _Route(path, at)
            if attempt == 0 and not self._discover(src, dst, t):
                return None
        return None

    def _break(self, src: int, dst: int, a: int, b: int, hop: int, t: float) -> None:
        """Link ``a -> b`` failed at ``t``: the route error reaches the source after crossing
        ``hop`` hops back and removes the link from its cache."""
        learned = t + hop * (DIFS_S + PLCP_S + 60 * 8 / self._data_bps)
        cache = self._links.get(src, {})
        for link in ((a, b), (b, a)):
            if link in cache:
                since, until = cache[link]
                cache[link] = (since, min(until, max(learned, since)))
                self._versions[src] = self._versions.get(src, 0) + 1

    def send(self, src: int, dst: int, t: float, size_bytes: int) -> float | None:
        """Delivery time [s] at ``dst`` of a packet ``src`` sends at ``t`` [s], or None (lost)."""
        p = self.params
        self._medium.forget_before(t - 10.0)
        payload = p.payload_bytes or size_bytes
        route = self._route(src, dst, t)
        if route is None:
            return None
        at = max(t, route.valid_from)
        frame = payload + IP_UDP_BYTES + LLC_BYTES + MAC_BYTES + DSR_FIXED_BYTES + ADDRESS_BYTES * len(route.path)
        for hop, (a, b) in enumerate(zip(route.path, route.path[1:])):
            queued = at
            received, acked, done = self._unicast(a, b, queued, frame)
            for retry in range(1, p.maintenance_retries + 1):
                if acked:
                    break
                again, acked, done = self._unicast(a, b, max(done, queued + retry * p.maintenance_timeout_s), frame)
                received = again if received is None else received
            if not acked:                         # route maintenance gives up: the link is broken
                self._break(src, dst, a, b, hop, done)
            if received is None:
                return None
            at = received
        return at if at - t <= p.lost_after_s else None


class ManetChannel:
    """One direction (a flow between two nodes) of a :class:`ManetNetwork`."""

    def __init__(self, network: ManetNetwork, source: int, destination: int) -> None:
        self.network = network
        self.needs_size = network.params.payload_bytes == 0
        self.source = source
        self.destination = destination

    def transmit(self, send_time_s: float, size_bytes: int) -> float | None:
        return self.network.send(self.source, self.destination, send_time_s, size_bytes)

    @property
    def follows_base(self) -> bool:
        """Whether the machine's node stands where the simulated base is (:meth:`place_machine`)."""
        return self.network.base is not None

    def place_machine(self, t_s: float, x_m: float, y_m: float) -> None:
        """The simulated base is at (``x_m``, ``y_m``) [m] of its odometry from ``t_s`` on."""
        assert self.network.base is not None, "place_machine needs machine_follows_base"
        self.network.base.place(t_s, x_m, y_m)
