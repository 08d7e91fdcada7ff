"""``excavator-batch``: the stack in one process on a deterministic event clock, faster than real
time: the base mission, the arm's dig cycle, or both, optionally written to a bag."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from excavator_bags.analysis import format_summary, summarize_bag
from excavator_bags.format import BagError
from excavator_base_control.mission import MissionError
from excavator_base_control.trajectory import TrajectoryError
from excavator_batch.config import DEFAULT_MISSION, DEFAULT_PARAMS, REPO_ROOT, load_stack_config
from excavator_batch.runner import BatchRun
from excavator_common.cli import add_output, description
from excavator_common.params import ParameterFileError
from network_emulator.channels import ChannelConfigError
from operator_console.mission import load_mission


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="excavator-batch", description=description(__doc__))
    parser.add_argument("--params-file", type=Path, action="append",
                        help=f"ROS parameter file, repeatable (default {DEFAULT_PARAMS.relative_to(REPO_ROOT)})")
    parser.add_argument("--mission", type=Path, default=None,
                        help=f"mission file (default {DEFAULT_MISSION.relative_to(REPO_ROOT)} unless --dig alone)")
    parser.add_argument("--dig", action="store_true", help="also run the arm's default dig cycle")
    parser.add_argument("--arm-at", choices=("machine", "remote"), default="machine",
                        help="where the arm controller runs (default machine)")
    add_output(parser, "write the run to this bag folder", old=("--bag",))
    parser.add_argument("--max-duration", type=float, default=600.0, help="simulated seconds at most")
    options = parser.parse_args(argv)
    files = options.params_file or [DEFAULT_PARAMS]
    mission_file = options.mission or (None if options.dig else DEFAULT_MISSION)
    try:
        config = load_stack_config(files)
        waypoints = load_mission(mission_file, config.position.workspace).waypoints if mission_file else None
        run = BatchRun(config, waypoints=waypoints, arm_goal="dig" if options.dig else None, arm_placement=options.arm_at,
                       bag_path=options.output, max_duration_s=options.max_duration)
        started = time.perf_counter()
        result = run.run()
        wall = time.perf_counter() - started
    except (ParameterFileError, MissionError, ChannelConfigError, TrajectoryError, BagError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"simulated {result.simulated_s:.2f} s in {wall:.2f} s wall ({result.simulated_s / wall:.0f}x real time)")
    if options.output:
        print(format_summary(summarize_bag(options.output)))
        return 0
    ok = True
    if result.status is not None:
        print(f"mission {result.status.state.value}: mean error {result.mean_error_m * 1000:.2f} mm, "
              f"max {result.max_error_m * 1000:.2f} mm")
        ok = result.status.state.value == "done"
    if result.arm is not None:
        m = result.arm.metrics
        print(f"arm goal {result.arm_state}: O3 error mean {m['o3_mean_m'] * 1000:.2f} mm, "
              f"max {m['o3_max_m'] * 1000:.2f} mm")
        ok = ok and result.arm_state == "done"
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
