"""Arm control results on batch runs of the dig cycle: the paper's CTC vs robust comparison."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from excavator_arm_control.robust import RobustGains
from excavator_arm_control.trajectory import (ArmTrajectoryError, JointLimits, QuinticTrajectory, dig_cycle,
                                              inverse_kinematics)
from excavator_batch.arm_run import ArmScenario, run_arm
from excavator_plant.arm_model import ArmModel, ArmParams, SoilParams
from network_emulator.channels import NetemChannel, NetemParams

FREE, DIGGING = SoilParams(enabled=False), SoilParams()


@pytest.fixture(scope="module")
def trajectory():
    return dig_cycle(ArmParams())


@pytest.fixture(scope="module")
def runs(trajectory):
    cases = {"ctc0": ArmScenario("ctc", 0.0), "ctc": ArmScenario("ctc", 500.0), "rc": ArmScenario("rc", 500.0),
             "rc_bl": ArmScenario("rc", 500.0, robust=RobustGains(boundary_layer=1.0))}
    return {(soil_name, name): run_arm(replace(s, soil=soil), trajectory).metrics
            for soil_name, soil in (("free", FREE), ("digging", DIGGING)) for name, s in cases.items()}


def test_ctc_without_payload_tracks_the_dig_cycle(runs):
    assert runs["free", "ctc0"]["o3_max_m"] < 0.001
    assert runs["digging", "ctc0"]["o3_mean_m"] < 0.01


@pytest.mark.parametrize("setting", ["free", "digging"])
def test_unknown_payload_degrades_ctc_and_rc_recovers(runs, setting):
    ctc0, ctc, rc = runs[setting, "ctc0"], runs[setting, "ctc"], runs[setting, "rc"]
    print(f"{setting}: CTC O3 max {ctc['o3_max_m'] * 1e3:.1f} mm (paper ~56 mm for its trajectory), "
          f"mean {ctc['o3_mean_m'] * 1e3:.1f} mm; RC mean {rc['o3_mean_m'] * 1e3:.2f} mm")
    assert ctc["o3_mean_m"] > 2.0 * ctc0["o3_mean_m"]
    assert 0.02 < ctc["o3_max_m"] < 0.1
    assert rc["o3_mean_m"] < 0.5 * ctc["o3_mean_m"]
    assert rc["o4_mean_m"] < ctc["o4_mean_m"]
    assert rc["torque_peak_nm"][0] > ctc["torque_peak_nm"][0]      # "control inputs much larger"


def test_boundary_layer_removes_most_of_the_chattering(runs):
    pure, layer = runs["free", "rc"]["chatter_nm"], runs["free", "rc_bl"]["chatter_nm"]
    assert all(b < a / 5 for a, b in zip(pure, layer))
    assert runs["free", "rc_bl"]["o3_mean_m"] < runs["free", "ctc"]["o3_mean_m"]


def test_centred_bound_switches_less_than_the_papers(trajectory):
    paper = run_arm(ArmScenario("rc", 500.0, soil=FREE), trajectory).metrics
    centred = run_arm(ArmScenario("rc", 500.0, soil=FREE, robust=RobustGains(bound_form="centred")), trajectory).metrics
    assert centred["chatter_nm"][0] < paper["chatter_nm"][0]
    assert centred["o3_mean_m"] <= paper["o3_mean_m"] * 1.05


def test_remote_controller_over_netem_and_reference_at_the_sample_stamp(trajectory):
    def run(reference_time):
        return run_arm(ArmScenario("rc", 500.0, soil=FREE, placement="remote", reference_time=reference_time,
                                   robust=RobustGains(boundary_layer=1.0)), trajectory,
                       uplink=NetemChannel(NetemParams(delay_s=0.005, jitter_s=0.002, loss_probability=0.02, seed=1)),
                       downlink=NetemChannel(NetemParams(delay_s=0.005, jitter_s=0.002, loss_probability=0.02, seed=2)))
    stamp, arrival = run("stamp"), run("arrival")
    # A 10 +/- 4 ms round trip against a 10 ms period: jitter and 4 % loss leave some periods
    # without a fresh command (and others with two).
    stale = stamp.stale_periods / len(stamp.t)
    print(f"remote RC over netem: {stale:.1%} of periods without a fresh command, O3 mean "
          f"{stamp.metrics['o3_mean_m'] * 1e3:.2f} mm (reference at arrival: {arrival.metrics['o3_mean_m'] * 1e3:.2f} mm)")
    assert 0.04 < stale < 0.5
    ideal = run_arm(ArmScenario("rc", 500.0, soil=FREE, placement="remote"), trajectory)
    assert ideal.stale_periods == 0
    assert stamp.metrics["o3_mean_m"] < 0.01
    assert stamp.metrics["o3_mean_m"] < arrival.metrics["o3_mean_m"]


def test_quintic_segments_are_smooth_and_rest_to_rest(trajectory):
    dt = 1e-4
    ts = np.arange(0.0, trajectory.duration_s, dt)
    samples = [trajectory.sample(t) for t in ts]
    q = np.array([s.q for s in samples])
    dq = np.array([s.dq for s in samples])
    ddq = np.array([s.ddq for s in samples])
    np.testing.assert_allclose(np.diff(q, axis=0) / dt, (dq[1:] + dq[:-1]) / 2, atol=1e-5)
    np.testing.assert_allclose(np.diff(dq, axis=0) / dt, (ddq[1:] + ddq[:-1]) / 2, atol=1e-3)
    for t, _ in trajectory.knots:
        s = trajectory.sample(t)
        assert np.allclose(s.dq, 0.0) and np.allclose(s.ddq, 0.0)


def test_dig_cycle_cuts_through_the_soil(trajectory):
    model = ArmModel(ArmParams())
    depth = [DIGGING.ground_y_m - model.points(trajectory.sample(t).q)["O4"][1]
             for t in np.arange(0.0, trajectory.duration_s, 0.05)]
    assert 0.3 <= max(depth) <= 0.45
    assert sum(d > 0 for d in depth) * 0.05 > 3.0      # several seconds in the ground


def test_inverse_kinematics_round_trip():
    params = ArmParams()
    q = inverse_kinematics(params, 6.0, -1.0, -1.5)
    tip = ArmModel(params).points(q)["O4"]
    np.testing.assert_allclose(tip, [6.0, -1.0], atol=1e-12)
    assert sum(q) == pytest.approx(-1.5)
    with pytest.raises(ArmTrajectoryError, match="out of reach"):
        inverse_kinematics(params, 20.0, 0.0, 0.0)


@pytest.mark.parametrize("knots, message", [
    ([(0.0, (0.5, -1.2, -0.8))], "at least two key poses"),
    ([(0.0, (0.5, -1.2, -0.8)), (1.0, (2.0, -1.2, -0.8))], "boom_joint = 2.000 rad is outside its limits"),
    ([(0.0, (0.5, -1.2, -0.8)), (1.0, (0.5, float("nan"), -0.8))], "stick_joint = nan is not finite"),
    ([(0.0, (0.5, -1.2, -0.8)), (0.0, (0.6, -1.2, -0.8))], "is not after"),
    ([(0.0, (0.5, -1.2, -0.8)), (1.0, (0.6, -1.2))], "expected 3 joint positions"),
])
def test_bad_goals_are_refused(knots, message):
    with pytest.raises(ArmTrajectoryError, match=message):
        QuinticTrajectory(knots, JointLimits())
