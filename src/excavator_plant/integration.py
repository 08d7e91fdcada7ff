"""Fixed-step RK4 under zero-order-hold inputs, independent of how often it is queried."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

State = tuple[float, ...]
Derivative = Callable[[Sequence[float], Sequence[float]], Sequence[float]]
Stepper = Callable[[Sequence[float], Sequence[float], float, int], State]
"""``steps(x, u, h, n)``: ``n`` fixed steps of size ``h`` from ``x`` under held input ``u``."""


def rk4_step(f: Derivative, x: Sequence[float], u: Sequence[float], h: float) -> State:
    """One classical Runge-Kutta step of ``x' = f(x, u)`` with ``u`` held."""
    k1 = f(x, u)
    k2 = f([xi + 0.5 * h * ki for xi, ki in zip(x, k1)], u)
    k3 = f([xi + 0.5 * h * ki for xi, ki in zip(x, k2)], u)
    k4 = f([xi + h * ki for xi, ki in zip(x, k3)], u)
    h6 = h / 6.0
    return tuple([xi + h6 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)])


def rk4_stepper(f: Derivative) -> Stepper:
    """A :data:`Stepper` of classical RK4 steps of ``x' = f(x, u)``."""
    def steps(x: Sequence[float], u: Sequence[float], h: float, n: int) -> State:
        state = tuple(x)
        for _ in range(n):
            state = rk4_step(f, state, u, h)
        return state
    return steps


class GridIntegrator:
    """Integrates on a grid of ``step_s`` that restarts only when the input changes.

    The state at a time between grid points is a partial step from the last grid point,
    computed but not committed, so results depend only on the sequence of (time, input)
    events, never on how often :meth:`advance_to` is called.
    """

    def __init__(self, steps: Stepper, x0: Sequence[float], u0: Sequence[float], *, step_s: float,
                 t0_s: float = 0.0) -> None:
        if not (math.isfinite(step_s) and step_s > 0.0):
            raise ValueError(f"integration step must be finite and > 0, got {step_s!r}")
        self.steps = steps
        self.step_s = step_s
        self.u: tuple[float, ...] = tuple(u0)
        self.time_s = t0_s
        self.state: State = tuple(float(v) for v in x0)
        self._grid_origin_s, self._grid_steps, self._grid_state = t0_s, 0, self.state

    @property
    def _grid_time_s(self) -> float:
        return self._grid_origin_s + self._grid_steps * self.step_s

    def set_state(self, x: Sequence[float]) -> None:
        """Replace the state at the current time."""
        self._grid_state = self.state = tuple(float(v) for v in x)
        self._grid_origin_s, self._grid_steps = self.time_s, 0

    def set_input(self, u: Sequence[float]) -> None:
        """Hold ``u`` from the current time on."""
        u = tuple(u)
        if u != self.u and self.time_s > self._grid_time_s:
            self.set_state(self.state)  # commit the partial step: the grid restarts here
        self.u = u

    def advance_to(self, t_s: float) -> None:
        """Integrate up to ``t_s`` [s]; earlier times are a no-op."""
        if t_s <= self.time_s:
            return
        h = self.step_s
        n = 0
        while self._grid_origin_s + (self._grid_steps + n + 1) * h <= t_s + 1e-12:
            n += 1
        x = self.steps(self._grid_state, self.u, h, n) if n else self._grid_state
        self._grid_steps += n
        self._grid_state = x
        rest = t_s - self._grid_time_s
        self.state = self.steps(x, self.u, rest, 1) if rest > 1e-12 else x
        self.time_s = t_s
