"""Dual-rate Kalman filter (Eq. 3-3 to 3-5)."""

import numpy as np
import pytest

from slungload_ros.core.estimator import ATTITUDE, MOCAP, DualRateKalman
from slungload_ros.core.linear import discretise, linearise
from slungload_ros.core.model import SlungLoadModel, hover_state
from slungload_ros.core.params import EstimatorParams


@pytest.fixture
def setup(vehicle, params):
    model = discretise(linearise(vehicle), 0.01)
    return model, EstimatorParams.from_params(params)


def _run(vehicle, kf, seconds=6.0, u_of_t=None, seed=0, plant_vehicle=None):
    rng = np.random.default_rng(seed)
    plant = SlungLoadModel(plant_vehicle or vehicle)
    x = hover_state([0.2, -0.1, 1.0], 0.15, -0.1)
    u = vehicle.u_eq.copy()
    errs = []
    for k in range(int(seconds * 100)):
        t = k * 0.01
        est = kf.step(t, u)
        errs.append(est.xi - x)
        u = vehicle.u_eq + (u_of_t(t) if u_of_t else 0.0)
        for i in range(10):
            x = plant.step(x, u, 1e-3)
            tp = t + (i + 1) * 1e-3
            if (k * 10 + i + 1) % 20 == 0:
                pl = plant.load_position(x)
                from slungload_ros.core.kinematics import swing_angles
                pq = x[:3] + rng.normal(0, 1e-3, 3)
                th, ph = swing_angles(pq, pl + rng.normal(0, 1e-3, 3))
                kf.add_measurement(MOCAP, tp, [*pq, th, ph])
            if (k * 10 + i + 1) % 2 == 0:
                kf.add_measurement(ATTITUDE, tp, np.array(plant.attitude(x)))
    return np.array(errs), kf.estimate(u)


@pytest.mark.parametrize('gain', ['time_varying', 'steady_state'])
def test_tracks_velocities_and_swing_rates(vehicle, setup, gain):
    model, ep = setup
    import dataclasses
    kf = DualRateKalman(model, dataclasses.replace(ep, gain=gain))
    errs, _ = _run(vehicle, kf, u_of_t=lambda t: np.array([0.0, 0.01 * np.sin(t),
                                                           0.01 * np.cos(t)]))
    tail = errs[300:]
    assert np.max(np.abs(tail[:, 0:3])) < 0.01          # positions [m]
    assert np.max(np.abs(tail[:, 5:8])) < 0.05          # velocities [m/s]
    assert np.max(np.abs(tail[:, 3:5])) < 0.01          # swing [rad]
    assert np.max(np.abs(tail[:, 8:10])) < 0.06         # swing rates [rad/s]


def test_corrects_only_with_new_groups(vehicle, setup):
    model, ep = setup
    kf = DualRateKalman(model, ep)
    kf.add_measurement(MOCAP, 0.0, [0, 0, 1, 0, 0])
    est = kf.step(0.01, vehicle.u_eq)
    assert est.mocap_used and not est.attitude_used
    est = kf.step(0.02, vehicle.u_eq)
    assert not est.mocap_used and not est.attitude_used
    p_before = kf.P.copy()
    kf.add_measurement(ATTITUDE, 0.021, [0.0, 0.0])
    est = kf.step(0.03, vehicle.u_eq)
    assert est.attitude_used and not est.mocap_used
    # An attitude-only update shrinks the attitude-state covariance, not position's (much).
    assert kf.P[10, 10] < p_before[10, 10] + kf.Q[10, 10]
    assert kf.stats.mocap_updates == 1 and kf.stats.attitude_updates == 1


