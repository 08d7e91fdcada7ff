"""Boom/stick/bucket arm: rigid-link dynamics (5)-(9) in the corrected relative-angle form.

    D(q) q'' + C(q, q') q' + G(q) + diag(B) q' = tau - F_L

with q = (th2, th3, th4): boom angle from the horizontal, stick relative to boom, bucket relative
to stick [rad]; SI units throughout. The transcribed paper mixes two forms (its C, G, Gamma and
F_L are premultiplied by Gamma = [[1, -1, 0], [0, 1, -1], [0, 0, 1]], its D is not); this is the
self-consistent relative form with Gamma = I (``docs/models.md``): D is the paper's (6)
exactly, C is the Christoffel form (so D' - 2C is skew-symmetric), G is the gradient of the
potential energy. The swing joint th1 (about a vertical axis, G1 = 0) is not modelled.

A payload ``payload_kg`` sits at the bucket's centre of mass: it adds mass but no inertia about
that point. ``O3`` (the stick/bucket joint) is "the bucket" and ``O4`` (the tip) "the bucket
head" of the paper's figures.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from excavator_common.compiled import scalar_core

Vector = Sequence[float] | np.ndarray
"""Joint angles or rates: a sequence or an array of three floats."""
Joints = tuple[float, float, float]
"""Boom, stick and bucket values (angles, rates or torques) as the scalar cores take and give them."""


def as_joints(values: Vector) -> Joints:
    """Three floats as the scalar cores take them (one compiled signature for every caller)."""
    return float(values[0]), float(values[1]), float(values[2])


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
    soil; h is the cut depth below ``ground_y_m``. Defaults: Psi = 0.3, inside the paper's
    0.1-0.45. k1 = 1e4 N/m^2 with b = 1.0 m is a scenario choice for a loose, easily dug soil (the
    paper gives no value; firm soils are an order of magnitude or more above it): neither control
    law models the soil, so it acts on both as an unmodelled disturbance.
    """

    specific_force_n_m2: float = 1.0e4  # k1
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


# Scalar core -------------------------------------------------------------------------------------
# Plain functions of floats and tuples: compiled by numba when it is installed (the plant then
# integrates about 20x faster), run as ordinary Python otherwise. One source for both.
# K = (m_bo, m_st, m_bu+load, I_bo, I_st, I_bu, a2, a3, a4, r2, r3, r4, al2, al3, al4, g, B_bo, B_st, B_bu)
# S = (k1 b, Psi, ground_y, speed_epsilon, enabled)

def _terms(K, t2, t3, t4, w2, w3, w4):
    """Upper triangle of D (6) and C q' (7) + G (8) + B q' (9)."""
    mbo, mst, mbu, ibo, ist, ibu, a2, a3 = K[0], K[1], K[2], K[3], K[4], K[5], K[6], K[7]
    r2, r3, r4, al2, al3, al4, g = K[9], K[10], K[11], K[12], K[13], K[14], K[15]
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
    g4 = mbu * g * r4 * math.cos(t2 + t3 + t4 + al4)
    g3 = mst * g * r3 * math.cos(t2 + t3 + al3) + mbu * g * a3 * math.cos(t2 + t3) + g4
    g2 = mbo * g * r2 * math.cos(t2 + al2) + (mst + mbu) * g * a2 * math.cos(t2) + g3
    return ((d22, d23, d24, d33, d34, d44),
            (cq2 + g2 + K[16] * w2, cq3 + g3 + K[17] * w3, cq4 + g4 + K[18] * w4))


def _coriolis(K, t3, t4, w2, w3, w4):
    """C(q, q') of (7), Christoffel form, by rows [N m s/rad]."""
    mst, mbu, a2, a3, r3, r4, al3, al4 = K[1], K[2], K[6], K[7], K[10], K[11], K[13], K[14]
    h3 = a2 * (mst * r3 * math.sin(t3 + al3) + mbu * a3 * math.sin(t3))
    h34 = mbu * a2 * r4 * math.sin(t3 + t4 + al4)
    h4 = mbu * a3 * r4 * math.sin(t4 + al4)
    w23, w234 = w2 + w3, w2 + w3 + w4
    return ((-(h3 + h34) * w3 - (h34 + h4) * w4, -(h3 + h34) * w23 - (h34 + h4) * w4, -(h34 + h4) * w234),
            ((h3 + h34) * w2 - h4 * w4, -h4 * w4, -h4 * w234),
            ((h34 + h4) * w2 + h4 * w3, h4 * w23, 0.0))


