"""The packet core of the MANET model (:mod:`network_emulator.manet`), compiled.

Functions of numpy arrays and numbers only, compiled by numba (``excavator_common.compiled``):
:func:`send` computes one packet's delivery time exactly as the model describes it (radio, 802.11b
DCF, DSR, random way-point), from a network state held in the arrays below, which
:class:`network_emulator.manet.ManetNetwork` allocates and owns. The random numbers are Python's
own (MT19937 as CPython's ``random.Random`` draws them, seeded from its state), and distances are
CPython's ``math.hypot``, so the model gives the same packets to the last bit whether compiled or
not.

The state (``n`` nodes):

* ``cfg`` float [CFG_SIZE]: the parameters, indexed by the ``CFG_*`` constants.
* ``rng`` int [n + 1, 625]: the MT19937 states (624 words and the index) of each node's mobility
  (rows 0..n-1) and of the network (row n).
* ``motion`` float [n, capacity, 6] with ``counts[:n]`` rows used: a way-point node's legs (t0, x0,
  y0, x1, y1, end), a recorded node's course changes (t, x, y, vx, vy, -), the base follower's
  placements (t, x, y, ...; row 0 the origin from -inf), a standing node's one row; ``kinds``
  int [n, 2] says which (``MOVES_*``) and keeps the leg a way-point node's last query fell in.
* ``medium`` float [2, capacity] with ``counts[COUNT_MEDIUM]`` used: air-time reservations
  (starts, ends), sorted.
* ``links`` float [n, n, n, 2]: node i's link cache, (learned, broken) of link (a, b), NaN when
  unknown; ``versions`` int [n] counts each cache's changes.
* ``paths`` int [n, n, n + 2] (cache version, hops + 1 or -1 for none, nodes) and ``path_spans``
  float [n, n, 2] (valid from, until): the fewest-hop path last found per (source, destination).
* ``searches`` int [n, n, 4] (under way, propagating, requests sent, abandoned), ``search_times``
  float [n, n, 2] (next request, period) and ``heard`` bool [n, n, n]: route discoveries.
* ``held`` float [n, n]: until when node a holds its last data packet for next hop b (the time b
  first received it, or a gave up on it): with ``CFG_HOLD``, a data packet handed to DSR at a for b
  before then is lost, as in ns-3's DSR.
* ``shortcuts`` float [n, n]: until when relay c holds off a gratuitous route reply to source s
  (with ``CFG_SHORTEN``, automatic route shortening; ns-3's gratuitous reply table: every frame of
  s's packets that c overhears extends the hold-off to ``CFG_GRAT_HOLDOFF`` after it, so c sends
  one reply per spell of overhearing, not one per hold-off).
* ``busy`` float [n, BUSY_KEEP, 2]: each node's MAC, its last frames' (handed down, done) [s]:
  a frame handed to a MAC that is still busy with one handed down before waits until that one is
  acknowledged or given up (802.11's one queue per node, FIFO).
* ``sender`` float [2]: when the last packet's source was done with it (its last fragment's first
  hop acknowledged or given up), the earliest its next packet can start.
* ``log`` float [rows, 4]: the last packet's events (``EVENT_*``, node, time [s], the node an
  attempt is addressed to or -1) in rows 1.., their number in ``log[0, 0]``; with one row, none
  are kept (the delay breakdown, :mod:`network_emulator.delay_terms`, asks for them).

A packet larger than one IP datagram of ``CFG_MTU`` bytes goes as fragments, one after the other
along the same route; it arrives with its last fragment, and is lost with any of them.
"""

from __future__ import annotations

import math

import numpy as np

from excavator_common.compiled import inline_core, scalar_core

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
IP_BYTES = 20
SPEED_OF_LIGHT_MPS = 299_792_458.0

(CFG_AREA, CFG_SPEED_MIN, CFG_SPEED_MAX, CFG_PAUSE, CFG_SENSITIVITY, CFG_BUDGET, CFG_LOSS_PER_DECADE,
 CFG_FADING, CFG_NAKAGAMI_M, CFG_DATA_BPS, CFG_ACK_S, CFG_ACK_TIMEOUT, CFG_BROADCAST_BPS, CFG_RETRY_LIMIT,
 CFG_CW_MIN, CFG_CW_MAX, CFG_PAYLOAD, CFG_JITTER, CFG_NONPROP_TIMEOUT, CFG_REQUEST_PERIOD,
 CFG_MAX_REQUEST_PERIOD, CFG_REQUEST_RETRIES, CFG_MAINTENANCE_TIMEOUT, CFG_MAINTENANCE_RETRIES,
 CFG_MAC_QUEUE_MAX_DELAY, CFG_SEND_BUFFER_TIMEOUT, CFG_LOST_AFTER, CFG_MEDIUM_PER_PACKET, CFG_LOOKAHEAD,
 CFG_MTU, CFG_HOLD, CFG_SHORTEN, CFG_GRAT_HOLDOFF, CFG_SALVAGE, CFG_SIZE) = range(35)
