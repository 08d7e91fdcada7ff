"""``excavator-batch``: the base mission in one process, deterministic and faster than real time."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from excavator_bags.analysis import format_summary, summarize_bag
from excavator_bags.bag import BagError
from excavator_base_control.trajectory import TrajectoryError
from excavator_batch.base_mission import BaseMissionRun
from excavator_batch.config import DEFAULT_PARAMS, REPO_ROOT, load_mission_setup
from excavator_common.params import ParameterFileError
from network_emulator.channels import ChannelConfigError
from operator_console.mission import MissionFileError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="excavator-batch", description=__doc__)
    parser.add_argument("--params-file", type=Path, action="append",
                        help=f"ROS parameter file, repeatable (default {DEFAULT_PARAMS.relative_to(REPO_ROOT)})")
    parser.add_argument("--mission", type=Path, default=REPO_ROOT / "config" / "missions" / "default.yaml")
    parser.add_argument("--bag", type=Path, help="write the run to this bag folder")
    parser.add_argument("--max-duration", type=float, default=600.0, help="simulated seconds at most")
    options = parser.parse_args(argv)
    files = options.params_file or [DEFAULT_PARAMS]
    try:
        config, mission = load_mission_setup(files, options.mission)
        run = BaseMissionRun(config, waypoints=mission.waypoints, bag_path=options.bag,
                             max_duration_s=options.max_duration)
        started = time.perf_counter()
        result = run.run()
        wall = time.perf_counter() - started
    except (ParameterFileError, MissionFileError, ChannelConfigError, TrajectoryError, BagError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"simulated {result.simulated_s:.2f} s in {wall:.2f} s wall ({result.simulated_s / wall:.0f}x real time)")
    if options.bag:
        print(format_summary(summarize_bag(options.bag)))
    else:
        print(f"mission {result.status.state.value}: mean error {result.mean_error_m * 1000:.2f} mm, "
              f"max {result.max_error_m * 1000:.2f} mm")
    return 0 if result.status.state.value == "done" else 1


if __name__ == "__main__":
    raise SystemExit(main())
