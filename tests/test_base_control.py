"""Velocity PI loop (14)-(19), backstepping (20)-(22) and the waypoint trajectory."""

from __future__ import annotations

import math

import numpy as np
import pytest

from excavator_base_control.backstepping import BacksteppingGains, backstepping_command, wrap_angle
from excavator_base_control.supervisor import CommandSupervisor, SupervisorState
from excavator_base_control.trajectory import (
    CircleTrajectory,
    FigureEightTrajectory,
    MotionLimits,
    TrajectoryError,
    WaypointTrajectory,
)
from excavator_base_control.velocity_pi import VelocityGains, VelocityPI
from excavator_plant.base_model import BaseParams, BasePlant

PERIOD = 0.01


def _step_response(v_ref: float, w_ref: float, seconds: float = 3.0):
    p = BaseParams()
    plant, pi = BasePlant(p), VelocityPI(VelocityGains(), p.torque_limit_nm)
    t, v, w = [], [], []
    for k in range(int(seconds / PERIOD)):
        plant.advance_to(k * PERIOD)
        vk, wk = plant.body_velocity
        t.append(k * PERIOD), v.append(vk), w.append(wk)
        plant.apply_torque(*pi.update(v_ref, w_ref, vk, wk, PERIOD))
    return np.array(t), np.array(v), np.array(w)


def _settling_time(t, y, target, band=0.02):
    outside = np.nonzero(np.abs(y - target) > band * abs(target))[0]
    return t[outside[-1] + 1]


def test_velocity_step_settles_as_model_notes_say():
    t, v, w = _step_response(0.3, 0.5)
    assert _settling_time(t, v, 0.3) == pytest.approx(0.41, abs=0.04)
    assert _settling_time(t, w, 0.5) == pytest.approx(0.80, abs=0.06)
    assert v.max() / 0.3 - 1 == pytest.approx(0.20, abs=0.05)
    assert w.max() / 0.5 - 1 == pytest.approx(0.20, abs=0.05)


def test_pi_does_not_wind_up_against_the_torque_limit():
    pi = VelocityPI(VelocityGains(), torque_limit_nm=0.1)
    for _ in range(500):
        tau = pi.update(1.0, 0.0, 0.0, 0.0, PERIOD)
        assert max(map(abs, tau)) <= 0.1
    # The integral stops where the output saturates instead of growing for 5 s.
    assert pi.integral_v < 0.1


def _track(trajectory, seconds: float):
    """Closed loop at the paper's rates: backstepping every 0.05 s, PI every 10 ms."""
    p = BaseParams()
    r0 = trajectory.sample(0.0)
    start = (r0.x - 0.3 * math.sin(r0.theta), r0.y + 0.3 * math.cos(r0.theta), r0.theta + math.radians(20))
    plant, pi = BasePlant(p, initial_pose=start), VelocityPI(VelocityGains(), p.torque_limit_nm)
    setpoint, errors = (0.0, 0.0), []
    for k in range(int(seconds / PERIOD)):
        t = k * PERIOD
        plant.advance_to(t)
        if k % 5 == 0:
            ref = trajectory.sample(t)
            setpoint = backstepping_command(plant.pose, ref, BacksteppingGains())
            errors.append(math.hypot(ref.x - plant.pose[0], ref.y - plant.pose[1]))
        plant.apply_torque(*pi.update(*setpoint, *plant.body_velocity, PERIOD))
    return errors


@pytest.mark.parametrize("trajectory", [CircleTrajectory(radius_m=1.0, speed_m_s=0.2),
                                        FigureEightTrajectory(amplitude_m=1.5, period_s=60.0)],
                         ids=["circle", "figure-eight"])
def test_backstepping_converges_from_offset(trajectory):
    errors = _track(trajectory, 60.0)
    assert errors[0] == pytest.approx(0.3, abs=1e-9)
    assert errors[-1] < 0.01
    assert max(errors[-40:]) < 0.01


def test_backstepping_has_no_correction_on_the_reference():
    ref = CircleTrajectory().sample(3.0)
    u1, u2 = backstepping_command((ref.x, ref.y, ref.theta), ref, BacksteppingGains())
    assert (u1, u2) == pytest.approx((ref.v, ref.omega))


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)


def test_waypoint_trajectory_is_feasible_and_within_limits():
    limits = MotionLimits(max_speed_m_s=0.3, max_turn_rate_rad_s=0.8, max_accel_m_s2=0.3)
    traj = WaypointTrajectory((0.0, 0.0, 0.0), [(2, 0), (3, 1), (3, 3), (1, 3)], limits)
    dt = 0.01
    samples = [traj.sample(k * dt) for k in range(int(traj.duration_s / dt) + 2)]
    v = np.array([s.v for s in samples])
    w = np.array([s.omega for s in samples])
    assert v.max() <= 0.3 + 1e-9 and np.abs(w).max() <= 0.8 + 1e-6
    assert samples[0].v == 0.0 and samples[-1].v == 0.0
    assert np.abs(np.diff(v) / dt).max() <= 0.3 * 1.05
    # Nonholonomic consistency: the reference moves along its own heading at speed v.
    x = np.array([s.x for s in samples])
    y = np.array([s.y for s in samples])
    th = np.array([s.theta for s in samples])
    vx, vy = np.diff(x) / dt, np.diff(y) / dt
    mid_th = (th[1:] + th[:-1]) / 2
    lateral = -np.sin(mid_th) * vx + np.cos(mid_th) * vy
    assert np.abs(lateral).max() < 0.01
    assert (samples[-1].x, samples[-1].y) == pytest.approx((1.0, 3.0), abs=1e-9)