def test_rejects_stale_out_of_order_and_invalid(vehicle, setup):
    model, ep = setup
    kf = DualRateKalman(model, ep)
    assert kf.add_measurement(MOCAP, 1.0, [0, 0, 1, 0, 0])
    kf.step(1.0, vehicle.u_eq)
    assert not kf.add_measurement(MOCAP, 1.0, [0, 0, 1, 0, 0])        # duplicate stamp
    assert not kf.add_measurement(MOCAP, 0.99, [0, 0, 1, 0, 0])       # out of order
    assert not kf.add_measurement(ATTITUDE, 0.5, [0.0, 0.0])          # stale (> max age)
    assert not kf.add_measurement(ATTITUDE, 1.01, [np.nan, 0.0])      # invalid
    assert not kf.add_measurement(ATTITUDE, 1.02, [0.0])              # wrong length
    s = kf.stats
    assert (s.rejected_out_of_order, s.rejected_stale, s.rejected_invalid) == (2, 1, 2)
    # Valid data after bad data is still used.
    assert kf.add_measurement(ATTITUDE, 1.03, [0.0, 0.0])


def test_disturbance_states_estimate_u_hat_not_copy(vehicle, setup):
    # The plant is 10 % heavier: u_hat must converge to the thrust that really hovers the
    # model, i.e. differ from the applied input by the missing weight.
    model, ep = setup
    kf = DualRateKalman(model, ep, disturbance_states=True)
    heavy = vehicle.with_masses(m_q=vehicle.m_q * 1.1)
    applied = np.array([heavy.f_eq, 0.0, 0.0])
    rng = np.random.default_rng(1)
    plant = SlungLoadModel(heavy)
    x = hover_state([0.0, 0.0, 1.0])
    for k in range(3000):
        est = kf.step(k * 0.01, applied)
        for i in range(10):
            x = plant.step(x, applied, 1e-3)
        if k % 2 == 0:
            kf.add_measurement(MOCAP, (k + 1) * 0.01, [*(x[:3] + rng.normal(0, 1e-3, 3)), 0, 0])
        kf.add_measurement(ATTITUDE, (k + 1) * 0.01, [0.0, 0.0])
    # Applied thrust hovers the heavy plant; the model thinks u_eq hovers: d = u_eq - applied.
    assert est.u_hat[0] == pytest.approx(vehicle.f_eq, abs=0.02)
    assert est.disturbance[0] == pytest.approx(vehicle.f_eq - applied[0], abs=0.02)
    assert abs(est.u_hat[0] - applied[0]) > 0.4


def _hover_filter(vehicle, ep, **changes):
    import dataclasses
    model = discretise(linearise(vehicle), 0.01)
    kf = DualRateKalman(model, dataclasses.replace(ep, **changes))
    return kf


def _hover_steps(kf, vehicle, t0, seconds, mocap=True, z=1.0, rng=None):
    """Hover at (0, 0, z): mocap every 2nd step (50 Hz), attitude every step."""
    est = None
    for k in range(int(round(seconds * 100))):
        t = t0 + k * 0.01
        if mocap and k % 2 == 0:
            noise = np.zeros(3) if rng is None else rng.normal(0.0, 1e-3, 3)
            kf.add_measurement(MOCAP, t, [noise[0], noise[1], z + noise[2], 0.0, 0.0])
        kf.add_measurement(ATTITUDE, t, [0.0, 0.0])
        est = kf.step(t, vehicle.u_eq)
    return est


@pytest.mark.parametrize('gain', ['time_varying', 'steady_state'])
def test_health_ages_from_measured_to_lost_and_covariance_grows(vehicle, setup, gain):
    _, ep = setup
    kf = _hover_filter(vehicle, ep, gain=gain)
    est = _hover_steps(kf, vehicle, 0.0, 2.0)
    assert est.health == 'measured' and est.mocap_age_s <= 0.02 + 1e-9
    p_measured = est.covariance_diag[:3].copy()
    # Attitude keeps coming, motion capture stops: predicting, then lost.
    healths, ages = [], []
    for k in range(80):
        t = 2.0 + k * 0.01
        kf.add_measurement(ATTITUDE, t, [0.0, 0.0])
        e = kf.step(t, vehicle.u_eq)
        healths.append(e.health)
        ages.append(e.mocap_age_s)
    assert np.all(np.diff(ages) > 0)
    assert healths[2] == 'measured' and healths[10] == 'predicting'
    assert healths[-1] == 'lost'
    first_lost = healths.index('lost')
    assert ages[first_lost] > ep.max_prediction_s >= ages[first_lost - 1]
    # The position variance grows while it predicts, also with the steady-state gains.
    assert np.all(e.covariance_diag[:3] > 10.0 * p_measured)


