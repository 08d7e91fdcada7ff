"""Wheeled excavator base: kinematics (1)-(3) and dynamics (4) of the reference paper.

The plant follows the ``f(t, x, u, params)`` convention. State (SI units)::

    x = (x_A [m], y_A [m], theta_c [rad], theta_R [rad], theta_L [rad],
         omega_R [rad/s], omega_L [rad/s])

Input ``u = (tau_R, tau_L)`` [N m], the right and left wheel torques.

Corrections to the transcribed paper (see the project's model notes, section 1):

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

from excavator_plant.integration import GridIntegrator, rk4_stepper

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
    return derivative(params)(x, u)


@lru_cache(maxsize=16)
def derivative(params: BaseParams) -> Callable[[Sequence[float], Sequence[float]], State]:
    """``x' = f(x, u)`` for fixed ``params``, with the model constants computed once."""
    r, big_r = params.wheel_radius_m, params.half_track_m
    a, b = params.inertia_a, params.inertia_b
    det = a * a - b * b
    half_r, turn = r / 2.0, r / (2.0 * big_r)
    skew = params.coriolis_form == "skew"
    c_gain = r * r * params.mass_kg * params.com_offset_m / (2.0 * big_r) if skew else a / 2.0

    def f(x: Sequence[float], u: Sequence[float]) -> State:
        theta, w_r, w_l = x[2], x[5], x[6]
        v = half_r * (w_r + w_l)
        theta_dot = turn * (w_r - w_l)
        if skew:    # C_c = [[0, c], [-c, 0]], c = r^2 M d theta' / (2R)
            c = c_gain * theta_dot
            cq_r, cq_l = c * w_l, -c * w_r
        else:       # transcribed C_c = [[0, K], [K, 0]], K = A/2
            cq_r, cq_l = c_gain * w_l, c_gain * w_r
        # D_c q'' = tau - C_c q', D_c = [[A, B], [B, A]]
        rhs_r, rhs_l = u[0] - cq_r, u[1] - cq_l
        return (v * math.cos(theta), v * math.sin(theta), theta_dot, w_r, w_l,
                (a * rhs_r - b * rhs_l) / det, (a * rhs_l - b * rhs_r) / det)

    return f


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
        self._integrator = GridIntegrator(rk4_stepper(derivative(params)),
                                          (*initial_pose, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0),
                                          step_s=step_s, t0_s=t0_s)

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
        torque = saturate_torques(tau_right, tau_left, self.params)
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
