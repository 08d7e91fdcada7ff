"""The base model (paper (1)-(4)) with the model-notes corrections."""

from __future__ import annotations

import math
import random

import pytest

from excavator_plant.base_model import (
    BaseModelError,
    BaseParams,
    BasePlant,
    base_dynamics,
    body_velocity,
    kinetic_energy,
    wheel_rates,
)


def test_inertia_terms_match_model_notes():
    p = BaseParams()
    assert p.half_track_m == pytest.approx(0.175)
    assert p.inertia_a == pytest.approx(0.0143125, rel=1e-12)
    assert p.inertia_b == pytest.approx(-0.0071875, rel=1e-12)


def test_kinematics_round_trip_and_straight_line():
    p = BaseParams()
    w_r, w_l = wheel_rates(0.3, 0.5, p)
    assert body_velocity(w_r, w_l, p) == pytest.approx((0.3, 0.5))
    dx = base_dynamics(0.0, (0, 0, math.pi / 2, 0, 0, 5.0, 5.0), (0, 0), p)
    assert dx[0] == pytest.approx(0.0, abs=1e-15)
    assert dx[1] == pytest.approx(5.0 * p.wheel_radius_m)   # (2): y' = r/2 (wR + wL) sin(th)
    assert dx[2] == 0.0                                     # (3): no turning


def test_skew_coriolis_conserves_energy_while_turning():
    plant = BasePlant(BaseParams(), step_s=0.005)
    plant.set_state((0.0, 0.0, 0.0, 0.0, 0.0, 8.0, -2.0))
    e0 = kinetic_energy(plant.state, plant.params)
    plant.advance_to(20.0)
    assert kinetic_energy(plant.state, plant.params) == pytest.approx(e0, rel=1e-9)


def test_transcribed_coriolis_is_unstable_in_turning():
    """The printed C_c = [[0, K], [K, 0]] has an open-loop eigenvalue of about +0.33 1/s."""
    plant = BasePlant(BaseParams(coriolis_form="transcribed"), step_s=0.005)
    plant.set_state((0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -1.0))
    plant.advance_to(10.0)
    growth = abs(plant.state[5]) / 1.0
    assert growth == pytest.approx(math.exp(0.3333 * 10.0), rel=0.05)


def test_integration_does_not_depend_on_call_pattern():
    a, b = BasePlant(BaseParams()), BasePlant(BaseParams())
    for plant in (a, b):
        plant.apply_torque(0.4, 0.1)
    a.advance_to(1.0)
    for k in range(1, 1001):
        b.advance_to(k * 0.001)
    assert a.state == pytest.approx(b.state, abs=1e-12)


def test_5ms_substep_agrees_with_1ms():
    coarse, fine = BasePlant(BaseParams(), step_s=0.005), BasePlant(BaseParams(), step_s=0.001)
    for k in range(200):
        for plant in (coarse, fine):
            plant.advance_to(k * 0.01)
            plant.apply_torque(0.5 * math.sin(k * 0.1), 0.5 * math.cos(k * 0.07))
    for plant in (coarse, fine):
        plant.advance_to(2.0)
    assert coarse.state == pytest.approx(fine.state, abs=1e-9)


def test_torques_are_saturated_and_non_finite_refused():
    plant = BasePlant(BaseParams(torque_limit_nm=1.5))
    assert plant.apply_torque(10.0, -10.0) == (1.5, -1.5)
    with pytest.raises(BaseModelError, match="non-finite"):
        plant.apply_torque(math.nan, 0.0)
    assert plant.torque == (1.5, -1.5)


@pytest.mark.parametrize("field", ["mass_kg", "wheel_radius_m", "track_width_m"])
def test_bad_parameters_are_refused(field):
    with pytest.raises(BaseModelError, match=field):
        BaseParams(**{field: -1.0})


def test_wheels_brake_when_torque_commands_stop():
    from excavator_plant.base_model import BaseParams, BasePlant, wheel_rates
    from excavator_plant.wheel_actuator import BrakeSettings, WheelActuator
    params = BaseParams()
    actuator = WheelActuator(BrakeSettings(), params.torque_limit_nm)
    plant = BasePlant(params, step_s=0.005)
    w = wheel_rates(0.3, 0.0, params)
    plant.set_state((0.0, 0.0, 0.0, 0.0, 0.0, *w))        # driving straight at 0.3 m/s
    actuator.on_command(0.0, (0.01, 0.01))
    assert actuator.torque(0.05, w) == (0.01, 0.01) and not actuator.braking(0.1)
    t = 0.0
    while t < 2.0:                                        # the loop died at t = 0: nothing arrives
        t += 0.01
        plant.advance_to(t)
        rates = (float(plant.state[5]), float(plant.state[6]))
        plant.apply_torque(*actuator.torque(t, rates))
        if t > 0.11:
            assert actuator.braking(t)
    v, _ = plant.body_velocity
    assert abs(v) < 0.005                                 # stopped within 2 s (about 0.5 s to 1 cm/s)
    with pytest.raises(ValueError, match="gain_nms_rad"):
        BrakeSettings(gain_nms_rad=-1.0)


def test_compiled_core_equals_the_python_source_bit_for_bit():
    from excavator_common.compiled import COMPILED
    from excavator_plant import base_model
    if not COMPILED:
        pytest.skip("numba not installed: the pure-Python core is the only one")
    rng = random.Random(7)
    for form in ("skew", "transcribed"):
        k = base_model.constants(BaseParams(coriolis_form=form, com_offset_m=0.05))
        for _ in range(200):
            x = tuple(rng.uniform(-5.0, 5.0) for _ in range(7))
            u = (rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0))
            h, n = rng.choice([0.005, 0.0013]), rng.randint(1, 4)
            assert base_model._rk4_steps(k, x, u, h, n) == base_model._rk4_steps.py_func(k, x, u, h, n)


def test_resting_base_is_not_integrated_yet_ends_where_integration_would():
    """At rest without torque the state's derivative is exactly zero: skipping those steps changes
    nothing, before, during or after the rest."""
    def run(skip_rest: bool) -> list[tuple[float, ...]]:
        plant = BasePlant(BaseParams(), initial_pose=(0.3, -0.2, 0.4))
        if not skip_rest:
            plant._integrator.at_rest = None
        states = []
        for i in range(1, 400):
            plant.advance_to(i * 0.0037)
            if i == 100:
                plant.apply_torque(0.4, -0.1)
            if i == 200:
                plant.apply_torque(0.0, 0.0)
            states.append(plant.state)
        return states
    assert run(skip_rest=True) == run(skip_rest=False)
