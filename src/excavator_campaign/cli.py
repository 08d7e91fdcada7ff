"""``excavator-sweep SPEC``: a campaign of batch runs over axes of parameters (seeds,
networks, controllers, payloads, missions), on this machine's cores or on a Ray cluster.

    excavator-sweep config/sweeps/data-rates.yaml              # local pool, every core
    excavator-sweep config/sweeps/data-rates.yaml --ray auto   # on the Ray cluster of this machine
    excavator-sweep report reports/sweeps/data-rates           # table and plots with 95 % CIs

The whole sweep file and every run's parameters are checked before anything runs (a problem
exits 2, naming the entry). Results go to ``reports/sweeps/NAME`` (``--out``): ``runs.jsonl``,
``results.csv``, ``results.parquet``. Re-running the same command skips the runs already done and
retries those that failed; Ctrl-C (or SIGTERM) stops at once, keeping every finished run (those
in flight run again next time).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import random
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import Any, TextIO

from excavator_batch.config import REPO_ROOT
from excavator_campaign import report as reporting
from excavator_campaign.execute import Executor, LocalPool, RayExecutor
from excavator_campaign.results import SWEEP, ResultsError, RunLog, read_table, write_tables
from excavator_campaign.spec import RunSpec, SweepSpec, SweepSpecError, load_spec, plan
from excavator_common.cli import add_output, description

DEFAULT_OUT = REPO_ROOT / "reports" / "sweeps"


def _duration(seconds: float) -> str:
    seconds = max(0, round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


class Progress:
    """Runs done, failures, rate and ETA: one line, redrawn on a terminal, else every 5 % or 10 s."""

    def __init__(self, total: int, stream: TextIO = sys.stderr) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.stream = stream
        self.started = time.monotonic()
        self._last_print = -1e9
        self._tty = stream.isatty()

    def line(self) -> str:
        elapsed = time.monotonic() - self.started
        rate = self.done / elapsed * 60 if elapsed > 0 and self.done else 0.0
        eta = (self.total - self.done) / (rate / 60) if rate else float("nan")
        return (f"[sweep] {self.done}/{self.total} runs, {self.failed} failed, {rate:.1f} runs/min, "
                f"elapsed {_duration(elapsed)}, ETA {_duration(eta) if eta == eta else '-'}")

    def update(self, row: dict[str, Any]) -> None:
        self.done += 1
        if row.get("status") != "ok":
            self.failed += 1
            self._clear()
            print(f"[sweep] run {row['run']} failed: {row.get('error', '')}", file=self.stream, flush=True)
        now = time.monotonic()
        if self._tty:
            self.stream.write("\r" + self.line() + "\033[K")
            self.stream.flush()
        elif self.done == self.total or now - self._last_print >= 10 or self.done % max(1, self.total // 20) == 0:
            print(self.line(), file=self.stream, flush=True)
            self._last_print = now

    def _clear(self) -> None:
        if self._tty:
            self.stream.write("\r\033[K")

    def finish(self) -> None:
        if self._tty:
            self.stream.write("\n")
            self.stream.flush()


def _interrupt_on_term() -> None:
    def handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, handler)


def describe(spec: SweepSpec, runs: Sequence[RunSpec]) -> dict[str, Any]:
    """What ``report`` needs to know of the sweep (``sweep.json``)."""
    return {"name": spec.name, "spec": str(spec.path), "job": spec.job, "runs": len(runs),
            "axes": [a.name for a in spec.axes], "fixed": dict(spec.fixed),
            "report": {"metric": spec.report.metric, "x": spec.report.x, "by": spec.report.by}}


def run_sweep(options: argparse.Namespace) -> int:
    try:
        spec = load_spec(options.spec)
        out: Path = options.output or DEFAULT_OUT / spec.name
        if options.bags:
            spec = dataclasses.replace(spec, bags=True)
        runs = plan(spec, bags_dir=out / "bags")
    except SweepSpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    axes = [a.name for a in spec.axes]
    if options.dry_run:
        print(f"{spec.name}: {len(runs)} runs of the {spec.job} job over {', '.join(axes)}")
        for run in runs[:10]:
            print(f"  run {run.index} [{run.key}]: " + ", ".join(f"{k}={v!r}" for k, v in run.values))
        if len(runs) > 10:
            print(f"  ... and {len(runs) - 10} more")
        return 0
    out.mkdir(parents=True, exist_ok=True)
    (out / SWEEP).write_text(json.dumps(describe(spec, runs), indent=2, default=str))
    log = RunLog(out)
    todo = [r for r in runs if not log.done(r.key)]
    random.Random(0).shuffle(todo)   # runs of every kind spread over the sweep, so the ETA is honest early
    retried = sum(r.key in log.rows for r in todo)
    try:
        executor: Executor = RayExecutor(options.ray, options.workers) if options.ray else LocalPool(options.workers)
    except (RuntimeError, ConnectionError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{spec.name}: {len(runs)} runs of the {spec.job} job over {', '.join(axes)}; {len(runs) - len(todo)} done "
          f"before, {len(todo)} to run{f' ({retried} failed before: retried)' if retried else ''}, on the "
          f"{executor.name}; results in {out}", flush=True)
    progress = Progress(len(todo))
    interrupted = False
    _interrupt_on_term()
    try:
        for row in executor.rows(todo):
            log.append(row)
            progress.update(row)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        progress.finish()
        executor.close(at_once=interrupted)
    rows = [log.rows[r.key] for r in runs if r.key in log.rows]
    paths = write_tables(out, rows, axes)
    failed = [r for r in rows if r.get("status") != "ok"]
    missing = len(runs) - len(rows)
    print(f"{len(rows) - len(failed)} ok, {len(failed)} failed, {missing} not run; wrote "
          + ", ".join(p.name for p in paths))
    for row in failed[:5]:
        print(f"  run {row['run']} failed: {row.get('error', '')}")
    if interrupted:
        print("interrupted: re-run the same command to run the rest", file=sys.stderr)
        return 130
    if failed:
        print("some runs failed: re-run the same command to retry them", file=sys.stderr)
        return 1
    return 0


def run_report(options: argparse.Namespace) -> int:
    try:
        rows, sweep = read_table(options.results)
    except (ResultsError, OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    defaults = sweep.get("report", {})
    axes = sweep.get("axes", [])
    metrics = options.metric or [defaults.get("metric", "error_mean_m")]
    x = options.x or defaults.get("x") or (axes[0] if axes else None)
    by = options.by if options.by is not None else defaults.get("by")
    columns = set().union(*(r.keys() for r in rows)) if rows else set()
    problems = [f"no column {name!r}" for name in (*metrics, x, by) if name and name not in columns]
    if x is None or problems:
        known = sorted(c for c in columns if c not in ("key", "error"))
        print(f"error: {'; '.join(problems) or 'give --x AXIS'} in {options.results}; columns: {known}", file=sys.stderr)
        return 2
    out: Path = options.output or (options.results if options.results.is_dir() else options.results.parent)
    out.mkdir(parents=True, exist_ok=True)
    pooled = reporting.pooled_axes(axes, x, by)
    texts = []
    for metric in metrics:
        table = reporting.cells(rows, metric, x, by, options.interval)
        texts.append(reporting.markdown(metric, x, by, table, pooled, options.interval))
        if not options.no_plots:
            name = f"{metric}_vs_{x}" + (f"_by_{by}" if by else "") + ".png"
            reporting.plot(metric, x, by, table, out / name)
            print(f"wrote {out / name}")
    text = "\n".join(texts)
    (out / "report.md").write_text(f"# {sweep.get('name', 'sweep')}: {len(rows)} runs\n\n" + text)
    print(text)
    print(f"wrote {out / 'report.md'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["report"]:
        parser = argparse.ArgumentParser(prog="excavator-sweep report", description=description(reporting.__doc__))
        parser.add_argument("results", type=Path, help="a results folder, or its results.parquet / results.csv")
        parser.add_argument("--metric", action="append",
                            help="metric column, repeatable (default: the sweep file's report.metric)")
        parser.add_argument("--x", help="the axis along x (default: the sweep file's report.x, else the first axis)")
        parser.add_argument("--by", help="a second axis compared side by side (series and table columns)")
        add_output(parser, "where report.md and the plots go (default: the results folder)", old=("--out",))
        parser.add_argument("--interval", choices=reporting.INTERVALS, default="t",
                            help="Student t (default) or percentile bootstrap intervals of the mean")
        parser.add_argument("--no-plots", action="store_true", help="the table only")
        return run_report(parser.parse_args(argv[1:]))
    parser = argparse.ArgumentParser(prog="excavator-sweep", description=description(__doc__),
                                     epilog="excavator-sweep report --help: the analysis of a results folder")
    parser.add_argument("spec", type=Path, help="sweep file (YAML; see config/sweeps)")
    add_output(parser, "results folder (default reports/sweeps/NAME)", old=("--out",))
    parser.add_argument("--workers", type=int, help="parallel runs (default: every core, or every CPU of the cluster)")
    parser.add_argument("--ray", metavar="ADDRESS",
                        help="run on a Ray cluster: auto, HOST:PORT, ray://HOST:10001, or local (pip install '.[cluster]')")
    parser.add_argument("--bags", action="store_true", help="also write each run's bag (bags/run-NNNN)")
    parser.add_argument("--dry-run", action="store_true", help="check the sweep and list its runs; run nothing")
    options = parser.parse_args(argv)
    if options.workers is not None and options.workers < 1:
        parser.error(f"--workers must be >= 1, got {options.workers}")
    return run_sweep(options)


if __name__ == "__main__":
    raise SystemExit(main())
