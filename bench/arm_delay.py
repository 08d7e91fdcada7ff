"""Delay margin of the remote arm loop: tracking error against one-way delay, in batch.

    .venv/bin/python bench/arm_delay.py

The dig cycle (with soil and the unknown 500 kg payload) with the controller at the remote side,
over netem-style channels of increasing delay (jitter 40 % of the delay, 2 % loss each way).
Prints the mean and max O3 error for CTC and both forms of the robust law with a boundary layer.
"""

from __future__ import annotations

from excavator_arm_control.robust import RobustGains
from excavator_arm_control.trajectory import dig_cycle
from excavator_batch.arm_run import ArmScenario, run_arm
from excavator_plant.arm_model import ArmParams
from network_emulator.channels import NetemChannel, NetemParams

LAWS = {"CTC": ("ctc", RobustGains()),
        "RC (paper bound, BL 1)": ("rc", RobustGains(boundary_layer=1.0)),
        "RC (centred bound, BL 1)": ("rc", RobustGains(boundary_layer=1.0, bound_form="centred")),
        "RC (centred bound, BL 50)": ("rc", RobustGains(boundary_layer=50.0, bound_form="centred"))}


def main() -> None:
    trajectory = dig_cycle(ArmParams())
    print(f"{'law':26s} " + "  ".join(f"{d * 1e3:4.1f} ms: mean/max [mm]" for d in (0.0, 0.0025, 0.005, 0.0075, 0.01)))
    for name, (kind, gains) in LAWS.items():
        cells = []
        for delay in (0.0, 0.0025, 0.005, 0.0075, 0.01):
            channel = lambda seed: NetemChannel(NetemParams(delay_s=delay, jitter_s=0.4 * delay,  # noqa: E731
                                                            loss_probability=0.02, seed=seed))
            m = run_arm(ArmScenario(kind, 500.0, placement="remote", robust=gains), trajectory,
                        uplink=channel(1), downlink=channel(2)).metrics
            cells.append(f"{m['o3_mean_m'] * 1e3:8.1f} / {m['o3_max_m'] * 1e3:6.1f}      ")
        print(f"{name:26s} " + "".join(cells))


if __name__ == "__main__":
    main()