def inverse_dynamics_core(K: tuple[float, ...], t2: float, t3: float, t4: float, w2: float, w3: float, w4: float,
                          a2: float, a3: float, a4: float, v2: float, v3: float, v4: float) -> Joints:
    """D(q) a + C(q, q') v + G(q) + B q' [N m]: the model side of the control laws, for their own
    scalar cores (K = :attr:`ArmModel.constants`)."""
    (d22, d23, d24, d33, d34, d44), g = _terms(K, t2, t3, t4, 0.0, 0.0, 0.0)   # at rest the bias is G
    c = _coriolis(K, t3, t4, w2, w3, w4)
    return (d22 * a2 + d23 * a3 + d24 * a4 + (c[0][0] * v2 + c[0][1] * v3 + c[0][2] * v4) + g[0] + K[16] * w2,
            d23 * a2 + d33 * a3 + d34 * a4 + (c[1][0] * v2 + c[1][1] * v3 + c[1][2] * v4) + g[1] + K[17] * w3,
            d24 * a2 + d34 * a3 + d44 * a4 + (c[2][0] * v2 + c[2][1] * v3 + c[2][2] * v4) + g[2] + K[18] * w4)


def _tip(K, t2, t3, t4):
    """O4 and the rows of its Jacobian."""
    t23 = t2 + t3
    t234 = t23 + t4
    a2, a3, a4 = K[6], K[7], K[8]
    x4, y4 = a4 * math.cos(t234), a4 * math.sin(t234)
    x3, y3 = a3 * math.cos(t23), a3 * math.sin(t23)
    x2, y2 = a2 * math.cos(t2), a2 * math.sin(t2)
    return ((x2 + x3 + x4, y2 + y3 + y4), (-(y2 + y3 + y4), -(y3 + y4), -y4), (x2 + x3 + x4, x3 + x4, x4))


def _soil_force(K, S, t2, t3, t4, w2, w3, w4):
    """World-frame soil reaction at O4, (11)-(12), and the tip Jacobian rows."""
    (x, y), jx, jy = _tip(K, t2, t3, t4)
    depth = S[2] - y
    if S[4] == 0.0 or depth <= 0.0:
        return 0.0, 0.0, jx, jy
    vx = jx[0] * w2 + jx[1] * w3 + jx[2] * w4
    vy = jy[0] * w2 + jy[1] * w3 + jy[2] * w4
    f_t = S[0] * depth                                  # (11) F_t = k1 b h
    scale = f_t / max(math.sqrt(vx * vx + vy * vy), S[3])
    return -scale * vx, -scale * vy + S[1] * f_t, jx, jy  # (12) F_n = Psi F_t, upwards


def _soil_torque(K, S, t2, t3, t4, w2, w3, w4):
    """F_L of (13): -J_O4^T f_world [N m]."""
    fx, fy, jx, jy = _soil_force(K, S, t2, t3, t4, w2, w3, w4)
    return (-(jx[0] * fx + jy[0] * fy), -(jx[1] * fx + jy[1] * fy), -(jx[2] * fx + jy[2] * fy))


def _acceleration(K, t2, t3, t4, w2, w3, w4, tau2, tau3, tau4):
    """q'' from D q'' = tau - (C q' + G + B q'), by cofactors of the symmetric D."""
    dd, h = _terms(K, t2, t3, t4, w2, w3, w4)
    a, b, c, d, e, f = dd
    r0, r1, r2 = tau2 - h[0], tau3 - h[1], tau4 - h[2]
    m00, m01, m02 = d * f - e * e, c * e - b * f, b * e - c * d
    m11, m12, m22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * m00 + b * m01 + c * m02
    return ((m00 * r0 + m01 * r1 + m02 * r2) / det, (m01 * r0 + m11 * r1 + m12 * r2) / det,
            (m02 * r0 + m12 * r1 + m22 * r2) / det)


def _derivative(K, S, x, u):
    load = _soil_torque(K, S, x[0], x[1], x[2], x[3], x[4], x[5])
    acc = _acceleration(K, x[0], x[1], x[2], x[3], x[4], x[5], u[0] - load[0], u[1] - load[1], u[2] - load[2])
    return (x[3], x[4], x[5], acc[0], acc[1], acc[2])


