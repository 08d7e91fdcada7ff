"""The stack's timing on a busy machine, ordinary threads against real-time ones, side by side.

    .venv/bin/python bench/stack_realtime.py [--load 2] [--repeats 2] [--mission config/missions/short.yaml]

Runs ``scripts/demo`` (the whole stack, recorded) alternately with ``EXCAVATOR_REALTIME=off`` and
``on`` while ``--load`` busy processes of ordinary priority hold the cores (a build, a browser, a
test runner), and reports from each run's bag: the machine-side sample timing as the recorder
received it (p99 and max of the interval minus its period: odometry 50 ms, joint states 10 ms),
the mission's position error, and the CPU time of every process of the stack (the demo's
children, reaped by it).
"""

from __future__ import annotations

import argparse
import os
import random
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PERIODS_S = {"/machine/odom": 0.05, "/machine/joint_states": 0.01}


def busy(seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


def run_demo(mode: str, mission: Path, out: Path) -> tuple[float, float]:
    """One demo run; returns (wall time [s], CPU time of the stack's processes [s])."""
    env = dict(os.environ, EXCAVATOR_REALTIME=mode, ROS_DOMAIN_ID=str(random.randint(101, 200)),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", EXCAVATOR_LOG_ROOT=str(out / "logs"))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.monotonic()
    result = subprocess.run([str(REPO / "scripts" / "demo"), "--mission", str(mission), "--bag", str(out / "bag")],
                            env=env, capture_output=True, text=True)
    wall = time.monotonic() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0:
        sys.exit(f"demo ({mode}) failed:\n{result.stdout[-2000:]}\n{result.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def timing(bag: Path) -> dict[str, tuple[float, float]]:
    """Per machine-side sample topic: (p99, max) of the received interval minus the period [ms]."""
    from excavator_bags.analysis import read_messages
    times: dict[str, list[int]] = {topic: [] for topic in PERIODS_S}
    for topic, t_ns, _ in read_messages(bag, set(PERIODS_S)):
        times[topic].append(t_ns)
    figures = {}
    for topic, stamps in times.items():
        excess_ms = (np.diff(np.sort(stamps)) / 1e9 - PERIODS_S[topic]) * 1e3
        figures[topic] = (float(np.percentile(excess_ms, 99)), float(excess_ms.max()))
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--load", type=int, default=2, help="busy processes beside the stack (default 2)")
    parser.add_argument("--repeats", type=int, default=2, help="runs per mode, alternating (default 2)")
    parser.add_argument("--mission", type=Path, default=REPO / "config" / "missions" / "short.yaml")
    options = parser.parse_args()
    if options.load < 0 or options.repeats < 1:
        parser.error("--load must be >= 0 and --repeats >= 1")
    from multiprocessing import Process

    from excavator_bags.analysis import summarize_bag
    with tempfile.TemporaryDirectory(prefix="stack-realtime-") as tmp:
        for k in range(options.repeats):
            for mode in ("off", "on"):
                out = Path(tmp) / f"{mode}-{k}"
                hogs = [Process(target=busy, args=(900.0,), daemon=True) for _ in range(options.load)]
                for hog in hogs:
                    hog.start()
                try:
                    wall, cpu = run_demo(mode, options.mission, out)
                finally:
                    for hog in hogs:
                        hog.kill()
                        hog.join()
                figures = timing(out / "bag")
                err = summarize_bag(out / "bag")["position_error_m"]
                print(f"EXCAVATOR_REALTIME={mode:3} load {options.load}: " + ", ".join(
                    f"{topic} interval excess p99 {p99:.2f} ms max {worst:.1f} ms" for topic, (p99, worst) in
                    figures.items()) + f"; position error mean {err['mean'] * 1e3:.2f} mm max "
                    f"{err['max'] * 1e3:.1f} mm; stack CPU {cpu:.1f} s in {wall:.1f} s", flush=True)


if __name__ == "__main__":
    main()
