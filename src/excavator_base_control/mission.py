"""Waypoint missions: the checks every mission passes, wherever it is made or received.

The operator console checks a mission before sending it (so the operator hears at once what is
wrong); the position controller checks it again where it is applied, since anything can publish
on its mission topic. Both call :func:`validate_waypoints`: a waypoint must be a pair of finite
numbers inside the workspace, must not repeat the previous point, and a mission has between one
and ``max_waypoints`` waypoints.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

MAX_WAYPOINTS = 200


class MissionError(ValueError):
    """A mission is malformed or unsafe; the message names the bad entry and what to do."""


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned rectangle the base may be sent to [m]."""

    x_min: float = -10.0
    x_max: float = 10.0
    y_min: float = -10.0
    y_max: float = 10.0

    def __post_init__(self) -> None:
        bounds = (self.x_min, self.x_max, self.y_min, self.y_max)
        if not all(math.isfinite(b) for b in bounds) or self.x_min >= self.x_max or self.y_min >= self.y_max:
            raise MissionError(f"workspace bounds must be finite with min < max, got "
                               f"x [{self.x_min}, {self.x_max}], y [{self.y_min}, {self.y_max}]")

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


def number(value: Any, where: str, axis: str) -> float:
    """``value`` as a float, or a :class:`MissionError` naming ``where`` and ``axis``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionError(f"{where}: {axis} = {value!r} is not a number")
    if not math.isfinite(value):
        raise MissionError(f"{where}: {axis} = {value!r} is not finite")
    return float(value)


def _waypoint(entry: Any, where: str) -> tuple[float, float]:
    if isinstance(entry, dict):
        extra = sorted(set(entry) - {"x", "y"})
        if extra or "x" not in entry or "y" not in entry:
            raise MissionError(f"{where}: expected keys x and y, got {sorted(entry)[:5]}")
        return number(entry["x"], where, "x"), number(entry["y"], where, "y")
    if isinstance(entry, (list, tuple)) and len(entry) == 2:
        return number(entry[0], where, "x"), number(entry[1], where, "y")
    raise MissionError(f"{where}: expected [x, y] or {{x: .., y: ..}}, got {str(entry)[:60]}")


def validate_waypoints(raw: Sequence[Any], workspace: Workspace, *, source: str = "mission",
                       max_waypoints: int = MAX_WAYPOINTS) -> tuple[tuple[float, float], ...]:
    """Check every waypoint; return them as (x, y) pairs or raise :class:`MissionError`."""
    if not isinstance(raw, (list, tuple)) or len(raw) < 1:
        raise MissionError(f"{source}: a mission needs at least one waypoint")
    if len(raw) > max_waypoints:
        raise MissionError(f"{source}: {len(raw)} waypoints, more than the {max_waypoints} a mission may have; "
                           "split it into missions")
    points: list[tuple[float, float]] = []
    for i, item in enumerate(raw, start=1):
        where = f"{source}: waypoint {i}"
        x, y = _waypoint(item, where)
        if not workspace.contains(x, y):
            raise MissionError(
                f"{where} ({x}, {y}) is outside the workspace x [{workspace.x_min}, {workspace.x_max}],"
                f" y [{workspace.y_min}, {workspace.y_max}] m; move it inside or widen the workspace")
        if points and math.hypot(x - points[-1][0], y - points[-1][1]) < 1e-3:
            raise MissionError(f"{where} ({x}, {y}) repeats waypoint {i - 1}; remove it")
        points.append((x, y))
    return tuple(points)
