"""Delay margin of the remote arm loop: tracking error against one-way delay, in batch.

    .venv/bin/python bench/arm_delay.py

The dig cycle (with soil and the unknown 500 kg payload) with the controller at the remote side,
over netem channels of increasing delay (jitter 40 % of the delay, 2 % loss each way), as batch
runs of the stack. Prints the mean and max O3 error for CTC and forms of the robust law.
"""

from __future__ import annotations

from typing import Any

from excavator_batch.arm_compare import arm_overrides
from excavator_batch.config import DEFAULT_PARAMS, load_stack_config
from excavator_batch.runner import BatchRun
from excavator_common import names

LAWS: dict[str, tuple[str, dict[str, Any]]] = {
    "CTC": ("ctc", {}),
    "RC (paper bound, BL 1)": ("rc", {"rc.bound_form": "paper", "rc.boundary_layer": 1.0}),
    "RC (centred bound, BL 1)": ("rc", {"rc.bound_form": "centred", "rc.boundary_layer": 1.0}),
    "RC (centred bound, BL 50)": ("rc", {"rc.bound_form": "centred", "rc.boundary_layer": 50.0})}
DELAYS_S = (0.0, 0.0025, 0.005, 0.0075, 0.01)


def main() -> None:
    print(f"{'law':26s} " + "  ".join(f"{d * 1e3:4.1f} ms: mean/max [mm]" for d in DELAYS_S))
    for name, (kind, law) in LAWS.items():
        cells = []
        for delay in DELAYS_S:
            overrides = arm_overrides(kind, 500.0, law, True, placement="remote")
            overrides[names.NETWORK_EMULATOR] = {
                "uplink.topics": ["joint_states", "arm_status"], "downlink.topics": ["arm_torque_cmd", "arm_goal"],
                **{f"{d}.channel.{k}": v for d, seed in (("uplink", 1), ("downlink", 2)) for k, v in
                   {"model": "netem", "delay_s": delay, "jitter_s": 0.4 * delay, "loss_probability": 0.02,
                    "seed": seed}.items()}}
            result = BatchRun(load_stack_config([DEFAULT_PARAMS], overrides), arm_goal="dig",
                              arm_placement="remote").run()
            m = result.arm.metrics if result.arm is not None else {}
            cells.append(f"{m['o3_mean_m'] * 1e3:8.1f} / {m['o3_max_m'] * 1e3:6.1f}      ")
        print(f"{name:26s} " + "".join(cells))


if __name__ == "__main__":
    main()