def _rk4_steps(K, S, x, u, h, n):
    """``n`` classical RK4 steps of the arm under held torques ``u``."""
    for _ in range(n):
        k1 = _derivative(K, S, x, u)
        k2 = _derivative(K, S, (x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1], x[2] + 0.5 * h * k1[2],
                                x[3] + 0.5 * h * k1[3], x[4] + 0.5 * h * k1[4], x[5] + 0.5 * h * k1[5]), u)
        k3 = _derivative(K, S, (x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1], x[2] + 0.5 * h * k2[2],
                                x[3] + 0.5 * h * k2[3], x[4] + 0.5 * h * k2[4], x[5] + 0.5 * h * k2[5]), u)
        k4 = _derivative(K, S, (x[0] + h * k3[0], x[1] + h * k3[1], x[2] + h * k3[2],
                                x[3] + h * k3[3], x[4] + h * k3[4], x[5] + h * k3[5]), u)
        h6 = h / 6.0
        x = (x[0] + h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
             x[1] + h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
             x[2] + h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
             x[3] + h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
             x[4] + h6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
             x[5] + h6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]))
    return x


_terms = scalar_core(_terms)
_coriolis = scalar_core(_coriolis)
inverse_dynamics_core = scalar_core(inverse_dynamics_core)
_tip = scalar_core(_tip)
_soil_force = scalar_core(_soil_force)
_soil_torque = scalar_core(_soil_torque)
_acceleration = scalar_core(_acceleration)
_derivative = scalar_core(_derivative)
_rk4_steps = scalar_core(_rk4_steps)


class ArmModel:
    """D, C, G, friction, kinematics and Jacobian of the arm; numpy API plus fast scalar paths."""

    def __init__(self, params: ArmParams) -> None:
        self.params = params

    @cached_property
    def constants(self) -> tuple[float, ...]:
        """K of the scalar core: masses, inertias, lengths, angles, g, friction (see above)."""
        p = self.params
        return tuple(float(v) for v in (
            p.boom_mass_kg, p.stick_mass_kg, p.carried_mass_kg, p.boom_inertia_kgm2, p.stick_inertia_kgm2,
            p.bucket_inertia_kgm2, p.boom_length_m, p.stick_length_m, p.bucket_length_m, p.boom_com_m,
            p.stick_com_m, p.bucket_com_m, p.boom_com_angle_rad, p.stick_com_angle_rad, p.bucket_com_angle_rad,
            p.gravity_m_s2, p.boom_friction_nms, p.stick_friction_nms, p.bucket_friction_nms))

    def terms(self, q: Vector, dq: Vector) -> tuple[tuple[float, ...], tuple[float, float, float]]:
        """Upper triangle of D (d22, d23, d24, d33, d34, d44) and C q' + G + B q'."""
        return _terms(self.constants, float(q[0]), float(q[1]), float(q[2]),
                      float(dq[0]), float(dq[1]), float(dq[2]))

    def acceleration(self, q: Vector, dq: Vector,
                     tau: Vector) -> tuple[float, float, float]:
        """q'' solving D q'' = tau - (C q' + G + B q') (tau includes any external torque)."""
        return _acceleration(self.constants, *map(float, q), *map(float, dq), *map(float, tau))

    def tip_kinematics(self, q: Vector) -> tuple[tuple[float, float], tuple[tuple[float, ...], ...]]:
        """O4 position [m] and its Jacobian rows (dx/dq, dy/dq)."""
        tip, jx, jy = _tip(self.constants, float(q[0]), float(q[1]), float(q[2]))
        return tip, (jx, jy)

    # -- numpy API --------------------------------------------------------------------------------
    def mass_matrix(self, q: Vector) -> np.ndarray:
        """D(q), (6) [kg m^2]."""
        return self._mass_and_gravity(q)[0]

    def _mass_and_gravity(self, q: Vector) -> tuple[np.ndarray, np.ndarray]:
        (a, b, c, d, e, f), bias = self.terms(q, (0.0, 0.0, 0.0))
        return np.array([[a, b, c], [b, d, e], [c, e, f]]), np.array(bias)

    def inverse_dynamics(self, q: Vector, dq: Vector, acceleration: Vector, velocity: Vector) -> Joints:
        """D(q) a + C(q, q') v + G(q) + B q' [N m]: the model side of (23) (a = v', v = q') and of
        (25) (a = v' - mu r, v the reference velocity)."""
        return inverse_dynamics_core(self.constants, *map(float, q), *map(float, dq), *map(float, acceleration),
                                 *map(float, velocity))

    def coriolis_matrix(self, q: Vector, dq: Vector) -> np.ndarray:
        """C(q, q'), (7), Christoffel form [N m s/rad]."""
        return np.array(_coriolis(self.constants, float(q[1]), float(q[2]), *map(float, dq)))

    def gravity(self, q: Vector) -> np.ndarray:
        """G(q), (8) [N m]: at rest, C q' and B q' vanish and the core's bias term is G alone."""
        return self._mass_and_gravity(q)[1]

    def friction(self, dq: Vector) -> np.ndarray:
        """B q', (9) [N m]."""
        p = self.params
        return np.array([p.boom_friction_nms, p.stick_friction_nms, p.bucket_friction_nms]) * np.asarray(dq)

    def points(self, q: Vector) -> dict[str, np.ndarray]:
        """Joint and tip positions O2, O3 (bucket), O4 (bucket head) in the arm plane [m]: (x, y)
        for one pose, an n x 2 array for an n x 3 array of poses."""
        p, angles = self.params, np.asarray(q, dtype=float)
        t2 = angles[..., 0]
        t23 = t2 + angles[..., 1]
        t234 = t23 + angles[..., 2]
        o2 = p.boom_length_m * np.stack([np.cos(t2), np.sin(t2)], axis=-1)
        o3 = o2 + p.stick_length_m * np.stack([np.cos(t23), np.sin(t23)], axis=-1)
        o4 = o3 + p.bucket_length_m * np.stack([np.cos(t234), np.sin(t234)], axis=-1)
        return {"O2": o2, "O3": o3, "O4": o4}

    def tip_jacobian(self, q: Vector) -> np.ndarray:
        """d O4 / d q, 2 x 3 [m/rad]."""
        return np.array(self.tip_kinematics(q)[1])

    def energy(self, q: Vector, dq: Vector) -> float:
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


