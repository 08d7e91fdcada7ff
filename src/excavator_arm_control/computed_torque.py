"""Computed-torque control (23), with the payload-free model as its estimate.

    tau = D^(q) v' + C^(q, q') q' + G^(q) + B^ q',   v' = q_d'' - k_v e' - k_p e,   e = q - q_d

(the transcription writes q_d'' where v' is meant). k_v = 100, k_p = 150 as in the paper.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from excavator_arm_control.trajectory import ArmReference
from excavator_plant.arm_model import ArmModel


@dataclass(frozen=True)
class CtcGains:
    kp: float = 150.0   # [1/s^2]
    kv: float = 100.0   # [1/s]


class ComputedTorqueController:
    def __init__(self, model: ArmModel, gains: CtcGains = CtcGains()) -> None:
        self.model = model
        self.gains = gains

    def torque(self, q: Sequence[float], dq: Sequence[float], ref: ArmReference) -> np.ndarray:
        qa, dqa = np.asarray(q), np.asarray(dq)
        e, de = qa - ref.q, dqa - ref.dq
        v_dot = np.asarray(ref.ddq) - self.gains.kv * de - self.gains.kp * e
        return self.model.inverse_dynamics(qa, dqa, v_dot, dqa)
