"""Campaign throughput: runs per minute on the local process pool against a Ray cluster of this
machine, with 1 and 2 workers, on the same sweep, side by side in one process.

    .venv/bin/python bench/sweep_speed.py [--runs 24] [--mission short]

The sweep: the base mission over the MANET fast model, ``--runs`` seeds. Each executor is started,
warmed up with one run per worker (interpreter start, imports, compilation: reported as start-up),
then runs the whole plan, and is closed. Ray's overhead per run: its time for the plan minus the
pool's, times the workers, per run.
Every executor's rows are checked to be identical.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from excavator_batch.config import REPO_ROOT
from excavator_campaign.execute import Executor, LocalPool, RayExecutor
from excavator_campaign.spec import load_spec, plan

SPEC = """\
name: bench
params_files: [{params}]
mission: {mission}
set:
  network_emulator/channel.model: manet
axes:
  seed:
    params: [network_emulator/channel.seed]
    range: [1, {stop}]
"""


def measure(make: Any, runs: list[Any], warm_up: list[Any]) -> dict[str, Any]:
    """Start-up (the executor, then one warm-up run per worker: interpreter, imports, compilation)
    and the plan's time [s] on the warm executor, and its rows."""
    started = time.perf_counter()
    executor: Executor = make()
    list(executor.rows(warm_up[:executor.workers]))
    ready = time.perf_counter()
    rows = sorted(executor.rows(runs), key=lambda r: int(r["run"]))
    done = time.perf_counter()
    executor.close()
    return {"start": ready - started, "runs": done - ready, "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=24)
    parser.add_argument("--mission", default="short", help="a mission of config/missions (default short)")
    options = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(SPEC.format(params=REPO_ROOT / "config" / "excavator.yaml",
                                    mission=REPO_ROOT / "config" / "missions" / f"{options.mission}.yaml",
                                    stop=options.runs + 1))
        runs = plan(load_spec(path))
        executors = {"local pool, 1 worker": lambda: LocalPool(1),
                     "Ray (local), 1 worker": lambda: RayExecutor("local", 1),
                     "local pool, 2 workers": lambda: LocalPool(2),
                     "Ray (local), 2 workers": lambda: RayExecutor("local", 2)}
        warm_up = [dataclasses.replace(r, index=-1 - i, key=f"warm-up-{i}") for i, r in enumerate(runs[:2])]
        results = {name: measure(make, runs, warm_up) for name, make in executors.items()}
    reference = json.dumps(results["local pool, 1 worker"]["rows"])
    print(f"{len(runs)} base-mission runs ({options.mission} mission, MANET fast model), 2 cores")
    print(f"{'executor':24s} {'start [s]':>9s} {'runs [s]':>9s} {'runs/min':>9s}  rows identical")
    for name, r in results.items():
        print(f"{name:24s} {r['start']:9.2f} {r['runs']:9.2f} {len(runs) / r['runs'] * 60:9.1f}  "
              f"{json.dumps(r['rows']) == reference}")
    for workers in (1, 2):
        s = "s" if workers > 1 else ""
        local = results[f"local pool, {workers} worker{s}"]["runs"]
        ray = results[f"Ray (local), {workers} worker{s}"]["runs"]
        print(f"{workers} worker{s}: Ray overhead {(ray - local) * workers / len(runs) * 1e3:+.0f} ms per run")
    for kind in ("local pool", "Ray (local)"):
        one, two = results[f"{kind}, 1 worker"]["runs"], results[f"{kind}, 2 workers"]["runs"]
        print(f"{kind}: 1 -> 2 workers speed-up {one / two:.2f}x")

if __name__ == "__main__":
    main()
