"""The command-path rules of the steppers, property-based: command age, the machine's own limits,
sender authority, e-stop semantics under a flood, bounded refusal logs, and the remote side's
own checks of what it receives."""

from __future__ import annotations

import logging
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from excavator_base_control.position_controller import MissionState
from excavator_base_control.supervisor import SupervisorState
from excavator_common import names, topics
from excavator_common.guards import Authority, Refusals, Source, TokenBucket, age_refusal
from excavator_common.values import NS, JointSample, PathValue, PoseSample, TorqueCommand, VelocityCommand
from excavator_plant.arm_plant import ArmPlantSettings
from excavator_plant.sampling import PlantSettings
from excavator_sides.machine import PlantConfig, PlantSide, VelocityLoop, VelocityLoopConfig
from excavator_sides.remote import PositionControllerConfig, PositionControllerSide

PROPS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
EMULATOR = Source.fixed(names.NETWORK_EMULATOR)
CONSOLE = Source.fixed(names.OPERATOR_CONSOLE)
T0 = 1_000 * NS
finite = st.floats(-1e6, 1e6, allow_nan=False)
anything = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([math.nan, math.inf, 1e300]))


def _wheels(loop: VelocityLoop, t_ns: int, rates: tuple[float, float] = (0.0, 0.0)) -> TorqueCommand:
    loop.on_wheels(t_ns, JointSample(t_ns, (0.0, 0.0), rates, ()), Source.fixed(names.PLANT))
    return next(v for topic, v in loop.take_outputs() if topic == topics.WHEEL_TORQUE_CMD)


@PROPS
@given(age_s=st.floats(-10.0, 10.0), v=finite, w=finite)
def test_a_command_applies_only_when_fresh_and_then_within_the_machine_limits(age_s, v, w):
    loop = VelocityLoop(VelocityLoopConfig())
    s = loop.config.loop
    loop.on_command(T0, VelocityCommand(T0 - round(age_s * NS), v, w), EMULATOR)
    fresh = -s.max_command_lead_s <= age_s <= s.max_command_age_s
    state = loop.supervisor.state(T0 / NS)
    assert (state is SupervisorState.RUNNING) == fresh
    if fresh:
        got_v, got_w = loop.supervisor.setpoint(T0 / NS)
        assert abs(got_v) <= s.max_speed_m_s and abs(got_w) <= s.max_turn_rate_rad_s
        assert got_v == max(-s.max_speed_m_s, min(s.max_speed_m_s, v))
    else:
        reason = "stale" if age_s > 0 else "future"
        assert loop.refusals.counts == {reason: 1}


def test_refused_commands_do_not_feed_the_watchdog():
    loop = VelocityLoop(VelocityLoopConfig())
    loop.on_command(T0, VelocityCommand(T0, 0.2, 0.0), EMULATOR)
    for k in range(1, 20):                     # every later command is 3 s old: refused
        t = T0 + k * NS // 20
        loop.on_command(t, VelocityCommand(t - 3 * NS, 0.2, 0.0), EMULATOR)
    assert loop.supervisor.state(T0 / NS + 0.95) is SupervisorState.COMM_LOST
    assert loop.refusals.counts["stale"] == 19


@PROPS
@given(commands=st.lists(st.tuples(anything, anything), min_size=1, max_size=60))
def test_no_sequence_of_commands_makes_the_setpoint_exceed_the_limits_or_jump(commands):
    loop = VelocityLoop(VelocityLoopConfig())
    s = loop.config.loop
    dt = 0.01
    previous = (0.0, 0.0)
    for k, (v, w) in enumerate(commands):
        t = T0 + k * round(dt * NS)
        loop.on_command(t, VelocityCommand(t, v, w), EMULATOR)
        _wheels(loop, t)
        now = (loop.shaper.v, loop.shaper.omega)
        assert all(math.isfinite(x) for x in now)
        assert abs(now[0]) <= s.max_speed_m_s + 1e-12 and abs(now[1]) <= s.max_turn_rate_rad_s + 1e-12
        assert abs(now[0] - previous[0]) <= s.max_accel_m_s2 * dt + 1e-12
        assert abs(now[1] - previous[1]) <= s.max_angular_accel_rad_s2 * dt + 1e-12
        previous = now


