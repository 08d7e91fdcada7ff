"""The results page's sections: each figure, the command that measures it, and the claims it supports.

A *batch* section is computed here, on the deterministic event clock (the same figures bit for bit
on every machine): the test command recomputes every one and fails when the committed page no
longer matches. A *measured* section runs a benchmark or the live stack (timings, CPU, real
processes): ``scripts/results --all`` runs them again and the page keeps the commit and date of
each. A :class:`Claim` is a sentence of the page's prose with the condition on the figures that
makes it true; a claim that no longer holds is an error, so that a conclusion cannot outlive the
numbers it cites.
"""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
Values = dict[str, Any]


@dataclass(frozen=True)
class Claim:
    """A sentence (``{name}`` placeholders from the values, with format specs) and when it holds."""

    text: str
    holds: Callable[[Values], bool]


@dataclass(frozen=True)
class Computed:
    """What a section computed: its figures (a flat mapping), its Markdown and the files it wrote."""

    values: Values
    markdown: str
    files: tuple[str, ...] = ()


@dataclass(frozen=True)
class Section:
    """One section of the page."""

    name: str
    title: str
    command: str
    kind: str                                            # "batch" or "measured"
    compute: Callable[[Path], Computed]
    claims: tuple[Claim, ...] = ()
    readme: Callable[[Values], str] | None = None        # its line in the README's results table
    notes: str = ""                                      # prose that cites no figure
    extra: Mapping[str, Any] = field(default_factory=dict)


# -- helpers ----------------------------------------------------------------------------------------

def _mm(v: float) -> float:
    return round(v * 1e3, 2)


def _sweep(spec_file: str, workers: int | None = None) -> list[dict[str, Any]]:
    """Every row of a shipped sweep, run on the local pool, in plan order."""
    from excavator_campaign.execute import LocalPool
    from excavator_campaign.spec import load_spec, plan
    runs = plan(load_spec(REPO / spec_file))
    pool = LocalPool(workers)
    try:
        rows = {row["key"]: row for row in pool.rows(runs)}
    finally:
        pool.close()
    return [rows[r.key] for r in runs]


def _cells(rows: Sequence[Mapping[str, Any]], metric: str, x: str, by: str | None = None,
           interval: str = "t") -> list[Any]:
    from excavator_campaign.report import cells
    return cells(rows, metric, x, by, interval)


def _ci(cell: Any, scale: float = 1.0, digits: int = 2) -> str:
    if math.isnan(cell.mean):
        return "-"
    interval = f" [{cell.ci_low * scale:.{digits}f}, {cell.ci_high * scale:.{digits}f}]" \
        if math.isfinite(cell.ci_low) else ""
    failed = f", {cell.failed} failed" if cell.failed else ""
    return f"{cell.mean * scale:.{digits}f}{interval} ({cell.n}{failed})"


