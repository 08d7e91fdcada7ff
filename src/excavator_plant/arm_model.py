"""Boom/stick/bucket arm: rigid-link dynamics (5)-(9) in the corrected relative-angle form.

    D(q) q'' + C(q, q') q' + G(q) + diag(B) q' = tau - F_L

with q = (th2, th3, th4): boom angle from the horizontal, stick relative to boom, bucket relative
to stick [rad]; SI units throughout. The transcribed paper mixes two forms (its C, G, Gamma and
F_L are premultiplied by Gamma = [[1, -1, 0], [0, 1, -1], [0, 0, 1]], its D is not); this is the
self-consistent relative form with Gamma = I of the project's model notes: D is the paper's (6)
exactly, C is the Christoffel form (so D' - 2C is skew-symmetric), G is the gradient of the
potential energy. The swing joint th1 (about a vertical axis, G1 = 0) is not modelled.

A payload ``payload_kg`` sits at the bucket's centre of mass: it adds mass but no inertia about
that point. ``O3`` (the stick/bucket joint) is "the bucket" and ``O4`` (the tip) "the bucket
head" of the paper's figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Sequence

import numpy as np


class ArmModelError(ValueError):
    """Raised for physically meaningless arm parameters."""


@dataclass(frozen=True)
class ArmParams:
    """Arm parameters (paper Appendix); inertias about each link's centre of mass."""

    boom_mass_kg: float = 1566.0        # M_bo
    stick_mass_kg: float = 735.0        # M_st
    bucket_mass_kg: float = 432.0       # M_bu
    boom_inertia_kgm2: float = 14250.6  # I_bo
    stick_inertia_kgm2: float = 727.7   # I_st
    bucket_inertia_kgm2: float = 224.6  # I_bu
    boom_length_m: float = 5.16         # a2 = O1O2
    stick_length_m: float = 2.59        # a3 = O2O3
    bucket_length_m: float = 1.33       # a4 = O3O4
    boom_com_m: float = 2.71            # r2 = O1G2
    stick_com_m: float = 0.64           # r3 = O2G3
    bucket_com_m: float = 0.65          # r4 = O3G4
    boom_com_angle_rad: float = 0.2566  # alpha2 = angle G2 O1 O2
    stick_com_angle_rad: float = 0.3316  # alpha3 = angle G3 O2 O3
    bucket_com_angle_rad: float = 0.3944  # alpha4 = angle G4 O3 O4
    boom_friction_nms: float = 0.0      # B_bo, viscous [N m s/rad] (not given in the paper)
    stick_friction_nms: float = 0.0     # B_st
    bucket_friction_nms: float = 0.0    # B_bu
    gravity_m_s2: float = 9.81
    payload_kg: float = 0.0             # M_load, in the bucket at its centre of mass

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ArmModelError(f"arm parameter {name} must be a finite number, got {value!r}")
            if name.endswith(("_kg", "_kgm2", "_m")) and name != "payload_kg" and value <= 0.0:
                raise ArmModelError(f"arm parameter {name} must be > 0, got {value!r}")
            if (name.endswith("_nms") or name == "payload_kg") and value < 0.0:
                raise ArmModelError(f"arm parameter {name} must be >= 0, got {value!r}")

    @property
    def carried_mass_kg(self) -> float:
        """Bucket plus payload: the unknown parameter of the robust law."""
        return self.bucket_mass_kg + self.payload_kg

    def with_payload(self, payload_kg: float) -> ArmParams:
        return replace(self, payload_kg=payload_kg)


