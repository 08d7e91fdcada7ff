"""The ns-3 engine against the packet-level reference: re-run every reference trace and compare.

    .venv/bin/python bench/ns3_reference.py [--only mobile_ray] [--workers 2]

For each trace in ``tests/data/ns3-traces`` (scenario, rate, seed in its name) runs the
engine with the same settings (``network_emulator.ns3_engine``, one child process per run) and
reports whether the per-packet records are identical, the largest difference otherwise, and the
wall time per run. Needs ``pip install '.[ns3]'``.
"""

from __future__ import annotations

import argparse
import re
import statistics
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from network_emulator.ns3_engine import Ns3Params, simulate
from network_emulator.traces import PacketTrace, load_trace

REFERENCE = Path(__file__).resolve().parents[1] / "tests" / "data" / "ns3-traces"
NAME = re.compile(r"(?P<scenario>mobile_ray|mobile_ld|fixed30_ray)_n3_arpstatic_r(?P<rate>[\d.]+)_s(?P<seed>\d+)\.csv\.gz")


def params_of(path: Path) -> Ns3Params:
    """The engine's parameters for one reference trace, from its file name."""
    match = NAME.fullmatch(path.name)
    if match is None:
        raise ValueError(f"not a reference trace name: {path.name}")
    scenario = match["scenario"]
    return Ns3Params(data_rate_mbps=float(match["rate"]), scenario="fixed" if scenario.startswith("fixed") else "mobile",
                     fixed_distance_m=30.0, fading="none" if scenario == "mobile_ld" else "rayleigh",
                     seed=int(match["seed"]))


def largest_difference(a: PacketTrace, b: PacketTrace) -> float:
    """Largest absolute difference of any time in two traces [s]; inf if a packet's fate differs."""
    worst = 0.0
    for x, y in zip(a.records, b.records, strict=True):
        for u, v in ((x.state_recv, y.state_recv), (x.ctrl_recv, y.ctrl_recv)):
            if (u is None) != (v is None):
                return float("inf")
            if u is not None and v is not None:
                worst = max(worst, abs(u - v))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="only traces whose name contains this")
    parser.add_argument("--workers", type=int, default=2)
    options = parser.parse_args()
    paths = sorted(p for p in REFERENCE.glob("*.csv.gz") if options.only in p.name)

    def one(path: Path) -> tuple[Path, float, float]:
        started = time.perf_counter()
        trace = simulate(params_of(path)).trace
        wall = time.perf_counter() - started
        return path, largest_difference(trace, load_trace(path)), wall

    identical = 0
    walls = []
    with ThreadPoolExecutor(max_workers=options.workers) as pool:
        for path, difference, wall in pool.map(one, paths):
            walls.append(wall)
            identical += difference == 0.0
            print(f"{path.name:42s} {'identical' if difference == 0.0 else f'differs by {difference:.3g} s'}"
                  f"  ({wall:.1f} s)", flush=True)
    print(f"{identical} of {len(paths)} traces identical packet by packet; wall time per run median "
          f"{statistics.median(walls):.1f} s (incl. the ns-3 import), {options.workers} at a time")


if __name__ == "__main__":
    main()
