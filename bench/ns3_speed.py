"""The fast MANET model against the ns-3 engine: run time of the same scenario, side by side.

    .venv/bin/python bench/ns3_speed.py [--seeds 1,2]

For every scenario (mobile with and without fading, fixed 30 m with fading, fixed 110 m where
relays carry every packet) at 1 and 11 Mbps, runs the reference protocol (2400 state packets,
each answered) through the fast model in process and through ns-3 (one child process per run),
alternately, and prints the wall time of each, the ratio (ns-3's simulation alone, and with its
7-15 s of import and set-up), and the round-trip loss of both. The fast model runs the protocol
as ``record_trace`` does, in one compiled call; "per packet" is the same run sent packet by
packet from Python, as the emulator and the batch runner send theirs (the same packets, checked).
A fast run takes milliseconds, so its time is the best of FAST_REPEATS runs; ns-3's is one run.
Needs ``pip install '.[ns3]'``. The fast model's compiled core is loaded (or compiled) once before
the first run, as a node does when it starts.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

from network_emulator.manet import CONTROLLER, MACHINE, ManetChannel, ManetNetwork, ManetParams, warm_up
from network_emulator.ns3_engine import Ns3Params, simulate
from network_emulator.traces import record_trace, trace_figures

FAST_REPEATS = 3
SCENARIOS = {"mobile, fading": {"scenario": "mobile", "fading": "rayleigh"},
             "mobile, no fading": {"scenario": "mobile", "fading": "none"},
             "fixed 30 m, fading": {"scenario": "fixed", "fixed_distance_m": 30.0, "fading": "rayleigh"},
             "fixed 110 m, fading": {"scenario": "fixed", "fixed_distance_m": 110.0, "fading": "rayleigh"}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1", help="comma-separated seeds (default 1)")
    parser.add_argument("--scenario", action="append", choices=list(SCENARIOS),
                        help="run this scenario only (repeat for more; default all)")
    options = parser.parse_args()
    seeds = [int(s) for s in options.seeds.split(",")]
    chosen = options.scenario or list(SCENARIOS)
    print(f"{'scenario':22s} {'Mbps':>4s} {'fast [s]':>9s} {'per packet [s]':>14s} {'ns-3 sim [s]':>12s} "
          f"{'ns-3 total [s]':>14s} {'ratio sim':>9s} {'ratio total':>11s}  round-trip loss fast / ns-3")
    worst = float("inf")
    warm_up()
    for label, settings in SCENARIOS.items():
        if label not in chosen:
            continue
        for rate in (1.0, 11.0):
            fast_s, packet_s, sim_s, total_s, fast_traces, ns3_traces = [], [], [], [], [], []
            for seed in seeds:
                params = ManetParams(data_rate_mbps=rate, seed=seed, **settings)  # type: ignore[arg-type]
                runs_s = []
                for _ in range(FAST_REPEATS):         # milliseconds a run: the best of a few, past the machine's noise
                    started = time.perf_counter()
                    network = ManetNetwork(params)
                    trace = record_trace(ManetChannel(network, MACHINE, CONTROLLER),
                                         ManetChannel(network, CONTROLLER, MACHINE), packets=2400)
                    runs_s.append(time.perf_counter() - started)
                fast_traces.append(trace)
                fast_s.append(min(runs_s))
                started = time.perf_counter()
                network = ManetNetwork(params)
                one_by_one = record_trace(ManetChannel(network, MACHINE, CONTROLLER),
                                          ManetChannel(network, CONTROLLER, MACHINE), packets=2400, in_core=False)
                packet_s.append(time.perf_counter() - started)
                if one_by_one != fast_traces[-1]:
                    raise SystemExit(f"{label}, {rate} Mbps, seed {seed}: the compiled protocol's packets differ "
                                     "from those sent one by one")
                started = time.perf_counter()
                run = simulate(Ns3Params(**dataclasses.asdict(params)))
                total_s.append(time.perf_counter() - started)
                sim_s.append(run.run_s)
                ns3_traces.append(run.trace)
            fast, packet, sim, total = (statistics.median(v) for v in (fast_s, packet_s, sim_s, total_s))
            worst = min(worst, sim / fast)
            print(f"{label:22s} {rate:4.0f} {fast:9.3f} {packet:14.3f} {sim:12.2f} {total:14.1f} {sim / fast:9.0f}x "
                  f"{total / fast:10.0f}x  {trace_figures(fast_traces).round_trip_loss_pct:5.1f} % / "
                  f"{trace_figures(ns3_traces).round_trip_loss_pct:5.1f} %", flush=True)
    print(f"smallest ratio (ns-3 simulation time / fast model): {worst:.0f}x (goal >= 100x)")


if __name__ == "__main__":
    main()
