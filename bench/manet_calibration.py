"""The fast MANET model against ns-3, scenario by scenario: the calibration criteria.

    .venv/bin/python bench/manet_calibration.py [--seeds 1-5] [--rates 1,11] [--fast-seeds 1-5] [--by-distance] [--terms]
        [--same-movements]

For each scenario (mobile with fading, mobile without fading, fixed 30 m with fading, fixed
110 m with fading, where relays carry every packet) and rate, runs the reference protocol (2400
state packets, each answered) through the fast model and compares it with ns-3 over the same
seeds pooled: state one-way median (goal within 15 %) and p95 (within 30 %), round-trip loss
(within a factor 2), the loss bursts (share of lost packets in bursts of 1, 2-4, 5-19, 20-99 and
100+ packets) and the machine-controller distance (two-sample KS statistic, goal <= 0.1). The
ns-3 side is the packet-level reference traces where they exist (the engine reproduces them byte
for byte: bench/ns3_reference.py), else the engine's runs kept in ``tests/data/ns3-engine-traces``
(seeds 6-10 of every scenario, 11-40 of the two where a run may lose its route for good, mobile
with fading and fixed 110 m, whose figures only 40 seeds settle), else the engine itself
(``pip install '.[ns3]'``).

The reference's distances come from ten node pairs (five seeds, two mobility draws), too few to
tell two random way-point implementations apart; ``--mobility`` compares the fast model's random
way-point with ns-3's ``RandomWaypointMobilityModel`` over 500 node pairs each instead. With
``--same-movements`` the fast model's nodes replay ns-3's own movements of each seed (recorded
from the engine once and kept in ``reports/ns3-movements``), so that the two models are compared
on the same geometry, packet for packet in time, and what remains is the protocols'; each
scenario then also says how much of each engine's run is in outages (100 round-trip losses in a
row or more: a route lost for good, which a seed may or may not meet) and compares the delays and
the loss over the packets where neither engine is in one. ``--terms`` splits the state packets'
one-way delay into terms (route, queue, access, retry, air, relay, maintenance:
``network_emulator.delay_terms``) from ns-3's MAC and PHY events and the fast model's, and says
where the lost ones were lost. ``--record-engine`` runs ns-3 for the seeds and scenarios the
reference lacks and keeps them in ``tests/data/ns3-engine-traces`` (and their movements), for the
tests to check the model on seeds it was not tuned on.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from scipy import stats

from network_emulator.calibration import (
    BURST_BINS,
    OUTAGE_PACKETS,
    SCENARIOS,
    both_connected,
    burst_shares,
    distances,
    movements_name,
    round_trip_lost,
    trace_name,
)
from network_emulator.delay_terms import (
    LOSSES,
    OTHER_FRAMES,
    OVERLAPS,
    TERMS,
    fast_terms,
    ns3_terms,
    shared_air,
    term_figures,
)
from network_emulator.manet import (
    CONTROLLER,
    MACHINE,
    ManetChannel,
    ManetNetwork,
    ManetParams,
    Movements,
    RandomWaypoint,
    Track,
    read_movements,
    write_movements,
)
from network_emulator.ns3_engine import Ns3Params, simulate_movements, simulate_seeds
from network_emulator.traces import PacketTrace, load_trace, record_trace, trace_figures, write_trace

REFERENCE = Path(__file__).resolve().parents[1] / "tests" / "data" / "ns3-traces"
ENGINE_TRACES = REFERENCE.with_name("ns3-engine-traces")   # the engine's runs beyond the reference's seeds
MOVEMENTS = Path(__file__).resolve().parents[1] / "reports" / "ns3-movements"
TEST_MOVEMENTS = Path(__file__).resolve().parents[1] / "tests" / "data" / "ns3-movements"   # the tests' seeds


def seeds_of(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1)) if "," not in text else [int(s) for s in text.split(",")]


RECORDED_UNTIL_S = 620.0
"""How long ns-3's movements are recorded [s]: the reference protocol's 121 s, and the sweeps'
missions that replay them (up to their 600 s limit), with margin."""


def ns3_movements(settings: dict[str, object], seeds: list[int]) -> list[Movements]:
    """ns-3's node movements of each seed (they do not depend on the data rate), from the cache or
    recorded by the engine (in parallel, one child process per seed)."""
    def one(seed: int) -> Movements:
        name = movements_name(settings, seed)
        for kept in (TEST_MOVEMENTS / name, MOVEMENTS / name):
            if kept.exists():
                return read_movements(kept)
        movements = simulate_movements(Ns3Params(seed=seed, **settings),  # type: ignore[arg-type]
                                       until_s=RECORDED_UNTIL_S)
        write_movements(movements, MOVEMENTS / name, RECORDED_UNTIL_S)
        return movements
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        return list(pool.map(one, seeds))


FAST_CHANGES: dict[str, object] = {}
"""Fast-model parameters changed from their defaults for an experiment (``--fast-param``)."""


def fast_traces(settings: dict[str, object], rate: float, seeds: list[int],
                movements: list[Movements] | None = None) -> list[PacketTrace]:
    traces = []
    for k, seed in enumerate(seeds):
        network = ManetNetwork(ManetParams(data_rate_mbps=rate, seed=seed, **settings, **FAST_CHANGES),  # type: ignore[arg-type]
                               movements[k] if movements else None)
        traces.append(record_trace(ManetChannel(network, MACHINE, CONTROLLER), ManetChannel(network, CONTROLLER, MACHINE),
                                   packets=2400))
    return traces


def kept_trace(stem: str, rate: float, seed: int) -> Path | None:
    """ns-3's trace of a scenario, rate and seed if one is kept: the reference's, else the engine's."""
    return next((d / trace_name(stem, rate, seed) for d in (REFERENCE, ENGINE_TRACES)
                 if (d / trace_name(stem, rate, seed)).exists()), None)


