"""The arm integrated with fixed RK4 substeps: joint torques held, soil force from the state."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from excavator_plant.arm_model import ArmModel, ArmModelError, SoilParams, rk4_steps, soil_force, soil_torque
from excavator_plant.integration import GridIntegrator


@dataclass(frozen=True)
class ArmActuatorLimits:
    """Joint torque limits [N m]. The paper gives none; these exceed the dig cycle's needs."""

    boom_nm: float = 6.0e5
    stick_nm: float = 3.0e5
    bucket_nm: float = 1.5e5

    def __post_init__(self) -> None:
        for name in ("boom_nm", "stick_nm", "bucket_nm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ArmModelError(f"actuator limit {name} must be finite and > 0, got {value!r}")

    def clip(self, tau: Sequence[float]) -> tuple[float, float, float]:
        limits = (self.boom_nm, self.stick_nm, self.bucket_nm)
        return tuple(max(-lim, min(lim, t)) for t, lim in zip(tau, limits))  # type: ignore[return-value]


class ArmPlant:
    """State ``(q, q')`` under zero-order-hold joint torques and the soil load F_L."""

    def __init__(self, model: ArmModel, soil: SoilParams, *, step_s: float = 0.001,
                 limits: ArmActuatorLimits = ArmActuatorLimits(), q0: Sequence[float] = (0.0, 0.0, 0.0),
                 t0_s: float = 0.0) -> None:
        self.model = model
        self.soil = soil
        self.limits = limits

        self._integrator = GridIntegrator(lambda x, u, h, n: rk4_steps(model, soil, x, u, h, n),
                                          (*map(float, q0), 0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                          step_s=step_s, t0_s=t0_s)

    @property
    def q(self) -> tuple[float, float, float]:
        return self._integrator.state[0:3]  # type: ignore[return-value]

    @property
    def dq(self) -> tuple[float, float, float]:
        return self._integrator.state[3:6]  # type: ignore[return-value]

    @property
    def torque(self) -> tuple[float, float, float]:
        return self._integrator.u  # type: ignore[return-value]

    @property
    def time_s(self) -> float:
        return self._integrator.time_s

    def set_state(self, q: Sequence[float], dq: Sequence[float]) -> None:
        self._integrator.set_state((*q, *dq))

    def apply_torque(self, tau: Sequence[float]) -> tuple[float, float, float]:
        """Hold joint torques from now on (clipped to the limits); returns what was applied."""
        if len(tau) != 3 or not all(math.isfinite(t) for t in tau):
            raise ArmModelError(f"joint torque command must be three finite numbers, got {tuple(tau)!r}")
        boom, stick, bucket = (float(t) for t in self.limits.clip(tau))
        self._integrator.set_input((boom, stick, bucket))
        return boom, stick, bucket

    def advance_to(self, t_s: float) -> None:
        self._integrator.advance_to(t_s)

    def load_torque(self) -> tuple[float, float, float]:
        """F_L at the current state [N m]."""
        return soil_torque(self.model, self.soil, self.q, self.dq)

    def tip_force(self) -> tuple[float, float]:
        """The soil's reaction at the bucket tip O4 now, (11)-(12), in the arm plane (x, y up) [N]."""
        return soil_force(self.model, self.soil, self.q, self.dq)


@dataclass(frozen=True)
class ArmPlantSettings:
    """Arm integration and sampling; the initial pose is the dig cycle's carry pose."""

    integration_step_s: float = 0.001
    sample_period_s: float = 0.01
    initial_boom_rad: float = 0.9339
    initial_stick_rad: float = -2.1290
    initial_bucket_rad: float = -0.0049
    status_period_s: float = 0.1
    wrench_period_s: float = 0.05       # the soil's force on the bucket, sampled this often
    enabled: bool = True                # False: a base-only machine (batch runs of the base mission)

    def __post_init__(self) -> None:
        for name in ("integration_step_s", "sample_period_s", "status_period_s", "wrench_period_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ArmModelError(f"arm plant setting {name} must be finite and > 0, got {value!r}")

    @property
    def initial_q(self) -> tuple[float, float, float]:
        return self.initial_boom_rad, self.initial_stick_rad, self.initial_bucket_rad