def test_gate_rejects_a_replayed_pose_and_counts_it(vehicle, setup):
    _, ep = setup
    kf = _hover_filter(vehicle, ep)
    _hover_steps(kf, vehicle, 0.0, 2.0, rng=np.random.default_rng(3))
    assert kf.stats.rejected_gate == 0
    # An old frame from the floor (z -0.45 m) between genuine ones.
    kf.add_measurement(MOCAP, 2.0, [0.0, 0.0, -0.45, 0.0, 0.0])
    est = kf.step(2.0, vehicle.u_eq)
    assert kf.stats.rejected_gate == 1 and not est.mocap_used
    assert abs(est.xi[2] - 1.0) < 0.01
    est = _hover_steps(kf, vehicle, 2.01, 1.0, rng=np.random.default_rng(4))
    assert kf.stats.rejected_gate == 1 and est.health == 'measured'
    assert abs(est.xi[2] - 1.0) < 0.01


def test_persistent_rejection_is_loss_not_a_jump(vehicle, setup):
    _, ep = setup
    kf = _hover_filter(vehicle, ep)
    _hover_steps(kf, vehicle, 0.0, 2.0)
    # Every pose from now on is 1 m off: never taken as a position, the estimate ages out.
    est = _hover_steps(kf, vehicle, 2.0, ep.max_prediction_s, z=2.0)
    assert est.health == 'lost'
    assert abs(est.xi[2] - 1.0) < 0.05
    assert kf.stats.rejected_gate >= 25 and kf.stats.gate_rejections_in_row >= 25
    # Once lost, the next pose starts the estimate again where motion capture says.
    est = _hover_steps(kf, vehicle, 2.0 + ep.max_prediction_s, 0.5, z=2.0)
    assert kf.stats.reacquisitions == 1
    assert est.health == 'measured' and abs(est.xi[2] - 2.0) < 0.01


def test_gate_off_takes_every_pose(vehicle, setup):
    _, ep = setup
    kf = _hover_filter(vehicle, ep, gate_chi2=0.0)
    _hover_steps(kf, vehicle, 0.0, 2.0)
    kf.add_measurement(MOCAP, 2.0, [0.0, 0.0, -0.45, 0.0, 0.0])
    est = kf.step(2.0, vehicle.u_eq)
    assert est.mocap_used and kf.stats.rejected_gate == 0 and est.xi[2] < 0.9


def test_health_limits_are_checked(params):
    from slungload_ros.core.errors import ParameterError
    bad = dict(params, **{'estimator.measured_age_s': 0.6, 'estimator.max_prediction_s': 0.5})
    with pytest.raises(ParameterError, match='measured_age_s'):
        EstimatorParams.from_params(bad)


def test_a_stall_of_the_filter_itself_is_not_a_lost_motion_capture(vehicle, setup):
    _, ep = setup
    kf = _hover_filter(vehicle, ep)
    _hover_steps(kf, vehicle, 0.0, 2.0)
    # The estimator's process did not run for 0.6 s (longer than max_prediction_s): the
    # first step after it has no correction, but the frames of the stall may be queued.
    kf.add_measurement(ATTITUDE, 2.6, [0.0, 0.0])
    est = kf.step(2.6, vehicle.u_eq)
    assert est.health == 'predicting' and est.mocap_age_s > ep.max_prediction_s
    # Motion capture really gone: lost one max_prediction_s after the resume.
    for k in range(1, 60):
        t = 2.6 + k * 0.01
        kf.add_measurement(ATTITUDE, t, [0.0, 0.0])
        est = kf.step(t, vehicle.u_eq)
        if est.health == 'lost':
            break
    assert est.health == 'lost' and t - 2.6 == pytest.approx(ep.max_prediction_s, abs=0.011)