def ns3_traces(stem: str, settings: dict[str, object], rate: float, seeds: list[int]) -> list[PacketTrace]:
    """ns-3's traces of the seeds: the kept ones (:func:`kept_trace`), else run by the engine now."""
    kept = [kept_trace(stem, rate, seed) for seed in seeds]
    missing = [seed for seed, path in zip(seeds, kept, strict=True) if path is None]
    params = Ns3Params(data_rate_mbps=rate, **settings)  # type: ignore[arg-type]
    ran = dict(zip(missing, (run.trace for run in simulate_seeds(params, missing)), strict=True)) if missing else {}
    return [load_trace(path) if path is not None else ran[seed] for seed, path in zip(seeds, kept, strict=True)]


def record_engine(labels: list[str], rates: list[float], seeds: list[int]) -> None:
    """Run the engine for the scenarios, rates and seeds the reference lacks and keep the traces
    (``tests/data/ns3-engine-traces``) and the node movements (``tests/data/ns3-movements``)."""
    ENGINE_TRACES.mkdir(parents=True, exist_ok=True)
    for label in labels:
        stem, settings = SCENARIOS[label]
        for seed in seeds:
            name = movements_name(settings, seed)
            if not (TEST_MOVEMENTS / name).exists():
                write_movements(ns3_movements(settings, [seed])[0], TEST_MOVEMENTS / name, RECORDED_UNTIL_S)
        for rate in rates:
            missing = [s for s in seeds if kept_trace(stem, rate, s) is None]
            runs = simulate_seeds(Ns3Params(data_rate_mbps=rate, **settings), missing)  # type: ignore[arg-type]
            for seed, run in zip(missing, runs, strict=True):
                write_trace(run.trace, ENGINE_TRACES / trace_name(stem, rate, seed))
                print(f"kept {trace_name(stem, rate, seed)}", flush=True)


DISTANCE_BINS_M = (0.0, 40.0, 60.0, 79.0, 100.0, 130.0, math.inf)


def loss_by_distance(traces: list[PacketTrace]) -> list[str]:
    """Round-trip loss [%] per machine-controller distance bin (:data:`DISTANCE_BINS_M`), "-" for none."""
    records = [r for t in traces for r in t.records if not math.isnan(r.dist_m)]
    out = []
    for lo, hi in zip(DISTANCE_BINS_M, DISTANCE_BINS_M[1:]):
        inside = [round_trip_lost(r) for r in records if lo <= r.dist_m < hi]
        out.append(f"{100.0 * sum(inside) / len(inside):5.1f}" if inside else "    -")
    return out


def mark(ok: bool) -> str:
    return "ok" if ok else "MISS"


