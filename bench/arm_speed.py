"""Batch arm simulation speed: simulated seconds per wall second at the plant's 1 ms RK4 step.

    .venv/bin/python bench/arm_speed.py [--repeats 5]

Runs the dig cycle (soil, unknown 500 kg payload) with CTC and with the robust law (pure
switching, the hardest case), alternately, and prints the median speed of each. Goal: at least
50x real time for the robust law. The first run compiles the arm core (numba) and is not counted.
"""

from __future__ import annotations

import argparse
import statistics
import time

from excavator_arm_control.trajectory import dig_cycle
from excavator_batch.arm_run import ArmScenario, run_arm
from excavator_plant import arm_model
from excavator_plant.arm_model import ArmParams


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    options = parser.parse_args()
    trajectory = dig_cycle(ArmParams())
    run_arm(ArmScenario("rc", 500.0), trajectory)  # warm-up: compile the core
    speeds: dict[str, list[float]] = {"ctc": [], "rc": []}
    for _ in range(options.repeats):
        for kind in speeds:
            started = time.perf_counter()
            run_arm(ArmScenario(kind, 500.0), trajectory)
            speeds[kind].append((trajectory.duration_s + 1.0) / (time.perf_counter() - started))
    print(f"dig cycle {trajectory.duration_s + 1.0:.1f} s simulated, RK4 step 1 ms, control 10 ms, "
          f"arm core {'compiled (numba)' if arm_model.COMPILED else 'pure Python'}")
    for kind, values in speeds.items():
        print(f"{kind.upper():4s} median {statistics.median(values):5.0f}x real time "
              f"(min {min(values):.0f}x, max {max(values):.0f}x)")


if __name__ == "__main__":
    main()
