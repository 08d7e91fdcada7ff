"""Reports from bags alone: metrics (JSON), Markdown and HTML with PNG figures in the style of the
paper's figures; ``compare`` overlays several runs in one report.

Figures: the base trajectory against the reference with the waypoints (as Figure 13), the wheel
torques (Figures 14-15), the arm's O3/O4 tracking errors and joint torques (Figures 5-10; only
when the arm moved), and per-direction packet delay over time with a tick per lost packet,
matched from the machine-side and remote-side copies of each sample (with the emulator's own
counts from ``/network/statistics`` for comparison).
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from excavator_bags.analysis import NS, STAMPED_LINKS, Run, format_summary, load_run, summarize

FIGURES = {
    "trajectory": "Base trajectory against the reference (cf. Figure 13)",
    "wheel_torques": "Wheel torque commands (cf. Figures 14-15)",
    "tracking_error": "Base position tracking error over time",
    "arm_errors": "Arm O3 and O4 tracking errors (cf. Figures 5-8)",
    "arm_torques": "Arm joint torque commands (cf. Figures 9-10)",
    "network": "Per-direction one-way delay and loss over time",
}


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _seconds(run: Run, t_ns: Sequence[int] | np.ndarray) -> np.ndarray:
    return (np.asarray(t_ns, dtype=np.int64) - run.first_ns) / NS


def _label(run: Run, runs: Sequence[Run]) -> str:
    return run.path.name if len(runs) > 1 else ""


def figures(runs: Sequence[Run], out: Path) -> dict[str, Path]:
    """Write the figures for one or more runs (overlaid) into ``out``; returns name -> PNG path."""
    plt = _pyplot()
    written: dict[str, Path] = {}

    def save(fig: Any, name: str) -> None:
        fig.suptitle(FIGURES[name])
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written[name] = path

    if any(r.odom for r in runs):
        fig, ax = plt.subplots(figsize=(6, 5))
        for run in runs:
            ref = np.asarray([(x, y) for _, x, y in run.references]) if run.references else np.zeros((0, 2))
            xy = np.asarray([run.odom[s][:2] for s in sorted(run.odom)])
            label = _label(run, runs)
            if len(ref):     # wide and light underneath: visible where the machine tracks it exactly
                ax.plot(ref[:, 0], ref[:, 1], "-", lw=5, alpha=0.35, color="tab:green" if len(runs) == 1 else None,
                        label=f"reference {label}".strip(), zorder=1)
            ax.plot(xy[:, 0], xy[:, 1], lw=1.2, label=f"actual {label}".strip(), zorder=2)
            ax.plot(*xy[0], "k^", ms=8, label="start" if run is runs[0] else None, zorder=3)
            if run.waypoints:
                w = np.asarray(run.waypoints)
                ax.plot(w[:, 0], w[:, 1], "o", mfc="none", mec="tab:blue", ms=9, mew=1.5,
                        label="waypoints" if run is runs[0] else None, zorder=3)
                for k, (x, y) in enumerate(run.waypoints, start=1):
                    ax.annotate(str(k), (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, "trajectory")
    def panels(name: str, rows_of: Any, ylabels: Sequence[str], scale: float = 1.0) -> None:
        """Stacked time plots, one panel per value column; ``rows_of(run)`` gives rows (t_ns, v1, ...)."""
        data = {run.path: np.asarray(rows_of(run), dtype=float) for run in runs}
        if not any(len(a) for a in data.values()):
            return
        fig, axes = plt.subplots(len(ylabels), 1, figsize=(8, 1.2 + 1.8 * len(ylabels)), sharex=True, squeeze=False)
        for run in runs:
            a = data[run.path]
            if len(a):
                for i, ax in enumerate(axes[:, 0]):
                    ax.plot(_seconds(run, a[:, 0].astype(np.int64)), a[:, i + 1] * scale, lw=0.8,
                            label=_label(run, runs) or None)
        for ax, ylabel in zip(axes[:, 0], ylabels):
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel("time [s]")
        if len(runs) > 1:
            axes[0, 0].legend(fontsize=8)
        save(fig, name)

    panels("wheel_torques", lambda run: run.wheel_torques, ("right wheel [N m]", "left wheel [N m]"))
    panels("tracking_error", lambda run: run.tracking_errors(), ("position error [mm]",), 1e3)
    if any(run.arm_moved for run in runs):       # a base-only run's arm only holds: nothing to show
        panels("arm_errors", lambda run: run.arm_errors(), ("O3 error [mm]", "O4 error [mm]"), 1e3)
        panels("arm_torques", lambda run: [(t, *tau) for t, tau in run.arm_torques if len(tau) == 3],
               ("boom [kN m]", "stick [kN m]", "bucket [kN m]"), 1e-3)
    carried = [(name, direction) for name, direction in STAMPED_LINKS
               if any(any(run.link_packets(name, direction)) for run in runs)]
    if carried:
        fig, axes = plt.subplots(len(carried), 1, figsize=(8, 2.6 * len(carried)), sharex=True, squeeze=False)
        for ax, (name, direction) in zip(axes[:, 0], carried):
            for run in runs:
                delivered, lost = run.link_packets(name, direction)
                if delivered:
                    d = np.asarray(delivered)
                    ax.plot(_seconds(run, d[:, 0].astype(np.int64)), d[:, 1], ".", ms=2,
                            label=f"delay {_label(run, runs)}".strip())
                if lost:         # a tick at the top of the panel per lost packet (a loss has no delay)
                    ax.plot(_seconds(run, lost), np.full(len(lost), 0.97), "|", ms=9, color="red",
                            transform=ax.get_xaxis_transform(), label=f"lost ({len(lost)}) {_label(run, runs)}".strip())
            ax.set_ylabel(f"{direction} {name}\ndelay [ms]")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
        axes[-1, 0].set_xlabel("time [s]")
        save(fig, "network")
    return written


def _number(value: Any, scale: float = 1.0, digits: int = 2) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value * scale:.{digits}f}"


def metrics_table(summaries: Sequence[dict[str, Any]]) -> str:
    """A Markdown table of the headline metrics, one row per run."""
    lines = ["| run | duration [s] | mission | base error mean / max [mm] | wheel torque RMS R/L [N m] "
             "| arm O3 / O4 max [mm] | link loss (lost/sent) | link delay p50 / p95 [ms] |",
             "|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        err, arm = s["position_error_m"], s.get("arm") or {}
        rms = s["wheel_torque_nm"]["rms_right_left"]
        loss = ", ".join(f"{n} {link['lost']}/{link['sent']}" for n, link in s["links"].items()) or "-"
        delay = ", ".join(f"{n} {_number(link['recorded_delay_ms'].get('p50'))} / "
                          f"{_number(link['recorded_delay_ms'].get('p95'))}" for n, link in s["links"].items()) or "-"
        arm_text = (f"{_number(arm['o3_error_m']['max'], 1e3)} / {_number(arm['o4_error_m']['max'], 1e3)}"
                    if arm.get("o3_error_m") else "-")
        lines.append(f"| {Path(s['bag']).name} | {s['duration_s']:.1f} | {s['mission'].get('state', '-')} | "
                     f"{_number(err['mean'], 1e3)} / {_number(err['max'], 1e3)} | "
                     f"{' / '.join(f'{v:.3g}' for v in rms) or '-'} | {arm_text} | {loss} | {delay} |")
    return "\n".join(lines) + "\n"


def network_check(summary: dict[str, Any]) -> list[str]:
    """Per link: the loss matched from the bag's two copies next to the emulator's own counts."""
    lines = []
    for name, link in summary["links"].items():
        reported = summary["emulator"].get(name)
        if reported:
            lines.append(f"- {link['direction']} `{name}`: bag {link['sent']} sent, {link['lost']} lost after the "
                         f"first delivery; emulator {reported.get('sent')} sent, {reported.get('dropped')} dropped, "
                         f"{reported.get('duplicated', '0')} duplicated, {reported.get('in_flight')} in flight")
    return lines


def write_report(bags: Sequence[Path], out: Path, title: str | None = None) -> dict[str, Any]:
    """Analyse one bag (a report) or several (a comparison) into ``out``: ``metrics.json``,
    ``report.md``, ``report.html`` and the PNG figures. Returns the metrics."""
    runs = [load_run(bag) for bag in bags]
    summaries = [summarize(run) for run in runs]
    out.mkdir(parents=True, exist_ok=True)
    written = figures(runs, out)
    metrics: dict[str, Any] = summaries[0] if len(summaries) == 1 else {"runs": summaries}
    metrics["figures"] = {name: path.name for name, path in written.items()}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=str))
    title = title or (f"Run report: {runs[0].path.name}" if len(runs) == 1 else
                      "Comparison: " + ", ".join(r.path.name for r in runs))
    sections = [f"# {title}", "", metrics_table(summaries)]
    for summary in summaries:
        sections += [f"## {Path(summary['bag']).name}", "", "```", format_summary(summary), "```", ""]
        checks = network_check(summary)
        if checks:
            sections += ["Network, from the bag's two copies of each sample and from the emulator's statistics:",
                         "", *checks, ""]
        if summary["problems"]:
            sections += ["Problems reading the bag:", "", *[f"- {p}" for p in summary["problems"]], ""]
    for name, path in written.items():
        sections += [f"## {FIGURES[name]}", "", f"![{FIGURES[name]}]({path.name})", ""]
    markdown = "\n".join(sections)
    (out / "report.md").write_text(markdown)
    (out / "report.html").write_text(_html(title, summaries, written))
    return metrics


def _html(title: str, summaries: Sequence[dict[str, Any]], written: dict[str, Path]) -> str:
    rows = metrics_table(summaries).splitlines()
    header = [c.strip() for c in rows[0].strip("|").split("|")]
    body = [[c.strip() for c in row.strip("|").split("|")] for row in rows[2:]]
    table = ("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>" +
             "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in body) +
             "</table>")
    details = "".join(f"<h2>{html.escape(Path(s['bag']).name)}</h2><pre>{html.escape(format_summary(s))}</pre>"
                      for s in summaries)
    images = "".join(f"<h2>{html.escape(FIGURES[name])}</h2><img src='{path.name}' alt='{html.escape(name)}'>"
                     for name, path in written.items())
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}table{border-collapse:collapse}"
            "td,th{border:1px solid #ccc;padding:3px 6px;font-size:13px}img{max-width:100%}</style></head>"
            f"<body><h1>{html.escape(title)}</h1>{table}{details}{images}</body></html>\n")