NS3_MOBILITY = r"""
namespace mobility_check {
using namespace ns3;
static NodeContainer* g_nodes;
static std::vector<double>* g_out;
static void Sample(uint32_t pairs) {
    for (uint32_t k = 0; k < pairs; ++k) {
        g_out->push_back(g_nodes->Get(2 * k)->GetObject<MobilityModel>()->GetDistanceFrom(
            g_nodes->Get(2 * k + 1)->GetObject<MobilityModel>()));
    }
}
std::vector<double> Run(uint32_t pairs, double area, double period, double until) {
    RngSeedManager::SetSeed(12345);
    RngSeedManager::SetRun(1);
    std::vector<double> out;
    g_out = &out;
    NodeContainer nodes;
    nodes.Create(2 * pairs);
    g_nodes = &nodes;
    std::ostringstream uniform;
    uniform << "ns3::UniformRandomVariable[Min=0.0|Max=" << area << "]";
    ObjectFactory position;
    position.SetTypeId("ns3::RandomRectanglePositionAllocator");
    position.Set("X", StringValue(uniform.str()));
    position.Set("Y", StringValue(uniform.str()));
    Ptr<PositionAllocator> allocator = position.Create()->GetObject<PositionAllocator>();
    MobilityHelper moving;
    moving.SetMobilityModel("ns3::RandomWaypointMobilityModel",
                            "Speed", StringValue("ns3::UniformRandomVariable[Min=0.5|Max=2.0]"),
                            "Pause", StringValue("ns3::ConstantRandomVariable[Constant=1.0]"),
                            "PositionAllocator", PointerValue(allocator));
    moving.SetPositionAllocator(allocator);
    moving.Install(nodes);
    for (double t = 1.0; t < until; t += period) Simulator::Schedule(Seconds(t), &Sample, pairs);
    Simulator::Stop(Seconds(until));
    Simulator::Run();
    Simulator::Destroy();
    return out;
}
}
"""
PAIRS, SAMPLE_PERIOD_S, UNTIL_S = 500, 0.5, 121.0


def ns3_mobility_child() -> None:
    """In a child process: ns-3's random way-point, PAIRS node pairs, their distances as JSON."""
    from ns import ns  # here only: ns-3 takes seconds to import and runs once per process
    ns.cppyy.cppdef(NS3_MOBILITY)
    print(json.dumps(list(ns.cppyy.gbl.mobility_check.Run(PAIRS, 174.0, SAMPLE_PERIOD_S, UNTIL_S))))


def mobility_check() -> None:
    done = subprocess.run([sys.executable, __file__, "--mobility-child"], capture_output=True, text=True, check=True)
    ns3 = np.asarray(json.loads(done.stdout.strip().splitlines()[-1]))
    params = ManetParams()
    fast = []
    for pair in range(PAIRS):
        a = RandomWaypoint(params, random.Random(f"mobility-{pair}-0"))
        b = RandomWaypoint(params, random.Random(f"mobility-{pair}-1"))
        for t in np.arange(1.0, UNTIL_S, SAMPLE_PERIOD_S):
            (xa, ya), (xb, yb) = a.position(t), b.position(t)
            fast.append(math.hypot(xb - xa, yb - ya))
    ks = stats.ks_2samp(fast, ns3).statistic
    print(f"random way-point, {PAIRS} node pairs each, 1-121 s: distance median fast {np.median(fast):.1f} m, "
          f"ns-3 {np.median(ns3):.1f} m; KS {ks:.3f} {mark(ks <= 0.1)}")


def terms_table(labels: list[str], rates: list[float], seeds: list[int]) -> None:
    """Where the state packets' one-way delay goes, term by term, in ns-3 (its MAC and PHY events)
    and in the fast model on ns-3's movements of the same seeds."""
    print("state packets' one-way delay by term [ms]: mean over all delivered / mean over the slowest 5 %; "
          "fast model (ns-3's movements) vs ns-3")
    for label in labels:
        _, settings = SCENARIOS[label]
        movements = ns3_movements(settings, seeds)
        for rate in rates:
            runs = simulate_seeds(Ns3Params(data_rate_mbps=rate, **settings), seeds, events=True)  # type: ignore[arg-type]
            ns3 = [ns3_terms(run.events, [r.state_send for r in run.trace.records], rate * 1e6) for run in runs]
            fast = [fast_terms(ManetNetwork(ManetParams(data_rate_mbps=rate, seed=seed, **settings,  # type: ignore[arg-type]
                                                        **FAST_CHANGES),
                                            movements[k])) for k, seed in enumerate(seeds)]
            f, n = term_figures(fast), term_figures(ns3)
            print(f"{label:16s} {rate:4g} Mbps  delivered {f.packets} / {n.packets}  median {f.delay_ms[0]:.2f} / "
                  f"{n.delay_ms[0]:.2f}  p95 {f.delay_ms[1]:.2f} / {n.delay_ms[1]:.2f}  hops {f.hops:.2f} / {n.hops:.2f}")
            for name, fm, nm, ft, nt in zip(TERMS, f.mean_ms, n.mean_ms, f.tail_ms, n.tail_ms, strict=True):
                print(f"    {name:12s} {fm:7.2f} / {nm:7.2f}    slowest 5 %: {ft:7.2f} / {nt:7.2f}")
            print("    state packets lost [% of sent]: " + ", ".join(
                f"{where} {fl:.1f} / {nl:.1f}" for where, fl, nl in zip(LOSSES, f.lost_pct, n.lost_pct, strict=True)))
            print(flush=True)