def test_waypoint_trajectory_leaves_along_current_heading():
    traj = WaypointTrajectory((0.0, 0.0, math.pi / 2), [(1.0, 2.0)], MotionLimits())
    assert traj.sample(0.0).theta == pytest.approx(math.pi / 2)


def test_waypoints_that_go_nowhere_are_refused():
    with pytest.raises(TrajectoryError, match="do not lead anywhere"):
        WaypointTrajectory((1.0, 1.0, 0.0), [(1.0, 1.0)], MotionLimits())


def test_supervisor_watchdog_and_latched_estop():
    sup = CommandSupervisor(timeout_s=0.5, resume_policy="automatic")
    assert sup.state(0.0) is SupervisorState.WAITING and sup.setpoint(0.0) == (0.0, 0.0)
    sup.on_command(1.0, 0.2, 0.1)
    assert sup.setpoint(1.4) == (0.2, 0.1)
    assert sup.state(1.51) is SupervisorState.COMM_LOST and sup.setpoint(1.51) == (0.0, 0.0)
    sup.on_command(2.0, 0.2, 0.1)
    assert sup.state(2.0) is SupervisorState.RUNNING       # automatic resume
    sup.engage(2.0)
    sup.on_command(2.1, 0.3, 0.0)
    assert sup.state(2.1) is SupervisorState.ESTOP and sup.setpoint(2.1) == (0.0, 0.0)
    assert not sup.release(2.5)                            # within the hold after the engage: ignored
    assert sup.state(2.5) is SupervisorState.ESTOP
    sup.on_command(3.05, 0.3, 0.0)
    assert sup.release(3.1)                                # a deliberate, later release
    assert sup.setpoint(3.2) == (0.3, 0.0)


def test_after_a_communication_loss_the_operator_must_re_enable():
    sup = CommandSupervisor(timeout_s=0.5)                 # the default policy: operator
    sup.on_command(1.0, 0.2, 0.1)
    assert sup.state(1.2) is SupervisorState.RUNNING
    assert sup.state(1.6) is SupervisorState.COMM_LOST
    for t in (2.0, 2.05, 2.1):                             # commands are back ...
        sup.on_command(t, 0.2, 0.1)
    assert sup.state(2.1) is SupervisorState.AWAITING_ENABLE and sup.setpoint(2.1) == (0.0, 0.0)
    sup.release(2.12)                                      # ... the operator releases
    assert sup.state(2.15) is SupervisorState.RUNNING and sup.setpoint(2.15) == (0.2, 0.1)
    sup.release(2.9)                                       # a release during an outage is no re-enable
    assert sup.state(3.0) is SupervisorState.COMM_LOST
    sup.on_command(3.1, 0.1, 0.0)
    assert sup.state(3.1) is SupervisorState.AWAITING_ENABLE
    with pytest.raises(ValueError, match="resume_policy"):
        CommandSupervisor(resume_policy="sometimes")


def test_an_unauthorised_sender_stops_the_base_and_blocks_release():
    sup = CommandSupervisor(timeout_s=0.5)
    sup.on_command(1.0, 0.2, 0.1)
    sup.on_authority(("bag_player",))
    sup.on_command(1.1, 0.5, 0.5)                          # refused
    assert not sup.release(1.1)                            # refused too
    assert sup.state(1.1) is SupervisorState.UNAUTHORIZED and sup.setpoint(1.1) == (0.0, 0.0)
    sup.on_authority(())
    sup.on_command(1.2, 0.3, 0.0)
    assert sup.state(1.2) is SupervisorState.AWAITING_ENABLE
    assert sup.release(1.22)
    assert sup.setpoint(1.25) == (0.3, 0.0)


def test_the_remote_side_aborts_or_pauses_a_mission_when_the_machine_stops():
    from excavator_base_control.position_controller import MissionSettings, MissionState, PositionController
    for settings, state, after in ((MissionSettings(), "awaiting_enable", MissionState.ABORTED),
                                   (MissionSettings(), "estop", MissionState.ABORTED),
                                   (MissionSettings(), "unauthorized", MissionState.ABORTED),
                                   (MissionSettings(), "comm_lost", MissionState.ABORTED),
                                   (MissionSettings(comm_loss_abort_s=0.0), "comm_lost", MissionState.PAUSED),
                                   (MissionSettings(), "running", MissionState.RUNNING)):
        controller = PositionController(BacksteppingGains(), MotionLimits(), settings)
        controller.pose = (0.0, 0.0, 0.0)
        controller.start_waypoint_mission(0.0, [(2.0, 0.0)])
        controller.on_machine_state(1.0, state)
        assert controller.status.state is after, state
        if after is MissionState.ABORTED:
            assert state in controller.status.message
