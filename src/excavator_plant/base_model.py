"""Wheeled excavator base: kinematics (1)-(3) and dynamics (4) of the reference paper.

The plant follows the ``f(t, x, u, params)`` convention. State (SI units)::

    x = (x_A [m], y_A [m], theta_c [rad], theta_R [rad], theta_L [rad],
         omega_R [rad/s], omega_L [rad/s])

Input ``u = (tau_R, tau_L)`` [N m], the right and left wheel torques.

Corrections to the transcribed paper (``docs/models.md``):

* the half-track ``R = L / 2``;
* the Coriolis matrix is the skew form ``C_c = [[0, c], [-c, 0]]`` with
  ``c = r^2 M d theta_c' / (2 R)``; the transcribed symmetric ``[[0, K], [K, 0]]``,
  ``K = A / 2`` (wrong units, pumps energy into turning) is selectable for comparison only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Literal

from excavator_common.compiled import scalar_core
from excavator_plant.integration import GridIntegrator

State = tuple[float, float, float, float, float, float, float]
STATE_NAMES = ("x_m", "y_m", "theta_rad", "wheel_right_rad", "wheel_left_rad",
               "wheel_right_rad_s", "wheel_left_rad_s")
CoriolisForm = Literal["skew", "transcribed"]


class BaseModelError(ValueError):
    """Raised for physically meaningless base parameters."""


@dataclass(frozen=True)
class BaseParams:
    """Excavator base parameters (paper Appendix); SI units."""

    mass_kg: float = 10.0                 # M, mass of the entire base
    inertia_a_kgm2: float = 1.0           # I_A, inertia about point A
    wheel_inertia_kgm2: float = 0.001     # I_0, inertia of the wheel complex
    track_width_m: float = 0.35           # L, width of the base
    wheel_radius_m: float = 0.035         # r
    com_offset_m: float = 0.05            # d, distance A to C
    coriolis_form: CoriolisForm = "skew"
    torque_limit_nm: float = 2.0          # actuator saturation per wheel

    def __post_init__(self) -> None:
        for name in ("mass_kg", "inertia_a_kgm2", "wheel_inertia_kgm2", "track_width_m",
                     "wheel_radius_m", "torque_limit_nm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise BaseModelError(f"base parameter {name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.com_offset_m) and self.com_offset_m >= 0.0):
            raise BaseModelError(f"base parameter com_offset_m must be finite and >= 0, "
                                 f"got {self.com_offset_m!r}")
        if self.coriolis_form not in ("skew", "transcribed"):
            raise BaseModelError(f"coriolis_form must be 'skew' or 'transcribed', "
                                 f"got {self.coriolis_form!r}")

    @cached_property
    def half_track_m(self) -> float:
        """R = L / 2 [m]."""
        return self.track_width_m / 2.0

    @cached_property
    def inertia_a(self) -> float:
        """A of (4): M r^2/4 + (I_A + M d^2) r^2/(4 R^2) + I_0 [kg m^2]."""
        r, big_r, m = self.wheel_radius_m, self.half_track_m, self.mass_kg
        return (m * r * r / 4.0
                + (self.inertia_a_kgm2 + m * self.com_offset_m ** 2) * r * r / (4.0 * big_r ** 2)
                + self.wheel_inertia_kgm2)

    @cached_property
    def inertia_b(self) -> float:
        """B of (4): M r^2/4 - (I_A + M d^2) r^2/(4 R^2) [kg m^2]."""
        r, big_r, m = self.wheel_radius_m, self.half_track_m, self.mass_kg
        return (m * r * r / 4.0
                - (self.inertia_a_kgm2 + m * self.com_offset_m ** 2) * r * r / (4.0 * big_r ** 2))


def body_velocity(omega_right: float, omega_left: float, params: BaseParams) -> tuple[float, float]:
    """Forward speed v [m/s] and turn rate w [rad/s] from wheel rates, (1)-(3)."""
    r = params.wheel_radius_m
    return r * (omega_right + omega_left) / 2.0, r * (omega_right - omega_left) / (2.0 * params.half_track_m)


def wheel_rates(v: float, omega: float, params: BaseParams) -> tuple[float, float]:
    """Inverse of :func:`body_velocity`: wheel rates [rad/s] for (v, w)."""
    r, big_r = params.wheel_radius_m, params.half_track_m
    return (v + big_r * omega) / r, (v - big_r * omega) / r


def saturate_torques(tau_right: float, tau_left: float, params: BaseParams) -> tuple[float, float]:
    """Clip both wheel torques to +/- ``torque_limit_nm``."""
    lim = params.torque_limit_nm
    return max(-lim, min(lim, tau_right)), max(-lim, min(lim, tau_left))


def base_dynamics(t: float, x: Sequence[float], u: Sequence[float], params: BaseParams) -> State:
    """Time derivative of the base state, kinematics (1)-(3) and dynamics (4)."""
    del t  # time-invariant
    return _derivative(constants(params), tuple(map(float, x)), tuple(map(float, u)))


# Scalar core (compiled by numba when installed, see excavator_common.compiled):
# K = (r/2, r/(2R), A, B, A^2 - B^2, c, skew), c = r^2 M d / (2R) (skew) or A/2 (transcribed).

def _derivative(K, x, u):
    """(1)-(4): the state's time derivative."""
    half_r, turn, a, b, det, c_gain, skew = K
    theta, w_r, w_l = x[2], x[5], x[6]
    v = half_r * (w_r + w_l)
    theta_dot = turn * (w_r - w_l)
    if skew != 0.0:     # C_c = [[0, c], [-c, 0]], c = r^2 M d theta' / (2R)
        c = c_gain * theta_dot
        cq_r, cq_l = c * w_l, -c * w_r
    else:               # transcribed C_c = [[0, K], [K, 0]], K = A/2
        cq_r, cq_l = c_gain * w_l, c_gain * w_r
    # D_c q'' = tau - C_c q', D_c = [[A, B], [B, A]]
    rhs_r, rhs_l = u[0] - cq_r, u[1] - cq_l
    return (v * math.cos(theta), v * math.sin(theta), theta_dot, w_r, w_l,
            (a * rhs_r - b * rhs_l) / det, (a * rhs_l - b * rhs_r) / det)


