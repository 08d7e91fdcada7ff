"""The one factory of arm control laws: CTC (23) or the robust law (24)-(35), on the payload-free model."""

from __future__ import annotations

from excavator_arm_control.computed_torque import ComputedTorqueController, CtcGains
from excavator_arm_control.robust import RobustController, RobustGains
from excavator_arm_control.tracking import ArmLaw
from excavator_plant.arm_model import ArmModel, ArmParams

LAWS = ("ctc", "rc")


def make_law(kind: str, params: ArmParams, ctc: CtcGains = CtcGains(), rc: RobustGains = RobustGains()) -> ArmLaw:
    """The law ``kind`` built on ``params`` without payload: the payload is unknown to the controllers."""
    nominal = params.with_payload(0.0)
    if kind == "ctc":
        return ComputedTorqueController(ArmModel(nominal), ctc)
    if kind == "rc":
        return RobustController(nominal, rc)
    raise ValueError(f"arm controller must be one of {list(LAWS)}, got {kind!r}")
