"""Trajectory planner (core/trajectory_planner.py) and the CasADi model it plans on."""

import dataclasses
import math

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.metrics import cable_angle
from slungload_ros.core.model import SlungLoadModel, hover_state
from slungload_ros.core.model_casadi import (dynamics_function, load_values,
                                             parametric_rk4_function, rk4_function)
from slungload_ros.core.trajectory_planner import (PlannerParams, PlanningError,
                                                   TrajectoryPlanner, bound_params, plan)

START = np.array([0.0, 0.0, 1.0])
GOAL = np.array([0.8, 0.6, 1.0])


@pytest.fixture(scope='module')
def aggressive(vehicle):
    return dataclasses.replace(vehicle, angle_max=math.radians(20.0))


@pytest.fixture(scope='module')
def pp(params):
    return PlannerParams.from_params(params)


@pytest.fixture(scope='module')
def leg(aggressive, pp):
    return plan(START, GOAL, aggressive, pp)


def test_the_casadi_model_is_the_python_model(vehicle):
    f = dynamics_function(vehicle)
    model = SlungLoadModel(vehicle)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.normal(0.0, 0.4, 14)
        u = vehicle.u_eq + rng.normal(0.0, 0.3, 3)
        assert np.allclose(np.array(f(x, u)).ravel(), model.derivatives(x, u),
                           atol=1e-12, rtol=1e-12)


def test_the_plan_is_optimal_and_sampled_at_the_control_period(leg, pp):
    assert leg.optimal, leg.status
    assert leg.status == 'Solve_Succeeded'
    assert np.allclose(np.diff(leg.t), pp.ts)
    assert leg.t[-1] >= leg.duration_s > leg.t[-2]
    assert leg.x.shape == (leg.t.size, 14) and leg.u.shape == (leg.t.size, 3)
    assert leg.min_time_s == pytest.approx(leg.duration_s)


def test_the_sampled_plan_keeps_every_bound(leg, aggressive, pp):
    k = pp.bound_margin
    assert np.all(np.abs(leg.u[:, 1:]) <= k * aggressive.angle_max + 1e-9)
    band = pp.thrust_band * aggressive.f_eq
    assert np.all(leg.u[:, 0] >= max(aggressive.f_min, aggressive.f_eq - band) - 1e-9)
    assert np.all(leg.u[:, 0] <= min(aggressive.f_max, aggressive.f_eq + band) + 1e-9)
    # Every 10 ms sample, not only the shooting nodes, keeps the swing bound (the limit less
    # the tracking room).
    swing = pp.swing_max_rad - pp.swing_margin_rad
    assert pp.swing_margin_rad > 0.0
    assert np.all(cable_angle(leg.x[:, 3], leg.x[:, 4]) <= swing)
    assert np.all(leg.x[:, 0:3] >= np.asarray(pp.geofence_min_m))
    assert np.all(leg.x[:, 0:3] <= np.asarray(pp.geofence_max_m))
    # The altitude band (a shape of the plan, not a safety bound) holds at the nodes and
    # halfway through each interval; in between it may bulge by a fraction of a millimetre.
    assert np.all(np.abs(leg.x[:, 2] - 1.0) <= pp.altitude_band_m + 1e-3)
    # The swing bound is what limits this leg: the plan uses it.
    assert cable_angle(leg.x[:, 3], leg.x[:, 4]).max() > 0.95 * swing


def test_the_plan_reaches_rest_at_the_goal(leg, aggressive):
    assert np.array_equal(leg.x[-1], hover_state(GOAL))
    assert np.allclose(leg.u[-1], aggressive.u_eq)
    # The plan's own samples approach rest continuously ...
    assert np.abs(leg.x[-2] - leg.x[-1]).max() < 1e-2
    # ... and its inputs, held at 1 kHz on the nonlinear model, bring the load to rest there.
    model = SlungLoadModel(aggressive)
    x = leg.x[0].copy()
    for u in leg.u[:-1]:
        for _ in range(10):
            x = model.step(x, u, leg.ts / 10)
    assert np.linalg.norm(x[0:3] - GOAL) < 0.02
    assert math.degrees(cable_angle(x[3], x[4])) < 0.5
    assert np.abs(x[5:10]).max() < 0.05


def test_a_given_duration_comes_after_the_minimum_time(leg, aggressive, pp):
    longer = plan(START, GOAL, aggressive,
                  dataclasses.replace(pp, duration_s=leg.duration_s + 1.0))
    assert longer.optimal
    assert longer.duration_s == pytest.approx(leg.duration_s + 1.0)
    assert longer.min_time_s == pytest.approx(leg.duration_s, rel=1e-3)
    # Shorter than possible: minimum time comes first.
    short = plan(START, GOAL, aggressive, dataclasses.replace(pp, duration_s=0.5))
    assert short.duration_s == pytest.approx(leg.duration_s, rel=1e-3)


