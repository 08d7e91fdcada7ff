"""Batch runner speed: simulated seconds per wall-clock second for the default base mission.

    .venv/bin/python bench/batch_speed.py [--repeats 5]

Runs the default mission over the default (netem-style) channel with and without writing the
bag, alternately in one process, and prints the median speed of each. Goal: at least 100x real
time for the base mission.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from excavator_batch.config import DEFAULT_MISSION, load_stack_config
from excavator_batch.runner import BatchRun
from operator_console.mission import load_mission


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    options = parser.parse_args()
    config = load_stack_config()
    waypoints = load_mission(DEFAULT_MISSION, config.position.workspace).waypoints
    speeds: dict[str, list[float]] = {"without bag": [], "with bag": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(options.repeats):
            for label in speeds:
                bag = Path(tmp) / f"run{i}" if label == "with bag" else None
                started = time.perf_counter()
                result = BatchRun(config, waypoints=waypoints, bag_path=bag).run()
                speeds[label].append(result.simulated_s / (time.perf_counter() - started))
    print(f"default mission: {result.simulated_s:.2f} s simulated, {options.repeats} runs each")
    for label, values in speeds.items():
        print(f"{label:12s} median {statistics.median(values):6.0f}x real time "
              f"(min {min(values):.0f}x, max {max(values):.0f}x)")


if __name__ == "__main__":
    main()
