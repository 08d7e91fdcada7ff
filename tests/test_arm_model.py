"""The corrected arm model: model-notes check values, structural properties, energy, Pinocchio."""

from __future__ import annotations

import math

import numpy as np
import pytest

from excavator_common.compiled import COMPILED
from excavator_plant.arm_model import ArmModel, ArmModelError, ArmParams, SoilParams, soil_force, soil_torque
from excavator_plant.arm_plant import ArmPlant

Q = (0.5, -1.2, -0.8)
DQ = (0.3, -0.4, 0.5)
# Joint range used for the property tests [rad]: boom, stick, bucket.
LOW, HIGH = np.array([-0.6, -2.6, -2.4]), np.array([1.2, -0.3, 0.6])


def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(LOW, HIGH, (n, 3)), rng.uniform(-1.0, 1.0, (n, 3))


def test_check_values_of_the_model_notes():
    m = ArmModel(ArmParams())
    np.testing.assert_allclose(m.mass_matrix(Q), [[69713.3549, 9280.06255, 1024.96755],
                                                  [9280.06255, 5670.30597, 1075.38538],
                                                  [1024.96755, 1075.38538, 407.120]], rtol=1e-8)
    np.testing.assert_allclose(np.linalg.eigvalsh(m.mass_matrix(Q)), [184.590, 4555.98, 71050.2], rtol=1e-5)
    np.testing.assert_allclose(m.gravity(Q), [96051.2125, 13935.8055, 1235.73034], rtol=1e-8)  # printed digits
    np.testing.assert_allclose(m.coriolis_matrix(Q, DQ) @ DQ, [-434.294514, -738.320355, -133.194148], rtol=1e-8)


def test_mass_matrix_symmetric_positive_definite_over_the_joint_range():
    m = ArmModel(ArmParams(payload_kg=1114.644))
    for q in np.stack(np.meshgrid(*[np.linspace(lo, hi, 9) for lo, hi in zip(LOW, HIGH)]), -1).reshape(-1, 3):
        d = m.mass_matrix(q)
        assert np.array_equal(d, d.T)
        assert np.linalg.eigvalsh(d).min() > 100.0


def test_d_dot_minus_two_c_is_skew_symmetric():
    m = ArmModel(ArmParams(payload_kg=500.0))
    qs, dqs = _random_states(200, seed=1)
    h = 1e-6
    for q, dq in zip(qs, dqs):
        d_dot = (m.mass_matrix(q + h * dq) - m.mass_matrix(q - h * dq)) / (2 * h)
        n = d_dot - 2 * m.coriolis_matrix(q, dq)
        assert np.abs(n + n.T).max() < 1e-4 * np.abs(d_dot).max() + 1e-6


def test_scalar_terms_agree_with_the_matrix_api():
    params = ArmParams(payload_kg=500.0, boom_friction_nms=100.0, stick_friction_nms=50.0, bucket_friction_nms=20.0)
    m = ArmModel(params)
    qs, dqs = _random_states(50, seed=2)
    for q, dq in zip(qs, dqs):
        _, h = m.terms(q, dq)
        np.testing.assert_allclose(h, m.coriolis_matrix(q, dq) @ dq + m.gravity(q) + m.friction(dq), rtol=1e-12)
        tau = np.array([1e5, 2e4, 3e3])
        np.testing.assert_allclose(m.acceleration(q, dq, tau), np.linalg.solve(m.mass_matrix(q), tau - h), rtol=1e-9)


def test_scalar_inverse_dynamics_agrees_with_the_matrix_api():
    params = ArmParams(payload_kg=500.0, boom_friction_nms=100.0, stick_friction_nms=50.0, bucket_friction_nms=20.0)
    m = ArmModel(params)
    qs, dqs = _random_states(50, seed=3)
    accelerations, velocities = _random_states(50, seed=4)
    for q, dq, a, v in zip(qs, dqs, accelerations, velocities):
        expected = m.mass_matrix(q) @ a + m.coriolis_matrix(q, dq) @ v + m.gravity(q) + m.friction(dq)
        np.testing.assert_allclose(m.inverse_dynamics(q, dq, a, v), expected, rtol=1e-12, atol=1e-9)


def test_energy_is_conserved_without_torque_friction_or_soil():
    plant = ArmPlant(ArmModel(ArmParams(payload_kg=500.0)), SoilParams(enabled=False), step_s=0.001)
    plant.set_state(Q, (0.2, -0.3, 0.4))
    e0 = plant.model.energy(plant.q, plant.dq)
    plant.advance_to(10.0)
    drift = abs(plant.model.energy(plant.q, plant.dq) - e0)
    print(f"energy drift over 10 s of free motion, RK4 1 ms: {drift:.3e} J of {abs(e0):.3e} J")
    assert drift < 1e-6 * abs(e0)


