"""``excavator-arm-compare``: the paper's CTC vs robust-control comparison, reproduced in batch.

Runs the dig cycle with CTC without payload, CTC with the unknown 500 kg payload, RC with the
payload and RC with a boundary layer, in two settings: ``free`` (the arm moves through the dig
cycle with no soil, the paper's setting: the payload is the only model error) and ``digging``
(the same motion cutting 0.3-0.43 m deep through the default soil, an unmodelled disturbance for
both laws). Each case is a batch run of the stack (plant and arm controller at the machine) from
the parameter files, with the case's settings on top. Writes table.md, metrics.json and PNG
figures (as the paper's Figures 4-10, named by what they show) into the output folder.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from excavator_batch.config import DEFAULT_PARAMS, REPO_ROOT, load_stack_config
from excavator_batch.runner import ArmRun, BatchRun
from excavator_common import names
from excavator_common.cli import add_output, description

PAYLOAD_KG = 500.0
PAPER_RC = {"rc.bound_form": "paper", "rc.boundary_layer": 0.0}
CASES: dict[str, tuple[str, float, dict[str, Any]]] = {
    "CTC, no payload": ("ctc", 0.0, {}),
    "CTC, unknown 500 kg": ("ctc", PAYLOAD_KG, {}),
    "RC, unknown 500 kg": ("rc", PAYLOAD_KG, PAPER_RC),
    "RC + boundary layer, 500 kg": ("rc", PAYLOAD_KG, {**PAPER_RC, "rc.boundary_layer": 1.0}),
}
SETTINGS = {"free": False, "digging": True}


def arm_overrides(controller: str, payload_kg: float, law: dict[str, Any], soil: bool,
                  placement: str = "machine") -> dict[str, dict[str, Any]]:
    """Parameters of one arm case: the plant's true payload and soil, the controller and its law;
    a perfect network (with the controller at the machine only the goal crosses it)."""
    return {names.PLANT: {"arm.payload_kg": payload_kg, "soil.enabled": soil},
            names.ARM_CONTROLLER: {"controller": controller, "placement": placement, **law},
            names.NETWORK_EMULATOR: {"uplink.channel.model": "ideal", "downlink.channel.model": "ideal"}}


def run_case(files: Sequence[Path], controller: str, payload_kg: float, law: dict[str, Any], soil: bool) -> ArmRun:
    config = load_stack_config(files, arm_overrides(controller, payload_kg, law, soil))
    result = BatchRun(config, arm_goal="dig").run()
    assert result.arm is not None
    return result.arm


def run_all(files: Sequence[Path] = (DEFAULT_PARAMS,), progress: bool = True) -> dict[str, dict[str, ArmRun]]:
    results: dict[str, dict[str, ArmRun]] = {}
    for setting, soil in SETTINGS.items():
        results[setting] = {}
        for name, (controller, payload, law) in CASES.items():
            started = time.perf_counter()
            results[setting][name] = run_case(files, controller, payload, law, soil)
            if progress:
                print(f"  {setting:8s} {name:28s} {time.perf_counter() - started:5.2f} s", flush=True)
    return results


def table(results: dict[str, dict[str, ArmRun]]) -> str:
    lines = []
    for setting, cases in results.items():
        lines += [f"### {setting}", "",
                  "| case | O3 max [mm] | O3 mean [mm] | O4 max [mm] | O4 mean [mm] | torque RMS boom/stick/bucket [kN m] "
                  "| torque peak [kN m] | chattering [N m per period] |", "|---|---|---|---|---|---|---|---|"]
        for name, r in cases.items():
            m = r.metrics

            def fmt(v: Sequence[float], s: float = 1e-3) -> str:
                return "/".join(f"{x * s:.1f}" for x in v)
            lines.append(f"| {name} | {m['o3_max_m'] * 1e3:.2f} | {m['o3_mean_m'] * 1e3:.2f} | {m['o4_max_m'] * 1e3:.2f} "
                         f"| {m['o4_mean_m'] * 1e3:.2f} | {fmt(m['torque_rms_nm'])} | {fmt(m['torque_peak_nm'])} "
                         f"| {fmt(m['chatter_nm'], 1.0)} |")
        lines.append("")
    return "\n".join(lines)


def figures(results: dict[str, dict[str, ArmRun]], out: Path) -> list[Path]:
    """PNG figures per setting, named by content (the paper's figure number in the title)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for setting, r in results.items():
        ctc0, ctc, rc = r["CTC, no payload"], r["CTC, unknown 500 kg"], r["RC, unknown 500 kg"]

        def save(fig: Any, name: str) -> None:
            path = out / f"{setting}_{name}.png"
            fig.tight_layout()
            fig.savefig(path, dpi=110)
            plt.close(fig)
            written.append(path)

        fig, ax = plt.subplots(figsize=(6, 4.5))
        ax.plot(ctc0.o3[:, 0], ctc0.o3[:, 1], lw=3, alpha=0.5, label="actual (CTC, no payload)")
        ax.plot(ctc0.o3_ref[:, 0], ctc0.o3_ref[:, 1], "k--", lw=1, label="desired")
        ax.plot(*ctc0.o3_ref[0], "go", label="start")
        ax.set(xlabel="x [m]", ylabel="y [m]", title=f"Bucket (O3) trajectory, {setting} (cf. Fig. 4)", aspect="equal")
        ax.legend()
        save(fig, "arm_bucket_trajectory")
        for fig_no, point, pair, labels, name in (
                (5, "o3", (ctc0, ctc), ("without payload", "with unknown payload"), "arm_o3_error_ctc_payload"),
                (6, "o4", (ctc0, ctc), ("without payload", "with unknown payload"), "arm_o4_error_ctc_payload"),
                (8, "o3", (ctc, rc), ("CTC", "RC"), "arm_o3_error_ctc_vs_rc"),
                (9, "o4", (ctc, rc), ("CTC", "RC"), "arm_o4_error_ctc_vs_rc")):
            fig, ax = plt.subplots(figsize=(7, 3.5))
            for res, style, label in zip(pair, ("-", "--"), labels):
                ax.plot(res.t - res.t[0], getattr(res, f"{point}_error_m") * 1e3, style, label=label)
            what = "bucket (O3)" if point == "o3" else "bucket head (O4)"
            law = "CTC" if fig_no < 8 else "unknown payload"
            ax.set(xlabel="t [s]", ylabel="tracking error [mm]", title=f"{what} error, {law}, {setting} (cf. Fig. {fig_no})")
            ax.legend()
            save(fig, name)
        for fig_no, runs, name in ((7, (ctc,), "arm_torques_ctc_payload"), (10, (rc, ctc), "arm_torques_ctc_vs_rc")):
            fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
            for res in runs:       # RC first: its chattering band stays behind the CTC line
                is_rc = res is rc
                for j, (ax, joint) in enumerate(zip(axes, ("boom", "stick", "bucket"))):
                    ax.plot(res.t - res.t[0], res.torque[:, j] / 1e3, color="tab:orange" if is_rc else "tab:blue",
                            lw=0.5 if is_rc else 1.2, alpha=0.6 if is_rc else 1.0, label="RC" if is_rc else "CTC",
                            zorder=1 if is_rc else 2)
                    ax.set_ylabel(f"{joint} [kN m]")
            axes[0].set_title(f"Control torques, unknown payload, {setting} (cf. Fig. {fig_no})")
            axes[0].legend()
            axes[-1].set_xlabel("t [s]")
            save(fig, name)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="excavator-arm-compare", description=description(__doc__))
    parser.add_argument("--params-file", type=Path, action="append",
                        help=f"ROS parameter file, repeatable (default {DEFAULT_PARAMS.relative_to(REPO_ROOT)})")
    add_output(parser, "output folder (default reports/arm-compare)", old=("--out",),
               default=Path("reports") / "arm-compare")
    parser.add_argument("--no-plots", action="store_true", help="table and metrics only")
    options = parser.parse_args(argv)
    options.output.mkdir(parents=True, exist_ok=True)
    print("running the dig cycle (16.5 s simulated per case):")
    results = run_all(options.params_file or [DEFAULT_PARAMS])
    text = table(results)
    (options.output / "table.md").write_text(text)
    (options.output / "metrics.json").write_text(json.dumps(
        {s: {n: r.metrics for n, r in cases.items()} for s, cases in results.items()}, indent=2))
    print(text)
    if not options.no_plots:
        paths = figures(results, options.output)
        print(f"{len(paths)} figures in {options.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
