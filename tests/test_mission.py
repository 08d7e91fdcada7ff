"""Operator missions are validated before anything is sent."""

from __future__ import annotations

import pytest

from excavator_base_control.mission import MissionError, Workspace, validate_waypoints
from operator_console.mission import load_mission, parse_waypoint_args

WS = Workspace(-5.0, 5.0, -5.0, 5.0)


def test_default_missions_are_valid(repo):
    for name in ("default", "short"):
        mission = load_mission(repo / "config" / "missions" / f"{name}.yaml", Workspace())
        assert len(mission.waypoints) >= 1


def test_both_waypoint_forms(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("mission:\n  name: t\n  waypoints:\n    - [1, 2]\n    - {x: 3.5, y: -1}\n")
    assert load_mission(f, WS).waypoints == ((1.0, 2.0), (3.5, -1.0))


@pytest.mark.parametrize("body, message", [
    ("mission:\n  waypoints: []\n", "at least one waypoint"),
    ("mission:\n  waypoints:\n    - [1, .nan]\n", r"waypoint 1: y = nan is not finite"),
    ("mission:\n  waypoints:\n    - [1, 1]\n    - [.inf, 1]\n", r"waypoint 2: x = inf is not finite"),
    ("mission:\n  waypoints:\n    - [1, 1]\n    - [9, 1]\n", r"waypoint 2 \(9.0, 1.0\) is outside the workspace"),
    ("mission:\n  waypoints:\n    - [1, 1]\n    - [1, 1]\n", "waypoint 2 .* repeats waypoint 1"),
    ("mission:\n  waypoints:\n    - [1, 'a']\n", "y = 'a' is not a number"),
    ("mission:\n  waypoints:\n    - [1, 2, 3]\n", r"expected \[x, y\]"),
    ("mission:\n  waypoints:\n    - {x: 1}\n", "expected keys x and y"),
    ("mission:\n  speed: 3\n  waypoints:\n    - [1, 1]\n", r"unknown mission key\(s\) \['speed'\]"),
    ("waypoints:\n  - [1, 1]\n", "top-level 'mission:'"),
    ("mission: [\n", "not valid YAML"),
])
def test_bad_mission_files_name_the_problem(tmp_path, body, message):
    f = tmp_path / "bad.yaml"
    f.write_text(body)
    with pytest.raises(MissionError, match=message):
        load_mission(f, WS)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(MissionError, match="cannot read mission file"):
        load_mission(tmp_path / "nope.yaml", WS)


def test_command_line_waypoints():
    assert parse_waypoint_args(["1,2", "3.5,-1"], WS).waypoints == ((1.0, 2.0), (3.5, -1.0))
    with pytest.raises(MissionError, match="waypoint 2 '3' is not of the form X,Y"):
        parse_waypoint_args(["1,2", "3"], WS)
    with pytest.raises(MissionError, match="outside the workspace"):
        validate_waypoints([[0, 6]], WS)


def test_too_many_waypoints_are_refused():
    with pytest.raises(MissionError, match="201 waypoints, more than the 200"):
        validate_waypoints([[0.01 * i, 0.0] for i in range(201)], WS)
