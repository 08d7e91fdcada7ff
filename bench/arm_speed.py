"""Batch arm simulation speed: simulated seconds per wall second at the plant's 1 ms RK4 step.

    .venv/bin/python bench/arm_speed.py [--repeats 5]

Runs the dig cycle (soil, unknown 500 kg payload, controller at the machine) as a batch run of the
stack with CTC and with the robust law (pure switching, the hardest case), alternately, and
prints the median speed of each. The first run compiles the arm core (numba) and is not counted.
"""

from __future__ import annotations

import argparse
import statistics
import time

from excavator_batch.arm_compare import PAPER_RC, arm_overrides
from excavator_batch.config import DEFAULT_PARAMS, load_stack_config
from excavator_batch.runner import BatchRun
from excavator_common.compiled import COMPILED


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    options = parser.parse_args()
    configs = {kind: load_stack_config([DEFAULT_PARAMS], arm_overrides(kind, 500.0, PAPER_RC if kind == "rc" else {},
                                                                       True)) for kind in ("ctc", "rc")}
    BatchRun(configs["rc"], arm_goal="dig").run()   # warm-up: compile the core
    speeds: dict[str, list[float]] = {kind: [] for kind in configs}
    simulated, events = 0.0, 0
    for _ in range(options.repeats):
        for kind, config in configs.items():
            started = time.perf_counter()
            result = BatchRun(config, arm_goal="dig").run()
            simulated, events = result.simulated_s, result.events
            speeds[kind].append(simulated / (time.perf_counter() - started))
    print(f"dig cycle: {simulated:.1f} s simulated, RK4 step 1 ms, control 10 ms, "
          f"arm core {'compiled (numba)' if COMPILED else 'pure Python'}, {events} events")
    periods = simulated / 0.01
    for kind, values in speeds.items():
        median = statistics.median(values)
        print(f"{kind.upper():4s} median {median:5.0f}x real time (min {min(values):.0f}x, max {max(values):.0f}x), "
              f"{simulated / median / periods * 1e6:.0f} us per 10 ms control period")


if __name__ == "__main__":
    main()
