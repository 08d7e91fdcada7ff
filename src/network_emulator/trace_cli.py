"""``excavator-trace``: record a per-packet trace from any channel model, or summarise a trace.

    excavator-trace record --params-file config/excavator.yaml --packets 2400 -o my.csv
    excavator-trace info tests/data/ns3-traces/fixed30_ray_n3_arpstatic_r11_s*.csv.gz

``record`` runs the reference protocol (a state packet every 0.05 s from t = 1 s, answered at once
by a control packet) through the emulator's uplink and downlink channels as configured in the
parameter files, and writes the reference CSV format; replay it with the channel model
``trace`` (``trace_file``, ``flow: state`` on the uplink, ``flow: control`` on the downlink).
With ``model: ns3`` the packets go through the real ns-3 (``pip install '.[ns3]'``), one child
process per seed (``--seeds 1-20`` writes one trace per seed, ``{seed}`` in the output name).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from excavator_common import names
from excavator_common.cli import description, subcommand
from excavator_common.params import ParameterFileError, load_parameter_files, node_parameters
from excavator_common.stats import percentiles
from network_emulator.channels import ChannelConfigError
from network_emulator.config import link_specs
from network_emulator.factory import make_channels, parameters, radio_network
from network_emulator.ns3_engine import Ns3Params, simulate_seeds
from network_emulator.traces import Flow, PacketTrace, load_trace, record_trace, trace_figures, write_trace

DEFAULT_PARAMS = Path(__file__).resolve().parents[2] / "config" / "excavator.yaml"


def summary(trace: PacketTrace) -> str:
    lines = []
    flows: tuple[Flow, Flow] = ("state", "control")
    for flow in flows:
        delays = trace.delays(flow)
        got = [d * 1e3 for d in delays if d is not None]
        lost = 100.0 * (len(delays) - len(got)) / max(len(delays), 1)
        p = percentiles(got)
        stats = ("delay min/med/p95/p99/max " + "/".join(f"{p[k]:.2f}" for k in ("min", "p50", "p95", "p99", "max"))
                 + " ms" if p else "nothing delivered")
        lines.append(f"{flow:8s} {len(delays):5d} packets, {lost:5.1f} % lost, {stats}")
    return "\n".join(lines)


def _seeds(text: str) -> list[int]:
    """'1-20' or '1,3,5' to a list of seeds."""
    try:
        seeds: list[int] = []
        for part in text.split(","):
            first, _, last = part.partition("-")
            seeds.extend(range(int(first), int(last or first) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must look like 1-20 or 1,3,5, got {text!r}") from None
    if not seeds:
        raise argparse.ArgumentTypeError(f"no seeds in {text!r}")
    return seeds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="excavator-trace", description=description(__doc__))
    sub = parser.add_subparsers(dest="command", required=True)
    rec = subcommand(sub, "record", "record a trace from the configured channel models")
    rec.add_argument("--params-file", type=Path, action="append", help="ROS parameter file, repeatable")
    rec.add_argument("--packets", type=int, default=2400, help="state packets (default 2400 = 120 s)")
    rec.add_argument("-o", "--output", type=Path, required=True,
                     help="trace CSV to write ({seed} in the name is replaced by each seed's number)")
    rec.add_argument("--seeds", type=_seeds, help="model ns3 only: seeds to run, e.g. 1-20 or 1,3,5 "
                     "(default: the parameter file's seed)")
    info = subcommand(sub, "info", "loss and delay figures of one or more traces (pooled)")
    info.add_argument("trace", type=Path, nargs="+", help="trace CSV files (reference format), pooled")
    options = parser.parse_args(argv)
    try:
        if options.command == "record":
            files = load_parameter_files(options.params_file or [DEFAULT_PARAMS])
            uplink, downlink = link_specs(node_parameters(files, names.NETWORK_EMULATOR))
            engine = radio_network(parameters(uplink.channel), parameters(downlink.channel))
            if isinstance(engine, Ns3Params):
                seeds = options.seeds or [engine.seed]
                if len(seeds) > 1 and "{seed}" not in str(options.output):
                    raise ChannelConfigError("several seeds need {seed} in the output name, e.g. -o trace_s{seed}.csv")
                print(f"ns-3: {len(seeds)} run(s) of {options.packets} packets, each in its own process ...",
                      flush=True)
                results = simulate_seeds(engine, seeds, packets=options.packets)
                runs = [(str(options.output).replace("{seed}", str(seed)), r.trace) for seed, r in zip(seeds, results)]
                print("ns-3 wall time per run: " + ", ".join(f"seed {seed} {r.setup_s:.1f} s import and set-up + "
                                                            f"{r.run_s:.1f} s simulation"
                                                            for seed, r in zip(seeds, results)))
            else:
                runs = [(str(options.output), record_trace(*make_channels(uplink.channel, downlink.channel),
                                                           packets=options.packets))]
            for path, trace in runs:
                write_trace(trace, path)
                print(f"wrote {len(trace.records)} packets to {path}")
                print(summary(trace))
            if len(runs) > 1:
                print("pooled:", trace_figures([trace for _, trace in runs]).row())
        else:
            traces = [load_trace(path) for path in options.trace]
            for path, trace in zip(options.trace, traces):
                print(f"{path}:\n{summary(trace)}")
            print("pooled, as the reference table (state one-way min/med/p95/p99/max ms | loss % state/ctrl/"
                  "round trip | round trip min/med/p95/p99/max ms):")
            print(trace_figures(traces).row())
    except (ChannelConfigError, ParameterFileError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