SHARED_AIR_PACKETS = 600
"""Reference packets per run for ``--shared-air`` (30 s: ns-3's events of every frame are many)."""


def shared_air_table(labels: list[str], rates: list[float], seeds: list[int]) -> None:
    """ns-3's attempts over 40-90 m hops by what else is on the air, decoded against the fading-only
    rule the fast model applies to every attempt (its medium never carries two frames at once)."""
    print(f"ns-3's attempts over 40-90 m hops, seeds {seeds[0]}-{seeds[-1]}, {SHARED_AIR_PACKETS} packets each: "
          "share of the attempts, decoded / as fading alone decides [%]")
    for label in labels:
        _, settings = SCENARIOS[label]
        tracks = [[Track(course) for course in movements] for movements in ns3_movements(settings, seeds)]
        for rate in rates:
            params = Ns3Params(data_rate_mbps=rate, **settings)  # type: ignore[arg-type]
            runs = simulate_seeds(params, seeds, packets=SHARED_AIR_PACKETS, events=True)
            parts = [shared_air(run.events, lambda n, t, k=k: tracks[k][n].position(t), params)
                     for k, run in enumerate(runs)]
            attempts = [sum(p.attempts[i] for p in parts) for i in range(len(OVERLAPS))]
            total = sum(attempts)
            cells = []
            for i, name in enumerate(OVERLAPS):
                decoded, expected = sum(p.decoded[i] for p in parts), sum(p.expected[i] for p in parts)
                cells.append(f"{name} {100 * attempts[i] / total:4.1f} %: {100 * decoded / max(attempts[i], 1):4.1f} / "
                             f"{100 * expected / max(attempts[i], 1):4.1f}")
            met = [sum(p.met[i] for p in parts) for i in range(len(OTHER_FRAMES))]
            print(f"{label:16s} {rate:4g} Mbps  {total} attempts  " + "  ".join(cells)
                  + "\n    the other frames (% of the attempts meeting one): " + ", ".join(
                      f"{name} {100 * m / total:.1f}" for name, m in zip(OTHER_FRAMES, met, strict=True)), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1-5", help="ns-3 seeds (default 1-5, the reference's)")
    parser.add_argument("--fast-seeds", default=None, help="fast model seeds (default: the same)")
    parser.add_argument("--rates", default="1,11", help="data rates [Mbps] (default 1,11)")
    parser.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated scenario names")
    parser.add_argument("--mobility", action="store_true", help="only the random way-point check against ns-3")
    parser.add_argument("--by-distance", action="store_true",
                        help="also the round-trip loss by machine-controller distance, fast model and ns-3")
    parser.add_argument("--same-movements", action="store_true",
                        help="the fast model replays ns-3's node movements of each seed (needs the ns3 extra)")
    parser.add_argument("--terms", action="store_true",
                        help="the delay breakdown term by term, ns-3 (its MAC and PHY events) against the fast model "
                             "on ns-3's movements (needs the ns3 extra)")
    parser.add_argument("--shared-air", action="store_true",
                        help="ns-3's attempts by what else is on the air, decoded against the fading-only rule "
                             "(needs the ns3 extra)")
    parser.add_argument("--distance-floor", metavar="SEEDS",
                        help="only the end-node distance KS between ns-3's runs of --seeds and of these other seeds "
                             "(how far two independent draws of the mobility differ)")
    parser.add_argument("--record-engine", action="store_true",
                        help="run ns-3 for the seeds the reference lacks and keep the traces and movements in tests/data")
    parser.add_argument("--fast-param", action="append", default=[], metavar="NAME=JSON",
                        help="a fast-model parameter changed for an experiment, e.g. hold_until_received=false")
    parser.add_argument("--mobility-child", action="store_true", help=argparse.SUPPRESS)
    options = parser.parse_args()
    if options.mobility_child:
        ns3_mobility_child()
        return
    if options.mobility:
        mobility_check()
        return
    for change in options.fast_param:
        name, _, value = change.partition("=")
        FAST_CHANGES[name] = json.loads(value)
    seeds = seeds_of(options.seeds)
    if options.distance_floor:
        for label in options.scenarios.split(","):
            stem, settings = SCENARIOS[label]
            if settings["scenario"] == "fixed":
                continue
            a, b = (distances(ns3_traces(stem, settings, 1.0, seeds_of(x))) for x in (options.seeds, options.distance_floor))
            print(f"{label:16s} ns-3 seeds {options.seeds} against {options.distance_floor}: distance median "
                  f"{np.median(a):.1f} / {np.median(b):.1f} m, KS {stats.ks_2samp(a, b).statistic:.3f}")
        return
    if options.record_engine:
        record_engine(options.scenarios.split(","), [float(r) for r in options.rates.split(",")], seeds)
        return
    if options.shared_air:
        shared_air_table(options.scenarios.split(","), [float(r) for r in options.rates.split(",")], seeds)
        return
    if options.terms:
        terms_table(options.scenarios.split(","), [float(r) for r in options.rates.split(",")], seeds)
        return
    fast_seeds = seeds_of(options.fast_seeds) if options.fast_seeds else seeds
    bins = " ".join(f"{lo}-{hi}" if hi < 10**9 else f"{lo}+" for lo, hi in BURST_BINS)
    print(f"state one-way median / p95 [ms], round-trip loss [%], lost packets per burst length {bins} [%], "
          "distance KS; fast model vs ns-3")
    for label in options.scenarios.split(","):
        stem, settings = SCENARIOS[label]
        movements = ns3_movements(settings, fast_seeds) if options.same_movements else None   # any rate's
        for rate in (float(r) for r in options.rates.split(",")):
            fast, ns3 = fast_traces(settings, rate, fast_seeds, movements), ns3_traces(stem, settings, rate, seeds)
            f, n = trace_figures(fast), trace_figures(ns3)
            ok_median = abs(f.state_ms[1] / n.state_ms[1] - 1) <= 0.15
            ok_p95 = abs(f.state_ms[2] / n.state_ms[2] - 1) <= 0.30
            loss_ratio = (max(f.round_trip_loss_pct, 0.01) / max(n.round_trip_loss_pct, 0.01))
            ok_loss = 0.5 <= loss_ratio <= 2.0
            d_fast, d_ns3 = distances(fast), distances(ns3)
            ks = stats.ks_2samp(d_fast, d_ns3).statistic if d_fast.size and d_ns3.size else float("nan")
            print(f"{label:16s} {rate:4g} Mbps  median {f.state_ms[1]:7.2f} / {n.state_ms[1]:7.2f} {mark(ok_median):4s}  "
                  f"p95 {f.state_ms[2]:7.2f} / {n.state_ms[2]:7.2f} {mark(ok_p95):4s}  loss {f.round_trip_loss_pct:5.1f} / "
                  f"{n.round_trip_loss_pct:5.1f} {mark(ok_loss):4s}  bursts "
                  + "/".join(f"{v:.0f}" for v in burst_shares(fast)) + " vs "
                  + "/".join(f"{v:.0f}" for v in burst_shares(ns3))
                  + f"  distance median {np.median(d_fast):5.1f} / {np.median(d_ns3):5.1f} m, KS {ks:.3f} "
                  f"{mark(ks <= 0.1)}", flush=True)
            if options.same_movements:
                paired = both_connected(fast, ns3)
                print(f"    outages (>= {OUTAGE_PACKETS} losses in a row) {paired.outage_pct[0]:.1f} / "
                      f"{paired.outage_pct[1]:.1f} % of packets; where neither is in one ({paired.packets}): median "
                      "{:.2f} / {:.2f}  p95 {:.2f} / {:.2f}  loss {:.2f} / {:.2f}".format(
                          *paired.median_ms, *paired.p95_ms, *paired.loss_pct), flush=True)
            if options.by_distance:
                edges = " ".join(f"{lo:g}-{hi:g}" if hi < math.inf else f"{lo:g}+" for lo, hi in
                                 zip(DISTANCE_BINS_M, DISTANCE_BINS_M[1:]))
                print(f"    round-trip loss [%] by distance {edges} m: fast {' '.join(loss_by_distance(fast))} | "
                      f"ns-3 {' '.join(loss_by_distance(ns3))}", flush=True)


if __name__ == "__main__":
    main()