def warm_up() -> None:
    """Compile the scalar core now (a no-op without numba, fast once numba has cached it).

    Nodes call this during start-up: compiling on first use would stall a running loop for
    seconds on a fresh installation.
    """
    model, soil = ArmModel(ArmParams()), SoilParams(ground_y_m=10.0)
    rk4_steps(model, soil, (0.5, -1.2, -0.8, 0.1, 0.1, 0.1), (1e5, 1e4, 1e3), 0.001, 1)
    model.mass_matrix((0.5, -1.2, -0.8))
    model.tip_kinematics((0.5, -1.2, -0.8))
    soil_torque(model, soil, (0.5, -1.2, -0.8), (0.1, 0.1, 0.1))


def soil_constants(soil: SoilParams) -> tuple[float, float, float, float, float]:
    """S of the scalar core."""
    return (soil.specific_force_n_m2 * soil.cut_width_m, soil.normal_ratio, soil.ground_y_m,
            soil.speed_epsilon_m_s, 1.0 if soil.enabled else 0.0)


def soil_force(model: ArmModel, soil: SoilParams, q: Vector,
               dq: Vector) -> tuple[float, float]:
    """World-frame soil reaction at the bucket tip O4 [N], (11)-(12); zero above ground."""
    fx, fy, _, _ = _soil_force(model.constants, soil_constants(soil), *map(float, q), *map(float, dq))
    return fx, fy


def soil_torque(model: ArmModel, soil: SoilParams, q: Vector,
                dq: Vector) -> tuple[float, float, float]:
    """F_L of (13) as joint torques: F_L = -J_O4(q)^T f_world [N m]."""
    return _soil_torque(model.constants, soil_constants(soil), *map(float, q), *map(float, dq))


def rk4_steps(model: ArmModel, soil: SoilParams, x: Vector, tau: Vector, h: float,
              n: int) -> tuple[float, ...]:
    """``n`` RK4 steps of (q, q') under held ``tau`` (compiled when numba is available)."""
    return _rk4_steps(model.constants, soil_constants(soil), tuple(map(float, x)), tuple(map(float, tau)),
                      float(h), int(n))
