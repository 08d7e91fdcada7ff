"""Live driving at the remote side: deadman, limits and ramps, and missions and driving never fight."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from excavator_base_control.position_controller import MissionState
from excavator_base_control.teleop import DriveSettings, Teleop
from excavator_common import names, topics
from excavator_common.guards import Source
from excavator_common.values import NS, Drive, PathValue, PoseSample, VelocityCommand
from excavator_sides.remote import PositionControllerConfig, PositionControllerSide

EMULATOR = Source.fixed(names.NETWORK_EMULATOR)
WEB = Source.fixed(names.WEB_CONSOLE)
T0 = 1_000 * NS
PERIOD = NS // 20                        # state packets at 20 Hz


def _side() -> PositionControllerSide:
    side = PositionControllerSide(PositionControllerConfig())
    side.start(0)
    return side


def _answer(side: PositionControllerSide, t_ns: int) -> VelocityCommand:
    side.on_state(t_ns, PoseSample(t_ns, 0.0, 0.0, 0.0, 0.0, 0.0), EMULATOR)
    return [v for topic, v in side.take_outputs() if topic == topics.remote(topics.CMD_VEL)][-1]


def _drive(side: PositionControllerSide, start_ns: int, end_ns: int, v: float, omega: float = 0.0,
           source: Source = WEB) -> list[tuple[int, VelocityCommand]]:
    """Hold a drive request (sent every 50 ms) from ``start_ns`` to ``end_ns``; the answers to the
    state packets meanwhile."""
    out = []
    for t in range(start_ns, end_ns, PERIOD):
        side.on_drive(t, Drive(t, v, omega), source)
        out.append((t, _answer(side, t + PERIOD // 2)))
    return out


def test_held_drive_ramps_to_the_limit_and_stops_within_half_a_second_of_release():
    side = _side()
    held = _drive(side, T0, T0 + 2 * NS, 5.0, 0.0)           # asks far beyond the limit
    speeds = [cmd.v for _, cmd in held]
    assert max(speeds) == pytest.approx(DriveSettings().max_speed_m_s)     # clamped
    assert all(b - a <= DriveSettings().accel_m_s2 * 0.05 + 1e-9 for a, b in zip(speeds, speeds[1:]))  # ramped
    # Released without a word (the browser vanished): the deadman ends the request.
    t = T0 + 2 * NS
    after = [(k * PERIOD, _answer(side, t + k * PERIOD).v) for k in range(1, 20)]
    stopped_at = next(dt for dt, v in after if abs(v) < 0.02)
    print(f"deadman stop: below 0.02 m/s {stopped_at / 1e6:.0f} ms after the last request")
    assert stopped_at <= 0.35 * NS and all(v == 0.0 for dt, v in after if dt >= 0.35 * NS)


def test_an_explicit_release_stops_faster_than_the_deadman():
    side = _side()
    _drive(side, T0, T0 + NS, 0.3)
    t = T0 + NS
    side.on_drive(t, Drive(t, 0.0, 0.0), WEB)
    after = [(k * PERIOD, _answer(side, t + k * PERIOD).v) for k in range(1, 12)]
    assert next(dt for dt, v in after if abs(v) < 0.02) <= 0.15 * NS


def test_driving_ends_a_mission_and_a_mission_ends_driving():
    side = _side()
    _answer(side, T0)
    side.on_mission(T0, PathValue(T0, ((2.0, 0.0, 0.0),)), Source.fixed(names.OPERATOR_CONSOLE))
    assert side.controller.status.state is MissionState.RUNNING
    side.on_drive(T0 + PERIOD, Drive(T0 + PERIOD, 0.2, 0.0), WEB)
    assert side.controller.status.state is MissionState.ABORTED
    assert "driving" in side.controller.status.message
    assert side.teleop.active
    side.on_mission(T0 + 2 * PERIOD, PathValue(T0 + 2 * PERIOD, ((1.0, 1.0, 0.0),)), WEB)
    assert side.controller.status.state is MissionState.RUNNING and not side.teleop.target(T0 / NS + 0.1) != (0, 0)
    # A zero request does not interrupt the mission (a console idling with its stick centred).
    side.on_drive(T0 + 3 * PERIOD, Drive(T0 + 3 * PERIOD, 0.0, 0.0), WEB)
    assert side.controller.status.state is MissionState.RUNNING


def test_drive_requests_are_checked_where_they_are_applied():
    side = _side()
    _answer(side, T0)
    side.on_drive(T0, Drive(T0, 0.3, 0.0), Source.fixed("rogue"))
    side.on_drive(T0, Drive(T0, math.nan, 0.0), WEB)
    side.on_drive(T0, Drive(T0 - 5 * NS, 0.3, 0.0), WEB)         # stale
    side.on_drive(T0, Drive(T0 + 5 * NS, 0.3, 0.0), WEB)         # from the future
    assert not side.teleop.active
    assert side.refusals.counts == {"unauthorized": 1, "malformed": 1, "stale": 1, "future": 1}
    assert all(_answer(side, T0 + k * PERIOD).v == 0.0 for k in range(1, 5))


def test_an_estop_engage_ends_driving():
    side = _side()
    _drive(side, T0, T0 + NS, 0.3)
    side.on_estop(T0 + NS, True, Source.fixed("anyone"))
    assert side.teleop.target(T0 / NS + 1.0) == (0.0, 0.0)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(0.0, 0.3)), min_size=1, max_size=40))
def test_the_output_never_leaves_the_limits_nor_jumps(requests):
    s = DriveSettings()
    teleop, t, previous = Teleop(s), 0.0, (0.0, 0.0)
    for v, w, gap in requests:
        teleop.request(t, v, w)
        t += gap
        out = teleop.command(t)
        assert abs(out[0]) <= s.max_speed_m_s and abs(out[1]) <= s.max_turn_rate_rad_s
        assert abs(out[0] - previous[0]) <= max(s.accel_m_s2, s.brake_m_s2) * 0.1 + 1e-12
        if abs(out[0]) > abs(previous[0]) and out[0] * previous[0] >= 0:          # speeding up: the gentle ramp
            assert abs(out[0]) - abs(previous[0]) <= s.accel_m_s2 * 0.1 + 1e-12
        previous = out


def test_drive_settings_are_checked():
    with pytest.raises(ValueError, match="deadman_s must be > 0"):
        DriveSettings(deadman_s=0.0)
    from excavator_common.params import ParameterFileError, from_parameters
    from excavator_sides.remote import PositionControllerConfig
    with pytest.raises(ParameterFileError, match="drive: max_speed_m_s must be > 0"):
        from_parameters(PositionControllerConfig, {"drive.max_speed_m_s": -1.0})


# -- arm jogging --------------------------------------------------------------------------------------

def _arm():
    from excavator_sides.arm import ArmController, ArmControllerConfig
    arm = ArmController(ArmControllerConfig(placement="remote"))
    arm.start(0)
    return arm


def _arm_reference(arm, t_ns: int, q=(0.3, -1.2, -0.8)):
    from excavator_common.values import JointSample
    arm.on_joint_sample(t_ns, JointSample(t_ns, q, (0.0, 0.0, 0.0), ()), EMULATOR)
    return [v for topic, v in arm.take_outputs() if topic == topics.remote(topics.ARM_REFERENCE)][-1]


def test_a_held_jog_moves_the_arm_reference_and_a_release_holds_it():
    from excavator_common.values import ArmJog
    arm = _arm()
    ms = NS // 1000
    start = _arm_reference(arm, T0).position
    refs = []
    for k in range(1, 101):                                   # boom up, held 1 s (requests every 50 ms)
        t = T0 + 10 * k * ms
        if k % 5 == 1:
            arm.on_jog(t, ArmJog(t, (1.0, 0.0, 0.0)), WEB)  # asks beyond the limit
        refs.append(_arm_reference(arm, t))
    assert arm.tracking.jogging
    rates = [r.velocity[0] for r in refs]
    assert max(rates) == pytest.approx(0.2) and refs[-1].position[0] - start[0] > 0.15
    assert refs[-1].position[1:] == start[1:]                 # only the boom moves
    t = T0 + 1010 * ms
    arm.on_jog(t, ArmJog(t, (0.0, 0.0, 0.0)), WEB)
    released = refs[-1].position[0]
    after = [_arm_reference(arm, t + k * 10 * ms).position[0] for k in range(1, 100)]
    print(f"arm jog: boom reference +{released - start[0]:.3f} rad in 1 s, {after[-1] - released:.4f} rad after the release")
    assert abs(after[-1] - released) < 0.01 and after[-1] == after[-20]     # holds still
    assert not arm.tracking.jogging


def test_a_jog_ends_a_goal_and_checks_its_sender():
    from excavator_common.values import ArmGoal, ArmJog
    arm = _arm()
    _arm_reference(arm, T0)
    arm.on_goal(T0, ArmGoal(T0, ((5.0, (0.5, -1.0, -0.5)),)), WEB)
    assert arm.tracking.status.state.value == "running"
    arm.on_jog(T0 + 1, ArmJog(T0 + 1, (0.0, 0.1, 0.0)), Source.fixed("rogue"))
    arm.on_jog(T0 + 1, ArmJog(T0 + 1, (0.0, math.inf, 0.0)), WEB)
    assert arm.refusals.counts == {"unauthorized": 1, "malformed": 1} and arm.tracking.status.state.value == "running"
    arm.on_jog(T0 + 2, ArmJog(T0 + 2, (0.0, 0.1, 0.0)), WEB)
    assert arm.tracking.jogging and "jogging" in arm.tracking.status.message


def test_the_arm_status_repeats_in_every_state_so_a_lost_done_is_repaired():
    from excavator_common.values import ArmGoal, JointSample
    arm = _arm()
    ms = NS // 1000
    pose = (0.3, -1.2, -0.8)
    _arm_reference(arm, T0, pose)
    arm.on_goal(T0, ArmGoal(T0, ((0.5, pose),)), WEB)        # half a second, to where the arm is
    statuses = []
    for k in range(1, 301):                                   # 3 s of 100 Hz joint samples
        t = T0 + 10 * k * ms
        arm.on_joint_sample(t, JointSample(t, pose, (0.0, 0.0, 0.0), ()), EMULATOR)
        statuses += [(t, v.values("arm")["state"]) for topic, v in arm.take_outputs()
                     if topic == topics.remote(topics.ARM_STATUS)]
    done = [t for t, state in statuses if state == "done"]
    assert [state for _, state in statuses if state != "done"] and done[0] < T0 + 2 * NS
    # After the goal: one status every 0.5 s, all "done", until the end (a lost one is repeated).
    assert all(state == "done" for t, state in statuses if t >= done[0])
    gaps = [b - a for a, b in zip(done, done[1:])]
    assert len(done) >= 4 and max(gaps) <= NS // 2 + 10 * ms