def _plot_cells(path: Path, series: Mapping[str, Sequence[Any]], xlabel: str, ylabel: str, title: str,
                scale: float = 1.0) -> None:
    """Means with 95 % interval bars against x, one line per series."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for label, cells in series.items():
        xs = [c.x for c in cells]
        means = [c.mean * scale for c in cells]
        err = [[(c.mean - c.ci_low) * scale if math.isfinite(c.ci_low) else 0.0 for c in cells],
               [(c.ci_high - c.mean) * scale if math.isfinite(c.ci_high) else 0.0 for c in cells]]
        ax.errorbar(xs, means, yerr=err, marker="o", capsize=3, label=label)
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)


# -- batch sections -----------------------------------------------------------------------------------

def arm_compare(out: Path) -> Computed:
    from excavator_batch.arm_compare import figures, run_all, table
    results = run_all(progress=False)
    values: Values = {}
    for setting, cases in results.items():
        for case, run in cases.items():
            key = f"{setting}/{case}"
            m = run.metrics
            values[key + "/o3_max_mm"], values[key + "/o3_mean_mm"] = _mm(m["o3_max_m"]), _mm(m["o3_mean_m"])
            values[key + "/o4_max_mm"], values[key + "/o4_mean_mm"] = _mm(m["o4_max_m"]), _mm(m["o4_mean_m"])
            values[key + "/boom_peak_knm"] = round(m["torque_peak_nm"][0] / 1e3, 1)
            values[key + "/boom_chatter_nm"] = round(m["chatter_nm"][0], 1)
    files = [p.name for p in figures({"free": results["free"]}, out)]
    return Computed(values, table(results).replace("### free", "Free motion (the paper's setting):")
                    .replace("### digging", "Digging through the default soil (an unmodelled disturbance for both):"),
                    tuple(files))


ARM_CLAIMS = (
    Claim("With the unknown 500 kg payload, CTC's largest bucket (O3) error in free motion is "
          "{free/CTC, unknown 500 kg/o3_max_mm:.1f} mm; the paper reports about 56 mm for its own trajectory.",
          lambda v: 20.0 < v["free/CTC, unknown 500 kg/o3_max_mm"] < 100.0),
    Claim("As in the paper, the robust law's mean error is far below CTC's "
          "({free/RC, unknown 500 kg/o3_mean_mm:.2f} against {free/CTC, unknown 500 kg/o3_mean_mm:.1f} mm) "
          "and its torques are larger (boom peak {free/RC, unknown 500 kg/boom_peak_knm:.0f} against "
          "{free/CTC, unknown 500 kg/boom_peak_knm:.0f} kN m).",
          lambda v: v["free/RC, unknown 500 kg/o3_mean_mm"] * 5 < v["free/CTC, unknown 500 kg/o3_mean_mm"]
          and v["free/RC, unknown 500 kg/boom_peak_knm"] > v["free/CTC, unknown 500 kg/boom_peak_knm"]),
    Claim("The pure switching law chatters (the boom's torque changes by "
          "{free/RC, unknown 500 kg/boom_chatter_nm:.0f} N m per period on average); the boundary layer cuts "
          "that to {free/RC + boundary layer, 500 kg/boom_chatter_nm:.0f} N m.",
          lambda v: v["free/RC + boundary layer, 500 kg/boom_chatter_nm"] * 3
          < v["free/RC, unknown 500 kg/boom_chatter_nm"]),
    Claim("Without payload CTC tracks the free motion within {free/CTC, no payload/o3_max_mm:.2f} mm: the payload is "
          "its only model error.", lambda v: v["free/CTC, no payload/o3_max_mm"] < 1.0),
)


def base_mission(out: Path) -> Computed:
    from excavator_batch.config import DEFAULT_MISSION, DEFAULT_PARAMS, load_stack_config
    from excavator_batch.runner import BatchRun, mission_done
    from operator_console.mission import load_mission
    config = load_stack_config([DEFAULT_PARAMS])
    mission = load_mission(DEFAULT_MISSION, config.position.workspace)
    result = BatchRun(config, waypoints=mission.waypoints).run()
    odom = result.flows["odom"]
    values = {"done": mission_done(result), "mean_mm": _mm(result.mean_error_m), "max_mm": _mm(result.max_error_m),
              "simulated_s": round(result.simulated_s, 2), "odom_sent": odom.sent, "odom_lost": odom.dropped}
    text = ("| mission | done | tracking error mean / max [mm] | simulated [s] | odometry sent / lost |\n"
            "|---|---|---|---|---|\n"
            f"| `config/missions/default.yaml` | {'yes' if values['done'] else 'no'} | {values['mean_mm']:.2f} / "
            f"{values['max_mm']:.2f} | {values['simulated_s']:.1f} | {odom.sent} / {odom.dropped} |\n")
    return Computed(values, text)


def data_rates(out: Path) -> Computed:
    rows = _sweep("config/sweeps/data-rates.yaml")
    metrics = {"error_mean_m": ("tracking error mean [mm]", 1e3), "error_max_m": ("tracking error max [mm]", 1e3),
               "odom_loss_pct": ("odometry loss [%]", 1.0), "cmd_vel_loss_pct": ("command loss [%]", 1.0),
               "base_done": ("missions done", 1.0)}
    table = {m: _cells(rows, m, "data_rate_mbps") for m in metrics}
    values: Values = {}
    for m, cells in table.items():
        scale = metrics[m][1]
        for c in cells:
            values[f"{m}/{c.x:g}/mean"] = round(c.mean * scale, 3)
            values[f"{m}/{c.x:g}/low"] = round(c.ci_low * scale, 3)
            values[f"{m}/{c.x:g}/high"] = round(c.ci_high * scale, 3)
    values["runs"] = len(rows)
    values["done"] = sum(int(r.get("base_done") or 0) for r in rows)
    rates = [c.x for c in table["error_mean_m"]]
    lines = ["| data rate [Mbps] | " + " | ".join(label for label, _ in metrics.values()) + " |",
             "|---|" + "---|" * len(metrics)]
    for i, rate in enumerate(rates):
        lines.append(f"| {rate:g} | " + " | ".join(_ci(table[m][i], metrics[m][1], 2) for m in metrics) + " |")
    _plot_cells(out / "data_rates.png", {"fast MANET model, 30 seeds": table["error_mean_m"]}, "data rate [Mbps]",
                "tracking error mean [mm]", "Base mission against the data rate (mean, 95 % CI)", 1e3)
    return Computed(values, "Mean [95 % interval, Student t] (runs) over 30 seeds per rate:\n\n" + "\n".join(lines)
                    + "\n\n![tracking error against the data rate](results/data_rates.png)\n", ("data_rates.png",))


def _rates(v: Values, metric: str) -> list[float]:
    return [v[f"{metric}/{rate:g}/mean"] for rate in (1.0, 2.0, 5.5, 11.0)]


DATA_RATE_CLAIMS = (
    Claim("{done} of {runs} missions completed within the runs' 600 s.", lambda v: v["done"] <= v["runs"]),
    Claim("1 Mbps tracks worst on average ({error_mean_m/1/mean:.2f} mm mean error); above it the rate does not order "
          "the error: the intervals of 2, 5.5 and 11 Mbps ({error_mean_m/2/mean:.2f}, {error_mean_m/5.5/mean:.2f} and "
          "{error_mean_m/11/mean:.2f} mm) overlap.",
          lambda v: v["error_mean_m/1/mean"] == max(_rates(v, "error_mean_m"))
          and min(v[f"error_mean_m/{r:g}/high"] for r in (2.0, 5.5, 11.0))
          > max(v[f"error_mean_m/{r:g}/low"] for r in (2.0, 5.5, 11.0))),
    Claim("The odometry's loss hardly depends on the rate ({odom_loss_pct/1/mean:.1f} / {odom_loss_pct/2/mean:.1f} / "
          "{odom_loss_pct/5.5/mean:.1f} / {odom_loss_pct/11/mean:.1f} %): it comes from the mobile network's outages, "
          "whose seeds differ, not from the per-hop delay the rate sets.",
          lambda v: max(_rates(v, "odom_loss_pct")) < 2 * min(_rates(v, "odom_loss_pct"))),
)


def base_delay_loss(out: Path) -> Computed:
    rows = _sweep("config/sweeps/base-delay-loss.yaml")
    cells = _cells(rows, "error_mean_m", "delay_s", "loss_probability")
    done = _cells(rows, "base_done", "delay_s", "loss_probability")
    values: Values = {}
    for c, d in zip(cells, done):
        values[f"{c.x:g}/{c.by:g}/mean_mm"] = round(c.mean * 1e3, 3) if math.isfinite(c.mean) else None
        values[f"{c.x:g}/{c.by:g}/done"] = round(d.mean * d.n) if math.isfinite(d.mean) else 0
    losses = list(dict.fromkeys(c.by for c in cells))
    delays = list(dict.fromkeys(c.x for c in cells))
    lines = ["| one-way delay [s] | " + " | ".join(f"loss {p:g}" for p in losses) + " |", "|---|" + "---|" * len(losses)]
    for x in delays:
        row = []
        for p in losses:
            c = next(c for c in cells if c.x == x and c.by == p)
            row.append(f"{_ci(c, 1e3, 2)}, {values[f'{x:g}/{p:g}/done']} done")
        lines.append(f"| {x:g} | " + " | ".join(row) + " |")
    return Computed(values, "Tracking error mean [mm] (netem both ways, jitter 20 % of the delay; 5 seeds per cell), "
                    "mean [95 % interval] (runs), and how many missions completed:\n\n" + "\n".join(lines) + "\n")


DELAY_CLAIMS = (
    Claim("Without loss the mean error grows with the delay: {0/0/mean_mm:.2f} mm without delay, {0.1/0/mean_mm:.2f} mm "
          "at 100 ms, {0.2/0/mean_mm:.2f} mm at 200 ms.",
          lambda v: v["0/0/mean_mm"] < v["0.1/0/mean_mm"] < v["0.2/0/mean_mm"]),
    Claim("At 300 and 400 ms one way no mission completes ({0.3/0/done} and {0.4/0/done} of 5 without loss): the "
          "tracking error passes the 0.25 m bound and the remote side aborts rather than chase.",
          lambda v: v["0.3/0/done"] == 0 and v["0.4/0/done"] == 0),
)


def arm_delay_margin(out: Path) -> Computed:
    rows = _sweep("config/sweeps/arm-delay-margin.yaml")
    cells = _cells(rows, "o3_mean_m", "delay_s", "controller")
    values = {f"{c.by}/{c.x * 1e3:g}ms/o3_mean_mm": round(c.mean * 1e3, 2) for c in cells}
    delays = list(dict.fromkeys(c.x for c in cells))
    lines = ["| one-way delay [ms] | CTC | RC, paper's bound, eps = 1 |", "|---|---|---|"]
    for x in delays:
        ctc, rc = (next(c for c in cells if c.x == x and c.by == law) for law in ("ctc", "rc"))
        lines.append(f"| {x * 1e3:g} | {_ci(ctc, 1e3, 1)} | {_ci(rc, 1e3, 1)} |")
    _plot_cells(out / "arm_delay_margin.png", {law.upper(): [c for c in cells if c.by == law] for law in ("ctc", "rc")},
                "one-way delay [s]", "O3 error mean [mm]", "Dig cycle, controller at the remote side", 1e3)
    return Computed(values, "Bucket (O3) error mean [mm] over the dig cycle with the controller at the remote side "
                    "(unknown 500 kg, soil, 2 % loss, jitter 40 % of the delay; 5 seeds), mean [95 % interval] (runs):"
                    "\n\n" + "\n".join(lines) + "\n\n![O3 error against the delay](results/arm_delay_margin.png)\n",
                    ("arm_delay_margin.png",))


ARM_DELAY_CLAIMS = (
    Claim("The robust law holds its error near its no-delay figure up to 6 ms ({rc/0ms/o3_mean_mm:.1f} mm at 0, "
          "{rc/6ms/o3_mean_mm:.1f} mm at 6 ms) and loses it by 10 ms ({rc/10ms/o3_mean_mm:.0f} mm).",
          lambda v: v["rc/6ms/o3_mean_mm"] < 2 * v["rc/0ms/o3_mean_mm"] + 2 and v["rc/10ms/o3_mean_mm"] > 20),
    Claim("CTC, which does not know the payload, starts from {ctc/0ms/o3_mean_mm:.1f} mm and breaks down between 6 and "
          "8 ms ({ctc/6ms/o3_mean_mm:.0f} against {ctc/8ms/o3_mean_mm:.0f} mm): the paper's gains leave little delay "
          "margin, which is why the arm controller node defaults to the centred bound with eps = 50.",
          lambda v: v["ctc/8ms/o3_mean_mm"] > 2 * v["ctc/6ms/o3_mean_mm"]
          and v["ctc/0ms/o3_mean_mm"] > v["rc/0ms/o3_mean_mm"]),
)


# -- measured sections --------------------------------------------------------------------------------

def measured(command: Sequence[str], keep: Callable[[str], bool] = lambda line: True,
             timeout_s: float = 3600.0) -> Callable[[Path], Computed]:
    """A section that runs ``command`` (from the repository) and keeps its output lines that ``keep``."""
    def compute(out: Path) -> Computed:
        result = subprocess.run([*command], cwd=REPO, capture_output=True, text=True, timeout=timeout_s)
        if result.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed (exit {result.returncode}):\n{result.stderr[-2000:]}")
        lines = [line.rstrip() for line in result.stdout.splitlines() if line.strip() and keep(line)]
        return Computed({"lines": len(lines)}, "```\n" + "\n".join(lines) + "\n```\n")
    return compute


PY = sys.executable


def demo(out: Path) -> Computed:
    result = subprocess.run([str(REPO / "scripts" / "demo")], cwd=REPO, capture_output=True, text=True, timeout=900)
    if result.returncode != 0:
        raise RuntimeError(f"scripts/demo failed (exit {result.returncode}):\n{result.stderr[-2000:]}")
    summary = result.stdout[result.stdout.index("bag: "):].strip()
    summary = "\n".join(line if not line.startswith("bag: ") else "bag: bags/demo-<run-id>" + line[line.index("  ("):]
                        for line in summary.splitlines())
    (out / "demo-summary.txt").write_text(summary + "\n")
    return Computed({"lines": len(summary.splitlines())}, "```\n" + summary + "\n```\n", ("demo-summary.txt",))


def _bench(name: str, *args: str) -> list[str]:
    return [PY, str(REPO / "bench" / name), *args]


SECTIONS: tuple[Section, ...] = (
    Section("arm-compare", "The paper's arm comparison", "excavator-arm-compare", "batch", arm_compare, ARM_CLAIMS,
            readme=lambda v: f"CTC O3 max {v['free/CTC, unknown 500 kg/o3_max_mm']:.1f} mm with the unknown 500 kg "
            f"payload (paper: about 56 mm); RC mean {v['free/RC, unknown 500 kg/o3_mean_mm']:.2f} against CTC "
            f"{v['free/CTC, unknown 500 kg/o3_mean_mm']:.1f} mm",
            notes="Each case is a batch run of the stack, plant and arm controller at the machine, RK4 at 1 ms, "
                  "control every 10 ms; chattering is the mean change of the applied torque from one control period "
                  "to the next."),
    Section("base-mission", "The base mission", "excavator-batch --mission config/missions/default.yaml", "batch",
            base_mission, (Claim("The default mission completes with a mean error of {mean_mm:.2f} mm.",
                                 lambda v: bool(v["done"]) and v["mean_mm"] < 2.0),),
            readme=lambda v: f"default mission done, tracking error mean {v['mean_mm']:.2f} mm, max {v['max_mm']:.2f} mm "
            "(netem 5 +/- 2 ms, 2 % loss, batch)"),
    Section("data-rates", "The data-rate experiment", "excavator-sweep config/sweeps/data-rates.yaml", "batch",
            data_rates, DATA_RATE_CLAIMS,
            readme=lambda v: "tracking error mean " + " / ".join(f"{x:.2f}" for x in _rates(v, "error_mean_m"))
            + " mm at 1 / 2 / 5.5 / 11 Mbps, 30 seeds (fast MANET model)",
            notes="The paper's Figure 13: the default base mission over the fast MANET model, mobile with Rayleigh "
                  "fading, at each 802.11b rate."),
    Section("base-delay-loss", "Base mission against delay and loss", "excavator-sweep config/sweeps/base-delay-loss.yaml",
            "batch", base_delay_loss, DELAY_CLAIMS,
            readme=lambda v: f"mean error {v['0/0/mean_mm']:.2f} mm without delay, {v['0.2/0/mean_mm']:.2f} mm at 200 ms; "
            "no mission completes at 300 ms or more"),
    Section("arm-delay-margin", "The arm's delay margin", "excavator-sweep config/sweeps/arm-delay-margin.yaml", "batch",
            arm_delay_margin, ARM_DELAY_CLAIMS,
            readme=lambda v: f"O3 mean at 0 / 6 / 10 ms: CTC {v['ctc/0ms/o3_mean_mm']:.0f} / "
            f"{v['ctc/6ms/o3_mean_mm']:.0f} / {v['ctc/10ms/o3_mean_mm']:.0f} mm, RC {v['rc/0ms/o3_mean_mm']:.1f} / "
            f"{v['rc/6ms/o3_mean_mm']:.1f} / "
            f"{v['rc/10ms/o3_mean_mm']:.0f} mm"),
    Section("demo", "The demo", "scripts/demo", "measured", demo),
    Section("camera", "The camera", "bench/camera.py", "measured",
            measured(_bench("camera.py"), lambda line: "WARN" not in line)),
    Section("station", "The operator station", "pytest tests/test_web_console.py -s", "measured",
            measured([PY, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", "tests/test_web_console.py"],
                     lambda line: "figures:" in line or "passed" in line)),
    Section("round-trip", "Round trip through the stack", "bench/round_trip.py", "measured",
            measured(_bench("round_trip.py"))),
    Section("emulator-precision", "The emulator's release precision", "bench/emulator_precision.py --with-stack",
            "measured", measured(_bench("emulator_precision.py", "--with-stack"))),
    Section("batch-speed", "Batch speed, base mission", "bench/batch_speed.py", "measured",
            measured(_bench("batch_speed.py"))),
    Section("arm-speed", "Batch speed, dig cycle", "bench/arm_speed.py", "measured", measured(_bench("arm_speed.py"))),
    Section("stack-cpu", "The stack's CPU and sample timing",
            "bench/stack_realtime.py --modes on --load 0 --mission config/missions/default.yaml", "measured",
            measured(_bench("stack_realtime.py", "--modes", "on", "--load", "0", "--repeats", "2", "--mission",
                            "config/missions/default.yaml"))),
    Section("ns3-data-rates", "The data-rate experiment on both engines",
            "excavator-sweep config/sweeps/data-rates-engines.yaml", "measured",
            measured(["bash", "-c", "set -e; .venv/bin/excavator-sweep config/sweeps/data-rates-engines.yaml "
                      "-o reports/sweeps/data-rates-engines >/dev/null; .venv/bin/excavator-sweep report --no-plots "
                      "reports/sweeps/data-rates-engines --metric error_mean_m --metric odom_loss_pct "
                      "--metric cmd_vel_loss_pct"], lambda line: not line.startswith("wrote "))),
    Section("ns3-speed", "The fast model against ns-3: speed", "bench/ns3_speed.py --seeds 1,2", "measured",
            measured(_bench("ns3_speed.py", "--seeds", "1,2"))),
    Section("sweep-speed", "Campaign throughput", "bench/sweep_speed.py", "measured", measured(_bench("sweep_speed.py"))),
    Section("bag-throughput", "Recording throughput", "bench/bag_throughput.py", "measured",
            measured(_bench("bag_throughput.py"))),
)
"""Every section, in the page's order."""
