"""Hybrid plant of the simulated world: ground contact, taut/slack cable, transitions."""

import math
import os

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.kinematics import swing_angles
from slungload_ros.core.model import Disturbance, SlungLoadModel
from slungload_ros.core.params import VehicleParams, load_param_files
from slungload_ros.sim.plant import HybridPlant, PlantConfig

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS = VehicleParams.from_params(load_param_files([os.path.join(REPO, 'config',
                                                                  'vehicle.yaml')]))
DT = 1e-3
CFG = PlantConfig()


def _events(plant, u, seconds, dt=DT):
    """Step with a constant input; return the first step index of each contact change."""
    first = {}
    for k in range(int(round(seconds / dt))):
        plant.step(u, dt)
        s = plant.snapshot()
        if 'quad_off' not in first and not s.quad_on_ground:
            first['quad_off'] = (k, s)
        if 'taut' not in first and s.cable_taut:
            first['taut'] = (k, s)
        if 'load_off' not in first and not s.load_on_ground and s.load_pos[2] > CFG.load_rest_z:
            first['load_off'] = (k, s)
    return first


def test_resting_on_the_ground_stays_put():
    plant = HybridPlant(PARAMS)
    plant.reset_resting((0.3, -0.2))
    before = plant.snapshot()
    for u, on in (([0.0, 0.0, 0.0], True), ([0.9 * PARAMS.m_q * PARAMS.g, 0.05, -0.05], True),
                  ([PARAMS.f_max, 0.0, 0.0], False)):
        for _ in range(1000):
            plant.step(u, DT, motors_on=on)
        s = plant.snapshot()
        np.testing.assert_array_equal(s.quad_pos, before.quad_pos)
        np.testing.assert_array_equal(s.load_pos, before.load_pos)
        assert not s.quad_vel.any() and not s.load_vel.any()
        assert s.quad_on_ground and s.load_on_ground and not s.cable_taut
    assert before.quad_pos[2] == pytest.approx(CFG.ground_z_m + CFG.quad_rest_height_m)
    assert before.load_pos[2] == pytest.approx(CFG.ground_z_m + CFG.load_rest_height_m)
    assert plant.stats().quad_liftoffs == 0


def test_thrust_above_weight_lifts_quad_then_cable_taut_then_load():
    plant = HybridPlant(PARAMS)
    plant.reset_resting((0.0, 0.0))
    f = 1.1 * PARAMS.f_eq
    ev = _events(plant, [f, 0.0, 0.0], 2.5)
    assert set(ev) == {'quad_off', 'taut', 'load_off'}
    k_q, s_q = ev['quad_off']
    k_t, s_t = ev['taut']
    k_l, s_l = ev['load_off']
    assert k_q < k_t <= k_l
    assert s_q.load_on_ground and not s_q.cable_taut
    # Taut when the quadrotor is one cable length above the resting load (1 kHz resolution).
    assert s_t.quad_pos[2] == pytest.approx(CFG.load_rest_z + PARAMS.l, abs=3e-3)
    assert s_t.cable_distance_m == pytest.approx(PARAMS.l)
    assert s_t.theta_l == pytest.approx(0.0, abs=1e-9)
    assert s_t.phi_l == pytest.approx(0.0, abs=1e-9)
    # Before the jerk the quadrotor alone accelerates at (f - m_Q g) / m_Q ...
    a_alone = (f - PARAMS.m_q * PARAMS.g) / PARAMS.m_q
    t_taut = math.sqrt(2.0 * (PARAMS.l - CFG.quad_rest_height_m) / a_alone)
    assert k_t * DT == pytest.approx(t_taut, abs=5e-3)
    # ... and after it both climb together at (f - m_T g) / m_T with a positive tension.
    s = plant.snapshot()
    assert s.cable_taut and not s.load_on_ground
    assert s.tension_n == pytest.approx(PARAMS.m_l * f / (PARAMS.m_q + PARAMS.m_l), rel=1e-6)
    assert s.load_vel[2] == pytest.approx(s.quad_vel[2], abs=1e-9)
    st = plant.stats()
    assert (st.quad_liftoffs, st.slack_to_taut, st.load_liftoffs) == (1, 1, 1)


