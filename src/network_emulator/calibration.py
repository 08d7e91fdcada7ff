"""The fast MANET model against ns-3: the figures that compare two sets of reference-protocol
traces (``bench/manet_calibration.py`` and the calibration tests), beyond
:func:`~network_emulator.traces.trace_figures`.

* loss bursts: the share of the round-trip losses in runs of each length;
* outages: runs of :data:`OUTAGE_PACKETS` round-trip losses or more (a route lost for good or for
  long, which one run of a seed meets or not, so that a few seeds' losses are mostly a matter of
  which of them met one);
* :func:`both_connected`: two engines on the same node movements compared packet by packet where
  neither is in an outage;
* the machine-controller distances;
* the scenarios compared and the file names of ns-3's traces and node movements of each.

A round trip is lost when its answer never came or came more than 3 s after the state packet, as
in the reference figures.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from network_emulator.traces import PacketTrace, TraceRecord

SCENARIOS: dict[str, tuple[str, dict[str, object]]] = {
    "mobile-fading": ("mobile_ray", {"scenario": "mobile", "fading": "rayleigh"}),
    "mobile": ("mobile_ld", {"scenario": "mobile", "fading": "none"}),
    "fixed30-fading": ("fixed30_ray", {"scenario": "fixed", "fixed_distance_m": 30.0, "fading": "rayleigh"}),
    "fixed110-fading": ("fixed110_ray", {"scenario": "fixed", "fixed_distance_m": 110.0, "fading": "rayleigh"}),
}
"""The compared scenarios: name -> (the stem of their trace files, their ``manet`` parameters)."""
BURST_BINS = ((1, 1), (2, 4), (5, 19), (20, 99), (100, 10**9))
"""Loss-burst length bins [packets]: single losses, 2-4, 5-19, 20-99, 100 and more (outages)."""
OUTAGE_PACKETS = 100
"""A run of this many round-trip losses in a row is an outage (a route lost for good, or for long)."""
LOST_AFTER_S = 3.0


def trace_name(stem: str, rate_mbps: float, seed: int) -> str:
    """The file name of ns-3's trace of one scenario (its stem), rate and seed, as the reference's."""
    return f"{stem}_n3_arpstatic_r{rate_mbps:g}_s{seed}.csv.gz"


def movements_name(settings: dict[str, object], seed: int) -> str:
    """The file name of ns-3's node movements of one scenario (its parameters) and seed."""
    return "_".join(f"{k}-{v}" for k, v in sorted(settings.items())) + f"_s{seed}.json"


def round_trip_lost(r: TraceRecord) -> bool:
    """Whether a round trip is lost: no answer, or one more than 3 s after the state packet."""
    return r.ctrl_recv is None or r.ctrl_recv - r.state_send > LOST_AFTER_S


def _runs(trace: PacketTrace) -> list[tuple[int, int]]:
    """The runs of round-trip losses in a trace as (first index, length)."""
    runs, start = [], None
    for k, r in enumerate(trace.records):
        if round_trip_lost(r):
            start = k if start is None else start
        elif start is not None:
            runs.append((start, k - start))
            start = None
    if start is not None:
        runs.append((start, len(trace.records) - start))
    return runs


def burst_shares(traces: Sequence[PacketTrace]) -> list[float]:
    """Share of round-trip losses [%] in bursts of each length bin (:data:`BURST_BINS`)."""
    lengths = [n for trace in traces for _, n in _runs(trace)]
    total = sum(lengths)
    return [100.0 * sum(n for n in lengths if lo <= n <= hi) / total if total else 0.0 for lo, hi in BURST_BINS]


def outages(trace: PacketTrace) -> list[bool]:
    """Per packet, whether it falls in an outage (:data:`OUTAGE_PACKETS` losses in a row or more)."""
    inside = [False] * len(trace.records)
    for start, n in _runs(trace):
        if n >= OUTAGE_PACKETS:
            inside[start:start + n] = [True] * n
    return inside


@dataclass(frozen=True)
class Paired:
    """Two engines on the same node movements, packet by packet: each one's share of packets in
    outages [%]; over the ``packets`` outside an outage in both, each one's state one-way median
    and p95 [ms] and round-trip loss [%] (pairs: first engine, second engine)."""

    outage_pct: tuple[float, float]
    packets: int
    median_ms: tuple[float, float]
    p95_ms: tuple[float, float]
    loss_pct: tuple[float, float]


def both_connected(first: Sequence[PacketTrace], second: Sequence[PacketTrace]) -> Paired:
    """:class:`Paired` figures of two engines' traces of the same seeds and movements."""
    total = packets = 0
    in_outage = [0, 0]
    delays: tuple[list[float], list[float]] = ([], [])
    lost = [0, 0]
    for a, b in zip(first, second, strict=True):
        out_a, out_b = outages(a), outages(b)
        in_outage[0] += sum(out_a)
        in_outage[1] += sum(out_b)
        total += len(out_a)
        for pair, x, y in zip(zip(a.records, b.records, strict=True), out_a, out_b, strict=True):
            if x or y:
                continue
            packets += 1
            for k, r in enumerate(pair):
                lost[k] += round_trip_lost(r)
                if r.state_recv is not None:
                    delays[k].append(1e3 * (r.state_recv - r.state_send))

    def percentile(k: int, q: float) -> float:
        return float(np.percentile(delays[k], q)) if delays[k] else math.nan

    return Paired((100.0 * in_outage[0] / max(total, 1), 100.0 * in_outage[1] / max(total, 1)), packets,
                  (percentile(0, 50), percentile(1, 50)), (percentile(0, 95), percentile(1, 95)),
                  (100.0 * lost[0] / max(packets, 1), 100.0 * lost[1] / max(packets, 1)))


def distances(traces: Sequence[PacketTrace]) -> np.ndarray:
    """The machine-controller distance [m] at every state packet's send, where the trace has it."""
    return np.asarray([r.dist_m for t in traces for r in t.records if not math.isnan(r.dist_m)])
