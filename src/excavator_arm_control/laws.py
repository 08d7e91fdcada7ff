"""The one factory of arm control laws: CTC (23) or the robust law (24)-(35), on the payload-free model."""

from __future__ import annotations

from excavator_arm_control.computed_torque import ComputedTorqueController, CtcGains
from excavator_arm_control.robust import RobustController, RobustGains
from excavator_arm_control.tracking import ArmLaw
from excavator_arm_control.trajectory import ArmReference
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


def warm_up() -> None:
    """Compile both laws' scalar cores now (see :func:`excavator_plant.arm_model.warm_up`)."""
    at_rest = ArmReference((0.5, -1.2, -0.8), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for kind in LAWS:
        make_law(kind, ArmParams()).torque(at_rest.q, (0.1, 0.1, 0.1), at_rest)