def test_tip_jacobian_matches_finite_differences():
    m = ArmModel(ArmParams())
    h = 1e-7
    fd = np.column_stack([(m.points(np.add(Q, h * e))["O4"] - m.points(np.subtract(Q, h * e))["O4"]) / (2 * h)
                          for e in np.eye(3)])
    np.testing.assert_allclose(m.tip_jacobian(Q), fd, atol=1e-6)


def test_soil_acts_only_below_ground_and_opposes_motion():
    m = ArmModel(ArmParams())
    tip_y = m.points(Q)["O4"][1]
    above = SoilParams(ground_y_m=tip_y - 0.1)
    assert soil_force(m, above, Q, DQ) == (0.0, 0.0)
    below = SoilParams(ground_y_m=tip_y + 0.2)
    fx, fy = soil_force(m, below, Q, DQ)
    v = m.tip_jacobian(Q) @ DQ
    f_t = 1.0e4 * 1.0 * 0.2
    along = np.dot([fx, fy], v) / np.linalg.norm(v)
    assert along < 0.0
    assert math.hypot(fx, fy - 0.3 * f_t) == pytest.approx(f_t, rel=1e-9)
    np.testing.assert_allclose(soil_torque(m, below, Q, DQ), -m.tip_jacobian(Q).T @ [fx, fy])


def test_bad_arm_parameters_are_refused():
    with pytest.raises(ArmModelError, match="boom_mass_kg"):
        ArmParams(boom_mass_kg=-1.0)
    with pytest.raises(ArmModelError, match="payload_kg"):
        ArmParams(payload_kg=float("nan"))
    with pytest.raises(ArmModelError, match="Psi"):
        SoilParams(normal_ratio=2.0)


def _pinocchio_arm(params: ArmParams):
    pin = pytest.importorskip("pinocchio")
    model = pin.Model()
    model.gravity.linear = np.array([0.0, -params.gravity_m_s2, 0.0])
    links = [(params.boom_mass_kg, params.boom_inertia_kgm2, params.boom_com_m, params.boom_com_angle_rad, 0.0),
             (params.stick_mass_kg, params.stick_inertia_kgm2, params.stick_com_m, params.stick_com_angle_rad,
              params.boom_length_m),
             (params.carried_mass_kg, params.bucket_inertia_kgm2, params.bucket_com_m, params.bucket_com_angle_rad,
              params.stick_length_m)]
    parent = 0
    for i, (mass, inertia, r, alpha, offset) in enumerate(links):
        placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 2}")
        com = np.array([r * math.cos(alpha), r * math.sin(alpha), 0.0])
        model.appendBodyToJoint(parent, pin.Inertia(mass, com, np.diag([1.0, 1.0, inertia])), pin.SE3.Identity())
    return pin, model, model.createData()


def test_agrees_with_an_independent_rigid_body_formulation():
    params = ArmParams(payload_kg=500.0)
    pin, model, data = _pinocchio_arm(params)
    ours = ArmModel(params)
    qs, dqs = _random_states(200, seed=3)
    for q, dq in zip(qs, dqs):
        d = pin.crba(model, data, q)
        d = np.triu(d) + np.triu(d, 1).T
        g = pin.computeGeneralizedGravity(model, data, q)
        cdq = pin.rnea(model, data, q, dq, np.zeros(3)) - g
        np.testing.assert_allclose(ours.mass_matrix(q), d, rtol=0, atol=1e-9 * np.abs(d).max())
        np.testing.assert_allclose(ours.gravity(q), g, rtol=0, atol=1e-9 * np.abs(g).max())
        np.testing.assert_allclose(ours.coriolis_matrix(q, dq) @ dq, cdq, rtol=0, atol=1e-9 * np.abs(d).max())


def test_compiled_core_equals_the_python_source():
    from excavator_plant import arm_model
    if not COMPILED:
        pytest.skip("numba not installed: the pure-Python core is the only one")
    k = ArmModel(ArmParams(payload_kg=500.0, boom_friction_nms=10.0)).constants
    s = arm_model.soil_constants(SoilParams(ground_y_m=10.0))
    x, u = (*Q, *DQ), (1e5, 2e4, 3e3)
    # The leaves of the core, compiled and as written ...
    for fn, args in ((arm_model._terms, (k, *Q, *DQ)), (arm_model._tip, (k, *Q))):
        compiled, source = np.hstack(fn(*args)), np.hstack(fn.py_func(*args))
        np.testing.assert_allclose(compiled, source, rtol=1e-13)
    # ... and the whole integration step chain.
    assert arm_model._rk4_steps(k, s, x, u, 0.001, 50) == pytest.approx(
        arm_model._rk4_steps.py_func(k, s, x, u, 0.001, 50), rel=1e-12, abs=1e-12)
