"""One operator core: the configured limits, the e-stop policy and the goals every front end sends."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from excavator_arm_control.trajectory import DIG_CYCLE, ArmTrajectoryError, JointLimits
from excavator_base_control.teleop import DriveSettings
from excavator_common.names import ARM_CONTROLLER, OPERATOR_CONSOLE, POSITION_CONTROLLER, WEB_CONSOLE
from excavator_common.params import from_parameters, load_parameter_files, node_parameters
from excavator_sides.arm import ArmControllerConfig
from excavator_sides.remote import PositionControllerConfig
from operator_console import core
from operator_console.keyboard import KeyboardTeleop
from operator_console.web import BadRequest, parse


def _config(repo, node: str, cls):
    files = load_parameter_files([repo / "config" / "excavator.yaml"])
    return from_parameters(cls, node_parameters(files, node))


def test_the_consoles_ask_by_the_limits_the_controllers_apply(repo, tmp_path):
    for console in (OPERATOR_CONSOLE, WEB_CONSOLE):
        config = _config(repo, console, core.ConsoleConfig)
        assert config.drive == _config(repo, POSITION_CONTROLLER, PositionControllerConfig).drive
        assert config.jog == _config(repo, ARM_CONTROLLER, ArmControllerConfig).jog
    # A changed limit in the one place changes what every console asks for and accepts.
    text = (repo / "config" / "excavator.yaml").read_text().replace("max_speed_m_s: 0.3\n      max_turn", "max_speed_m_s: "
                                                                    "0.1\n      max_turn", 1)
    changed = tmp_path / "excavator.yaml"
    changed.write_text(text)
    files = load_parameter_files([changed])
    config = from_parameters(core.ConsoleConfig, node_parameters(files, WEB_CONSOLE))
    assert config.drive.max_speed_m_s == 0.1
    assert from_parameters(PositionControllerConfig, node_parameters(files, POSITION_CONTROLLER)).drive.max_speed_m_s == 0.1
    assert core.page_settings(config)["max_speed_m_s"] == 0.1
    request = parse(json.dumps({"op": "drive", "forward": 1.0, "turn": 0.0, "turbo": True}), config, 50)
    assert core.drive_request(config, 0, request.forward, request.turn, request.turbo).v == 0.1   # what the station sends
    with pytest.raises(BadRequest, match="beyond 1"):
        parse(json.dumps({"op": "drive", "forward": 1.5, "turn": 0.0}), config, 50)
    assert KeyboardTeleop.for_config(config).max_speed_m_s == 0.1


def test_requests_are_the_normal_fraction_of_the_limits_and_turbo_all_of_them():
    config = core.ConsoleConfig(drive=DriveSettings(max_speed_m_s=0.4, max_turn_rate_rad_s=1.0))
    normal = core.drive_request(config, 7, 1.0, -0.5)
    assert (normal.stamp_ns, normal.v, normal.omega) == (7, pytest.approx(0.67 * 0.4), pytest.approx(-0.5 * 0.67))
    turbo = core.drive_request(config, 7, 3.0, float("nan"), turbo=True)     # clamped; not finite: no turn
    assert (turbo.v, turbo.omega) == (0.4, 0.0)
    assert core.jog_request(config, (1.0, -1.0, 0.0), turbo=True) == (0.2, -0.2, 0.0)
    keys = KeyboardTeleop.for_config(config)
    assert keys.speed_m_s == pytest.approx(0.268) and keys.turn_rad_s == pytest.approx(0.67)
    for _ in range(20):
        keys.press("q", 0.0)                        # all speeds +10 %, never beyond the limits
    assert (keys.speed_m_s, keys.turn_rad_s) == (0.4, 1.0)


def test_one_estop_policy_and_one_way_to_build_the_goals():
    assert core.estop_offsets_s(core.OperatorSettings()) == pytest.approx([k / 10 for k in range(10)])
    assert len(core.estop_offsets_s(core.OperatorSettings(estop_repeat_s=0.05))) == 1
    config = core.ConsoleConfig()
    goal = core.arm_goal(5, core.dig_key_poses(config))
    assert goal.stamp_ns == 5 and len(goal.key_poses) == len(DIG_CYCLE) and all(len(q) == 3 for _, q in goal.key_poses)
    narrow = replace(config, joint_limits=JointLimits(boom_max_rad=0.5))
    with pytest.raises(ArmTrajectoryError):
        core.dig_key_poses(narrow)
    assert core.mission(3, [(1, 2)]).points == ((1.0, 2.0, 0.0),) and core.mission(3, ()).points == ()
    with pytest.raises(ValueError, match="normal_fraction must be in"):
        core.OperatorSettings(normal_fraction=1.5)
