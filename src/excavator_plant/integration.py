"""Fixed-step integration under zero-order-hold inputs, independent of how often it is queried."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

State = tuple[float, ...]
Stepper = Callable[[Sequence[float], Sequence[float], float, int], State]
"""``steps(x, u, h, n)``: ``n`` fixed steps of size ``h`` from ``x`` under held input ``u``."""


class GridIntegrator:
    """Integrates on a grid of ``step_s`` that restarts only when the input changes.

    The state at a time between grid points is a partial step from the last grid point,
    computed but not committed, so results depend only on the sequence of (time, input)
    events, never on how often :meth:`advance_to` is called.
    """

    def __init__(self, steps: Stepper, x0: Sequence[float], u0: Sequence[float], *, step_s: float,
                 t0_s: float = 0.0, at_rest: Callable[[State, tuple[float, ...]], bool] | None = None) -> None:
        if not (math.isfinite(step_s) and step_s > 0.0):
            raise ValueError(f"integration step must be finite and > 0, got {step_s!r}")
        self.steps = steps
        # at_rest(x, u): x' = f(x, u) is exactly zero, so steps from x would return x: skipped.
        self.at_rest = at_rest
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
        resting = self.at_rest is not None and self.at_rest(self._grid_state, self.u)
        x = self.steps(self._grid_state, self.u, h, n) if n and not resting else self._grid_state
        self._grid_steps += n
        self._grid_state = x
        rest = t_s - self._grid_time_s
        self.state = self.steps(x, self.u, rest, 1) if rest > 1e-12 and not resting else x
        self.time_s = t_s
