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
    in_readme: bool = False                              # its claims are also the README's conclusions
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


RATES = (1.0, 2.0, 5.5, 11.0)
"""802.11b's data rates [Mbit/s]."""


def _rates(v: Values, metric: str) -> list[float]:
    return [v[f"{metric}/{rate:g}/mean"] for rate in RATES]


DATA_RATE_CLAIMS = (
    Claim("{done} of {runs} missions completed within the runs' 600 s.", lambda v: v["done"] <= v["runs"]),
    Claim("The rate does not order the tracking error: the intervals of 1, 2, 5.5 and 11 Mbps "
          "({error_mean_m/1/mean:.2f}, {error_mean_m/2/mean:.2f}, {error_mean_m/5.5/mean:.2f} and "
          "{error_mean_m/11/mean:.2f} mm) overlap; the mobile network's outages, not the per-hop delay the rate "
          "sets, make the error.",
          lambda v: min(v[f"error_mean_m/{r:g}/high"] for r in RATES)
          > max(v[f"error_mean_m/{r:g}/low"] for r in RATES)),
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


# -- video on the radio (measured: 12 minutes of sweep, not recomputed by the test command) -----------

VIDEO_METRICS = {"error_mean_m": ("tracking error mean [mm]", 1e3, 2), "base_done": ("missions done [%]", 100.0, 0),
                 "command_age_p95_ms": ("command age p95 [ms]", 1.0, 0),
                 "watchdog_stops": ("watchdog stops", 1.0, 2), "stale_refused": ("commands refused as stale", 1.0, 0),
                 "frames_delivered_pct": ("frames delivered [%]", 1.0, 0),
                 "frame_latency_p95_ms": ("frame latency p95 [ms]", 1.0, 0), "video_kbps": ("video [kbit/s]", 1.0, 0)}


def _video_rows(spec_file: str) -> list[dict[str, Any]]:
    rows = _sweep(spec_file)
    for row in rows:
        row["configuration"] = f"{row['video']}/{row['classes']}"
        sent = row.get("frames_sent")
        row["frames_delivered_pct"] = 100.0 * row["frames_delivered"] / sent if sent else math.nan
    return rows


def _video_label(configuration: str) -> str:
    video, classes = configuration.split("/")
    return f"video {video}, classes {classes}"


def video_data_rates(out: Path) -> Computed:
    rows = _video_rows("config/sweeps/video-data-rates.yaml")
    tables = {m: _cells(rows, m, "data_rate_mbps", "configuration") for m in VIDEO_METRICS}
    values: Values = {"runs": len(rows), "failed": sum(r["status"] != "ok" for r in rows)}
    for m, cells in tables.items():
        scale = VIDEO_METRICS[m][1]
        for c in cells:
            key = f"{m}/{c.x:g}/{c.by}"
            values[key + "/mean"] = round(c.mean * scale, 3) if math.isfinite(c.mean) else None
            values[key + "/high"] = round(c.ci_high * scale, 3) if math.isfinite(c.ci_high) else None
            values[key + "/low"] = round(c.ci_low * scale, 3) if math.isfinite(c.ci_low) else None
    configurations = list(dict.fromkeys(c.by for c in tables["error_mean_m"]))
    rates = list(dict.fromkeys(c.x for c in tables["error_mean_m"]))
    for x in rates:
        for k in ("adaptive", "fixed"):
            off = values[f"error_mean_m/{x:g}/off/on/mean"]
            values[f"ratio/{x:g}/{k}/on"] = round(values[f"error_mean_m/{x:g}/{k}/on/mean"] / off, 2)
    parts = []
    for m, (label, scale, digits) in VIDEO_METRICS.items():
        lines = [f"**{label}**", "", "| data rate [Mbps] | " + " | ".join(_video_label(k) for k in configurations) + " |",
                 "|---|" + "---|" * len(configurations)]
        for x in rates:
            lines.append(f"| {x:g} | " + " | ".join(_ci(next(c for c in tables[m] if c.x == x and c.by == k), scale,
                                                       digits) for k in configurations) + " |")
        parts.append("\n".join(lines))
    for m, name, title in (("command_age_p95_ms", "video_command_age.png", "Command age at the machine, p95"),
                           ("frame_latency_p95_ms", "video_frame_latency.png", "Frame latency at the remote side, p95"),
                           ("error_mean_m", "video_tracking_error.png", "Tracking error mean")):
        scale = VIDEO_METRICS[m][1]
        series = {_video_label(k): [c for c in tables[m] if c.by == k and math.isfinite(c.mean)] for k in configurations}
        _plot_cells(out / name, {k: v for k, v in series.items() if v}, "data rate [Mbps]", VIDEO_METRICS[m][0],
                    f"{title} (mean, 95 % CI)", scale)
    text = ("Mean [95 % interval, Student t] (runs) over 30 seeds per cell; the base mission over the fast MANET model "
            "(mobile, Rayleigh fading), every packet at its real size; the flows: odometry and the base's status up, "
            "commands and the e-stop down, and the camera's frames, calibration and the receiver's reports.\n\n"
            + "\n\n".join(parts)
            + "\n\n![command age against the data rate](results/video_command_age.png)\n"
            "![frame latency against the data rate](results/video_frame_latency.png)\n"
            "![tracking error against the data rate](results/video_tracking_error.png)\n")
    return Computed(values, text, ("video_command_age.png", "video_frame_latency.png", "video_tracking_error.png"))


def _v(v: Values, metric: str, rate: float, configuration: str, what: str = "mean") -> float:
    return float(v[f"{metric}/{rate:g}/{configuration}/{what}"])


def _overlap(v: Values, metric: str, rate: float, a: str, b: str) -> bool:
    return _v(v, metric, rate, a, "low") < _v(v, metric, rate, b, "high") and \
        _v(v, metric, rate, b, "low") < _v(v, metric, rate, a, "high")


VIDEO_CLAIMS = (
    Claim("With the traffic classes on, what the camera costs the base mission's tracking is within the spread "
          "the network's outages give it: at 1 Mbps the mean error is {error_mean_m/1/adaptive/on/mean:.2f} mm with the "
          "adaptive camera and {error_mean_m/1/fixed/on/mean:.2f} mm with the fixed one against "
          "{error_mean_m/1/off/on/mean:.2f} mm without video ({ratio/1/adaptive/on:.2f}x and {ratio/1/fixed/on:.2f}x), "
          "at 2 Mbps {error_mean_m/2/adaptive/on/mean:.2f} and {error_mean_m/2/fixed/on/mean:.2f} against "
          "{error_mean_m/2/off/on/mean:.2f} mm ({ratio/2/adaptive/on:.2f}x and {ratio/2/fixed/on:.2f}x), the 95 % "
          "intervals overlapping at both rates; {base_done/1/fixed/on/mean:.0f} % of the missions with classes and the "
          "fixed camera complete at 1 Mbps and {base_done/2/fixed/on/mean:.0f} % at 2.",
          lambda v: all(v[f"error_mean_m/{r}/{k}/on/low"] <= v[f"error_mean_m/{r}/off/on/high"]
                        for r in ("1", "2") for k in ("adaptive", "fixed"))
          and all(_v(v, "base_done", r, "fixed/on") >= 90.0 for r in (1.0, 2.0, 5.5, 11.0))),
    Claim("It does cost time: the commands' age at the machine (p95) rises from {command_age_p95_ms/1/off/on/mean:.0f} "
          "to {command_age_p95_ms/1/fixed/on/mean:.0f} ms at 1 Mbps with the fixed camera, and the watchdog stops the "
          "base {watchdog_stops/1/fixed/on/mean:.1f} times a mission against {watchdog_stops/1/off/on/mean:.1f} "
          "(the mobile network's outages stop it without video too): a frame's fragment in the air, on the one "
          "shared medium, delays the command behind it even when the command goes first at its own radio.",
          lambda v: _v(v, "command_age_p95_ms", 1.0, "fixed/on") > _v(v, "command_age_p95_ms", 1.0, "off/on")),
    Claim("With one FIFO the fixed camera's 580 kbit/s take the link from the control: at 1 Mbps only "
          "{base_done/1/fixed/off/mean:.0f} % of the missions finish within 600 s, the commands' age p95 is "
          "{command_age_p95_ms/1/fixed/off/mean:.0f} ms, the mean error {error_mean_m/1/fixed/off/mean:.1f} mm and "
          "the frames arrive {frame_latency_p95_ms/1/fixed/off/mean:.0f} ms late (p95); at 2 Mbps "
          "{base_done/2/fixed/off/mean:.0f} % finish.",
          lambda v: _v(v, "base_done", 1.0, "fixed/off") < 50 and _v(v, "base_done", 2.0, "fixed/off") < 100),
    Claim("The adaptive camera gives way: {video_kbps/1/adaptive/on/mean:.0f} kbit/s at 1 Mbps and "
          "{video_kbps/11/adaptive/on/mean:.0f} at 11 Mbps (the fixed one 580), its frames' latency p95 "
          "{frame_latency_p95_ms/1/adaptive/on/mean:.0f} ms at 1 Mbps, {frame_latency_p95_ms/2/adaptive/on/mean:.0f} at "
          "2 and {frame_latency_p95_ms/11/adaptive/on/mean:.0f} at 11 Mbps against a 200 ms target (the outages of "
          "the mobile network are in the p95 too), with {frames_delivered_pct/1/adaptive/on/mean:.0f} % of its frames "
          "through at 1 Mbps where the fixed camera gets {frames_delivered_pct/1/fixed/on/mean:.0f} % through.",
          lambda v: _v(v, "video_kbps", 1.0, "adaptive/on") < 0.5 * _v(v, "video_kbps", 1.0, "fixed/on")
          and _v(v, "frames_delivered_pct", 1.0, "adaptive/on") > _v(v, "frames_delivered_pct", 1.0, "fixed/on")),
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
    Section("video-data-rates", "Video on the radio", "excavator-sweep config/sweeps/video-data-rates.yaml",
            "measured", video_data_rates, VIDEO_CLAIMS, in_readme=True,
            readme=lambda v: f"classes on, 1 Mbps: tracking error {v['error_mean_m/1/off/on/mean']:.2f} mm without "
            f"video, {v['error_mean_m/1/adaptive/on/mean']:.2f} adaptive, {v['error_mean_m/1/fixed/on/mean']:.2f} fixed; "
            f"one FIFO with the fixed camera: {v['base_done/1/fixed/off/mean']:.0f} % of missions finish"),
    Section("demo", "The demo", "scripts/demo", "measured", demo),
    Section("camera", "The camera", "bench/camera.py", "measured",
            measured(_bench("camera.py"), lambda line: "WARN" not in line)),
    Section("station", "The operator station", "pytest tests/test_web_console.py -s", "measured",
            measured([PY, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", "tests/test_web_console.py"],
                     lambda line: "figures:" in line or "passed" in line)),
    Section("round-trip", "Round trip through the stack", "bench/round_trip.py", "measured",
            measured(_bench("round_trip.py"))),
    Section("emulator-precision", "The emulator's release precision, with and without the camera",
            "bench/emulator_precision.py --with-stack [--camera off]", "measured",
            measured(["bash", "-c", f"set -e; for camera in on off; do {PY} bench/emulator_precision.py --with-stack "
                      "--camera $camera; done"])),
    Section("batch-speed", "Batch speed, base mission", "bench/batch_speed.py", "measured",
            measured(_bench("batch_speed.py"))),
    Section("arm-speed", "Batch speed, dig cycle", "bench/arm_speed.py", "measured", measured(_bench("arm_speed.py"))),
    Section("stack-cpu", "The stack's CPU and sample timing, with and without the camera",
            "bench/stack_realtime.py --modes on --cameras on,off --load 0 --mission config/missions/default.yaml",
            "measured", measured(_bench("stack_realtime.py", "--modes", "on", "--cameras", "on,off", "--load", "0",
                                        "--repeats", "2", "--mission", "config/missions/default.yaml"))),
    Section("ns3-data-rates", "The data-rate experiment on both engines",
            "excavator-sweep config/sweeps/data-rates-engines.yaml", "measured",
            measured(["bash", "-c", "set -e; .venv/bin/excavator-sweep config/sweeps/data-rates-engines.yaml "
                      "-o reports/sweeps/data-rates-engines >/dev/null; .venv/bin/excavator-sweep report --no-plots "
                      "reports/sweeps/data-rates-engines --metric error_mean_m --metric odom_loss_pct "
                      "--metric cmd_vel_loss_pct --metric odom_delay_p95_ms --metric cmd_vel_delay_p95_ms"],
                     lambda line: not line.startswith("wrote "))),
    Section("arm-manet-engines", "The arm's delay margin over the radio, on both engines",
            "excavator-sweep config/sweeps/arm-manet-engines.yaml", "measured",
            measured(["bash", "-c", "set -e; .venv/bin/excavator-sweep config/sweeps/arm-manet-engines.yaml "
                      "-o reports/sweeps/arm-manet-engines >/dev/null; .venv/bin/excavator-sweep report --no-plots "
                      "reports/sweeps/arm-manet-engines --metric o3_mean_m --metric o3_max_m "
                      "--metric joint_states_loss_pct --metric arm_torque_cmd_loss_pct "
                      "--metric joint_states_delay_p95_ms --metric arm_torque_cmd_delay_p95_ms"],
                     lambda line: not line.startswith("wrote "))),
    Section("manet-calibration", "The fast MANET model against ns-3",
            "bench/manet_calibration.py --same-movements --rates 1,2,5.5,11, --seeds 1-10 for the connected "
            "scenarios and 1-40 for those with outages", "measured",
            measured(["bash", "-c", f"set -e; {PY} bench/manet_calibration.py --same-movements --seeds 1-10 "
                      f"--rates 1,2,5.5,11 --scenarios mobile,fixed30-fading; {PY} bench/manet_calibration.py "
                      "--same-movements --seeds 1-40 --rates 1,2,5.5,11 --scenarios mobile-fading,fixed110-fading; "
                      f"{PY} bench/manet_calibration.py --seeds 1-5 --distance-floor 6-10"])),
    Section("manet-terms", "Where the delay goes, term by term",
            "bench/manet_calibration.py --terms --scenarios mobile-fading,fixed110-fading --rates 1,11", "measured",
            measured(_bench("manet_calibration.py", "--terms", "--scenarios", "mobile-fading,fixed110-fading",
                            "--rates", "1,11"))),
    Section("manet-shared-air", "What shares the air with ns-3's frames",
            "bench/manet_calibration.py --shared-air --scenarios mobile-fading,fixed110-fading --rates 1,11 --seeds 1-4",
            "measured",
            measured(_bench("manet_calibration.py", "--shared-air", "--scenarios", "mobile-fading,fixed110-fading",
                            "--rates", "1,11", "--seeds", "1-4"))),
    Section("ns3-speed", "The fast model against ns-3: speed", "bench/ns3_speed.py --seeds 1,2", "measured",
            measured(_bench("ns3_speed.py", "--seeds", "1,2"))),
    Section("sweep-speed", "Campaign throughput", "bench/sweep_speed.py", "measured", measured(_bench("sweep_speed.py"))),
    Section("bag-throughput", "Recording throughput", "bench/bag_throughput.py", "measured",
            measured(_bench("bag_throughput.py"))),
)
"""Every section, in the page's order."""
