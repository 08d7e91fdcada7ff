"""A sweep's metrics against one axis (and a second, side by side), with means and 95 %
confidence intervals over the runs of each cell (the other axes, seeds above all):
``excavator-sweep report RESULTS``.

The interval is Student's t by default: mean +/- t(0.975, n - 1) s / sqrt(n) over the cell's
successful runs (none with fewer than two); ``bootstrap`` gives the percentile bootstrap interval
of the mean instead (2000 resamples, a fixed seed: the same table every time), which stays inside
the data for heavy-tailed metrics such as per-seed loss percentages, where the t interval reaches
below zero. Writes ``report.md`` (one table per metric) and a PNG per metric.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class Cell:
    """The runs of one x value (and one ``by`` value): how many, their mean and its 95 % interval."""

    x: Any
    by: Any
    n: int
    failed: int
    mean: float
    ci_low: float
    ci_high: float
    std: float


INTERVALS = ("t", "bootstrap")


def confidence_interval(values: Sequence[float], level: float = 0.95,
                        interval: str = "t") -> tuple[float, float, float, float]:
    """(mean, low, high, standard deviation) of ``values`` (NaN where undefined); ``interval``
    ``t`` (Student) or ``bootstrap`` (percentile bootstrap of the mean)."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return math.nan, math.nan, math.nan, math.nan
    mean = float(a.mean())
    if a.size < 2:
        return mean, math.nan, math.nan, math.nan
    std = float(a.std(ddof=1))
    if interval == "bootstrap":
        ci = stats.bootstrap((a,), np.mean, n_resamples=2000, confidence_level=level, method="percentile",
                             rng=np.random.default_rng(0)).confidence_interval
        return mean, float(ci.low), float(ci.high), std
    half = float(stats.t.ppf(0.5 + level / 2, a.size - 1)) * std / math.sqrt(a.size)
    return mean, mean - half, mean + half, std


def _order(values: Sequence[Any]) -> list[Any]:
    distinct = list(dict.fromkeys(values))
    try:
        return sorted(distinct)
    except TypeError:
        return distinct


def cells(rows: Sequence[Mapping[str, Any]], metric: str, x: str, by: str | None = None,
          interval: str = "t") -> list[Cell]:
    """One cell per (x, by) value, in sorted order; runs that failed are counted, not averaged."""
    out = []
    for bv in _order([r.get(by) for r in rows]) if by else [None]:
        for xv in _order([r.get(x) for r in rows]):
            group = [r for r in rows if r.get(x) == xv and (by is None or r.get(by) == bv)]
            if not group:
                continue
            ok = [r for r in group if r.get("status") == "ok"]
            values = [float(r[metric]) for r in ok if isinstance(r.get(metric), int | float)]
            mean, low, high, std = confidence_interval(values, interval=interval)
            out.append(Cell(xv, bv, len(values), len(group) - len(ok), mean, low, high, std))
    return out


def pooled_axes(axes: Sequence[str], x: str, by: str | None) -> list[str]:
    """The axes a cell pools over (every axis but ``x`` and ``by``)."""
    return [a for a in axes if a not in (x, by)]


def markdown(metric: str, x: str, by: str | None, table: Sequence[Cell], pooled: Sequence[str],
             interval: str = "t") -> str:
    """A table: x down, one column group per ``by`` value (side by side), mean [95 % CI] (n)."""
    groups = list(dict.fromkeys(c.by for c in table))
    header = [x] + [f"{by} = {g}" if by else metric for g in groups]
    lines = [f"### {metric} against {x}" + (f", by {by}" if by else ""), "",
             f"Mean [95 % confidence interval, {'bootstrap' if interval == 'bootstrap' else 'Student t'}] (runs) "
             f"over {', '.join(pooled) or 'the runs'}; "
             f"failed runs are counted apart.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for xv in list(dict.fromkeys(c.x for c in table)):
        row = [f"{xv}"]
        for g in groups:
            c = next((c for c in table if c.x == xv and c.by == g), None)
            row.append("-" if c is None else _fmt(c))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def _fmt(c: Cell) -> str:
    failed = f", {c.failed} failed" if c.failed else ""
    if math.isnan(c.mean):
        return f"- (0{failed})"
    interval = f" [{c.ci_low:.4g}, {c.ci_high:.4g}]" if math.isfinite(c.ci_low) else ""
    return f"{c.mean:.4g}{interval} ({c.n}{failed})"


def plot(metric: str, x: str, by: str | None, table: Sequence[Cell], path: Path) -> None:
    """Means with 95 % interval bars against x, one series per ``by`` value."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    numeric = all(isinstance(c.x, int | float) for c in table)
    labels = list(dict.fromkeys(c.x for c in table))
    for g in dict.fromkeys(c.by for c in table):
        series = [c for c in table if c.by == g]
        xs = [c.x if numeric else labels.index(c.x) for c in series]
        means = np.array([c.mean for c in series])
        err = np.array([[c.mean - c.ci_low, c.ci_high - c.mean] for c in series]).T
        ax.errorbar(xs, means, yerr=np.nan_to_num(err), marker="o", capsize=3, label=f"{by} = {g}" if by else None)
    if not numeric:
        ax.set_xticks(range(len(labels)), [str(v) for v in labels])
    ax.set(xlabel=x, ylabel=metric, title=f"{metric} against {x} (mean, 95 % CI)")
    ax.grid(True, alpha=0.3)
    if by:
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
