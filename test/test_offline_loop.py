"""What the offline loop (sim/offline.py) relies on to hand the filter fewer samples."""

import dataclasses

import numpy as np

from slungload_ros.core.estimator import ATTITUDE, MOCAP, DualRateKalman
from slungload_ros.core.linear import discretise, linearise
from slungload_ros.core.params import EstimatorParams


def _filters(vehicle, params, change):
    model = discretise(linearise(vehicle), 0.01)
    est = dataclasses.replace(EstimatorParams.from_params(params), **change)
    return [DualRateKalman(model, est, disturbance_states=True) for _ in range(2)]


def _feed_and_compare(vehicle, params, **change):
    every, newest = _filters(vehicle, params, change)
    rng = np.random.default_rng(2)
    u = vehicle.u_eq.copy()
    for kf in (every, newest):
        kf.add_measurement(MOCAP, 0.0, [0.0, 0.0, 1.0, 0.1, -0.1])
    for k in range(300):
        t = k * 0.01
        samples = [(t - 0.01 + 0.002 * (i + 1), rng.normal(0.0, 0.01, 2)) for i in range(5)]
        pose = [0.001 * k, 0.0, 1.0, 0.1, -0.1] + rng.normal(0.0, 0.001, 5)
        for kf, fed in ((every, samples), (newest, samples[-1:])):
            if k > 0:
                for stamp, att in fed:
                    kf.add_measurement(ATTITUDE, stamp, att)
                if k % 2 == 0:
                    kf.add_measurement(MOCAP, t, pose)
        a, b = every.step(t, u), newest.step(t, u)
        np.testing.assert_array_equal(a.xi, b.xi)
        np.testing.assert_array_equal(a.covariance_diag, b.covariance_diag)
    assert every.stats.attitude_updates == newest.stats.attitude_updates == 299
    assert every.stats.nis_attitude_mean == newest.stats.nis_attitude_mean
    return every


def test_the_filter_uses_only_the_newest_attitude_sample_of_a_step(vehicle, params):
    # The offline loop draws every 500 Hz attitude sample's noise but hands the filter only
    # the newest before each step; that is the same filter only while the older ones would
    # be replaced unread. Should the filter ever use them (an average, a per-sample update),
    # this fails and the loop must hand it every sample again.
    kf = _feed_and_compare(vehicle, params)
    assert np.any(kf.x[:5] != 0.0)


def test_the_same_holds_with_the_steady_state_gain(vehicle, params):
    kf = _feed_and_compare(vehicle, params, gain='steady_state')
    assert kf._steady is not None