def test_tighter_tilt_bounds_take_longer(leg, vehicle, pp):
    thesis = plan(START, GOAL, vehicle, pp)
    assert thesis.optimal
    assert thesis.duration_s > leg.duration_s
    assert np.all(np.abs(thesis.u[:, 1:]) <= pp.bound_margin * vehicle.angle_max + 1e-9)


def test_the_limit_drops_every_margin_and_is_never_slower_than_a_plan(leg, aggressive, pp):
    b = bound_params(pp)
    assert (b.bound_margin, b.swing_margin_rad, b.rate_weight) == (1.0, 0.0, 0.0)
    limit = plan(START, GOAL, aggressive, b)
    assert limit.optimal, limit.status
    # Fewer constraints and time alone as the cost: the limit is below the plan's time, and
    # uses what the plan leaves (the whole tilt bound, or the whole swing limit).
    assert limit.min_time_s < leg.min_time_s
    tilt = np.abs(limit.u[:, 1:]).max()
    swing = cable_angle(limit.x[:, 3], limit.x[:, 4]).max()
    assert tilt <= aggressive.angle_max + 1e-9
    assert tilt > pp.bound_margin * aggressive.angle_max or swing > pp.swing_max_rad - \
        pp.swing_margin_rad
    assert swing <= pp.swing_max_rad
    # Thrust within the vehicle's bounds, not the plan's band.
    assert np.all(limit.u[:, 0] >= aggressive.f_min - 1e-9)
    assert np.all(limit.u[:, 0] <= aggressive.f_max + 1e-9)
    assert np.array_equal(limit.x[-1], hover_state(GOAL))


def test_a_planner_out_of_time_falls_back_to_minimum_jerk(aggressive, pp):
    planner = TrajectoryPlanner(aggressive, pp.intervals)
    fast = dataclasses.replace(pp, time_limit_s=0.01, max_iter=2)
    out = planner.plan(START, GOAL, fast)
    assert not out.optimal
    assert out.status.startswith('fallback:')
    assert out.min_time_s is None
    assert out.duration_s == pytest.approx(pp.shaping.duration(np.linalg.norm(GOAL - START)))
    assert np.allclose(out.x[0, 0:3], START) and np.array_equal(out.x[-1], hover_state(GOAL))


def test_a_goal_outside_the_geofence_is_refused(aggressive, pp):
    with pytest.raises(PlanningError, match='outside the geofence'):
        plan(START, [3.0, 0.0, 1.0], aggressive, pp)


def test_the_parametric_integrator_is_the_constant_one(vehicle):
    heavy = dataclasses.replace(vehicle, m_l=0.15, l=0.8)
    F, Fq = rk4_function(heavy, 2), parametric_rk4_function(vehicle, 2)
    rng = np.random.default_rng(5)
    for _ in range(10):
        x = rng.normal(0.0, 0.3, 14)
        u = heavy.u_eq + rng.normal(0.0, 0.2, 3)
        assert np.allclose(np.array(Fq(x, u, 0.02, load_values(heavy))).ravel(),
                           np.array(F(x, u, 0.02)).ravel(), atol=1e-12, rtol=1e-12)


def test_one_planner_plans_for_another_load_as_one_built_for_it(aggressive, pp):
    # An identified load (0.15 kg on 0.8 m where the files say 0.045 kg on 1.12 m) needs no
    # new Ipopt build: the masses and the cable length are parameters of the NLP.
    heavy = dataclasses.replace(aggressive, m_l=0.15, l=0.8)
    nominal = TrajectoryPlanner(aggressive, pp.intervals)
    own = TrajectoryPlanner(heavy, pp.intervals).plan(START, GOAL, pp)
    other = nominal.plan(START, GOAL, pp, heavy)
    assert other.optimal and own.optimal
    assert other.duration_s == pytest.approx(own.duration_s, rel=1e-6)
    assert np.allclose(other.x, own.x, atol=1e-6) and np.allclose(other.u, own.u, atol=1e-6)
    # It is a plan for the heavy load, not the nominal one: the pendulum is another.
    assert abs(other.duration_s - nominal.plan(START, GOAL, pp).duration_s) > 1e-3
    assert np.allclose(other.u[-1], heavy.u_eq)
    # Anything but the load is another vehicle, for which the planner was not built.
    with pytest.raises(ParameterError, match='another vehicle'):
        nominal.plan(START, GOAL, pp, dataclasses.replace(aggressive, angle_max=0.1))
