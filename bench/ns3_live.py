"""ns-3 in real time against ns-3 in simulated time: the reference protocol through the live engine.

    .venv/bin/python bench/ns3_live.py [--packets 1200] [--scenario fixed30|mobile-fading] [--rate 11]

Runs the reference protocol (a 98-byte state packet every 50 ms from the machine, answered by the
remote side the moment it arrives) through :class:`~network_emulator.ns3_live.Ns3RealTime`, as the
live emulator drives it (a thread handing out ns-3's reports, the answer sent from it), then the
same scenario and seed through ns-3 in simulated time (:func:`~network_emulator.ns3_engine.simulate`),
side by side, and prints both traces' figures (one-way and round-trip delays measured on the wall
clock for the live run) and how far the real-time simulator lagged the wall clock. The two runs
draw the same random numbers but not at the same instants (packets enter the live engine when the
wall clock says), so they agree statistically, not packet by packet. Needs ``pip install '.[ns3]'``.
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time
from pathlib import Path

from network_emulator.ns3_engine import Ns3Params, simulate
from network_emulator.ns3_live import LAG_WARN_S, Ns3RealTime
from network_emulator.traces import PacketTrace, TraceFigures, TraceRecord, trace_figures, write_trace

SCENARIOS = {"fixed30": {"scenario": "fixed", "fixed_distance_m": 30.0, "fading": "rayleigh"},
             "mobile-fading": {"scenario": "mobile", "fading": "rayleigh"}}


def live_trace(params: Ns3Params, packets: int, period_s: float = 0.05) -> tuple[PacketTrace, list[dict[str, float]]]:
    """The reference protocol through the real-time engine; its trace [s since the first send]
    and its lag, once per second."""
    engine = Ns3RealTime(params)
    lock = threading.Lock()
    sent: dict[int, float] = {}
    state: dict[int, float] = {}
    ctrl: dict[int, float] = {}

    def state_arrives(seq: int, t_s: float) -> None:
        state[seq] = t_s
        engine.send(t_s, False, params.payload_bytes, lambda t: ctrl.setdefault(seq, t), lambda: None)

    pump = threading.Thread(target=lambda: [None for _ in iter(lambda: engine.pump(lock), False)], daemon=True)
    pump.start()
    lags = []
    distances: list[float] = []
    t0 = time.monotonic()
    for seq in range(packets):
        due = t0 + seq * period_s
        time.sleep(max(0.0, due - time.monotonic()))
        now = time.monotonic() - t0
        with lock:
            sent[seq] = now
            engine.send(now, True, params.payload_bytes, lambda t, seq=seq: state_arrives(seq, t), lambda: None)
            if seq % round(1.0 / period_s) == 0 and seq:
                lags.append(engine.take_lag())
                distances.append(engine.distance_m)
    time.sleep(params.lost_after_s)
    engine.close()
    pump.join(timeout=5)
    per_second = round(1.0 / period_s)
    records = tuple(TraceRecord(seq, sent[seq], state.get(seq), state.get(seq), ctrl.get(seq) if seq in state else None,
                                distances[min(seq // per_second, len(distances) - 1)] if distances else -1.0)
                    for seq in range(packets))
    return PacketTrace(records), lags


def describe(label: str, f: TraceFigures) -> str:
    return (f"{label:10s} state one-way median {f.state_ms[1]:7.2f} ms, p95 {f.state_ms[2]:7.2f} ms, p99 "
            f"{f.state_ms[3]:7.2f} ms; round trip median {f.round_trip_ms[1]:7.2f} ms; loss state "
            f"{f.state_loss_pct:5.1f} %, round trip {f.round_trip_loss_pct:5.1f} %")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--packets", type=int, default=1200, help="state packets (default 1200, one minute)")
    parser.add_argument("--scenario", choices=sorted(SCENARIOS), default="fixed30")
    parser.add_argument("--rate", type=float, default=11.0, help="data rate [Mbps] (default 11)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--trace", type=Path, help="also write both traces here (OUT-live.csv, OUT-simulated.csv)")
    options = parser.parse_args()
    params = Ns3Params(data_rate_mbps=options.rate, seed=options.seed, **SCENARIOS[options.scenario])  # type: ignore[arg-type]
    print(f"{options.scenario}, {options.rate:g} Mbps, seed {options.seed}, {options.packets} packets", flush=True)
    live, lags = live_trace(params, options.packets)
    print(describe("real time", trace_figures([live])), flush=True)
    simulated = simulate(params, packets=options.packets, start_s=1.0)
    print(describe("simulated", trace_figures([simulated.trace])))
    if options.trace:
        write_trace(live, options.trace.with_name(options.trace.stem + "-live.csv"))
        write_trace(simulated.trace, options.trace.with_name(options.trace.stem + "-simulated.csv"))
    p50, p99, worst = ([lag[k] for lag in lags if lag] for k in ("p50", "p99", "max"))
    behind = sum(1 for v in p99 if v > LAG_WARN_S * 1e3)
    print(f"real-time lag behind the wall clock, medians over 1-s periods: p50 {statistics.median(p50):.2f} ms, "
          f"p99 {statistics.median(p99):.2f} ms; worst period's p99 {max(p99):.2f} ms, max {max(worst):.2f} ms; "
          f"{behind} of {len(p99)} periods with p99 > {LAG_WARN_S * 1e3:g} ms")


if __name__ == "__main__":
    main()
