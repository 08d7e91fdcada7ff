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
from dataclasses import dataclass
from functools import cached_property
from typing import Literal, Sequence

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
    _, _, theta, _, _, w_r, w_l = x
    tau_r, tau_l = u
    r, big_r = params.wheel_radius_m, params.half_track_m
    a, b = params.inertia_a, params.inertia_b
    v = r * (w_r + w_l) / 2.0
    theta_dot = r * (w_r - w_l) / (2.0 * big_r)
    if params.coriolis_form == "skew":
        c = r * r * params.mass_kg * params.com_offset_m * theta_dot / (2.0 * big_r)
        cq_r, cq_l = c * w_l, -c * w_r
    else:
        k = a / 2.0
        cq_r, cq_l = k * w_l, k * w_r
    # D_c q'' = tau - C_c q', D_c = [[A, B], [B, A]]
    rhs_r, rhs_l = tau_r - cq_r, tau_l - cq_l
    det = a * a - b * b
    acc_r = (a * rhs_r - b * rhs_l) / det
    acc_l = (a * rhs_l - b * rhs_r) / det
    return (v * math.cos(theta), v * math.sin(theta), theta_dot, w_r, w_l, acc_r, acc_l)


def kinetic_energy(x: Sequence[float], params: BaseParams) -> float:
    """Kinetic energy 1/2 q'^T D_c q' [J] (conserved by the skew form with zero torque)."""
    w_r, w_l = x[5], x[6]
    a, b = params.inertia_a, params.inertia_b
    return 0.5 * (a * w_r * w_r + 2.0 * b * w_r * w_l + a * w_l * w_l)


def _rk4(x: Sequence[float], u: Sequence[float], params: BaseParams, h: float) -> State:
    f = base_dynamics
    k1 = f(0.0, x, u, params)
    k2 = f(0.0, [xi + 0.5 * h * ki for xi, ki in zip(x, k1)], u, params)
    k3 = f(0.0, [xi + 0.5 * h * ki for xi, ki in zip(x, k2)], u, params)
    k4 = f(0.0, [xi + h * ki for xi, ki in zip(x, k3)], u, params)
    h6 = h / 6.0
    return tuple([xi + h6 * (a + 2.0 * b + 2.0 * c + d)  # type: ignore[return-value]
                  for xi, a, b, c, d in zip(x, k1, k2, k3, k4)])


class BasePlant:
    """The base integrated with fixed RK4 substeps under zero-order-hold wheel torques.

    Integration runs on a grid of ``step_s`` that restarts whenever the torque changes; the
    state at a time between grid points is a partial step from the last grid point, computed
    but not committed. Results therefore depend only on the sequence of (time, torque) events,
    never on how often the caller asks for the state.
    """

    def __init__(self, params: BaseParams, *, step_s: float = 0.005,
                 initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0), t0_s: float = 0.0) -> None:
        if not (math.isfinite(step_s) and step_s > 0.0):
            raise BaseModelError(f"integration step must be finite and > 0, got {step_s!r}")
        self.params = params
        self.step_s = step_s
        self.torque: tuple[float, float] = (0.0, 0.0)
        self._grid_origin_s = t0_s
        self._grid_steps = 0
        self._grid_state: State = (initial_pose[0], initial_pose[1], initial_pose[2],
                                   0.0, 0.0, 0.0, 0.0)
        self.time_s = t0_s
        self.state: State = self._grid_state

    @property
    def _grid_time_s(self) -> float:
        return self._grid_origin_s + self._grid_steps * self.step_s

    def set_state(self, state: Sequence[float]) -> None:
        """Replace the state at the current time (for tests and initial conditions)."""
        self._grid_state = self.state = tuple(float(v) for v in state)  # type: ignore[assignment]
        self._grid_origin_s, self._grid_steps = self.time_s, 0

    def apply_torque(self, tau_right: float, tau_left: float) -> tuple[float, float]:
        """Hold new wheel torques from now on (saturated); returns the torques applied."""
        if not (math.isfinite(tau_right) and math.isfinite(tau_left)):
            raise BaseModelError(f"non-finite wheel torque ({tau_right!r}, {tau_left!r})")
        torque = saturate_torques(tau_right, tau_left, self.params)
        if torque != self.torque and self.time_s > self._grid_time_s:
            self.set_state(self.state)  # commit the partial step: the grid restarts here
        self.torque = torque
        return torque

    def advance_to(self, t_s: float) -> None:
        """Integrate up to time ``t_s`` [s]; earlier times are a no-op."""
        if t_s <= self.time_s:
            return
        h, x = self.step_s, self._grid_state
        while self._grid_origin_s + (self._grid_steps + 1) * h <= t_s + 1e-12:
            x = _rk4(x, self.torque, self.params, h)
            self._grid_steps += 1
        self._grid_state = x
        rest = t_s - self._grid_time_s
        self.state = _rk4(x, self.torque, self.params, rest) if rest > 1e-12 else x
        self.time_s = t_s

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x_A [m], y_A [m], theta_c [rad])."""
        return self.state[0], self.state[1], self.state[2]

    @property
    def body_velocity(self) -> tuple[float, float]:
        """(v [m/s], w [rad/s])."""
        return body_velocity(self.state[5], self.state[6], self.params)