# Soil parameters ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class SoilParams:
    """Digging resistance (11)-(12) at the bucket tip while it is below the ground line.

    ``F_t = k1 b h`` opposes the tip's motion, ``F_n = Psi F_t`` pushes the tip up out of the
    soil; h is the cut depth below ``ground_y_m``. Defaults: Psi = 0.3 inside the paper's
    0.1-0.45; k1 = 5e4 N/m^2 and b = 1.0 m describe a loose, easily dug soil (specific digging
    forces reach several 1e5 N/m^2 in clay), chosen so the dig cycle stays within the actuators.
    """

    specific_force_n_m2: float = 5.0e4  # k1
    cut_width_m: float = 1.0            # b
    normal_ratio: float = 0.3           # Psi
    ground_y_m: float = -1.5            # ground line, relative to the boom pivot O1
    speed_epsilon_m_s: float = 0.05     # below this tip speed the resistance fades in linearly
    enabled: bool = True

    def __post_init__(self) -> None:
        if not (0.0 <= self.normal_ratio <= 1.0):
            raise ArmModelError(f"soil normal_ratio (Psi) must be in [0, 1], got {self.normal_ratio!r}")
        for name in ("specific_force_n_m2", "cut_width_m", "speed_epsilon_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ArmModelError(f"soil parameter {name} must be finite and > 0, got {value!r}")
        if not math.isfinite(self.ground_y_m):
            raise ArmModelError("soil ground_y_m must be finite")


class ArmModel:
    """D, C, G, friction, kinematics and Jacobian of the arm; numpy API plus fast scalar paths."""

    def __init__(self, params: ArmParams) -> None:
        self.params = params

    @cached_property
    def _k(self) -> tuple[float, ...]:
        p = self.params
        mbo, mst, mbu = p.boom_mass_kg, p.stick_mass_kg, p.carried_mass_kg
        a2, a3 = p.boom_length_m, p.stick_length_m
        r2, r3, r4 = p.boom_com_m, p.stick_com_m, p.bucket_com_m
        return (mbo, mst, mbu, p.boom_inertia_kgm2, p.stick_inertia_kgm2, p.bucket_inertia_kgm2,
                a2, a3, r2, r3, r4, p.boom_com_angle_rad, p.stick_com_angle_rad,
                p.bucket_com_angle_rad, p.gravity_m_s2)

    # -- scalar core (tuples of floats; used by the integrator and the controllers) -------------
    def terms(self, q: Sequence[float], dq: Sequence[float]) -> tuple[tuple[float, ...], tuple[float, float, float]]:
        """Upper triangle of D (d22, d23, d24, d33, d34, d44) and C q' + G + B q'."""
        mbo, mst, mbu, ibo, ist, ibu, a2, a3, r2, r3, r4, al2, al3, al4, g = self._k
        p = self.params
        t2, t3, t4 = q
        w2, w3, w4 = dq
        c3, s3 = math.cos(t3), math.sin(t3)
        c3a, s3a = math.cos(t3 + al3), math.sin(t3 + al3)
        c4a, s4a = math.cos(t4 + al4), math.sin(t4 + al4)
        c34a, s34a = math.cos(t3 + t4 + al4), math.sin(t3 + t4 + al4)
        # (6): D in the relative form, the paper's six formulas
        d44 = ibu + mbu * r4 * r4
        d33 = d44 + ist + mst * r3 * r3 + mbu * (a3 * a3 + 2.0 * a3 * r4 * c4a)
        d22 = (d33 + ibo + mbo * r2 * r2 + mst * (a2 * a2 + 2.0 * a2 * r3 * c3a)
               + mbu * (a2 * a2 + 2.0 * a2 * a3 * c3 + 2.0 * a2 * r4 * c34a))
        d34 = d44 + mbu * a3 * r4 * c4a
        d24 = d34 + mbu * a2 * r4 * c34a
        d23 = d24 + ist + mst * (r3 * r3 + a2 * r3 * c3a) + mbu * (a3 * a3 + a2 * a3 * c3 + a3 * r4 * c4a)
        # (7): Christoffel-form C q'
        h3 = a2 * (mst * r3 * s3a + mbu * a3 * s3)
        h34 = mbu * a2 * r4 * s34a
        h4 = mbu * a3 * r4 * s4a
        w23, w234 = w2 + w3, w2 + w3 + w4
        cq2 = (-(h3 + h34) * w3 - (h34 + h4) * w4) * w2 \
            + (-(h3 + h34) * w23 - (h34 + h4) * w4) * w3 - (h34 + h4) * w234 * w4
        cq3 = ((h3 + h34) * w2 - h4 * w4) * w2 - h4 * w4 * w3 - h4 * w234 * w4
        cq4 = ((h34 + h4) * w2 + h4 * w3) * w2 + h4 * w23 * w3
        # (8): gravity
        c2, c23 = math.cos(t2), math.cos(t2 + t3)
        g4 = mbu * g * r4 * math.cos(t2 + t3 + t4 + al4)
        g3 = mst * g * r3 * math.cos(t2 + t3 + al3) + mbu * g * a3 * c23 + g4
        g2 = mbo * g * r2 * math.cos(t2 + al2) + (mst + mbu) * g * a2 * c2 + g3
        # (9): viscous friction
        return ((d22, d23, d24, d33, d34, d44),
                (cq2 + g2 + p.boom_friction_nms * w2, cq3 + g3 + p.stick_friction_nms * w3,
                 cq4 + g4 + p.bucket_friction_nms * w4))

    def acceleration(self, q: Sequence[float], dq: Sequence[float],
                     tau: Sequence[float]) -> tuple[float, float, float]:
        """q'' solving D q'' = tau - (C q' + G + B q') (tau includes any external torque)."""
        (a, b, c, d, e, f), h = self.terms(q, dq)
        r0, r1, r2 = tau[0] - h[0], tau[1] - h[1], tau[2] - h[2]
        # Symmetric 3x3 solve by cofactors.
        m00, m01, m02 = d * f - e * e, c * e - b * f, b * e - c * d
        m11, m12, m22 = a * f - c * c, b * c - a * e, a * d - b * b
        det = a * m00 + b * m01 + c * m02
        return ((m00 * r0 + m01 * r1 + m02 * r2) / det,
                (m01 * r0 + m11 * r1 + m12 * r2) / det,
                (m02 * r0 + m12 * r1 + m22 * r2) / det)

    def tip_kinematics(self, q: Sequence[float]) -> tuple[tuple[float, float], tuple[tuple[float, ...], ...]]:
        """O4 position [m] and its Jacobian rows (dx/dq, dy/dq)."""
        p = self.params
        t2, t23 = q[0], q[0] + q[1]
        t234 = t23 + q[2]
        a2, a3, a4 = p.boom_length_m, p.stick_length_m, p.bucket_length_m
        x4 = (a4 * math.cos(t234), a4 * math.sin(t234))
        x3 = (a3 * math.cos(t23), a3 * math.sin(t23))
        x2 = (a2 * math.cos(t2), a2 * math.sin(t2))
        jx = (-(x2[1] + x3[1] + x4[1]), -(x3[1] + x4[1]), -x4[1])
        jy = (x2[0] + x3[0] + x4[0], x3[0] + x4[0], x4[0])
        return (x2[0] + x3[0] + x4[0], x2[1] + x3[1] + x4[1]), (jx, jy)

    # -- numpy API --------------------------------------------------------------------------------
    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """D(q), (6) [kg m^2]."""
        (a, b, c, d, e, f), _ = self.terms(q, (0.0, 0.0, 0.0))
        return np.array([[a, b, c], [b, d, e], [c, e, f]])

    def coriolis_matrix(self, q: Sequence[float], dq: Sequence[float]) -> np.ndarray:
        """C(q, q'), (7), Christoffel form [N m s/rad]."""
        mbo, mst, mbu, *_rest = self._k
        a2, a3, r3, r4 = self.params.boom_length_m, self.params.stick_length_m, \
            self.params.stick_com_m, self.params.bucket_com_m
        al3, al4 = self.params.stick_com_angle_rad, self.params.bucket_com_angle_rad
        t3, t4 = q[1], q[2]
        w2, w3, w4 = dq
        h3 = a2 * (mst * r3 * math.sin(t3 + al3) + mbu * a3 * math.sin(t3))
        h34 = mbu * a2 * r4 * math.sin(t3 + t4 + al4)
        h4 = mbu * a3 * r4 * math.sin(t4 + al4)
        return np.array([
            [-(h3 + h34) * w3 - (h34 + h4) * w4, -(h3 + h34) * (w2 + w3) - (h34 + h4) * w4,
             -(h34 + h4) * (w2 + w3 + w4)],
            [(h3 + h34) * w2 - h4 * w4, -h4 * w4, -h4 * (w2 + w3 + w4)],
            [(h34 + h4) * w2 + h4 * w3, h4 * (w2 + w3), 0.0]])

    def gravity(self, q: Sequence[float]) -> np.ndarray:
        """G(q), (8) [N m]."""
        p = self.params
        frictionless = replace(p, boom_friction_nms=0.0, stick_friction_nms=0.0, bucket_friction_nms=0.0)
        return np.array(ArmModel(frictionless).terms(q, (0.0, 0.0, 0.0))[1])

    def friction(self, dq: Sequence[float]) -> np.ndarray:
        """B q', (9) [N m]."""
        p = self.params
        return np.array([p.boom_friction_nms, p.stick_friction_nms, p.bucket_friction_nms]) * np.asarray(dq)

    def points(self, q: Sequence[float]) -> dict[str, np.ndarray]:
        """Joint and tip positions O2, O3 (bucket), O4 (bucket head) in the arm plane [m]."""
        p = self.params
        t2, t23, t234 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
        o2 = p.boom_length_m * np.array([math.cos(t2), math.sin(t2)])
        o3 = o2 + p.stick_length_m * np.array([math.cos(t23), math.sin(t23)])
        o4 = o3 + p.bucket_length_m * np.array([math.cos(t234), math.sin(t234)])
        return {"O2": o2, "O3": o3, "O4": o4}

    def tip_jacobian(self, q: Sequence[float]) -> np.ndarray:
        """d O4 / d q, 2 x 3 [m/rad]."""
        return np.array(self.tip_kinematics(q)[1])

    def energy(self, q: Sequence[float], dq: Sequence[float]) -> float:
        """Kinetic plus potential energy [J] (potential zero at the height of O1)."""
        p = self.params
        t2, t23, t234 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
        y_g2 = p.boom_com_m * math.sin(t2 + p.boom_com_angle_rad)
        y_o2 = p.boom_length_m * math.sin(t2)
        y_g3 = y_o2 + p.stick_com_m * math.sin(t23 + p.stick_com_angle_rad)
        y_o3 = y_o2 + p.stick_length_m * math.sin(t23)
        y_g4 = y_o3 + p.bucket_com_m * math.sin(t234 + p.bucket_com_angle_rad)
        potential = p.gravity_m_s2 * (p.boom_mass_kg * y_g2 + p.stick_mass_kg * y_g3 + p.carried_mass_kg * y_g4)
        w = np.asarray(dq)
        return float(0.5 * w @ self.mass_matrix(q) @ w + potential)


def soil_force(model: ArmModel, soil: SoilParams, q: Sequence[float],
               dq: Sequence[float]) -> tuple[float, float]:
    """World-frame soil reaction at the bucket tip O4 [N], (11)-(12); zero above ground."""
    if not soil.enabled:
        return 0.0, 0.0
    (x, y), (jx, jy) = model.tip_kinematics(q)
    depth = soil.ground_y_m - y
    if depth <= 0.0:
        return 0.0, 0.0
    vx = jx[0] * dq[0] + jx[1] * dq[1] + jx[2] * dq[2]
    vy = jy[0] * dq[0] + jy[1] * dq[1] + jy[2] * dq[2]
    speed = math.hypot(vx, vy)
    f_t = soil.specific_force_n_m2 * soil.cut_width_m * depth          # (11)
    f_n = soil.normal_ratio * f_t                                      # (12)
    scale = f_t / max(speed, soil.speed_epsilon_m_s)
    return -scale * vx, -scale * vy + f_n


def soil_torque(model: ArmModel, soil: SoilParams, q: Sequence[float],
                dq: Sequence[float]) -> tuple[float, float, float]:
    """F_L of (13) as joint torques: F_L = -J_O4(q)^T f_world [N m]."""
    fx, fy = soil_force(model, soil, q, dq)
    if fx == 0.0 and fy == 0.0:
        return 0.0, 0.0, 0.0
    _, (jx, jy) = model.tip_kinematics(q)
    return (-(jx[0] * fx + jy[0] * fy), -(jx[1] * fx + jy[1] * fy), -(jx[2] * fx + jy[2] * fy))
