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

from excavator_arm_control.trajectory import ArmReference
from excavator_common.compiled import scalar_core
from excavator_plant.arm_model import ArmModel, ArmParams, Joints, as_joints, inverse_dynamics_core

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


def _robust_torque(k0: tuple[float, ...], k1: tuple[float, ...], m0: float, gains: tuple[float, ...],
                   q: Joints, dq: Joints, rq: Joints, rdq: Joints, rddq: Joints) -> Joints:
    """(25)-(35) in scalars: k0, k1 the model constants without payload and with 1 kg of it, m0 the
    payload-free carried mass, gains (p12, mu, kd, kp, theta_0, rho, boundary layer)."""
    p12, mu, kd, kp, theta_0, rho, layer = gains
    e2, e3, e4 = q[0] - rq[0], q[1] - rq[1], q[2] - rq[2]
    de2, de3, de4 = dq[0] - rdq[0], dq[1] - rdq[1], dq[2] - rdq[2]
    v2, v3, v4 = rdq[0] - p12 * e2, rdq[1] - p12 * e3, rdq[2] - p12 * e4          # reference velocity
    r2, r3, r4 = de2 + p12 * e2, de3 + p12 * e3, de4 + p12 * e4
    acc2, acc3, acc4 = rddq[0] - p12 * de2 - mu * r2, rddq[1] - p12 * de3 - mu * r3, rddq[2] - p12 * de4 - mu * r4
    e0 = inverse_dynamics_core(k0, q[0], q[1], q[2], dq[0], dq[1], dq[2], acc2, acc3, acc4, v2, v3, v4)
    e1 = inverse_dynamics_core(k1, q[0], q[1], q[2], dq[0], dq[1], dq[2], acc2, acc3, acc4, v2, v3, v4)
    w2, w3, w4 = e1[0] - e0[0], e1[1] - e0[1], e1[2] - e0[2]                      # regressor W, per kg
    f = r2 * w2 + r3 * w3 + r4 * w4                                               # (31), (33)
    if layer == 0.0:
        switch = 1.0 if f > 0.0 else (-1.0 if f < 0.0 else 0.0)
    else:
        switch = min(max(f / layer, -1.0), 1.0)
    theta_v = theta_0 - rho * switch                                              # (34)
    return (w2 * theta_v + (e0[0] - m0 * w2) - kd * de2 - kp * e2,                # (35) + (32), W0 = e0 - m0 W
            w3 * theta_v + (e0[1] - m0 * w3) - kd * de3 - kp * e3,
            w4 * theta_v + (e0[2] - m0 * w4) - kd * de4 - kp * e4)


_robust_torque = scalar_core(_robust_torque)


class RobustController:
    """T = W Theta_v + W0 + T_1 for the payload-free ``params`` and a payload in [0, M_max]."""

    def __init__(self, params: ArmParams, gains: RobustGains = RobustGains()) -> None:
        nominal = replace(params, payload_kg=0.0)
        self._m0 = nominal.carried_mass_kg
        self._k0 = ArmModel(nominal).constants
        self._k1 = ArmModel(replace(nominal, payload_kg=1.0)).constants
        self.gains = gains
        m_bu, m_max = nominal.bucket_mass_kg, gains.max_payload_kg
        if gains.bound_form == "paper":
            theta_0, rho = 0.0, m_bu + m_max
        else:
            theta_0, rho = m_bu + m_max / 2.0, m_max / 2.0
        self._gains = tuple(float(v) for v in (gains.p12, gains.mu, gains.kd, gains.kp, theta_0, rho,
                                                gains.boundary_layer))    # one compiled signature

    def torque(self, q_measured: Sequence[float], dq_measured: Sequence[float], ref: ArmReference) -> Joints:
        """Joint torques [N m] for the measured state (q [rad], q' [rad/s]) against ``ref``."""
        return _robust_torque(self._k0, self._k1, self._m0, self._gains, as_joints(q_measured),
                              as_joints(dq_measured), as_joints(ref.q), as_joints(ref.dq), as_joints(ref.ddq))