def test_thrust_below_total_weight_cannot_keep_the_load_up():
    plant = HybridPlant(PARAMS)
    f = 0.5 * (PARAMS.m_q * PARAMS.g + PARAMS.f_eq)
    top = -math.inf
    for _ in range(8000):
        plant.step([f, 0.0, 0.0], DT)
        top = max(top, plant.snapshot().quad_pos[2])
    # The quadrotor flies, jerks the load up, both decelerate and the load lands again: the
    # jerk and the landing are inelastic, so the climb never exceeds what the jerk gave.
    st = plant.stats()
    assert st.quad_liftoffs == 1 and st.slack_to_taut >= 1 and st.load_touchdowns >= 1
    a_alone = (f - PARAMS.m_q * PARAMS.g) / PARAMS.m_q
    v_jerk = math.sqrt(2.0 * a_alone * (PARAMS.l - CFG.quad_rest_height_m))
    v_after = PARAMS.m_q / (PARAMS.m_q + PARAMS.m_l) * v_jerk
    decel = (PARAMS.f_eq - f) / (PARAMS.m_q + PARAMS.m_l)
    assert top == pytest.approx(CFG.load_rest_z + PARAMS.l + v_after ** 2 / (2 * decel),
                                abs=0.01)


def test_taut_free_flight_matches_core_model_exactly():
    dist = Disturbance(force_quad=np.array([0.05, -0.02, 0.0]),
                       force_load=np.array([0.0, 0.01, -0.03]),
                       attitude_bias=np.array([0.01, -0.02]),
                       pivot_offset=np.array([0.01, 0.0, -0.03]))
    plant = HybridPlant(PARAMS, dist)
    plant.reset_airborne((0.2, -0.1, 1.0), math.pi / 10, -math.pi / 10)
    model = SlungLoadModel(PARAMS, dist)
    x = plant.taut_state
    rng = np.random.default_rng(3)
    for k in range(2000):
        if k % 10 == 0:
            u = [PARAMS.f_eq * rng.uniform(0.9, 1.1), *rng.uniform(-0.08, 0.08, 2)]
        plant.step(u, DT)
        x = model.step(x, u, DT)
        assert plant.cable_taut
        np.testing.assert_array_equal(plant.taut_state, x)
    np.testing.assert_array_equal(plant.snapshot().load_pos, model.load_position(x))


@pytest.mark.parametrize('offset', [(0.0, 0.0, 0.0), (0.02, -0.01, -0.05)])
def test_momentum_conserved_across_the_cable_jerk(offset):
    plant = HybridPlant(PARAMS, Disturbance(pivot_offset=np.array(offset)))
    p_q = np.array([0.0, 0.0, 1.0])
    piv = p_q + np.array(offset)  # level attitude: the offset is not rotated
    direction = np.array([0.3, -0.2, -1.0]) / np.linalg.norm([0.3, -0.2, -1.0])
    p_l = piv + (PARAMS.l - 2e-4) * direction
    v_q = np.array([0.1, 0.4, 0.6])
    v_l = np.array([-0.2, 0.1, -0.8])
    plant.set_slack_state(p_q, v_q, p_l, v_l)
    f = PARAMS.f_eq
    external = np.array([0.0, 0.0, f - (PARAMS.m_q + PARAMS.m_l) * PARAMS.g])
    for _ in range(5):
        before = plant.momentum()
        e_before = _kinetic(plant)
        plant.step([f, 0.0, 0.0], DT)
        if plant.cable_taut:
            break
    assert plant.cable_taut and plant.stats().slack_to_taut == 1
    np.testing.assert_allclose(plant.momentum() - before, external * DT, atol=1e-12)
    # Inelastic: the separating velocity along the cable is gone, kinetic energy is lost.
    s = plant.snapshot()
    p_q1, v_q1, p_l1, v_l1 = plant.cartesian()
    n = (p_l1 - p_q1 - np.array(offset)) / PARAMS.l
    assert np.linalg.norm(p_l1 - p_q1 - np.array(offset)) == pytest.approx(PARAMS.l)
    assert abs(np.dot(v_l1 - v_q1, n)) < 1e-3  # the pivot also moves with the attitude rate
    assert _kinetic(plant) < e_before
    assert s.tension_n > 0.0


