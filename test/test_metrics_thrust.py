"""Metrics definitions and the thrust map (Eq. 4-1)."""

import os

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.metrics import cable_angle, percentiles, step_metrics, windup_overshoot
from slungload_ros.core.thrust_map import ThrustMap, fit_thrust_table

from conftest import ROOT, SHARED_REFERENCE


def test_step_metrics_of_a_known_second_order_response():
    # y = 1 - exp(-z w t)(cos(wd t) + z/sqrt(1-z^2) sin(wd t)): overshoot exp(-pi z/sqrt(1-z^2)).
    z, w = 0.5, 2.0
    t = np.linspace(0, 20, 20001)
    wd = w * np.sqrt(1 - z * z)
    y = 1 - np.exp(-z * w * t) * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t))
    m = step_metrics(t, y, 0.0, 1.0)
    assert m.overshoot_pct == pytest.approx(100 * np.exp(-np.pi * z / np.sqrt(1 - z * z)),
                                            rel=1e-3)
    assert m.steady_state_error < 1e-6
    # 2 % settling of this system is close to 4 / (z w) = 4 s.
    assert 3.0 < m.settling_time_s < 4.5
    assert 0.4 < m.rise_time_s < 1.0


def test_never_settling_is_nan():
    t = np.linspace(0, 10, 101)
    m = step_metrics(t, 0.5 * np.ones_like(t), 0.0, 1.0)
    assert np.isnan(m.settling_time_s) and np.isnan(m.rise_time_s)


def test_cable_angle_windup_percentiles():
    assert cable_angle(0.0, 0.0) == 0.0
    assert np.rad2deg(cable_angle(np.deg2rad(3), np.deg2rad(4))) == pytest.approx(5.0, abs=0.01)
    t = np.arange(10.0)
    e = np.array([0, 0.1, 0.2, 0.2, 0, -0.05, -0.1, 0, 0, 0])
    assert windup_overshoot(t, e, 4.0, +1) == pytest.approx(0.1)
    assert percentiles([1, 2, 3])['max'] == 3
    assert percentiles([]) == {'p50': None, 'p99': None, 'max': None}
    assert percentiles([1.0, 2.0], (99.9,)) == {'p99.9': pytest.approx(1.999), 'max': 2.0}
    assert isinstance(cable_angle(0.1, 0.2), float)
    assert cable_angle(0.1, 0.2) == pytest.approx(float(cable_angle(np.array(0.1), 0.2)))


def test_thesis_map_round_trip_and_bounds():
    m = ThrustMap()
    for f in np.linspace(0.5, 7.9, 50):
        assert m.from_normalised(m.to_normalised(f)) == pytest.approx(f, abs=1e-9)
    assert m.to_units(4.0) == pytest.approx(-71.2 * 16 + 1751 * 4 - 497.5)
    assert m.to_normalised(100.0) <= 1.0 and m.to_normalised(-5.0) >= 0.0


def test_non_monotone_map_rejected():
    with pytest.raises(ParameterError, match='not increasing'):
        ThrustMap(coefficients=(-500.0, 1751.0, 0.0))


@pytest.mark.parametrize('path', [
    os.path.join(ROOT, 'slungload_ros', 'data', 'thrust_table_B1.csv'),
    os.path.join(SHARED_REFERENCE, 'thrust_table_B1.csv'),
])
def test_refit_is_close_to_eq_4_1(path):
    if not os.path.exists(path):
        pytest.skip(f'{path} not present on this machine')
    coeffs, rms, n = fit_thrust_table(path)
    assert n == 58
    # Near hover (4-5 N, where the thesis says the map fits well) the refit and Eq. 4-1 agree
    # to a few percent of the 0..9600 scale.
    for f in (4.0, 4.5, 5.0):
        assert abs(np.polyval(coeffs, f) - np.polyval([-71.2, 1751, -497.5], f)) < 150
    assert rms < 400
