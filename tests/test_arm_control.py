"""Arm control results on batch runs of the dig cycle: the paper's CTC vs robust comparison."""

from __future__ import annotations

import numpy as np
import pytest

from excavator_arm_control.computed_torque import CtcGains
from excavator_arm_control.laws import make_law
from excavator_arm_control.robust import RobustGains
from excavator_arm_control.trajectory import (
    ArmReference,
    ArmTrajectoryError,
    JointLimits,
    QuinticTrajectory,
    dig_cycle,
    inverse_kinematics,
)
from excavator_batch.arm_compare import PAPER_RC, arm_overrides, run_case
from excavator_batch.config import DEFAULT_PARAMS, load_stack_config
from excavator_batch.runner import BatchRun
from excavator_common import names
from excavator_plant.arm_model import ArmModel, ArmParams, SoilParams

DIGGING = SoilParams()
FILES = [DEFAULT_PARAMS]


@pytest.fixture(scope="module")
def trajectory():
    return dig_cycle(ArmParams())


@pytest.fixture(scope="module")
def runs():
    cases = {"ctc0": ("ctc", 0.0, {}), "ctc": ("ctc", 500.0, {}), "rc": ("rc", 500.0, PAPER_RC),
             "rc_bl": ("rc", 500.0, {**PAPER_RC, "rc.boundary_layer": 1.0})}
    return {(soil_name, name): run_case(FILES, *case, soil).metrics
            for soil_name, soil in (("free", False), ("digging", True)) for name, case in cases.items()}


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


def _robust_in_matrices(params, gains, q, dq, ref):
    """(25)-(35) written with the model's matrices: the regressor from two payload-free models."""
    model0, model1 = ArmModel(params.with_payload(0.0)), ArmModel(params.with_payload(1.0))
    e, de = q - ref.q, dq - ref.dq
    v, r = ref.dq - gains.p12 * e, de + gains.p12 * e
    a = ref.ddq - gains.p12 * de - gains.mu * r

    def model_side(m):
        return m.mass_matrix(q) @ a + m.coriolis_matrix(q, dq) @ v + m.gravity(q) + m.friction(dq)

    e0 = model_side(model0)
    w = model_side(model1) - e0
    switch = np.sign(r @ w) if gains.boundary_layer == 0.0 else np.clip(r @ w / gains.boundary_layer, -1.0, 1.0)
    theta_0, rho = ((0.0, params.bucket_mass_kg + gains.max_payload_kg) if gains.bound_form == "paper" else
                    (params.bucket_mass_kg + gains.max_payload_kg / 2, gains.max_payload_kg / 2))
    return w * (theta_0 - rho * switch) + e0 - params.bucket_mass_kg * w - gains.kd * de - gains.kp * e


@pytest.mark.parametrize("gains", [RobustGains(), RobustGains(boundary_layer=1.0),
                                   RobustGains(bound_form="centred", boundary_layer=50.0)])
def test_robust_law_equals_its_equations_in_matrix_form(gains):
    params = ArmParams(payload_kg=300.0, boom_friction_nms=100.0, stick_friction_nms=50.0, bucket_friction_nms=20.0)
    law = make_law("rc", params, rc=gains)
    rng = np.random.default_rng(5)
    for _ in range(40):
        q, dq = rng.uniform([-0.6, -2.6, -2.4], [1.2, -0.3, 0.6]), rng.uniform(-1.0, 1.0, 3)
        ref = ArmReference(tuple(q + rng.normal(0.0, 0.01, 3)), tuple(rng.normal(0.0, 0.1, 3)),
                           tuple(rng.normal(0.0, 0.5, 3)))
        expected = _robust_in_matrices(params, gains, q, dq, ArmReference(*map(np.array, (ref.q, ref.dq, ref.ddq))))
        np.testing.assert_allclose(law.torque(tuple(q), tuple(dq), ref), expected, rtol=1e-9, atol=1e-6)


def test_computed_torque_equals_23_in_matrix_form():
    params = ArmParams(boom_friction_nms=100.0)
    model, gains = ArmModel(params), CtcGains()
    law = make_law("ctc", params.with_payload(700.0), ctc=gains)     # the law ignores the payload
    rng = np.random.default_rng(6)
    for _ in range(40):
        q, dq = rng.uniform([-0.6, -2.6, -2.4], [1.2, -0.3, 0.6]), rng.uniform(-1.0, 1.0, 3)
        rq, rdq, rddq = q + rng.normal(0.0, 0.01, 3), rng.normal(0.0, 0.1, 3), rng.normal(0.0, 0.5, 3)
        v_dot = rddq - gains.kv * (dq - rdq) - gains.kp * (q - rq)
        expected = model.mass_matrix(q) @ v_dot + model.coriolis_matrix(q, dq) @ dq + model.gravity(q) + model.friction(dq)
        np.testing.assert_allclose(law.torque(q, dq, ArmReference(tuple(rq), tuple(rdq), tuple(rddq))), expected,
                                   rtol=1e-9, atol=1e-6)


def test_centred_bound_switches_less_than_the_papers():
    paper = run_case(FILES, "rc", 500.0, PAPER_RC, False).metrics
    centred = run_case(FILES, "rc", 500.0, {**PAPER_RC, "rc.bound_form": "centred"}, False).metrics
    assert centred["chatter_nm"][0] < paper["chatter_nm"][0]
    assert centred["o3_mean_m"] <= paper["o3_mean_m"] * 1.05


def _remote(reference_time, network="netem"):
    overrides = arm_overrides("rc", 500.0, {**PAPER_RC, "rc.boundary_layer": 1.0, "reference_time": reference_time},
                              False, placement="remote")
    overrides[names.NETWORK_EMULATOR] = {"uplink.topics": ["joint_states", "arm_status"],
                                         "downlink.topics": ["arm_torque_cmd", "arm_goal"],
                                         "uplink.channel.model": network, "downlink.channel.model": network}
    result = BatchRun(load_stack_config(FILES, overrides), arm_goal="dig", arm_placement="remote").run()
    return result.arm


def test_remote_controller_over_netem_and_reference_at_the_sample_stamp():
    stamp, arrival = _remote("stamp"), _remote("arrival")
    # A 10 +/- 4 ms round trip against a 10 ms period: jitter and 4 % loss leave some periods
    # without a fresh command (and others with two).
    stale = stamp.stale_periods / len(stamp.t)
    print(f"remote RC over netem: {stale:.1%} of periods without a fresh command, O3 mean "
          f"{stamp.metrics['o3_mean_m'] * 1e3:.2f} mm (reference at arrival: {arrival.metrics['o3_mean_m'] * 1e3:.2f} mm)")
    assert 0.04 < stale < 0.5
    ideal = _remote("stamp", "ideal")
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
