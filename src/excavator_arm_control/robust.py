"""Robust control (24)-(35) for an unknown payload, after Spong's passivity-based robust law.

With e = q - q_d, the reference velocity v = q_d' - P12 e and r = e' + P12 e:

    W(t) Theta + W0(t) = D(q) {v' - mu r} + C(q, q') v + G(q)        (25), affine in the bucket mass
    T = T_f + T_1,   T_1 = -82.5 e' - 3200 e                           (26), (32)
    T_f = W Theta_v + W0,   f = r^T W                                  (28), (31), (33)

with Theta the bucket-plus-payload mass. The switching term (34) comes in two forms:

* ``paper``: Theta_v = -(M_bu + M_max) sgn(f) (nominal 0, radius M_bu + M_max);
* ``centred``: Theta_v = Theta_0 - rho sgn(f), Theta_0 = M_bu + M_max / 2, rho = M_max / 2, which
  switches over a much smaller range.

``boundary_layer`` > 0 replaces sgn(f) by sat(f / boundary_layer) (f in N m rad s^-1 kg^-1),
the usual remedy for chattering; 0 keeps the pure switching law of the paper.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from excavator_arm_control.trajectory import ArmReference
from excavator_plant.arm_model import ArmModel, ArmParams

BoundForm = Literal["paper", "centred"]


@dataclass(frozen=True)
class RobustGains:
    """Coefficients of the paper's simulation: P_cc = 100 I, P_11 = 80 I, P_12 = 40 I, mu = 3.5."""

    p12: float = 40.0          # [1/s]
    mu: float = 3.5            # [1/s]
    kd: float = 82.5           # T_1 = -kd e' - kp e  (32)
    kp: float = 3200.0
    max_payload_kg: float = 1114.644   # M_max = V_b rho = 0.58 * 1921.8
    bound_form: BoundForm = "paper"
    boundary_layer: float = 0.0

    def __post_init__(self) -> None:
        if self.bound_form not in ("paper", "centred"):
            raise ValueError(f"bound_form must be 'paper' or 'centred', got {self.bound_form!r}")
        if self.boundary_layer < 0.0 or self.max_payload_kg < 0.0:
            raise ValueError("boundary_layer and max_payload_kg must be >= 0")


class RobustController:
    """T = W Theta_v + W0 + T_1 for the payload-free ``params`` and a payload in [0, M_max]."""

    def __init__(self, params: ArmParams, gains: RobustGains = RobustGains()) -> None:
        nominal = replace(params, payload_kg=0.0)
        self._m0 = nominal.carried_mass_kg
        self._model0 = ArmModel(nominal)
        self._model1 = ArmModel(replace(nominal, payload_kg=1.0))
        self.gains = gains
        m_bu, m_max = nominal.bucket_mass_kg, gains.max_payload_kg
        if gains.bound_form == "paper":
            self.theta_0, self.rho = 0.0, m_bu + m_max
        else:
            self.theta_0, self.rho = m_bu + m_max / 2.0, m_max / 2.0
        self.last_switching = 0.0   # f of the last call, for diagnostics

    def torque(self, q_measured: Sequence[float], dq_measured: Sequence[float], ref: ArmReference) -> np.ndarray:
        g = self.gains
        q, dq = np.asarray(q_measured), np.asarray(dq_measured)
        e, de = q - ref.q, dq - ref.dq
        v = np.asarray(ref.dq) - g.p12 * e
        r = de + g.p12 * e
        a_minus_mu_r = np.asarray(ref.ddq) - g.p12 * de - g.mu * r
        e0 = self._model0.inverse_dynamics(q, dq, a_minus_mu_r, v)
        w = self._model1.inverse_dynamics(q, dq, a_minus_mu_r, v) - e0     # regressor, per kg
        w0 = e0 - self._m0 * w                                               # mass-free part
        f = float(r @ w)                                                     # (31), (33)
        self.last_switching = f
        switch = np.sign(f) if g.boundary_layer == 0.0 else float(np.clip(f / g.boundary_layer, -1.0, 1.0))
        theta_v = self.theta_0 - self.rho * switch                          # (34)
        tau: np.ndarray = w * theta_v + w0 - g.kd * de - g.kp * e            # (35) + (32)
        return tau