def _shifted(x, k, s):
    return (x[0] + s * k[0], x[1] + s * k[1], x[2] + s * k[2], x[3] + s * k[3], x[4] + s * k[4],
            x[5] + s * k[5], x[6] + s * k[6])


def _rk4_steps(K, x, u, h, n):
    """``n`` classical RK4 steps of the base under held wheel torques ``u``."""
    for _ in range(n):
        k1 = _derivative(K, x, u)
        k2 = _derivative(K, _shifted(x, k1, 0.5 * h), u)
        k3 = _derivative(K, _shifted(x, k2, 0.5 * h), u)
        k4 = _derivative(K, _shifted(x, k3, h), u)
        h6 = h / 6.0
        x = (x[0] + h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
             x[1] + h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
             x[2] + h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
             x[3] + h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
             x[4] + h6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
             x[5] + h6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
             x[6] + h6 * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]))
    return x


_derivative = scalar_core(_derivative)
_shifted = scalar_core(_shifted)
_rk4_steps = scalar_core(_rk4_steps)


@lru_cache(maxsize=16)
def constants(params: BaseParams) -> tuple[float, float, float, float, float, float, float]:
    """K of the scalar core for ``params``."""
    r, big_r = params.wheel_radius_m, params.half_track_m
    a, b = params.inertia_a, params.inertia_b
    skew = params.coriolis_form == "skew"
    c_gain = r * r * params.mass_kg * params.com_offset_m / (2.0 * big_r) if skew else a / 2.0
    return (r / 2.0, r / (2.0 * big_r), a, b, a * a - b * b, c_gain, 1.0 if skew else 0.0)


def rk4_stepper(params: BaseParams) -> Callable[[Sequence[float], Sequence[float], float, int], State]:
    """``steps(x, u, h, n)``: ``n`` RK4 steps of size ``h`` [s] from ``x`` under held wheel torques
    ``u`` (floats: the compiled core is typed by its first call)."""
    k = constants(params)
    return lambda x, u, h, n: _rk4_steps(k, x, u, h, n)


def warm_up() -> None:
    """Compile the scalar core now (see :func:`excavator_plant.arm_model.warm_up`)."""
    rk4_stepper(BaseParams())((0.0,) * 7, (0.1, 0.2), 0.005, 1)


def _at_rest(x: Sequence[float], u: Sequence[float]) -> bool:
    """Wheels still and no torque: every term of (1)-(4) is zero, the state stays as it is."""
    return x[5] == 0.0 and x[6] == 0.0 and u[0] == 0.0 and u[1] == 0.0


def kinetic_energy(x: Sequence[float], params: BaseParams) -> float:
    """Kinetic energy 1/2 q'^T D_c q' [J] (conserved by the skew form with zero torque)."""
    w_r, w_l = x[5], x[6]
    a, b = params.inertia_a, params.inertia_b
    return 0.5 * (a * w_r * w_r + 2.0 * b * w_r * w_l + a * w_l * w_l)


class BasePlant:
    """The base integrated with fixed RK4 substeps under zero-order-hold wheel torques."""

    def __init__(self, params: BaseParams, *, step_s: float = 0.005,
                 initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0), t0_s: float = 0.0) -> None:
        if not (math.isfinite(step_s) and step_s > 0.0):
            raise BaseModelError(f"integration step must be finite and > 0, got {step_s!r}")
        self.params = params
        self._integrator = GridIntegrator(rk4_stepper(params),
                                          (*initial_pose, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0),
                                          step_s=step_s, t0_s=t0_s, at_rest=_at_rest)

    @property
    def state(self) -> State:
        return self._integrator.state  # type: ignore[return-value]

    @property
    def time_s(self) -> float:
        return self._integrator.time_s

    @property
    def torque(self) -> tuple[float, float]:
        return self._integrator.u  # type: ignore[return-value]

    def set_state(self, state: Sequence[float]) -> None:
        """Replace the state at the current time (for tests and initial conditions)."""
        self._integrator.set_state(state)

    def apply_torque(self, tau_right: float, tau_left: float) -> tuple[float, float]:
        """Hold new wheel torques from now on (saturated); returns the torques applied."""
        if not (math.isfinite(tau_right) and math.isfinite(tau_left)):
            raise BaseModelError(f"non-finite wheel torque ({tau_right!r}, {tau_left!r})")
        torque = saturate_torques(float(tau_right), float(tau_left), self.params)
        self._integrator.set_input(torque)
        return torque

    def advance_to(self, t_s: float) -> None:
        """Integrate up to time ``t_s`` [s] with fixed substeps; earlier times are a no-op."""
        self._integrator.advance_to(t_s)

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x_A [m], y_A [m], theta_c [rad])."""
        return self.state[0], self.state[1], self.state[2]

    @property
    def body_velocity(self) -> tuple[float, float]:
        """(v [m/s], w [rad/s])."""
        return body_velocity(self.state[5], self.state[6], self.params)
