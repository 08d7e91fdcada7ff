"""Batch runner speed: simulated seconds per wall-clock second for the default base mission.

    .venv/bin/python bench/batch_speed.py [--repeats 5]

Runs the default mission over the default (netem-style) channel with and without writing the
bag, alternately in one process, and prints the median speed of each. Then the floor under any
speed: the runner's event queue alone, carrying as many events as the mission took (each a call
of a handler that does nothing), timed in the same process; the speed of that empty run is the
most the runner could reach with steppers that cost nothing.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from excavator_batch.config import DEFAULT_MISSION, load_stack_config
from excavator_batch.runner import BatchRun, EventQueue
from operator_console.mission import load_mission


def _nothing(t_ns: int, *args: object) -> None:
    """An event handler that does nothing."""


def empty_queue_s(events: int) -> float:
    """Wall time [s] of ``events`` events through an :class:`EventQueue` with handlers that do nothing."""
    queue = EventQueue()
    started = time.perf_counter()
    for k in range(events):
        queue.at(k, _nothing, k)
    while queue:
        t_ns, fn, args = queue.pop()
        fn(t_ns, *args)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    options = parser.parse_args()
    config = load_stack_config()
    waypoints = load_mission(DEFAULT_MISSION, config.position.workspace).waypoints
    speeds: dict[str, list[float]] = {"without bag": [], "with bag": [], "empty queue": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(options.repeats):
            for label in ("without bag", "with bag"):
                bag = Path(tmp) / f"run{i}" if label == "with bag" else None
                started = time.perf_counter()
                result = BatchRun(config, waypoints=waypoints, bag_path=bag).run()
                speeds[label].append(result.simulated_s / (time.perf_counter() - started))
            speeds["empty queue"].append(result.simulated_s / empty_queue_s(result.events))
    print(f"default mission: {result.simulated_s:.2f} s simulated, {result.events} events, {options.repeats} runs each")
    for label, values in speeds.items():
        print(f"{label:12s} median {statistics.median(values):6.0f}x real time "
              f"(min {min(values):.0f}x, max {max(values):.0f}x)")
    per_event_us = result.simulated_s / statistics.median(speeds["without bag"]) / result.events * 1e6
    print(f"without bag: {per_event_us:.1f} us per event, of which the empty queue "
          f"{result.simulated_s / statistics.median(speeds['empty queue']) / result.events * 1e6:.1f} us")


if __name__ == "__main__":
    main()