publisher_lists = st.lists(st.sampled_from([names.NETWORK_EMULATOR, "bag_player", "_NODE_NAME_UNKNOWN_", "rogue"]),
                           max_size=4)


@PROPS
@given(publishers=publisher_lists, unlisted=st.integers(0, 2))
def test_authority_refuses_while_any_sender_is_unknown_or_not_allowed(publishers, unlisted):
    authority = Authority.of([names.NETWORK_EMULATOR])
    source = Source.fixed(*publishers) if not unlisted else Source(lambda: (publishers, len(publishers) + unlisted))
    allowed = bool(publishers) and all(p == names.NETWORK_EMULATOR for p in publishers) and not unlisted
    assert (authority.refusal(source) is None) == allowed


def test_the_first_command_of_a_foreign_sender_is_refused_and_stops_the_base():
    loop = VelocityLoop(VelocityLoopConfig())
    loop.on_command(T0, VelocityCommand(T0, 0.3, 0.0), EMULATOR)
    assert loop.supervisor.state(T0 / NS) is SupervisorState.RUNNING
    rogue = Source.fixed(names.NETWORK_EMULATOR, "rogue")
    loop.on_command(T0 + 1, VelocityCommand(T0, 1.0, 0.0), rogue)
    assert loop.supervisor.state(T0 / NS) is SupervisorState.UNAUTHORIZED
    assert loop.supervisor.setpoint(T0 / NS) == (0.0, 0.0)
    loop.on_estop(T0 + 2, False, rogue)                          # a release is refused as well
    assert loop.supervisor.state(T0 / NS) is SupervisorState.UNAUTHORIZED
    loop.on_command(T0 + 3, VelocityCommand(T0, 0.3, 0.0), EMULATOR)   # the rogue is gone
    assert loop.supervisor.state(T0 / NS) is SupervisorState.AWAITING_ENABLE
    loop.on_estop(T0 + 4, False, EMULATOR)
    assert loop.supervisor.state(T0 / NS) is SupervisorState.RUNNING


