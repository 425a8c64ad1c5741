"""Nonlinear model (Eq. 2-29): energy, pendulum period, kinematics round trip."""

import math

import numpy as np
import pytest

from slungload_ros.core.kinematics import load_position, swing_angles
from slungload_ros.core.model import Disturbance, SlungLoadModel, hover_state


def test_energy_conserved_in_free_fall(vehicle):
    # With zero thrust every force is conservative (gravity): T + V is constant.
    m = SlungLoadModel(vehicle)
    x = hover_state([0.0, 0.0, 5.0], 0.4, -0.3)
    x[5:8] = [0.3, -0.2, 0.1]
    x[8:10] = [0.5, -0.7]
    e0 = m.energy(x)
    for _ in range(3000):
        x = m.step(x, [0.0, 0.0, 0.0], 1e-3)
    assert abs(m.energy(x) - e0) < 1e-6 * max(1.0, abs(e0))


def test_energy_conserved_without_gravity(vehicle):
    import dataclasses
    m = SlungLoadModel(dataclasses.replace(vehicle, g=0.0))
    x = hover_state([0.0, 0.0, 0.0], 0.6, 0.5)
    x[8:10] = [1.0, -1.5]
    x[5] = 0.4
    e0 = m.energy(x)
    for _ in range(5000):
        x = m.step(x, [0.0, 0.0, 0.0], 1e-3)
    assert abs(m.energy(x) - e0) < 1e-8


def test_pendulum_period_matches_linear_frequency(vehicle):
    # Hover thrust balances gravity; a small swing oscillates at sqrt(g (mQ+mL) / (mQ l)).
    m = SlungLoadModel(vehicle)
    x = hover_state([0.0, 0.0, 1.0], 0.0, 0.01)
    dt = 1e-3
    phis, ts = [], []
    for k in range(8000):
        x = m.step(x, vehicle.u_eq, dt)
        phis.append(x[4])
        ts.append((k + 1) * dt)
    phis = np.array(phis)
    # Upward zero crossings, linearly interpolated.
    idx = np.nonzero((phis[:-1] < 0) & (phis[1:] >= 0))[0]
    cross = [ts[i] + dt * (-phis[i]) / (phis[i + 1] - phis[i]) for i in idx]
    period = np.mean(np.diff(cross))
    expected = 2 * math.pi / vehicle.pendulum_frequency
    assert period == pytest.approx(expected, rel=2e-3)


def test_swing_kinematics_round_trip_whole_range():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        th = rng.uniform(-1.5, 1.5)
        ph = rng.uniform(-3.1, 3.1)
        pq = rng.uniform(-5, 5, 3)
        pl = load_position(pq, th, ph, 1.12)
        th2, ph2 = swing_angles(pq, pl)
        assert th2 == pytest.approx(th, abs=1e-9)
        assert ph2 == pytest.approx(ph, abs=1e-9)


def test_swing_matches_thesis_inverse_on_working_range():
    # Eq. 2-17, 2-18 (atan / asin) agree with the atan2 form where they are defined.
    for th, ph in [(0.1, -0.2), (-0.3, 0.25), (0.5, 0.5)]:
        pq = np.zeros(3)
        pl = load_position(pq, th, ph, 1.12)
        assert math.atan(-(pl[0]) / pl[2]) == pytest.approx(swing_angles(pq, pl)[1])
        assert math.asin(pl[1] / 1.12) == pytest.approx(swing_angles(pq, pl)[0])


def test_hover_is_an_equilibrium(vehicle):
    m = SlungLoadModel(vehicle)
    assert np.allclose(m.derivatives(hover_state([1, 2, 3]), vehicle.u_eq), 0.0, atol=1e-12)


def test_pivot_offset_moves_the_load(vehicle):
    d = Disturbance(pivot_offset=np.array([0.0, 0.0, -0.02]))
    m = SlungLoadModel(vehicle, d)
    x = hover_state([0.0, 0.0, 1.0])
    assert m.load_position(x)[2] == pytest.approx(1.0 - 0.02 - 1.12)
    # A tilted airframe swings the pivot and so excites the pendulum.
    x[10:12] = [-0.05 / vehicle.roll.C[0], 0.0]
    for _ in range(500):
        x = m.step(x, vehicle.u_eq, 1e-3)
    assert np.all(np.isfinite(x))
