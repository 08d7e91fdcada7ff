"""Mission and arm goal files: loading, and the checks the console makes before anything is sent.

A mission file is YAML::

    mission:
      name: survey-loop          # optional
      waypoints:                 # [x, y] in metres, in the odom frame
        - [2.0, 0.0]
        - {x: 3.0, y: 1.0}

The waypoints are checked by :func:`excavator_base_control.mission.validate_waypoints`, the very
check the position controller applies when the mission arrives.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from excavator_base_control.mission import MissionError, Workspace, number, validate_waypoints
from excavator_common.params import read_yaml


@dataclass(frozen=True)
class Mission:
    """A validated list of (x, y) waypoints."""

    waypoints: tuple[tuple[float, float], ...]
    name: str = "mission"


def load_mission(path: Path | str, workspace: Workspace) -> Mission:
    """Read and validate a mission YAML file."""
    path = Path(path)
    document = read_yaml(path, "mission", MissionError)
    if not isinstance(document, dict) or not isinstance(document.get("mission"), dict):
        raise MissionError(f"{path}: expected a top-level 'mission:' mapping with 'waypoints:'")
    body = document["mission"]
    unknown = sorted(set(body) - {"name", "waypoints"})
    if unknown:
        raise MissionError(f"{path}: unknown mission key(s) {unknown}; known: name, waypoints")
    return Mission(validate_waypoints(body.get("waypoints"), workspace, source=str(path)),
                   str(body.get("name", path.stem)))


def parse_waypoint_args(args: Sequence[str], workspace: Workspace) -> Mission:
    """Waypoints from command-line words such as ``2,0 3,1``."""
    raw: list[Any] = []
    for i, word in enumerate(args, start=1):
        parts = word.split(",")
        if len(parts) != 2:
            raise MissionError(f"command line: waypoint {i} {word!r} is not of the form X,Y")
        try:
            raw.append([float(parts[0]), float(parts[1])])
        except ValueError as exc:
            raise MissionError(f"command line: waypoint {i} {word!r} is not two numbers") from exc
    return Mission(validate_waypoints(raw, workspace, source="command line"), "command-line")


def load_arm_goal(path: Path | str) -> list[tuple[float, tuple[float, float, float]]]:
    """Arm key poses from YAML::

        arm_goal:
          key_poses:                 # seconds after the goal starts, joint angles [rad]
            - {time_s: 3.0, q: [0.5, -1.2, -0.8]}

    Shape and finiteness are checked here; joint limits by the caller.
    """
    path = Path(path)
    document = read_yaml(path, "arm goal", MissionError)
    body = document.get("arm_goal") if isinstance(document, dict) else None
    if not isinstance(body, dict) or not isinstance(body.get("key_poses"), list) or not body["key_poses"]:
        raise MissionError(f"{path}: expected 'arm_goal:' with a non-empty 'key_poses:' list")
    poses = []
    for i, item in enumerate(body["key_poses"], start=1):
        where = f"{path}: key pose {i}"
        if not isinstance(item, dict) or set(item) != {"time_s", "q"}:
            raise MissionError(f"{where}: expected {{time_s: .., q: [boom, stick, bucket]}}, got {item!r}")
        q = item["q"]
        if not isinstance(q, list) or len(q) != 3:
            raise MissionError(f"{where}: q must be three joint angles [rad], got {q!r}")
        poses.append((number(item["time_s"], where, "time_s"),
                      (number(q[0], where, "boom"), number(q[1], where, "stick"), number(q[2], where, "bucket"))))
    return poses
