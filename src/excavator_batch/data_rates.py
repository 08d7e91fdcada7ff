"""``excavator-data-rates``: the paper's Figure 13 experiment, the base mission over the wireless
network at 802.11b's four data rates.

For each data rate and seed the default base mission runs in batch over the paper's Table 3
network (13 mobile nodes, DSR, fading; one network carries both directions), simulated by the fast
``manet`` model or, with ``--engine ns3``, co-simulated packet by packet in the real ns-3
(``pip install '.[ns3]'``), and the tracking error, packet loss and delay percentiles are collected. Writes
``table.md``, ``metrics.json`` and ``trajectories.png`` (actual trajectories against the
reference, one panel per rate, as the paper's Figure 13) into the output folder.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from excavator_base_control.mission import MissionError
from excavator_base_control.trajectory import TrajectoryError
from excavator_batch.config import DEFAULT_MISSION, DEFAULT_PARAMS, REPO_ROOT, load_stack_config
from excavator_batch.metrics import flow_metrics
from excavator_batch.runner import BatchResult, BatchRun
from excavator_common import names, topics
from excavator_common.cli import add_output, description
from excavator_common.params import ParameterFileError
from network_emulator.channels import ChannelConfigError
from network_emulator.manet import DATA_RATES_MBPS
from operator_console.mission import load_mission


@dataclass(frozen=True)
class RateRun:
    """One mission at one data rate and seed."""

    rate_mbps: float
    seed: int
    result: BatchResult

    def metrics(self) -> dict[str, Any]:
        r = self.result
        assert r.status is not None, "a data-rate run is a base mission"
        values: dict[str, Any] = {"rate_mbps": self.rate_mbps, "seed": self.seed, "state": r.status.state.value,
                                  "simulated_s": r.simulated_s, "mean_error_m": r.mean_error_m,
                                  "max_error_m": r.max_error_m}
        for direction, name in (("uplink", topics.ODOM), ("downlink", topics.CMD_VEL)):
            flow = flow_metrics(r.flows[name])
            values[direction] = {
                "topic": name, **{k: flow[k] for k in ("sent", "dropped", "loss_pct")},
                "delay_ms": {k: flow[f"delay_{k}_ms"] for k in ("p50", "p95", "p99", "max")}
                if r.flows[name].delivered else {}}
        return values


def manet_overrides(rate_mbps: float, seed: int, fading: str, engine: str = "manet") -> dict[str, dict[str, Any]]:
    """Parameters putting both directions over one paper-scenario network carrying, as in the paper,
    only the state and control flows; like the paper's runs, the mission rides through outages
    (automatic resume at the machine; paused and re-planned, not aborted, at the remote side)."""
    channel = {"model": engine, "data_rate_mbps": rate_mbps, "seed": seed, "fading": fading}
    emulator: dict[str, Any] = {"uplink.topics": [topics.ODOM], "downlink.topics": [topics.CMD_VEL]}
    for direction in ("uplink", "downlink"):
        emulator.update({f"{direction}.channel.{k}": v for k, v in channel.items()})
    return {names.NETWORK_EMULATOR: emulator, names.VELOCITY_CONTROLLER: {"loop.resume_policy": "automatic"},
            names.POSITION_CONTROLLER: {"mission.comm_loss_abort_s": 0.0}}


def run_rates(files: Sequence[Path], waypoints: Sequence[tuple[float, float]], rates: Sequence[float],
              seeds: Sequence[int], fading: str = "rayleigh", progress: bool = True,
              engine: str = "manet") -> list[RateRun]:
    runs = []
    for rate in rates:
        for seed in seeds:
            started = time.perf_counter()
            config = load_stack_config(files, manet_overrides(rate, seed, fading, engine))
            result = BatchRun(config, waypoints=waypoints).run()
            runs.append(RateRun(rate, seed, result))
            if progress:
                m = runs[-1].metrics()
                print(f"  {rate:4.1f} Mbps seed {seed}: {m['state']}, mean error {m['mean_error_m'] * 1e3:6.2f} mm, "
                      f"loss {m['uplink']['loss_pct']:4.1f} % / {m['downlink']['loss_pct']:4.1f} % "
                      f"({time.perf_counter() - started:.1f} s)", flush=True)
    return runs


def table(runs: Sequence[RateRun]) -> str:
    """Per rate, over its seeds: tracking error, loss and delay percentiles (seed mean; max of max)."""
    lines = ["| data rate [Mbps] | seeds | done | tracking error mean / max [mm] | loss odom / cmd_vel [%] "
             "| odom delay p50 / p95 / p99 / max [ms] | cmd_vel delay p50 / p95 / p99 / max [ms] |",
             "|---|---|---|---|---|---|---|"]
    for rate in sorted({r.rate_mbps for r in runs}):
        ms = [r.metrics() for r in runs if r.rate_mbps == rate]
        def delays(direction: str) -> str:
            d = [m[direction]["delay_ms"] for m in ms if m[direction]["delay_ms"]]
            if not d:
                return "-"
            return " / ".join(f"{np.mean([x[k] for x in d]):.2f}" for k in ("p50", "p95", "p99")) + \
                f" / {max(x['max'] for x in d):.0f}"
        done = sum(m["state"] == "done" for m in ms)
        lines.append(f"| {rate:g} | {len(ms)} | {done}/{len(ms)} | {np.mean([m['mean_error_m'] for m in ms]) * 1e3:.2f} / "
                     f"{max(m['max_error_m'] for m in ms) * 1e3:.1f} | "
                     f"{np.mean([m['uplink']['loss_pct'] for m in ms]):.2f} / "
                     f"{np.mean([m['downlink']['loss_pct'] for m in ms]):.2f} | {delays('uplink')} | {delays('downlink')} |")
    return "\n".join(lines) + "\n"


def plot(runs: Sequence[RateRun], path: Path) -> None:
    """Actual trajectories against the reference, one panel per data rate (the paper's Figure 13)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rates = sorted({r.rate_mbps for r in runs})
    fig, axes = plt.subplots(1, len(rates), figsize=(4.2 * len(rates), 4.2), squeeze=False)
    for ax, rate in zip(axes[0], rates):
        chosen = [r for r in runs if r.rate_mbps == rate]
        ref = np.asarray(chosen[0].result.reference)
        if len(ref):
            ax.plot(ref[:, 1], ref[:, 2], "k--", lw=1.2, label="reference")
        for r in chosen:
            xy = np.asarray(r.result.path)
            ax.plot(xy[:, 1], xy[:, 2], lw=0.9, label=f"seed {r.seed} ({r.result.mean_error_m * 1e3:.1f} mm)")
        ax.set_title(f"{rate:g} Mbps")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Actual trajectories of the excavator base under various data rates")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="excavator-data-rates", description=description(__doc__))
    parser.add_argument("--params-file", type=Path, action="append",
                        help=f"ROS parameter file, repeatable (default {DEFAULT_PARAMS.relative_to(REPO_ROOT)})")
    parser.add_argument("--mission", type=Path, default=DEFAULT_MISSION, help="mission file")
    parser.add_argument("--rates", type=float, nargs="+", default=list(DATA_RATES_MBPS), help="data rates [Mbps]")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5], help="network seeds per rate")
    parser.add_argument("--fading", choices=("rayleigh", "nakagami", "none"), default="rayleigh",
                        help="small-scale fading of the radio links (default rayleigh)")
    parser.add_argument("--engine", choices=("manet", "ns3"), default="manet",
                        help="the fast model (default) or the real ns-3, co-simulated (pip install '.[ns3]')")
    add_output(parser, "output folder for table.md, metrics.json and the figure (default reports/data-rates)",
               old=("--out",), default=REPO_ROOT / "reports" / "data-rates")
    options = parser.parse_args(argv)
    bad = [r for r in options.rates if r not in DATA_RATES_MBPS]
    if bad:
        parser.error(f"--rates {bad} are not 802.11b data rates; choose from {list(DATA_RATES_MBPS)}")
    files = options.params_file or [DEFAULT_PARAMS]
    try:
        mission = load_mission(options.mission, load_stack_config(files).position.workspace)
        print(f"base mission {mission.name!r} over the MANET ({'ns-3' if options.engine == 'ns3' else 'fast model'}), "
              f"{len(options.rates)} rates x {len(options.seeds)} seeds, fading {options.fading}:", flush=True)
        runs = run_rates(files, mission.waypoints, options.rates, options.seeds, options.fading, engine=options.engine)
    except (ParameterFileError, MissionError, ChannelConfigError, TrajectoryError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    options.output.mkdir(parents=True, exist_ok=True)
    text = table(runs)
    (options.output / "table.md").write_text(text)
    (options.output / "metrics.json").write_text(json.dumps([r.metrics() for r in runs], indent=2))
    plot(runs, options.output / "trajectories.png")
    print(text)
    print(f"wrote {options.output}/table.md, metrics.json, trajectories.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
