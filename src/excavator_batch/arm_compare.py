"""``excavator-arm-compare``: the paper's CTC vs robust-control comparison, reproduced in batch.

Runs the dig cycle with CTC without payload, CTC with the unknown 500 kg payload, RC with the
payload and RC with a boundary layer, in two settings: ``free`` (the arm moves through the dig
cycle with no soil, the paper's setting: the payload is the only model error) and ``digging``
(the same motion cutting 0.3-0.43 m deep through the default soil, an unmodelled disturbance for both
laws). Writes ``table.md``, ``metrics.json`` and PNG figures in the style of the paper's
Figures 4-10 into the output folder.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

from excavator_arm_control.robust import RobustGains
from excavator_arm_control.trajectory import dig_cycle
from excavator_batch.arm_run import ArmResult, ArmScenario, run_arm
from excavator_plant.arm_model import ArmParams, SoilParams

PAYLOAD_KG = 500.0
CASES = {
    "CTC, no payload": ArmScenario("ctc", 0.0),
    "CTC, unknown 500 kg": ArmScenario("ctc", PAYLOAD_KG),
    "RC, unknown 500 kg": ArmScenario("rc", PAYLOAD_KG),
    "RC + boundary layer, 500 kg": ArmScenario("rc", PAYLOAD_KG, robust=RobustGains(boundary_layer=1.0)),
}
SETTINGS = {"free": SoilParams(enabled=False), "digging": SoilParams()}


def run_all(progress: bool = True) -> dict[str, dict[str, ArmResult]]:
    trajectory = dig_cycle(ArmParams())
    results: dict[str, dict[str, ArmResult]] = {}
    for setting, soil in SETTINGS.items():
        results[setting] = {}
        for name, scenario in CASES.items():
            started = time.perf_counter()
            results[setting][name] = run_arm(replace(scenario, soil=soil), trajectory)
            if progress:
                print(f"  {setting:8s} {name:28s} {time.perf_counter() - started:5.2f} s", flush=True)
    return results


def table(results: dict[str, dict[str, ArmResult]]) -> str:
    lines = []
    for setting, cases in results.items():
        lines += [f"### {setting}", "",
                  "| case | O3 max [mm] | O3 mean [mm] | O4 max [mm] | O4 mean [mm] | torque RMS boom/stick/bucket [kN m] "
                  "| torque peak [kN m] | chattering [N m per period] |", "|---|---|---|---|---|---|---|---|"]
        for name, r in cases.items():
            m = r.metrics
            fmt = lambda v, s=1e-3: "/".join(f"{x * s:.1f}" for x in v)  # noqa: E731
            lines.append(f"| {name} | {m['o3_max_m'] * 1e3:.2f} | {m['o3_mean_m'] * 1e3:.2f} | {m['o4_max_m'] * 1e3:.2f} "
                         f"| {m['o4_mean_m'] * 1e3:.2f} | {fmt(m['torque_rms_nm'])} | {fmt(m['torque_peak_nm'])} "
                         f"| {fmt(m['chatter_nm'], 1.0)} |")
        lines.append("")
    return "\n".join(lines)


def figures(results: dict[str, dict[str, ArmResult]], out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for setting, r in results.items():
        ctc0, ctc, rc = r["CTC, no payload"], r["CTC, unknown 500 kg"], r["RC, unknown 500 kg"]

        def save(fig, name: str) -> None:
            path = out / f"{setting}_{name}.png"
            fig.tight_layout()
            fig.savefig(path, dpi=110)
            plt.close(fig)
            written.append(path)

        fig, ax = plt.subplots(figsize=(6, 4.5))
        ax.plot(ctc0.o3_ref[:, 0], ctc0.o3_ref[:, 1], "k--", label="desired")
        ax.plot(ctc0.o3[:, 0], ctc0.o3[:, 1], label="actual (CTC, no payload)")
        ax.set(xlabel="x [m]", ylabel="y [m]", title=f"Fig. 4 - bucket (O3) trajectory, {setting}", aspect="equal")
        ax.legend()
        save(fig, "fig4_bucket_trajectory")
        for fig_no, point, pair, labels in (
                (5, "o3", (ctc0, ctc), ("without payload", "with unknown payload")),
                (6, "o4", (ctc0, ctc), ("without payload", "with unknown payload")),
                (8, "o3", (ctc, rc), ("CTC", "RC")),
                (9, "o4", (ctc, rc), ("CTC", "RC"))):
            fig, ax = plt.subplots(figsize=(7, 3.5))
            for res, style, label in zip(pair, ("-", "--"), labels):
                ax.plot(res.t, getattr(res, f"{point}_error_m") * 1e3, style, label=label)
            what = "bucket (O3)" if point == "o3" else "bucket head (O4)"
            law = "CTC" if fig_no < 8 else "unknown payload"
            ax.set(xlabel="t [s]", ylabel="tracking error [mm]", title=f"Fig. {fig_no} - {what} error, {law}, {setting}")
            ax.legend()
            save(fig, f"fig{fig_no}_{point}_error")
        for fig_no, runs in ((7, (ctc,)), (10, (ctc, rc))):
            fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
            for res, style, label in zip(runs, ("-", "--"), ("CTC", "RC")):
                for j, (ax, joint) in enumerate(zip(axes, ("boom", "stick", "bucket"))):
                    ax.plot(res.t, res.torque[:, j] / 1e3, style, label=label, linewidth=0.8)
                    ax.set_ylabel(f"{joint} [kN m]")
            axes[0].set_title(f"Fig. {fig_no} - control torques, unknown payload, {setting}")
            axes[0].legend()
            axes[-1].set_xlabel("t [s]")
            save(fig, f"fig{fig_no}_torques")
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="excavator-arm-compare", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("reports") / "arm-compare", help="output folder")
    parser.add_argument("--no-plots", action="store_true", help="table and metrics only")
    options = parser.parse_args(argv)
    options.out.mkdir(parents=True, exist_ok=True)
    print("running the dig cycle (16.5 s simulated per case):")
    results = run_all()
    text = table(results)
    (options.out / "table.md").write_text(text)
    (options.out / "metrics.json").write_text(json.dumps(
        {s: {n: r.metrics for n, r in cases.items()} for s, cases in results.items()}, indent=2))
    print(text)
    if not options.no_plots:
        paths = figures(results, options.out)
        print(f"{len(paths)} figures in {options.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