@PROPS
@given(toggles=st.lists(st.booleans(), min_size=2, max_size=400))
def test_an_estop_flood_leaves_the_machine_stopped_until_a_later_deliberate_release(toggles):
    loop = VelocityLoop(VelocityLoopConfig())
    loop.on_command(T0, VelocityCommand(T0, 0.3, 0.0), EMULATOR)
    toggles = [True, *toggles]
    for k, engage in enumerate(toggles):                     # a 1 kHz toggle
        loop.on_estop(T0 + k * NS // 1000, engage, EMULATOR)
    end = T0 + len(toggles) * NS // 1000
    assert loop.supervisor.state(end / NS) is SupervisorState.ESTOP
    last_engage = max(k for k, engage in enumerate(toggles) if engage)
    later = T0 + last_engage * NS // 1000 + round(1.01 * NS)
    loop.on_command(later, VelocityCommand(later, 0.3, 0.0), EMULATOR)
    loop.on_estop(later, False, EMULATOR)
    assert loop.supervisor.state(later / NS) is SupervisorState.RUNNING


def test_refusal_logs_are_throttled_and_bounded():
    lines: list[str] = []
    refusals = Refusals(lambda level, text: lines.append(text), "test")
    for k in range(1000):                       # 1000 refusals in one second, with huge details
        refusals(T0 + k * NS // 1000, "malformed", "x" * 100_000)
        refusals(T0 + k * NS // 1000, "stale", "old")
    refusals(T0 + NS + 1, "malformed", "again")
    assert len(lines) == 3
    assert all(len(line) < 500 for line in lines)
    assert "999 more refused as malformed" in lines[2]
    assert refusals.counts == {"malformed": 1001, "stale": 1000}


def test_token_bucket_passes_the_rate_and_cuts_a_flood():
    bucket = TokenBucket(50.0, 10.0)
    passed = sum(bucket.take(T0 + k * NS // 1000) for k in range(2000))     # 1 kHz for 2 s
    assert 100 <= passed <= 111


@PROPS
@given(n=st.integers(50, 1500), engages=st.sets(st.integers(0, 1499), max_size=60),
       sender=st.sampled_from([names.OPERATOR_CONSOLE, "rogue"]))
def test_the_link_polices_floods_and_senders_and_no_release_flood_hides_an_engage(n, engages, sender):
    from network_emulator.channels import IdealChannel
    from network_emulator.link import Link, is_urgent
    link = Link("downlink", IdealChannel(), [topics.ESTOP])
    source = Source.fixed(sender)
    toggles = [k in engages for k in range(n)]           # a flood of releases, engages among them
    admitted, last_engage = [], -math.inf
    for k, engage in enumerate(toggles):                 # 1 kHz: twenty times the flow's limit
        t = T0 + k * NS // 1000
        refused = link.admit(t, topics.ESTOP, source, is_urgent(topics.ESTOP, engage))
        admitted.append(refused is None)
        if engage:                                       # from anyone; only engages use the engages' share
            assert refused is None or (refused[0] == "policed" and t - last_engage < 21 * NS // 1000)
            last_engage = t if refused is None else last_engage
        elif sender == "rogue":
            assert refused is not None and refused[0] in ("policed", "unauthorized")
    for urgent in (False, True):                          # each kind: the burst, then 50/s
        assert sum(ok for ok, engage in zip(admitted, toggles) if engage is urgent) <= 25 + 50 * len(toggles) / 1000 + 1


def test_age_refusal_reasons():
    assert age_refusal(T0, T0 - NS // 10, 0.5, 0.01) is None
    assert age_refusal(T0, T0 - NS, 0.5, 0.01)[0] == "stale"
    assert age_refusal(T0, T0 + 3600 * NS, 0.5, 0.01)[0] == "future"


def test_the_plant_refuses_stale_foreign_and_malformed_torques():
    plant = PlantSide(PlantConfig())
    first = plant.start(0)
    plant.tick(first + NS // 10)
    plant.take_outputs()
    now = first + NS // 10
    velocity = Source.fixed(names.VELOCITY_CONTROLLER)
    for cmd, source, reason in ((TorqueCommand(now - NS, (1.0, 1.0)), velocity, "stale"),
                                (TorqueCommand(now + NS, (1.0, 1.0)), velocity, "future"),
                                (TorqueCommand(now, (math.nan, 1.0)), velocity, "malformed"),
                                (TorqueCommand(now, (1.0,)), velocity, "malformed"),
                                (TorqueCommand(now, (1.0, 1.0)), Source.fixed("rogue"), "unauthorized")):
        plant.on_wheel_torque(now, cmd, source)
        assert plant.refusals.counts.get(reason), reason
        assert plant.base.torque == (0.0, 0.0)
    plant.on_wheel_torque(now, TorqueCommand(now, (1.0, 1.0)), velocity)
    assert plant.base.torque == (1.0, 1.0)


@pytest.mark.parametrize(("policy", "first_state"), [("operator", SupervisorState.AWAITING_ENABLE),
                                                    ("automatic", SupervisorState.RUNNING)])
def test_a_restarted_velocity_loop_waits_for_the_release_under_the_operator_policy(policy, first_state):
    from excavator_base_control.velocity_pi import VelocityLoopSettings
    loop = VelocityLoop(VelocityLoopConfig(loop=VelocityLoopSettings(resume_policy=policy)), restarted=True)
    loop.on_command(T0, VelocityCommand(T0, 0.2, 0.0), EMULATOR)
    assert loop.supervisor.state(T0 / NS) is first_state
    loop.on_estop(T0 + NS, False, EMULATOR)       # the release, through the emulator
    loop.on_command(T0 + NS, VelocityCommand(T0 + NS, 0.2, 0.0), EMULATOR)
    assert loop.supervisor.state(T0 / NS + 1.0) is SupervisorState.RUNNING


@pytest.mark.parametrize("stall_s", [0.15, 0.4, 1.0])
def test_a_stalled_velocity_loop_never_makes_the_base_sprint_when_it_resumes(stall_s):
    # The loop process stalls (CPU starved, paused) while cruising at 0.3 m/s: the plant brakes after
    # 0.1 s; the backlog of wheel samples is then handled at once, its torques refused as stale. The
    # loop must not wind up against the brake: the samples' applied torques are not its own.
    plant, loop = PlantSide(PlantConfig()), VelocityLoop(VelocityLoopConfig())
    first = plant.start(0)
    ms, backlog, peak = NS // 1000, [], 0.0
    stall = (first + 5 * NS, first + 5 * NS + round(stall_s * NS))
    for t in range(first, first + 8 * NS, ms):
        plant.tick(t)
        backlog += [v for topic, v in plant.take_outputs() if topic == topics.WHEEL_STATES]
        if not stall[0] <= t < stall[1]:
            if (t - first) % (50 * ms) == 0:
                loop.on_command(t, VelocityCommand(t - 20 * ms, 0.3, 0.0), EMULATOR)
            for sample in backlog:
                loop.on_wheels(t, sample, Source.fixed(names.PLANT))
            backlog.clear()
            for topic, cmd in loop.take_outputs():
                if topic == topics.WHEEL_TORQUE_CMD:
                    plant.on_wheel_torque(t + ms // 2, cmd, Source.fixed(names.VELOCITY_CONTROLLER))
        if t >= stall[0]:
            peak = max(peak, plant.base.body_velocity[0])
    assert plant.refusals.counts.get("stale", 0) >= round(stall_s * 100) - 11
    assert loop.unfollowed > 0
    assert peak <= 1.15 * 0.3, f"{peak:.3f} m/s after a {stall_s} s stall"
    assert abs(plant.base.body_velocity[0] - 0.3) < 0.01      # and it settles back on the setpoint


# -- remote side -------------------------------------------------------------------------------------

def _remote() -> PositionControllerSide:
    side = PositionControllerSide(PositionControllerConfig())
    side.start(0)
    side.on_state(T0, PoseSample(T0, 0.0, 0.0, 0.0, 0.0, 0.0), Source.fixed(names.NETWORK_EMULATOR))
    side.take_outputs()
    return side


def _status(side: PositionControllerSide) -> dict[str, str]:
    statuses = [v for topic, v in side.take_outputs() if topic == topics.MISSION_STATUS]
    return statuses[-1].values("mission") | {"message": statuses[-1].entries[0][2]} if statuses else {}


def test_a_foreign_mission_is_refused_without_touching_the_running_one():
    side = _remote()
    side.on_mission(T0, PathValue(T0, ((2.0, 0.0, 0.0),)), CONSOLE)
    assert side.controller.status.state is MissionState.RUNNING
    side.on_mission(T0 + 1, PathValue(T0 + 1, ((50.0, 0.0, 0.0),)), Source.fixed("rogue"))
    assert side.controller.status.state is MissionState.RUNNING and side.controller.status.mission_id == 1
    assert side.refusals.counts == {"unauthorized": 1}
    assert "['rogue'] not allowed" in _status(side)["last_refusal"]


@pytest.mark.parametrize("points, reason", [
    (((50.0, 0.0, 0.0),), "outside the workspace"),
    (((1.0, math.nan, 0.0),), "not finite"),
    (tuple((0.01 * i, 0.0, 0.0) for i in range(1, 300)), "more than the 200"),
])
def test_the_controller_checks_missions_itself_and_says_why_on_the_status(points, reason):
    side = _remote()
    side.on_mission(T0, PathValue(T0, points), CONSOLE)
    status = _status(side)
    assert status["state"] == "refused" and reason in status["message"]


def test_a_mission_too_large_to_decode_is_refused_on_the_status_and_control_goes_on():
    side = _remote()
    side.on_mission(T0, PathValue(T0, ((2.0, 0.0, 0.0),)), CONSOLE)
    side.take_outputs()
    side.on_malformed(T0, topics.MISSION, "path has 200000 poses, more than the 2000 accepted", "oversized")
    status = _status(side)
    assert status["state"] == "running" and "200000 poses" in status["last_refusal"]
    assert status["refused_oversized"] == "1"


@PROPS
@given(x=st.floats(-5, 5), y=st.floats(-5, 5), theta=st.floats(-3.2, 3.2), t=st.floats(0.0, 60.0))
def test_the_remote_side_never_commands_beyond_the_mission_limits(x, y, theta, t):
    side = _remote()
    side.on_mission(T0, PathValue(T0, ((3.0, 0.0, 0.0), (3.0, 3.0, 0.0))), CONSOLE)
    stamp = T0 + round(t * NS)
    side.on_state(stamp, PoseSample(stamp, x, y, theta, 0.0, 0.0), EMULATOR)
    cmd = next(v for topic, v in side.take_outputs() if topic == topics.remote(topics.CMD_VEL))
    limits = side.config.limits
    assert abs(cmd.v) <= limits.max_speed_m_s and abs(cmd.omega) <= limits.max_turn_rate_rad_s
    assert cmd.stamp_ns == stamp


def test_after_an_outage_the_mission_pauses_and_is_replanned_from_the_pose():
    from dataclasses import replace
    config = PositionControllerConfig()
    side = PositionControllerSide(replace(config, mission=replace(config.mission, comm_loss_abort_s=0.0,
                                                                  max_tracking_error_m=0.0)))
    side.on_state(T0, PoseSample(T0, 0.0, 0.0, 0.0, 0.0, 0.0), EMULATOR)
    side.on_mission(T0, PathValue(T0, ((3.0, 0.0, 0.0), (3.0, 3.0, 0.0))), CONSOLE)
    for k in range(1, 40):                                  # 2 s of tracking
        t = T0 + k * NS // 20
        side.on_state(t, PoseSample(t, 0.0, 0.0, 0.0, 0.0, 0.0), EMULATOR)
    gap_end = T0 + 5 * NS                                   # 3 s without a packet
    side.on_state(gap_end, PoseSample(gap_end, 0.5, 0.0, 0.0, 0.0, 0.0), EMULATOR)
    assert side.controller.status.state is MissionState.PAUSED
    side.take_outputs()
    for k in range(1, 12):                                  # packets flow again: zero commands, then a re-plan
        t = gap_end + k * NS // 20
        side.on_state(t, PoseSample(t, 0.5, 0.0, 0.0, 0.0, 0.0), EMULATOR)
    out = side.take_outputs()
    assert side.controller.status.state is MissionState.RUNNING and side.controller.replans == 1
    assert any(topic == topics.PLANNED_PATH for topic, _ in out)
    planned = next(v for topic, v in out if topic == topics.PLANNED_PATH)
    assert planned.points[0][:2] == (0.5, 0.0)              # from where the machine is
    refs = [v for topic, v in out if topic == topics.BASE_REFERENCE]
    assert refs and all(math.hypot(r.x - 0.5, r.y) < 0.05 for r in refs)   # no sprint to catch up


@pytest.mark.parametrize("abort_s", [0.0, 0.5])
def test_a_machine_that_falls_behind_unseen_is_replanned_or_aborted_never_chased(abort_s):
    # Commands lost on the way down while states still come up: the machine stands still, the remote
    # side sees no gap. Past max_tracking_error_m the mission is re-planned from the pose (pause-and-
    # re-plan mode) or aborted; no command ever asks for more than the mission limit.
    from dataclasses import replace
    config = PositionControllerConfig()
    side = PositionControllerSide(replace(config, mission=replace(config.mission, comm_loss_abort_s=abort_s)))
    limit = config.limits.max_speed_m_s
    side.on_state(T0, PoseSample(T0, 0.0, 0.0, 0.0, 0.0, 0.0), EMULATOR)
    side.on_mission(T0, PathValue(T0, ((3.0, 0.0, 0.0), (3.0, 3.0, 0.0))), CONSOLE)
    errors, commands = [], []
    for k in range(1, 200):                                 # 10 s standing at the start
        t = T0 + k * NS // 20
        side.on_state(t, PoseSample(t, 0.0, 0.0, 0.0, 0.0, 0.0), EMULATOR)
        errors.append(side.controller.status.position_error_m)
        commands += [v.v for topic, v in side.take_outputs() if topic == topics.remote(topics.CMD_VEL)]
    assert max(e for e in errors if not math.isnan(e)) <= config.mission.max_tracking_error_m + 0.01
    assert max(commands) <= limit
    if abort_s:
        assert side.controller.status.state is MissionState.ABORTED
        assert "m from its reference" in side.controller.status.message
    else:
        assert side.controller.status.state is MissionState.RUNNING and side.controller.replans >= 2


def test_a_handler_log_line_names_the_stepper():
    lines: list[tuple[int, str]] = []
    loop = VelocityLoop(VelocityLoopConfig(), lambda level, text: lines.append((level, text)))
    loop.on_command(T0, VelocityCommand(T0 - 10 * NS, 0.1, 0.0), EMULATOR)
    assert lines and lines[0][0] == logging.ERROR and "velocity_controller" in lines[0][1] and "stale" in lines[0][1]


def test_every_status_also_goes_to_diagnostics_named_by_its_node():
    side = _remote()
    side.on_mission(T0, PathValue(T0, ((50.0, 0.0, 0.0),)), CONSOLE)          # refused: outside the workspace
    out = side.take_outputs()
    status = [v for topic, v in out if topic == topics.MISSION_STATUS][-1]
    diagnostics = [v for topic, v in out if topic == topics.DIAGNOSTICS][-1]
    assert [(name, level) for name, level, _, _ in diagnostics.entries] == \
        [(f"{names.POSITION_CONTROLLER}: mission", status.entries[0][1])]
    assert diagnostics.entries[0][1] == 1 and diagnostics.entries[0][2:] == status.entries[0][2:]     # WARN


def test_parameter_ranges_come_from_the_checks_themselves():
    from excavator_common.params import accepted_range
    from excavator_sides.machine import PlantConfig
    assert accepted_range(PlantConfig, "base.mass_kg", 10.0) == (0.0, math.inf, True)          # > 0
    assert accepted_range(PlantConfig, "arm.payload_kg", 0.0) == (0.0, math.inf, False)         # >= 0
    assert accepted_range(PlantConfig, "soil.ground_y_m", -1.5) == (-math.inf, math.inf, False)  # any
    from network_emulator.channels import NetemParams
    assert accepted_range(NetemParams, "loss_probability", 0.0) == (0.0, 1.0, False)


def _stamps(plant: PlantSide, until_ns: int) -> list[int]:
    plant.tick(until_ns)
    return [value.stamp_ns for _, value in plant.take_outputs() if hasattr(value, "stamp_ns")]


def test_the_plant_samples_on_its_grid_at_the_phase_it_is_given():
    """Every sample instant is the first one plus whole grid periods (the gcd of the sample
    periods), and the first one carries the phase a real-time node's timer has."""
    plant = PlantSide(PlantConfig())
    assert plant.sample_grid_ns == 10_000_000            # Table 3: pose 50 ms, wheels and joints 10 ms
    now = 7_250_000_123
    first = plant.start(now, phase_ns=1_234_567_891)
    assert first == 8 * NS + 4_567_891                   # the next whole second after the 0.5 s delay, plus the phase
    stamps = _stamps(plant, first + NS)
    assert len(stamps) >= 100 and all((s - first) % plant.sample_grid_ns == 0 for s in stamps)
    unphased = PlantSide(PlantConfig())
    assert unphased.start(now) == 8 * NS                 # the batch runner's start: phase 0
    odd = PlantSide(PlantConfig(plant=PlantSettings(pose_period_s=0.006, wheel_period_s=0.004),
                                arm_plant=ArmPlantSettings(enabled=False)))
    assert odd.sample_grid_ns == 2_000_000
    first = odd.start(0, phase_ns=3_000_001)
    assert first % odd.sample_grid_ns == 1_000_001
    assert all((s - first) % 2_000_000 == 0 for s in _stamps(odd, first + NS))