FADING_NONE, FADING_RAYLEIGH, FADING_NAKAGAMI = 0, 1, 2
EVENT_QUEUED, EVENT_ATTEMPT, EVENT_RECEIVED, EVENT_DROPPED = 0, 1, 2, 3   # as the ns-3 engine's events
MOVES_WAYPOINT, MOVES_STANDING, MOVES_TRACK, MOVES_BASE = 0, 1, 2, 3
COUNT_MEDIUM = -1          # counts[-1]: reservations on the medium; counts[:n]: motion rows
MEDIUM_KEEP_S = 10.0       # reservations that ended this long before a packet are forgotten
BUSY_KEEP = 8              # frames each node's MAC remembers (``busy``)
LEGS_PER_PACKET = 256      # way-point legs one packet may add beyond its look-ahead (CFG_LOOKAHEAD)
NEEDS_ROOM = -math.inf     # what send returns, having done nothing, when the arrays need more rows
MAX_SALVAGE = 15           # salvages of one packet at most (ns-3's DSR MaxSalvageCount)
_LOG4 = math.log(4.0)
_SG_MAGICCONST = 1.0 + math.log(4.5)


# -- CPython's random numbers (Modules/_randommodule.c and Lib/random.py) -----------------------
def _twist(mt):
    """The next 624 words of MT19937 state ``mt`` (words and index)."""
    for kk in range(624):
        y = (mt[kk] & 0x80000000) | (mt[(kk + 1) % 624] & 0x7FFFFFFF)
        mt[kk] = mt[(kk + 397) % 624] ^ (y >> 1) ^ (0x9908B0DF if y & 1 else 0)
    mt[624] = 0


def _genrand(rng, row):
    """The next 32-bit word of MT19937 state ``row`` (``genrand_uint32``)."""
    mt = rng[row]
    if mt[624] >= 624:
        _twist(mt)
    y = mt[mt[624]]
    mt[624] += 1
    y ^= y >> 11
    y ^= (y << 7) & 0x9D2C5680
    y ^= (y << 15) & 0xEFC60000
    y ^= y >> 18
    return y


def _random(rng, row):
    """``random.random()``: 53 random bits in [0, 1)."""
    a = _genrand(rng, row) >> 5
    b = _genrand(rng, row) >> 6
    return (a * 67108864.0 + b) * (1.0 / 9007199254740992.0)


def _uniform(rng, row, a, b):
    """``random.uniform(a, b)``."""
    return a + (b - a) * _random(rng, row)


def _randint(rng, row, a, b):
    """``random.randint(a, b)`` (``_randbelow_with_getrandbits``), for b - a + 1 < 2**32."""
    n = b - a + 1
    k = 0
    while (n >> k) > 0:
        k += 1
    r = _genrand(rng, row) >> (32 - k)
    while r >= n:
        r = _genrand(rng, row) >> (32 - k)
    return a + r


def _gammavariate(rng, row, alpha, beta):
    """``random.gammavariate(alpha, beta)``."""
    if alpha > 1.0:
        ainv = math.sqrt(2.0 * alpha - 1.0)
        bbb = alpha - _LOG4
        ccc = alpha + ainv
        while True:
            u1 = _random(rng, row)
            if not 1e-7 < u1 < 0.9999999:
                continue
            u2 = 1.0 - _random(rng, row)
            v = math.log(u1 / (1.0 - u1)) / ainv
            x = alpha * math.exp(v)
            z = u1 * u1 * u2
            r = bbb + ccc * v - x
            if r + _SG_MAGICCONST - 4.5 * z >= 0.0 or r >= math.log(z):
                return x * beta
    if alpha == 1.0:
        return -math.log(1.0 - _random(rng, row)) * beta
    while True:
        u = _random(rng, row)
        b = (math.e + alpha) / math.e
        p = b * u
        x = p ** (1.0 / alpha) if p <= 1.0 else -math.log((b - p) / alpha)
        u1 = _random(rng, row)
        if p > 1.0:
            if u1 <= x ** (alpha - 1.0):
                return x * beta
        elif u1 <= math.exp(-x):
            return x * beta


def _split(x):
    t = x * 134217729.0    # Veltkamp: 2**27 + 1
    hi = t - (t - x)
    return hi, x - hi


def _exact_product(x, y):
    """x * y as a rounded product and its exact error (Dekker)."""
    xh, xl = _split(x)
    yh, yl = _split(y)
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


def hypot(x, y):
    """``math.hypot(x, y)`` as CPython computes it (``vector_norm``), bit for bit; finite input."""
    x, y = abs(x), abs(y)
    high = x if x > y else y
    if high == 0.0:
        return high
    exponent = math.frexp(high)[1]
    scale = math.ldexp(1.0, -exponent)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for value in (x, y):
        v = value * scale
        hi, lo = _exact_product(v, v)
        total = csum + hi
        frac2 += (csum - total) + hi
        csum = total
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _exact_product(-h, h)
    total = csum + hi
    frac2 += (csum - total) + hi
    csum = total
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return h / scale


