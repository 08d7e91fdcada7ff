"""Computed-torque control (23), with the payload-free model as its estimate.

    tau = D^(q) v' + C^(q, q') q' + G^(q) + B^ q',   v' = q_d'' - k_v e' - k_p e,   e = q - q_d

(the transcription writes q_d'' where v' is meant). k_v = 100, k_p = 150 as in the paper.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from excavator_arm_control.trajectory import ArmReference
from excavator_common.compiled import scalar_core
from excavator_plant.arm_model import ArmModel, Joints, as_joints, inverse_dynamics_core


@dataclass(frozen=True)
class CtcGains:
    kp: float = 150.0   # [1/s^2]
    kv: float = 100.0   # [1/s]


def _ctc_torque(k: tuple[float, ...], kp: float, kv: float, q: Joints, dq: Joints, rq: Joints, rdq: Joints,
                rddq: Joints) -> Joints:
    """(23) in scalars, k the model constants."""
    e2, e3, e4 = q[0] - rq[0], q[1] - rq[1], q[2] - rq[2]
    de2, de3, de4 = dq[0] - rdq[0], dq[1] - rdq[1], dq[2] - rdq[2]
    return inverse_dynamics_core(k, q[0], q[1], q[2], dq[0], dq[1], dq[2], rddq[0] - kv * de2 - kp * e2,
                                 rddq[1] - kv * de3 - kp * e3, rddq[2] - kv * de4 - kp * e4, dq[0], dq[1], dq[2])


_ctc_torque = scalar_core(_ctc_torque)


class ComputedTorqueController:
    def __init__(self, model: ArmModel, gains: CtcGains = CtcGains()) -> None:
        self.model = model
        self.gains = gains

    def torque(self, q: Sequence[float], dq: Sequence[float], ref: ArmReference) -> Joints:
        """Joint torques [N m] for the measured state (q [rad], q' [rad/s]) against ``ref``."""
        return _ctc_torque(self.model.constants, float(self.gains.kp), float(self.gains.kv), as_joints(q), as_joints(dq),
                           as_joints(ref.q), as_joints(ref.dq), as_joints(ref.ddq))
