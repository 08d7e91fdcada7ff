"""Waypoint missions: loading and validation, before anything is sent.

A mission file is YAML::

    mission:
      name: survey-loop          # optional
      waypoints:                 # [x, y] in metres, in the odom frame
        - [2.0, 0.0]
        - {x: 3.0, y: 1.0}

Validation refuses the whole mission, naming the first bad entry, if a waypoint is not a pair
of finite numbers, repeats the previous point, lies outside the workspace, or if there is no
waypoint at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import yaml


class MissionFileError(ValueError):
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
            raise MissionFileError(f"workspace bounds must be finite with min < max, got "
                                   f"x [{self.x_min}, {self.x_max}], y [{self.y_min}, {self.y_max}]")

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


@dataclass(frozen=True)
class Mission:
    """A validated list of (x, y) waypoints."""

    waypoints: tuple[tuple[float, float], ...]
    name: str = "mission"


def _number(value: Any, where: str, axis: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionFileError(f"{where}: {axis} = {value!r} is not a number")
    if not math.isfinite(value):
        raise MissionFileError(f"{where}: {axis} = {value!r} is not finite")
    return float(value)


def _waypoint(entry: Any, where: str) -> tuple[float, float]:
    if isinstance(entry, dict):
        extra = sorted(set(entry) - {"x", "y"})
        if extra or "x" not in entry or "y" not in entry:
            raise MissionFileError(f"{where}: expected keys x and y, got {sorted(entry)}")
        return _number(entry["x"], where, "x"), _number(entry["y"], where, "y")
    if isinstance(entry, (list, tuple)) and len(entry) == 2:
        return _number(entry[0], where, "x"), _number(entry[1], where, "y")
    raise MissionFileError(f"{where}: expected [x, y] or {{x: .., y: ..}}, got {entry!r}")


def validate_waypoints(raw: Sequence[Any], workspace: Workspace, name: str = "mission",
                       source: str = "mission") -> Mission:
    """Check every waypoint; return the mission or raise :class:`MissionFileError`."""
    if not isinstance(raw, (list, tuple)) or len(raw) < 1:
        raise MissionFileError(f"{source}: a mission needs at least one waypoint, got {raw!r}")
    points: list[tuple[float, float]] = []
    for i, entry in enumerate(raw, start=1):
        where = f"{source}: waypoint {i}"
        x, y = _waypoint(entry, where)
        if not workspace.contains(x, y):
            raise MissionFileError(
                f"{where} ({x}, {y}) is outside the workspace x [{workspace.x_min}, {workspace.x_max}],"
                f" y [{workspace.y_min}, {workspace.y_max}] m; move it inside or widen the workspace")
        if points and math.hypot(x - points[-1][0], y - points[-1][1]) < 1e-3:
            raise MissionFileError(f"{where} ({x}, {y}) repeats waypoint {i - 1}; remove it")
        points.append((x, y))
    return Mission(tuple(points), name)


def _read_yaml(path: Path, what: str) -> Any:
    try:
        return yaml.safe_load(path.read_text())
    except OSError as exc:
        raise MissionFileError(f"cannot read {what} file {path}: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise MissionFileError(f"{path} is not valid YAML: {exc}") from exc


def load_mission(path: Path | str, workspace: Workspace) -> Mission:
    """Read and validate a mission YAML file."""
    path = Path(path)
    document = _read_yaml(path, "mission")
    if not isinstance(document, dict) or not isinstance(document.get("mission"), dict):
        raise MissionFileError(f"{path}: expected a top-level 'mission:' mapping with 'waypoints:'")
    body = document["mission"]
    unknown = sorted(set(body) - {"name", "waypoints"})
    if unknown:
        raise MissionFileError(f"{path}: unknown mission key(s) {unknown}; known: name, waypoints")
    return validate_waypoints(body.get("waypoints"), workspace, str(body.get("name", path.stem)),
                              source=str(path))


def parse_waypoint_args(args: Sequence[str], workspace: Workspace) -> Mission:
    """Waypoints from command-line words such as ``2,0 3,1``."""
    raw: list[Any] = []
    for i, word in enumerate(args, start=1):
        parts = word.split(",")
        if len(parts) != 2:
            raise MissionFileError(f"command line: waypoint {i} {word!r} is not of the form X,Y")
        try:
            raw.append([float(parts[0]), float(parts[1])])
        except ValueError as exc:
            raise MissionFileError(f"command line: waypoint {i} {word!r} is not two numbers") from exc
    return validate_waypoints(raw, workspace, "command-line", source="command line")


def load_arm_goal(path: Path | str) -> list[tuple[float, tuple[float, float, float]]]:
    """Arm key poses from YAML::

        arm_goal:
          key_poses:                 # seconds after the goal starts, joint angles [rad]
            - {time_s: 3.0, q: [0.5, -1.2, -0.8]}

    Shape and finiteness are checked here; joint limits by the caller.
    """
    path = Path(path)
    document = _read_yaml(path, "arm goal")
    body = document.get("arm_goal") if isinstance(document, dict) else None
    if not isinstance(body, dict) or not isinstance(body.get("key_poses"), list) or not body["key_poses"]:
        raise MissionFileError(f"{path}: expected 'arm_goal:' with a non-empty 'key_poses:' list")
    poses = []
    for i, entry in enumerate(body["key_poses"], start=1):
        where = f"{path}: key pose {i}"
        if not isinstance(entry, dict) or set(entry) != {"time_s", "q"}:
            raise MissionFileError(f"{where}: expected {{time_s: .., q: [boom, stick, bucket]}}, got {entry!r}")
        q = entry["q"]
        if not isinstance(q, list) or len(q) != 3:
            raise MissionFileError(f"{where}: q must be three joint angles [rad], got {q!r}")
        poses.append((_number(entry["time_s"], where, "time_s"),
                      tuple(_number(v, where, name) for v, name in zip(q, ("boom", "stick", "bucket")))))
    return poses  # type: ignore[return-value]
