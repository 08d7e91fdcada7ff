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
  waits for the ACK the controller's radio is still sending. Each node's MAC is one queue: a frame
  handed to a MAC still busy with an earlier one (retrying it, or waiting out its back-off) goes on
  the air after that one is acknowledged or given up.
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
  one. Route maintenance, as ns-3's DSR does it: when the MAC gives up on a hop (no ACK after the
  retry limit) and the next hop never got the frame, the hop is sent again after the maintenance
  timeout, up to the maintenance retry count (one: ns-3's traces show no hop sent a third time to
  the same next hop); then the link is declared broken, a route error removes it from the
  source's link cache, and the node salvages the packet (``salvage_packets``): one maintenance
  timeout after the last re-send it goes on over another route from that node's own link cache,
  or is dropped when the cache has none (a relay's cache holds no routes, so in effect the source
  salvages). A hop whose frame got through though every ACK was lost is neither sent again nor
  taken for broken. A frame that waits longer than ``mac_queue_max_delay_s`` for
  the medium is dropped from the MAC queue. Two behaviours of ns-3's DSR that its traces show
  (``network_emulator.delay_terms``, ``bench/manet_calibration.py --terms``): a node hands a data
  packet to its MAC only once its previous one for the same next hop has reached that hop, and
  one that comes sooner is lost (``hold_until_received``; at the source this is every loss in
  ns-3's bursts of 2-4 packets); and automatic route shortening (``shorten_routes``): a relay
  further along a packet's route than the next hop of a frame it overhears sends a gratuitous
  route reply straight to the source (ns-3 replies to the frame's IP source, which DSR keeps as
  the packet's source on every hop), which then routes to that relay directly, on fewer and
  longer links; once per spell of overhearing, every overheard frame renewing the relay's
  hold-off. The destination itself never does (as in ns-3's DSR), so a two-hop route is never
  shortened to one.
* **Mobility.** Random way-point (uniform start and destinations in the area, uniform speed,
  a pause at the start and after every leg, as ns-3's model), seeded per node so positions do
  not depend on the traffic; the ``fixed`` scenario keeps the machine
  (node 0) and the controller (node 1) standing ``fixed_distance_m`` apart while relays move.
  With ``machine_follows_base`` the machine's node stands where the simulated base is instead
  (:meth:`ManetChannel.place_machine`, from its odometry; :class:`BaseFollower`).

Packets delivered later than ``lost_after_s`` count as lost, as in the reference figures.

The per-packet work is :mod:`network_emulator.manet_core`, compiled by numba; this module holds
the parameters, builds the network's arrays and checks what comes in.

Where the model departs from the packet-level reference: route request floods do not occupy the
medium or collide with each other; there are no collisions or interference between data frames
(a transmission defers to every exchange already scheduled; alone on the air ns-3's frames reach
their addressee as fading alone says, but at 1 Mbps a third of its attempts share the air, mostly
with the same round trip's frames, and those it decodes less often or not at all:
``bench/manet_calibration.py --shared-air``); relays
learn no routes from the replies they forward, so they do not salvage. On ns-3's own node
movements (tests/test_manet.py, tests/test_manet_calibration.py) the per-hop floors, the one-hop
figures and everything without fading agree on every set of five seeds. With fading on the
mobile network and at 110 m, where whether a seed meets an outage decides most of its figures,
over forty seeds the loss, the outages, the median, the p95 and the loss outside outages agree at
every rate, and so do the loss bursts but at 110 m at 1 Mbps (where the model has more of its
losses in outages, 85 against 65 %).
``docs/network.md`` has the figures.
"""

from __future__ import annotations

import json
import math
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from network_emulator import manet_core
from network_emulator.channels import ChannelConfigError
from network_emulator.manet_core import ACK_BYTES, PLCP_S, SIFS_S, SLOT_S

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
    ``hold_until_received``: as ns-3's DSR, a node hands a data packet to its MAC only once its
    previous one for the same next hop has reached that hop; one that comes sooner is lost
    (false: every packet goes to the MAC and waits its turn there). ``shorten_routes``: as ns-3's
    DSR, a relay later on a packet's route that overhears an earlier hop tells the source (a
    gratuitous route reply straight to it, then none until the relay has not overheard the
    source's packets for ``gratuitous_reply_holdoff_s``), which then routes to that relay
    directly: fewer, longer hops; the destination never does. ``salvage_packets``: as ns-3's DSR,
    a node whose link broke under a packet sends it on over another route from its own link
    cache (false: the packet is dropped). ``movements_file``: the nodes
    follow the courses recorded in this file (as :func:`write_movements` writes them, e.g. ns-3's
    own of the same scenario and seed) instead of their random way-points, so that the model and
    the ns-3 engine are compared on one geometry; ``{seed}`` in the name stands for ``seed`` (a
    sweep over seeds replays each seed's), a relative path is from the working directory; a packet
    sent after the end the file gives (``until_s``, :func:`read_recording`) is refused.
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
    maintenance_retries: int = 1
    mac_queue_max_delay_s: float = 0.5
    mtu_bytes: int = 2296               # the largest IP datagram a frame carries (ns-3's Wi-Fi MTU); more: fragments
    send_buffer_timeout_s: float = 30.0
    hold_until_received: bool = True
    shorten_routes: bool = True
    salvage_packets: bool = True
    gratuitous_reply_holdoff_s: float = 1.0
    lost_after_s: float = 3.0
    movements_file: str = ""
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
                        "maintenance_timeout_s", "mac_queue_max_delay_s", "gratuitous_reply_holdoff_s")
        for name in positive + non_negative:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)) or value < 0.0 or \
                    (name in positive and value == 0.0):
                bound = "> 0" if name in positive else ">= 0"
                raise ChannelConfigError(f"manet {name} must be finite and {bound}, got {value!r}")
        if self.speed_min_mps > self.speed_max_mps:
            raise ChannelConfigError(f"manet speed_min_mps {self.speed_min_mps} exceeds speed_max_mps "
                                     f"{self.speed_max_mps}")
        for name in ("machine_follows_base", "hold_until_received", "shorten_routes", "salvage_packets"):
            if not isinstance(getattr(self, name), bool):
                raise ChannelConfigError(f"manet {name} must be true or false, got {getattr(self, name)!r}")
        if self.fixed_distance_m > self.area_m:
            raise ChannelConfigError(f"manet fixed_distance_m {self.fixed_distance_m} does not fit the area "
                                     f"{self.area_m} m")
        if self.retry_limit < 1 or self.request_retries < 1 or self.maintenance_retries < 0 or self.payload_bytes < 0:
            raise ChannelConfigError("manet retry_limit and request_retries must be >= 1, maintenance_retries and "
                                     "payload_bytes >= 0")
        if not (1 <= self.cw_min <= self.cw_max):
            raise ChannelConfigError(f"manet needs 1 <= cw_min <= cw_max, got {self.cw_min}, {self.cw_max}")
        if not 576 <= self.mtu_bytes <= 65535:
            raise ChannelConfigError(f"manet mtu_bytes must be in 576..65535 (an IP datagram), got {self.mtu_bytes!r}")
        if not isinstance(self.movements_file, str):
            raise ChannelConfigError(f"manet movements_file must be a path (or empty: random way-points), "
                                     f"got {self.movements_file!r}")
        if self.movements_file and not self.movements_path.is_file():
            raise ChannelConfigError(f"manet movements_file {str(self.movements_path)!r}: no such file (ns-3's "
                                     "movements of a scenario and seed: bench/manet_calibration.py --same-movements "
                                     "records them in reports/ns3-movements, tests/data/ns3-movements keeps the "
                                     "tests' seeds)")

    @property
    def movements_path(self) -> Path:
        """``movements_file`` for this seed (``{seed}`` replaced)."""
        try:
            return Path(self.movements_file.format(seed=self.seed))
        except (KeyError, IndexError, ValueError) as exc:
            raise ChannelConfigError(f"manet movements_file {self.movements_file!r}: only {{seed}} may stand in "
                                     f"braces ({exc})") from exc

    @property
    def range_m(self) -> float:
        """Distance at which the mean received power equals the sensitivity [m]."""
        budget = self.tx_power_dbm - self.sensitivity_dbm - self.reference_loss_db
        return float(10.0 ** (budget / (10.0 * self.path_loss_exponent)))


def paper_scenario(data_rate_mbps: float = 11.0, *, fading: str = "rayleigh", scenario: str = "mobile",
                   seed: int = 0) -> ManetParams:
    """The paper's network (Table 3) at one of 802.11b's data rates."""
    return ManetParams(data_rate_mbps=data_rate_mbps, fading=fading, scenario=scenario, seed=seed)


class _Motion:
    """Node movements held as the compiled core's arrays (``manet_core``: ``rng`` rows, ``motion``,
    ``counts``, ``kinds``), for ``nodes`` nodes; a network's keeps the medium's count too.
    ``on_grow`` is called when ``motion`` is replaced by a larger array."""

    def __init__(self, cfg: np.ndarray, nodes: int) -> None:
        self.on_grow: Callable[[], None] | None = None
        self.cfg = cfg
        self.rng = np.zeros((nodes + 1, 625), np.int64)
        self.motion = np.zeros((nodes, 64, 6))
        self.counts = np.zeros(nodes + 1, np.int64)
        self.kinds = np.zeros((nodes, 2), np.int64)

    def set_node(self, node: int, kind: int, rows: Sequence[Sequence[float]],
                 rng: random.Random | None = None) -> None:
        """Node ``node`` moves as ``kind`` (``manet_core.MOVES_*``) from ``rows``; a way-point node
        draws its legs from ``rng`` (from its current state on)."""
        self.kinds[node] = kind, 0
        self.counts[node] = 0
        self.make_room(len(rows))
        for k, row in enumerate(rows):
            self.motion[node, k, :len(row)] = row
        self.counts[node] = len(rows)
        if rng is not None:
            self.rng[node] = _mt_state(rng)

    def append(self, node: int, row: Sequence[float]) -> None:
        """Add one row (six numbers, fewer padded with zeros) to ``node``'s motion."""
        self.make_room(1)
        k = self.counts[node]
        self.motion[node, k] = 0.0
        self.motion[node, k, :len(row)] = row
        self.counts[node] = k + 1

    def make_room(self, rows: int) -> None:
        """At least ``rows`` free rows for every node (the arrays grow by doubling)."""
        capacity = self.motion.shape[1]
        needed = int(self.counts[:-1].max()) + rows
        if needed > capacity:
            grown = np.zeros((self.motion.shape[0], max(2 * capacity, needed), 6))
            grown[:, :capacity] = self.motion
            self.motion = grown
            if self.on_grow is not None:
                self.on_grow()

    def position(self, node: int, t: float) -> tuple[float, float]:
        """Where ``node`` is at ``t`` [s]: (x, y) [m]."""
        if self.kinds[node, 0] == manet_core.MOVES_WAYPOINT:
            while not manet_core.extend_legs(self.cfg, self.rng, self.motion, self.counts, node, t):
                self.make_room(self.motion.shape[1])
        x, y = manet_core.position(self.cfg, self.rng, self.motion, self.counts, self.kinds, node, t)
        return float(x), float(y)


def _mt_state(rng: random.Random) -> np.ndarray:
    """The MT19937 state of ``rng`` (624 words and the index), as ``manet_core`` draws from it."""
    return np.asarray(rng.getstate()[1], np.int64)


def _config(params: ManetParams) -> np.ndarray:
    """The parameters as ``manet_core``'s ``cfg`` vector."""
    p = params
    cfg = np.zeros(manet_core.CFG_SIZE)
    ack_s = PLCP_S + ACK_BYTES * 8 / ((p.ack_rate_mbps or p.data_rate_mbps) * 1e6)
    for index, value in ((manet_core.CFG_AREA, p.area_m), (manet_core.CFG_SPEED_MIN, p.speed_min_mps),
                         (manet_core.CFG_SPEED_MAX, p.speed_max_mps), (manet_core.CFG_PAUSE, p.pause_s),
                         (manet_core.CFG_SENSITIVITY, p.sensitivity_dbm),
                         (manet_core.CFG_BUDGET, p.tx_power_dbm - p.reference_loss_db),
                         (manet_core.CFG_LOSS_PER_DECADE, 10.0 * p.path_loss_exponent),
                         (manet_core.CFG_FADING, _FADING.index(p.fading)), (manet_core.CFG_NAKAGAMI_M, p.nakagami_m),
                         (manet_core.CFG_DATA_BPS, p.data_rate_mbps * 1e6), (manet_core.CFG_ACK_S, ack_s),
                         (manet_core.CFG_ACK_TIMEOUT, SIFS_S + SLOT_S + ack_s),
                         (manet_core.CFG_BROADCAST_BPS, p.broadcast_rate_mbps * 1e6),
                         (manet_core.CFG_RETRY_LIMIT, p.retry_limit), (manet_core.CFG_CW_MIN, p.cw_min),
                         (manet_core.CFG_CW_MAX, p.cw_max), (manet_core.CFG_PAYLOAD, p.payload_bytes),
                         (manet_core.CFG_JITTER, p.broadcast_jitter_s),
                         (manet_core.CFG_NONPROP_TIMEOUT, p.nonprop_request_timeout_s),
                         (manet_core.CFG_REQUEST_PERIOD, p.request_period_s),
                         (manet_core.CFG_MAX_REQUEST_PERIOD, p.max_request_period_s),
                         (manet_core.CFG_REQUEST_RETRIES, p.request_retries),
                         (manet_core.CFG_MAINTENANCE_TIMEOUT, p.maintenance_timeout_s),
                         (manet_core.CFG_MAINTENANCE_RETRIES, p.maintenance_retries),
                         (manet_core.CFG_MAC_QUEUE_MAX_DELAY, p.mac_queue_max_delay_s),
                         (manet_core.CFG_SEND_BUFFER_TIMEOUT, p.send_buffer_timeout_s),
                         (manet_core.CFG_LOST_AFTER, p.lost_after_s),
                         # every attempt of every hop, the route replies of one discovery's requests and
                         # the routes of its salvages included
                         (manet_core.CFG_MEDIUM_PER_PACKET,
                          (p.nodes - 1) * p.retry_limit * (p.request_retries + 1
                                                           + (p.maintenance_retries + 1)
                                                           * (1 + manet_core.MAX_SALVAGE * p.salvage_packets))
                          + p.nodes * (p.nodes - 1) * p.retry_limit),     # and the gratuitous replies
                         # how far one packet's work looks ahead: its discovery, then its delivery, with margin
                         (manet_core.CFG_LOOKAHEAD,
                          p.send_buffer_timeout_s + p.max_request_period_s + p.lost_after_s + 10.0),
                         (manet_core.CFG_MTU, p.mtu_bytes), (manet_core.CFG_HOLD, float(p.hold_until_received)),
                         (manet_core.CFG_SHORTEN, float(p.shorten_routes)),
                         (manet_core.CFG_SALVAGE, float(p.salvage_packets)),
                         (manet_core.CFG_GRAT_HOLDOFF, p.gratuitous_reply_holdoff_s)):
        cfg[index] = value
    return cfg


class RandomWaypoint:
    """Random way-point mobility of one node: move to a uniform destination at a uniform speed,
    pause, repeat (as ns-3's model, a node pauses at its start first). Legs are generated lazily
    from ``rng``; :meth:`position` is valid for any ``t >= 0``. A ``start`` given: the node stands
    there."""

    def __init__(self, params: ManetParams, rng: random.Random, start: tuple[float, float] | None = None) -> None:
        x0 = start if start is not None else (rng.uniform(0, params.area_m), rng.uniform(0, params.area_m))
        self.kind = manet_core.MOVES_STANDING if start is not None else manet_core.MOVES_WAYPOINT
        self.rows = [(0.0, *x0, *x0, params.pause_s)]
        self.rng = rng
        self._params = params

    @cached_property
    def _motion(self) -> _Motion:
        """This node alone in the core's arrays (a network copies ``rows`` and ``rng`` instead)."""
        motion = _Motion(_config(self._params), 1)
        motion.set_node(0, self.kind, self.rows, self.rng)
        return motion

    def position(self, t: float) -> tuple[float, float]:
        return self._motion.position(0, t)


Course = Sequence[tuple[float, float, float, float, float]]
Movements = Sequence[Course]


class Track:
    """A node moving as recorded: (t, x, y, vx, vy) at the start and at every course change
    [s, m, m/s], in time order; between two changes the node moves in a straight line (the
    course changes of ns-3's mobility models, ``ns3_engine.simulate_movements``)."""

    kind = manet_core.MOVES_TRACK

    def __init__(self, course: Course) -> None:
        if not course or course[0][0] > 0.0 or any(b[0] < a[0] for a, b in zip(course, course[1:])):
            raise ChannelConfigError("manet movements: every node needs a course starting at t <= 0 in time order")
        self.rows = list(course)
        self.rng = None

    @cached_property
    def _motion(self) -> _Motion:
        """This node alone in the core's arrays (a network copies ``rows`` instead)."""
        motion = _Motion(np.zeros(manet_core.CFG_SIZE), 1)
        motion.set_node(0, self.kind, self.rows)
        return motion

    def position(self, t: float) -> tuple[float, float]:
        return self._motion.position(0, t)


class BaseFollower:
    """The machine's node where the simulated base is: at ``origin`` (x, y) [m] plus the base's
    odometry position at the latest :meth:`place` at or before the time asked (at the origin
    before the first); node ``node`` of ``motion``."""

    def __init__(self, origin: tuple[float, float], motion: _Motion, node: int) -> None:
        self.origin = origin
        self._motion = motion
        self._node = node
        self._last_t = -math.inf
        motion.set_node(node, manet_core.MOVES_BASE, [(-math.inf, *origin)])

    def place(self, t: float, x_m: float, y_m: float) -> None:
        """The base is at (``x_m``, ``y_m``) in its odometry frame from ``t`` [s] on; placements
        come in time order (an earlier one is refused with ValueError)."""
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            raise ValueError(f"the base's position must be finite, got ({x_m}, {y_m})")
        if t < self._last_t:
            raise ValueError(f"the base placed at {t:.6f} s after {self._last_t:.6f} s")
        self._last_t = t
        self._motion.append(self._node, (t, self.origin[0] + x_m, self.origin[1] + y_m))

    def position(self, t: float) -> tuple[float, float]:
        return self._motion.position(self._node, t)


def read_recording(path: Path) -> tuple[Movements, float]:
    """Node movements from a JSON file and until when they were recorded [s]: an object with
    ``until_s`` and ``courses`` (as :func:`write_movements` writes ns-3's), or a bare list of
    courses (then without an end: ``inf``); a course is one node's [t, x, y, vx, vy] rows (as
    ``ns3_engine.simulate_movements`` gives them)."""
    try:
        recorded = json.loads(path.read_text())
        until_s = float(recorded["until_s"]) if isinstance(recorded, dict) else math.inf
        courses = recorded["courses"] if isinstance(recorded, dict) else recorded
        movements = [[(float(t), float(x), float(y), float(vx), float(vy)) for t, x, y, vx, vy in course]
                     for course in courses]
    except (OSError, ValueError, TypeError, KeyError) as exc:
        raise ChannelConfigError(f"manet movements {path}: not {{until_s, courses}} nor a list of courses of "
                                 f"[t, x, y, vx, vy] rows ({exc!r})") from exc
    if not until_s > 0.0:
        raise ChannelConfigError(f"manet movements {path}: until_s must be > 0, got {until_s!r}")
    for course in movements:
        Track(course)            # the same checks as when a network is built from them
    return movements, until_s


def read_movements(path: Path) -> Movements:
    """The node movements of a file :func:`read_recording` reads, without their end."""
    return read_recording(path)[0]


def write_movements(movements: Movements, path: Path, until_s: float | None = None) -> None:
    """Write node movements as :func:`read_recording` reads them: recorded up to ``until_s`` [s]
    (a network replaying them refuses packets after it), or without an end."""
    path.parent.mkdir(parents=True, exist_ok=True)
    courses = [[list(change) for change in course] for course in movements]
    path.write_text(json.dumps(courses if until_s is None else {"until_s": until_s, "courses": courses}))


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
        n = p.nodes
        centre = p.area_m / 2.0
        fixed = {MACHINE: (centre - p.fixed_distance_m / 2.0, centre),
                 CONTROLLER: (centre + p.fixed_distance_m / 2.0, centre)} if p.scenario == "fixed" else {}
        nodes: list[RandomWaypoint | Track]
        self._until_s = math.inf           # the end of the movements replayed, when a file says it
        if movements is None and p.movements_file:
            movements, self._until_s = read_recording(p.movements_path)
        if movements is None:
            nodes = [RandomWaypoint(p, random.Random(f"mobility-{p.seed}-{k}"), fixed.get(k)) for k in range(n)]
        elif len(movements) != n:
            raise ChannelConfigError(f"manet movements: {len(movements)} courses for {n} nodes")
        else:
            nodes = [Track(course) for course in movements]
        self._motion = _Motion(_config(p), n)
        for k, node in enumerate(nodes):
            self._motion.set_node(k, node.kind, node.rows, node.rng)
        self._motion.rng[n] = _mt_state(random.Random(f"manet-{p.seed}"))
        self.base: BaseFollower | None = None
        if p.machine_follows_base:
            self.base = BaseFollower(fixed.get(MACHINE, (centre, centre)), self._motion, MACHINE)
        self._medium = np.zeros((2, 4 * int(self._motion.cfg[manet_core.CFG_MEDIUM_PER_PACKET])))
        self._links = np.full((n, n, n, 2), math.nan)
        self._versions = np.zeros(n, np.int64)
        self._paths = np.full((n, n, n + 2), -1, np.int64)
        self._path_spans = np.zeros((n, n, 2))
        self._searches = np.zeros((n, n, 4), np.int64)
        self._search_times = np.zeros((n, n, 2))
        self._heard = np.zeros((n, n, n), np.bool_)
        self._held = np.full((n, n), -math.inf)
        self._shortcuts = np.full((n, n), -math.inf)
        self._busy = np.full((n, manet_core.BUSY_KEEP, 2), -math.inf)
        self._sender = np.zeros(2)
        self._log = np.zeros((1, 4))
        self._share_state()
        self._motion.on_grow = self._share_state

    def _share_state(self) -> None:
        """The arrays ``manet_core`` works on, in its argument order (again after one grew)."""
        m = self._motion
        self._state = (m.cfg, m.rng, m.motion, m.counts, m.kinds, self._medium, self._links, self._versions,
                       self._paths, self._path_spans, self._searches, self._search_times, self._heard,
                       self._held, self._shortcuts, self._busy, self._sender, self._log)

    def distance(self, a: int, b: int, t: float) -> float:
        """Distance between nodes ``a`` and ``b`` at ``t`` [m]."""
        try:
            return float(manet_core.distance(*self._state[:5], a, b, float(t)))
        except RuntimeError:              # the legs up to t need more rows (those drawn are kept)
            self._motion.make_room(self._motion.motion.shape[1])
            return self.distance(a, b, t)

    def send(self, src: int, dst: int, t: float, size_bytes: int) -> float | None:
        """Delivery time [s] at ``dst`` of a packet ``src`` sends at ``t`` [s], or None (lost)."""
        if t > self._until_s:
            self._past_the_movements(t)
        delivered = float(_core_send(*self._state, src, dst, float(t), int(size_bytes)))
        if delivered > manet_core.NEEDS_ROOM:
            return delivered
        if delivered == manet_core.NEEDS_ROOM:
            self._make_room(size_bytes)
            return self.send(src, dst, t, size_bytes)
        return None                       # NaN: lost

    def _past_the_movements(self, t: float) -> None:
        raise ChannelConfigError(f"manet movements_file {str(self.params.movements_path)!r} was recorded up to "
                                 f"{self._until_s:g} s; the run reached {t:.3f} s (past it the nodes would drift "
                                 "off in straight lines): record the movements for longer")

    def reference_protocol(self, src: int, dst: int, packets: int, period_s: float, start_s: float,
                           size_bytes: int) -> np.ndarray:
        """The reference protocol in compiled code, the same packets as :meth:`send` for each in
        turn: a ``size_bytes`` packet from ``src`` every ``period_s`` from ``start_s`` [s], answered
        by ``dst`` the moment it arrives. Rows (arrival, answer's arrival, NaN where lost, the
        ``src``-``dst`` distance [m] at sending)."""
        last_s = start_s + (packets - 1) * period_s + self.params.lost_after_s    # the last answer's at the latest
        if last_s > self._until_s:
            self._past_the_movements(last_s)
        out = np.empty((packets, 3))
        progress = np.zeros(2, np.int64)
        while not _core_reference_protocol(*self._state, src, dst, float(start_s), float(period_s),
                                           int(size_bytes), out, progress):
            self._make_room(size_bytes)
        return out

    def keep_events(self, rows: int = 4096) -> None:
        """From now on keep each packet's events (up to ``rows``) for :meth:`last_events`."""
        self._log = np.zeros((rows + 1, 4))
        self._share_state()

    def last_events(self) -> list[tuple[int, int, float, int]]:
        """The last packet's events as (kind, node, time [s], peer: the node an attempt is
        addressed to, else -1), kinds as the ns-3 engine's (``manet_core.EVENT_*``); empty unless
        :meth:`keep_events` was called."""
        return [(int(k), int(n), float(t), int(p)) for k, n, t, p in self._log[1:int(self._log[0, 0]) + 1]]

    @property
    def path_free_s(self) -> float:
        """When the last exchange of the last packet sent ended along its route (the medium it took
        is free again; a lost packet: when it was given up)."""
        return float(self._sender[1])

    @property
    def fragment_bytes(self) -> int:
        """The largest payload [bytes] one frame carries (the MTU less the IP and UDP headers)."""
        return self.params.mtu_bytes - manet_core.IP_UDP_BYTES

    def _make_room(self, size_bytes: int) -> None:
        """Rows for the legs and reservations one packet of ``size_bytes`` can add."""
        self._motion.make_room(manet_core.LEGS_PER_PACKET)
        count = self._motion.counts[manet_core.COUNT_MEDIUM]
        p = self.params
        room = p.mtu_bytes - manet_core.IP_BYTES
        fragments = max(1, -(-((p.payload_bytes or size_bytes) + manet_core.IP_UDP_BYTES - manet_core.IP_BYTES) // room))
        needed = count + fragments * self._motion.cfg[manet_core.CFG_MEDIUM_PER_PACKET]
        if needed > self._medium.shape[1]:
            grown = np.zeros((2, max(2 * self._medium.shape[1], int(needed) + 1)))
            grown[:, :count] = self._medium[:, :count]
            self._medium = grown
            self._share_state()


_core_send = manet_core.send
_core_reference_protocol = manet_core.reference_protocol


class ManetChannel:
    """One direction (a flow between two nodes) of a :class:`ManetNetwork`."""

    def __init__(self, network: ManetNetwork, source: int, destination: int) -> None:
        self.network = network
        self.needs_size = network.params.payload_bytes == 0
        self.source = source
        self.destination = destination
        self._send = network.send

    def transmit(self, send_time_s: float, size_bytes: int) -> float | None:
        return self._send(self.source, self.destination, send_time_s, size_bytes)

    def free_after(self, start_s: float) -> float:
        """When the source may start its next packet. With ``hold_until_received`` (as ns-3's DSR)
        at once: every packet goes down to DSR when it is sent, and DSR drops one that comes while
        its node still holds the last one for that next hop. Without, once the medium the last one
        took along its route is free again (the model's one shared medium: the source defers to
        its relays, so a backlog waits in the source's queue, in its class, not in the relays')."""
        if self.network.params.hold_until_received:
            return start_s
        return max(start_s, self.network.path_free_s)

    @property
    def fragment_bytes(self) -> int:
        """Packets larger than this [bytes] go as fragments, each queued and sent on its own; 0
        with ``hold_until_received``, where DSR takes the whole packet and IP below it fragments
        it (as in ns-3: the fragments go back to back along one route)."""
        return 0 if self.network.params.hold_until_received else self.network.fragment_bytes

    @property
    def follows_base(self) -> bool:
        """Whether the machine's node stands where the simulated base is (:meth:`place_machine`)."""
        return self.network.base is not None

    def place_machine(self, t_s: float, x_m: float, y_m: float) -> None:
        """The simulated base is at (``x_m``, ``y_m``) [m] of its odometry from ``t_s`` on."""
        assert self.network.base is not None, "place_machine needs machine_follows_base"
        self.network.base.place(t_s, x_m, y_m)


def warm_up() -> None:
    """Compile the packet core now (fast once numba has cached it, about a minute the first time
    on a fresh installation): a node that runs the model calls this while it starts, so the first
    packet does not stall its loop."""
    network = ManetNetwork(ManetParams(scenario="fixed", nodes=2))
    network.send(MACHINE, CONTROLLER, 1.0, 98)
    network.distance(MACHINE, CONTROLLER, 1.0)
    network.reference_protocol(MACHINE, CONTROLLER, 1, 0.05, 2.0, 98)