def _kinetic(plant):
    _, v_q, _, v_l = plant.cartesian()
    return 0.5 * PARAMS.m_q * v_q @ v_q + 0.5 * PARAMS.m_l * v_l @ v_l


def test_negative_tension_makes_the_cable_slack_and_the_load_falls_freely():
    dist = Disturbance()
    plant = HybridPlant(PARAMS, dist)
    plant.reset_airborne((0.0, 0.0, 2.0))
    plant.step([PARAMS.f_eq, 0.0, 0.0], DT)
    assert plant.cable_taut
    dist.force_quad = np.array([0.0, 0.0, -10.0])  # pushes the quadrotor down faster than g
    plant.step([0.0, 0.0, 0.0], DT)
    assert not plant.cable_taut and plant.stats().taut_to_slack == 1
    _, _, p_l0, v_l0 = plant.cartesian()
    plant.step([0.0, 0.0, 0.0], DT)
    _, _, p_l1, v_l1 = plant.cartesian()
    np.testing.assert_allclose(v_l1 - v_l0, [0.0, 0.0, -PARAMS.g * DT], atol=1e-12)


def test_touchdown_has_no_bounce_and_no_sinking():
    plant = HybridPlant(PARAMS)
    plant.reset_airborne((0.0, 0.0, 1.5))
    for _ in range(2000):
        plant.step([PARAMS.f_max, 0.0, 0.0], DT, motors_on=False)  # killed: falls
        s = plant.snapshot()
        assert s.quad_pos[2] >= CFG.quad_rest_z and s.load_pos[2] >= CFG.load_rest_z
    assert s.quad_on_ground and s.load_on_ground and not s.cable_taut
    assert s.quad_pos[2] == CFG.quad_rest_z and not s.quad_vel.any()
    st = plant.stats()
    assert st.quad_touchdowns == 1 and st.load_touchdowns == 1 and st.quad_liftoffs == 0


def test_slack_swing_angles_follow_the_kinematics():
    plant = HybridPlant(PARAMS)
    p_q = np.array([0.0, 0.0, 1.0])
    p_l = np.array([0.2, 0.3, 0.5])
    plant.set_slack_state(p_q, [0.0, 0.0, 0.0], p_l, [0.0, 0.0, 0.0])
    s = plant.snapshot()
    assert (s.theta_l, s.phi_l) == pytest.approx(swing_angles(p_q, p_l))
    assert s.cable_distance_m == pytest.approx(np.linalg.norm(p_l - p_q))
    assert s.tension_n == 0.0 and not s.cable_taut


def test_no_nan_over_20_s_of_random_thrust():
    plant = HybridPlant(PARAMS, Disturbance(pivot_offset=np.array([0.0, 0.0, -0.03])))
    rng = np.random.default_rng(20)
    l = PARAMS.l
    for k in range(20000):
        if k % 200 == 0:
            u = [rng.uniform(0.85, 1.3) * PARAMS.f_eq, *rng.uniform(-0.1, 0.1, 2)]
            on = rng.random() > 0.1  # sometimes killed for 0.2 s
        plant.step(u, DT, motors_on=on)
        if k % 10 == 0:
            s = plant.snapshot()
            values = np.concatenate([s.quad_pos, s.quad_vel, s.load_pos, s.load_vel,
                                     [s.theta_l, s.phi_l, s.dtheta_l, s.dphi_l, s.roll,
                                      s.pitch, s.tension_n]])
            assert np.all(np.isfinite(values)), k
            assert s.quad_pos[2] >= CFG.quad_rest_z and s.load_pos[2] >= CFG.load_rest_z
            assert s.cable_distance_m <= l + 5e-3
    st = plant.stats()
    assert st.slack_to_taut > 0 and st.taut_to_slack > 0 and st.quad_touchdowns > 0


def test_config_validation_names_the_key():
    with pytest.raises(ParameterError, match='sim.quad_rest_height_m'):
        PlantConfig(quad_rest_height_m=0.0)
    with pytest.raises(ParameterError, match='sim.load_rest_height_m'):
        PlantConfig(load_rest_height_m=0.1)
    with pytest.raises(ParameterError, match='sim.start_position_m'):
        HybridPlant(PARAMS).reset_airborne((0.0, 0.0, 0.3))  # load would be in the floor