def _bisect_left(a, count, x):
    lo, hi = 0, count
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


def _bisect_right(a, count, x):
    lo, hi = 0, count
    while lo < hi:
        mid = (lo + hi) // 2
        if x < a[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


# -- mobility -----------------------------------------------------------------------------------
def extend_legs(cfg, rng, motion, counts, node, t):
    """Add random way-point legs to ``node`` until they cover ``t`` [s] or its rows are full;
    whether they cover it. Legs alternate: travel to a uniform destination at a uniform speed,
    then a pause (the first leg is the pause at the start)."""
    legs = motion[node]
    while legs[counts[node] - 1, 5] < t:
        k = counts[node]
        if k == legs.shape[0]:
            return False
        _, _, _, x, y, end = legs[k - 1]
        if k % 2 == 0:
            nx, ny, leg_end = x, y, end + cfg[CFG_PAUSE]
        else:
            nx = _uniform(rng, node, 0.0, cfg[CFG_AREA])
            ny = _uniform(rng, node, 0.0, cfg[CFG_AREA])
            speed = _uniform(rng, node, cfg[CFG_SPEED_MIN], cfg[CFG_SPEED_MAX])
            leg_end = end + max(hypot(nx - x, ny - y) / speed, 1e-9)
        legs[k, 0], legs[k, 1], legs[k, 2], legs[k, 3], legs[k, 4], legs[k, 5] = end, x, y, nx, ny, leg_end
        counts[node] = k + 1
    return True


def position(cfg, rng, motion, counts, kinds, node, t):
    """Where ``node`` is at ``t`` [s]: (x, y) [m]."""
    rows = motion[node]
    kind = kinds[node, 0]
    if kind == MOVES_STANDING:
        return rows[0, 1], rows[0, 2]
    if kind == MOVES_TRACK:
        i = max(_bisect_right(rows[:, 0], counts[node], t) - 1, 0)
        return rows[i, 1] + rows[i, 3] * (t - rows[i, 0]), rows[i, 2] + rows[i, 4] * (t - rows[i, 0])
    if kind == MOVES_BASE:
        i = _bisect_right(rows[:, 0], counts[node], t) - 1
        return rows[i, 1], rows[i, 2]
    if rows[counts[node] - 1, 5] < t and not extend_legs(cfg, rng, motion, counts, node, t):
        raise RuntimeError("manet: a node's way-point legs outran their rows (more than LEGS_PER_PACKET "
                           "beyond one packet's look-ahead: send packets in rough time order)")
    i = kinds[node, 1]                     # the leg of the last query: most queries fall in it
    if not (rows[i, 5] >= t and (i == 0 or rows[i - 1, 5] < t)):
        i = kinds[node, 1] = _bisect_left(rows[:, 5], counts[node], t)
    t0 = rows[i, 0]
    span = rows[i, 5] - t0
    f = 0.0 if span <= 0.0 else min(max((t - t0) / span, 0.0), 1.0)
    return rows[i, 1] + f * (rows[i, 3] - rows[i, 1]), rows[i, 2] + f * (rows[i, 4] - rows[i, 2])


def distance(cfg, rng, motion, counts, kinds, a, b, t):
    """Distance between nodes ``a`` and ``b`` at ``t`` [m]."""
    xa, ya = position(cfg, rng, motion, counts, kinds, a, t)
    xb, yb = position(cfg, rng, motion, counts, kinds, b, t)
    return hypot(xa - xb, ya - yb)


# -- radio and medium ---------------------------------------------------------------------------
def _received(cfg, rng, motion, counts, kinds, a, b, t):
    """Whether one frame from ``a`` reaches ``b`` at ``t`` (fading drawn per frame)."""
    d = distance(cfg, rng, motion, counts, kinds, a, b, t)
    mean_dbm = cfg[CFG_BUDGET] - cfg[CFG_LOSS_PER_DECADE] * math.log10(max(d, 1.0))
    fading = cfg[CFG_FADING]
    if fading == FADING_NONE:
        return mean_dbm >= cfg[CFG_SENSITIVITY]
    ratio = 10.0 ** ((cfg[CFG_SENSITIVITY] - mean_dbm) / 10.0)   # needed power / mean power
    network = rng.shape[0] - 1
    if fading == FADING_RAYLEIGH:      # an exponential power gain (random.expovariate(1.0))
        return -math.log(1.0 - _random(rng, network)) >= ratio
    m = cfg[CFG_NAKAGAMI_M]
    return _gammavariate(rng, network, m, 1.0 / m) >= ratio


def _earliest_idle(medium, counts, t, duration):
    """Earliest time >= ``t`` from which the medium is idle for ``duration`` seconds."""
    count = counts[COUNT_MEDIUM]
    i = _bisect_right(medium[1], count, t)
    x = t
    while i < count and medium[0, i] < x + duration:
        x = max(x, medium[1, i])
        i += 1
    return x


def _reserve(medium, counts, start, end):
    count = counts[COUNT_MEDIUM]
    i = _bisect_left(medium[0], count, start)
    for k in range(count, i, -1):          # shift the later ones up (most go in at the end)
        medium[0, k], medium[1, k] = medium[0, k - 1], medium[1, k - 1]
    medium[0, i], medium[1, i] = start, end
    counts[COUNT_MEDIUM] = count + 1


def _forget_before(medium, counts, t):
    count = counts[COUNT_MEDIUM]
    i = _bisect_left(medium[1], count, t)
    if i > 256:
        for k in range(count - i):
            medium[0, k], medium[1, k] = medium[0, k + i], medium[1, k + i]
        counts[COUNT_MEDIUM] = count - i


def _note(log, kind, node, t, peer):
    """Keep one event of the packet being sent, when ``log`` has a row for it."""
    count = int(log[0, 0])
    if count + 1 < log.shape[0]:
        log[count + 1, 0], log[count + 1, 1], log[count + 1, 2], log[count + 1, 3] = kind, node, t, peer
        log[0, 0] = count + 1


def _unicast(cfg, rng, motion, counts, kinds, medium, log, a, b, t, frame_bytes):
    """One 802.11 DCF exchange ``a -> b`` queued at ``t``: (first reception at ``b`` or NaN,
    whether an ACK came back, time the sender is done with the frame, the first attempt's start,
    the attempts made). The receiver may hold the frame although every ACK was lost; the sender
    then sees a failure all the same. Its attempts and the reception go to ``log``."""
    data_s = PLCP_S + frame_bytes * 8 / cfg[CFG_DATA_BPS]
    exchange_s = data_s + SIFS_S + cfg[CFG_ACK_S]
    cw, backoff, ready = int(cfg[CFG_CW_MIN]), 0, t
    received, first = math.nan, t
    for attempt in range(int(cfg[CFG_RETRY_LIMIT])):
        wait = DIFS_S + backoff * SLOT_S
        start = _earliest_idle(medium, counts, ready, wait + exchange_s) + wait
        if attempt == 0:
            first = start
            if start - t > cfg[CFG_MAC_QUEUE_MAX_DELAY]:
                _note(log, EVENT_DROPPED, a, t, -1)
                return math.nan, True, t, t, 0    # expired in the MAC queue: dropped, the link is fine
        _reserve(medium, counts, start, start + exchange_s)
        _note(log, EVENT_ATTEMPT, a, start, b)
        end = start + data_s
        if _received(cfg, rng, motion, counts, kinds, a, b, start):
            if math.isnan(received):
                received = end + distance(cfg, rng, motion, counts, kinds, a, b, start) / SPEED_OF_LIGHT_MPS
                _note(log, EVENT_RECEIVED, b, received, -1)
            if _received(cfg, rng, motion, counts, kinds, b, a, end + SIFS_S):
                return received, True, start + exchange_s, first, attempt + 1
        cw = min(2 * cw + 1, int(cfg[CFG_CW_MAX]))
        backoff = _randint(rng, rng.shape[0] - 1, 0, cw)
        ready = end + cfg[CFG_ACK_TIMEOUT]
    return received, False, ready, first, int(cfg[CFG_RETRY_LIMIT])


def _mac_free(busy, node, t):
    """When ``node``'s MAC takes a frame handed to it at ``t`` [s]: after every frame handed down
    before ``t`` that it is still busy with."""
    moved = True
    while moved:
        moved = False
        for k in range(busy.shape[1]):
            if busy[node, k, 0] <= t < busy[node, k, 1]:
                t = busy[node, k, 1]
                moved = True
    return t


def _mac_took(busy, node, handed, done):
    """``node``'s MAC had a frame from ``handed`` until ``done`` [s] (replaces the one done first)."""
    oldest = 0
    for k in range(1, busy.shape[1]):
        if busy[node, k, 1] < busy[node, oldest, 1]:
            oldest = k
    busy[node, oldest, 0], busy[node, oldest, 1] = handed, done


# -- DSR ----------------------------------------------------------------------------------------
def _flood(cfg, rng, motion, counts, kinds, src, dst, t, propagate, heard, copies, arrivals):
    """A route request from ``src`` at ``t``: the copies the destination answers, as paths
    (``copies[k]``: hops + 1, nodes) and arrivals at ``dst``, sorted by arrival; their number.
    Every other node rebroadcasts the first copy it hears once, after a random jitter. As ns-3's
    DSR, the destination of a propagating request answers its first copy only: it records the
    request's id (in ``heard``, with the nodes that forwarded it) and drops later copies and the
    discovery's retries as duplicates; a non-propagating request (TTL 0) is never recorded, so
    every one that reaches the destination is answered."""
    nodes = heard.shape[0]
    rate_bps = cfg[CFG_BROADCAST_BPS]
    heard[src] = True
    queued = np.zeros(nodes, np.bool_)     # each node is queued once at most: it is heard then
    when_at = np.zeros(nodes)
    paths = np.zeros((nodes, nodes + 1), np.int64)
    queued[src] = True
    when_at[src] = t
    paths[src, 0], paths[src, 1] = 1, src
    found = 0
    while queued.any():
        node = -1
        for k in range(nodes):             # the earliest (time, node), as the heap pops it
            if queued[k] and (node < 0 or when_at[k] < when_at[node]):
                node = k
        queued[node] = False
        when = when_at[node]
        length = paths[node, 0]
        airtime = DIFS_S + PLCP_S + (MAC_BYTES + LLC_BYTES + 20 + DSR_REQUEST_BYTES
                                     + ADDRESS_BYTES * length) * 8 / rate_bps
        arrival = when + airtime
        for other in range(nodes):
            if (heard[other] and (propagate or other != dst)) or \
                    not _received(cfg, rng, motion, counts, kinds, node, other, when):
                continue
            if other == dst:
                copies[found, :length + 1] = paths[node, :length + 1]
                copies[found, 0] = length + 1
                copies[found, length + 1] = other
                arrivals[found] = arrival
                found += 1
                continue
            heard[other] = True
            if propagate:
                paths[other, :length + 1] = paths[node, :length + 1]
                paths[other, 0] = length + 1
                paths[other, length + 1] = other
                when_at[other] = arrival + _uniform(rng, rng.shape[0] - 1, 0.0, cfg[CFG_JITTER])
                queued[other] = True
    for k in range(1, found):              # a stable sort by arrival
        j = k
        while j > 0 and arrivals[j - 1] > arrivals[j]:
            arrivals[j - 1], arrivals[j] = arrivals[j], arrivals[j - 1]
            row = copies[j - 1].copy()
            copies[j - 1] = copies[j]
            copies[j] = row
            j -= 1
    if propagate and found > 0:
        heard[dst] = True
        return 1
    return found


def _reply(cfg, rng, motion, counts, kinds, medium, route, t):
    """The route reply from the route's destination back to its source; arrival or NaN."""
    length = route[0]
    frame = MAC_BYTES + LLC_BYTES + 20 + DSR_REQUEST_BYTES + ADDRESS_BYTES * length
    at = t
    unlogged = np.zeros((1, 4))
    for k in range(length, 1, -1):
        received, _, _, _, _ = _unicast(cfg, rng, motion, counts, kinds, medium, unlogged, route[k], route[k - 1],
                                        at, frame)
        if math.isnan(received):
            return math.nan
        at = received
    return at


def _learn(links, versions, node, route, t):
    """``node`` adds the links of ``route`` (hops + 1, nodes) to its link cache at ``t``."""
    for k in range(1, route[0]):
        a, b = route[k], route[k + 1]
        since, until = links[node, a, b, 0], links[node, a, b, 1]
        if math.isnan(since) or until <= t or since > t:
            links[node, a, b, 0], links[node, a, b, 1] = t, math.inf
            versions[node] += 1


def _discover(cfg, rng, motion, counts, kinds, medium, links, versions, searches, search_times, heard,
              src, dst, t):
    """Route discovery for a packet at ``t``: whether a route reply came within the send buffer
    timeout (its links, and the requests' at the destination, are then cached).

    As in DSR, discovery is one schedule of requests per destination, not one per packet: a
    packet that finds no route joins the discovery under way (its requests spaced by the doubling
    request period), and only a route found ends it. So after a few failed requests the next one
    is seconds away, and an outage outlasts the break that caused it.
    """
    nodes = versions.shape[0]
    search, times, search_heard = searches[src, dst], search_times[src, dst], heard[src, dst]
    if search[0] == 0 or t >= times[0]:    # none under way, or the last one has ended
        search[0], search[1], search[2], search[3] = 1, 0, 0, 0
        times[0], times[1] = t, cfg[CFG_REQUEST_PERIOD]
        search_heard[:] = False
    copies = np.zeros((nodes, nodes + 1), np.int64)
    arrivals = np.zeros(nodes)
    backwards = np.zeros(nodes + 1, np.int64)
    while search[3] == 0 and times[0] - t <= cfg[CFG_SEND_BUFFER_TIMEOUT]:
        found = False
        flood_heard = search_heard if search[1] else np.zeros(nodes, np.bool_)
        for c in range(_flood(cfg, rng, motion, counts, kinds, src, dst, times[0], search[1] == 1, flood_heard,
                              copies, arrivals)):
            path = copies[c]
            length = path[0]
            backwards[0] = length
            backwards[1:length + 1] = path[length:0:-1]
            _learn(links, versions, dst, backwards, arrivals[c])
            replied = _reply(cfg, rng, motion, counts, kinds, medium, path, arrivals[c])
            if not math.isnan(replied):
                _learn(links, versions, src, path, replied)
                found = True
        if found:
            search[0] = 0
            return True
        if search[1] == 0:
            times[0] += cfg[CFG_NONPROP_TIMEOUT]
            search[1] = 1
        else:
            times[0] += times[1]
            times[1] = min(2.0 * times[1], cfg[CFG_MAX_REQUEST_PERIOD])
            search[2] += 1
            search[3] = 1 if search[2] >= int(cfg[CFG_REQUEST_RETRIES]) else 0
    return False


def _shortest(links, versions, paths, path_spans, src, dst, t):
    """The fewest-hop path from ``src`` to ``dst`` over the links ``src`` knows at ``t``, in
    ``paths[src, dst]`` (hops + 1, or -1 when there is none). The usable links change only when
    the cache does or when ``t`` passes one of their learn or break times, so the answer is kept
    for that long (most packets reuse it)."""
    kept, span = paths[src, dst], path_spans[src, dst]
    if kept[0] == versions[src] and span[0] <= t < span[1]:
        return kept
    nodes = versions.shape[0]
    usable = np.zeros((nodes, nodes), np.bool_)
    next_change = math.inf
    cache = links[src]
    for a in range(nodes):
        for b in range(nodes):
            since, until = cache[a, b, 0], cache[a, b, 1]
            if math.isnan(since):
                continue
            if since <= t < until:
                usable[a, b] = True
                next_change = min(next_change, until)
            elif since > t:
                next_change = min(next_change, since)
    previous = np.full(nodes, -1, np.int64)
    previous[src] = src
    frontier = np.zeros(nodes, np.int64)
    following = np.zeros(nodes, np.int64)
    frontier[0], size = src, 1
    while size > 0 and previous[dst] < 0:
        grown = 0
        for f in range(size):
            a = frontier[f]
            for b in range(nodes):
                if usable[a, b] and previous[b] < 0:
                    previous[b] = a
                    following[grown] = b
                    grown += 1
        frontier[:grown] = following[:grown]
        size = grown
    kept[0] = versions[src]
    span[0], span[1] = t, next_change
    if previous[dst] < 0:
        kept[1] = -1
        return kept
    hops = 0
    node = dst
    while node != src:
        node = previous[node]
        hops += 1
    kept[1] = hops + 1
    node = dst
    for k in range(hops + 1, 0, -1):
        kept[1 + k] = node
        node = previous[node]
    return kept


def _route(cfg, rng, motion, counts, kinds, medium, links, versions, paths, path_spans, searches, search_times,
           heard, src, dst, t):
    """The route to use at ``t`` from ``src``'s link cache (now, or as soon as a link it has
    learned makes one), discovering one when the cache holds none: (hops + 1 and nodes, or -1;
    the time it is valid from)."""
    nodes = versions.shape[0]
    for attempt in range(2):
        kept = _shortest(links, versions, paths, path_spans, src, dst, t)
        if kept[1] > 0:
            return kept[1:].copy(), t
        cache = links[src]
        later = np.empty(nodes * nodes)
        size = 0
        for a in range(nodes):
            for b in range(nodes):
                since, until = cache[a, b, 0], cache[a, b, 1]
                if since > t and until > since:
                    later[size] = since
                    size += 1
        later = np.sort(later[:size])
        for k in range(size):
            if k > 0 and later[k] == later[k - 1]:
                continue
            kept = _shortest(links, versions, paths, path_spans, src, dst, later[k])
            if kept[1] > 0:
                return kept[1:].copy(), later[k]
        if attempt == 0 and not _discover(cfg, rng, motion, counts, kinds, medium, links, versions, searches,
                                          search_times, heard, src, dst, t):
            break
    return np.full(1, -1, np.int64), t


def _shorten(cfg, rng, motion, counts, kinds, medium, links, versions, shortcuts, route, hop, src, t, tries):
    """Automatic route shortening, as ns-3's DSR does it: every relay further along ``route`` than
    the next hop of hop ``hop`` (never the destination itself) that overhears one of the hop's
    ``tries`` attempts (from ``t``) looks up its gratuitous reply table. Unless it holds off a reply
    to the source, it sends one straight to the source (ns-3 takes the frame's IP source, which
    DSR keeps as the packet's source on every hop, for the node it heard), and its arrival teaches
    the source the route from itself to that relay directly, then on as before. Either way the
    hold-off then runs until ``CFG_GRAT_HOLDOFF`` after the overheard frame, so a relay that keeps
    overhearing the source's packets at least that often replies once (``FindAndUpdate``)."""
    length = route[0]
    a = route[1 + hop]
    back = np.empty(3, np.int64)                  # the reply's route: the source, the relay
    back[0], back[1] = 2, src
    for j in range(length - 1, hop + 2, -1):
        c = route[j]
        heard = False
        for _ in range(tries):
            if _received(cfg, rng, motion, counts, kinds, a, c, t):
                heard = True
                break
        if not heard:
            continue
        held_off = shortcuts[c, src] >= t
        shortcuts[c, src] = max(shortcuts[c, src], t + cfg[CFG_GRAT_HOLDOFF])
        if held_off:
            continue
        back[2] = c
        arrived = _reply(cfg, rng, motion, counts, kinds, medium, back, t)
        if not math.isnan(arrived):
            shorter = np.empty(length + 1, np.int64)
            shorter[0] = 2 + length - j
            shorter[1] = src
            shorter[2:shorter[0] + 1] = route[j:length + 1]
            _learn(links, versions, src, shorter, arrived)


def _data_frame_bytes(carried, route_length):
    """The MAC frame [bytes] of a data packet whose IP datagram carries ``carried`` bytes past its
    header, along a source route of ``route_length`` nodes (hops + 1)."""
    return carried + IP_BYTES + LLC_BYTES + MAC_BYTES + DSR_FIXED_BYTES + ADDRESS_BYTES * route_length


def _break(cfg, links, versions, src, a, b, hop, t):
    """Link ``a -> b`` failed at ``t``: the route error reaches the source after crossing ``hop``
    hops back and removes the link from its cache."""
    learned = t + hop * (DIFS_S + PLCP_S + 60 * 8 / cfg[CFG_DATA_BPS])
    for x, y in ((a, b), (b, a)):
        since, until = links[src, x, y, 0], links[src, x, y, 1]
        if not math.isnan(since):
            links[src, x, y, 1] = min(until, max(learned, since))
            versions[src] += 1


def send(cfg, rng, motion, counts, kinds, medium, links, versions, paths, path_spans, searches, search_times,
         heard, held, shortcuts, busy, sender, log, src, dst, t, size_bytes):
    """Delivery time [s] at ``dst`` of a packet ``src`` sends at ``t`` [s], NaN (lost), or
    NEEDS_ROOM before anything but drawing legs is done when ``motion`` lacks the rows for the
    way-point legs up to CFG_LOOKAHEAD after ``t`` and LEGS_PER_PACKET more for a node, or
    ``medium`` the CFG_MEDIUM_PER_PACKET reservations a fragment can add. ``sender[0]`` is then
    when ``src`` is done with the packet (its last fragment's first hop), ``sender[1]`` when the
    last exchange of the packet along the route is (the medium it took is free again); ``log``
    its events. With ``CFG_HOLD`` a node that still holds its previous data packet for the next
    hop (``held``) drops this one before its MAC sees it; a frame waits for its node's MAC
    (``busy``). With ``CFG_SALVAGE`` a node whose link broke under a single-fragment packet sends
    it on over another route from its own link cache (up to MAX_SALVAGE times)."""
    log[0, 0] = 0.0
    sender[0] = t
    sender[1] = t
    _forget_before(medium, counts, t - MEDIUM_KEEP_S)
    ahead = t + cfg[CFG_LOOKAHEAD]
    for node in range(motion.shape[0]):    # legs drawn ahead: the same legs, whenever they are drawn
        if kinds[node, 0] == MOVES_WAYPOINT and motion[node, counts[node] - 1, 5] < ahead and \
                not extend_legs(cfg, rng, motion, counts, node, ahead):
            return NEEDS_ROOM
    payload = int(cfg[CFG_PAYLOAD])
    if payload == 0:
        payload = size_bytes
    datagram = payload + IP_UDP_BYTES - IP_BYTES          # what IP carries: the UDP header and the payload
    room = int(cfg[CFG_MTU]) - IP_BYTES
    fragments = max(1, (datagram + room - 1) // room)
    if counts[COUNT_MEDIUM] + fragments * cfg[CFG_MEDIUM_PER_PACKET] > medium.shape[1] or \
            counts[:-1].max() + LEGS_PER_PACKET > motion.shape[1]:
        return NEEDS_ROOM
    route, valid_from = _route(cfg, rng, motion, counts, kinds, medium, links, versions, paths, path_spans,
                               searches, search_times, heard, src, dst, t)
    length = route[0]
    if length < 0:
        return math.nan
    start = max(t, valid_from)
    arrival = start
    for fragment in range(fragments):                     # back to back at the source, along one route
        frame = _data_frame_bytes(min(room, datagram - fragment * room), length)
        at = start
        hop = 0
        behind = 0                                        # hops from src to the node this route starts at
        salvaged = 0
        while hop < length - 1:
            a, b = route[1 + hop], route[2 + hop]
            queued = at
            if fragment == 0 and cfg[CFG_HOLD] > 0.0 and queued < held[a, b]:
                return math.nan                   # DSR still holds the last one for b: this one never reaches the MAC
            _note(log, EVENT_QUEUED, a, queued, -1)
            received, acked, done, first, tries = _unicast(cfg, rng, motion, counts, kinds, medium, log, a, b,
                                                           _mac_free(busy, a, queued), frame)
            _mac_took(busy, a, queued, done)
            if fragment == 0 and cfg[CFG_SHORTEN] > 0.0 and behind == 0 and hop + 4 <= length:
                _shorten(cfg, rng, motion, counts, kinds, medium, links, versions, shortcuts, route, hop, src, first,
                         tries)
            for retry in range(1, int(cfg[CFG_MAINTENANCE_RETRIES]) + 1):
                if acked or not math.isnan(received):   # as ns-3's DSR: again only if the next hop never
                    break                                # got it (though its every ACK may have been lost)
                again_at = max(done, queued + retry * cfg[CFG_MAINTENANCE_TIMEOUT])
                _note(log, EVENT_QUEUED, a, again_at, -1)
                again, acked, done, _, _ = _unicast(cfg, rng, motion, counts, kinds, medium, log, a, b,
                                                    _mac_free(busy, a, again_at), frame)
                _mac_took(busy, a, again_at, done)
                received = again if math.isnan(received) else received
            if a == src:
                sender[0] = done
                start = done                              # the next fragment leaves when this one has
            sender[1] = max(sender[1], done)
            if fragment == fragments - 1:
                held[a, b] = max(held[a, b], done if math.isnan(received) else received)
            if not math.isnan(received):
                at = received
                hop += 1
                continue
            if acked:
                return math.nan
            _break(cfg, links, versions, src, a, b, behind + hop, done)   # route maintenance gives up
            if cfg[CFG_SALVAGE] == 0.0 or fragments > 1 or salvaged == MAX_SALVAGE:
                return math.nan
            if a != src:
                _break(cfg, links, versions, a, a, b, 0, done)            # and a's own cache knows at once
            at = max(done, queued + (cfg[CFG_MAINTENANCE_RETRIES] + 1) * cfg[CFG_MAINTENANCE_TIMEOUT])
            kept = _shortest(links, versions, paths, path_spans, a, dst, at)
            if kept[1] <= 0:
                return math.nan                   # no other route in a's cache: dropped
            route = kept[1:].copy()               # salvaged: on over the other route, from a
            length = route[0]
            frame = _data_frame_bytes(datagram, length)
            behind += hop
            hop = 0
            salvaged += 1
        arrival = max(arrival, at)
    return arrival if arrival - t <= cfg[CFG_LOST_AFTER] else math.nan


def reference_protocol(cfg, rng, motion, counts, kinds, medium, links, versions, paths, path_spans, searches,
                       search_times, heard, held, shortcuts, busy, sender, log, src, dst, start, period, size_bytes,
                       out, progress):
    """The reference protocol in one call, packet by packet as :func:`send` called for each: a
    ``size_bytes`` packet ``src`` sends every ``period`` [s] from ``start``, answered by ``dst``
    the moment it arrives. Row k of ``out`` becomes (its arrival, its answer's arrival, NaN where
    lost, the ``src``-``dst`` distance [m] when it was sent). Goes on from packet ``progress[0]``
    (its answer alone when ``progress[1]`` is 1) and stops there, returning False, where a send
    needs room; True when every row is done."""
    for k in range(progress[0], out.shape[0]):
        sent = start + k * period
        if progress[1] == 0:
            arrived = send(cfg, rng, motion, counts, kinds, medium, links, versions, paths, path_spans, searches,
                           search_times, heard, held, shortcuts, busy, sender, log, src, dst, sent, size_bytes)
            if arrived == NEEDS_ROOM:
                progress[0] = k
                return False
            out[k, 0] = arrived
            out[k, 1] = math.nan
            progress[1] = 1
        if not math.isnan(out[k, 0]):
            answered = send(cfg, rng, motion, counts, kinds, medium, links, versions, paths, path_spans, searches,
                            search_times, heard, held, shortcuts, busy, sender, log, dst, src, out[k, 0], size_bytes)
            if answered == NEEDS_ROOM:
                progress[0] = k
                return False
            out[k, 1] = answered
        out[k, 2] = distance(cfg, rng, motion, counts, kinds, src, dst, sent)
        progress[1] = 0
    progress[0] = out.shape[0]
    return True


_twist = scalar_core(_twist)
_genrand = inline_core(_genrand)
_random = inline_core(_random)
_uniform = scalar_core(_uniform)
_randint = scalar_core(_randint)
_gammavariate = scalar_core(_gammavariate)
_split = inline_core(_split)
_exact_product = inline_core(_exact_product)
hypot = scalar_core(hypot)
_bisect_left = inline_core(_bisect_left)
_bisect_right = inline_core(_bisect_right)
extend_legs = scalar_core(extend_legs)
position = inline_core(position)
distance = inline_core(distance)
_received = inline_core(_received)
_note = inline_core(_note)
_data_frame_bytes = inline_core(_data_frame_bytes)
_earliest_idle = scalar_core(_earliest_idle)
_reserve = scalar_core(_reserve)
_forget_before = scalar_core(_forget_before)
_mac_free = inline_core(_mac_free)
_mac_took = inline_core(_mac_took)
_unicast = scalar_core(_unicast)
_flood = scalar_core(_flood)
_reply = scalar_core(_reply)
_learn = scalar_core(_learn)
_discover = scalar_core(_discover)
_shortest = scalar_core(_shortest)
_route = scalar_core(_route)
_shorten = scalar_core(_shorten)
_break = scalar_core(_break)
send = scalar_core(send)
reference_protocol = scalar_core(reference_protocol)
