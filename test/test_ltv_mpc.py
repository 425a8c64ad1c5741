"""LTV MPC (core/ltv_mpc.py): linearisation along a plan, reduction to MPC-du, fallback."""

import dataclasses
import math

import numpy as np
import pytest

from slungload_ros.core.commands import Reference
from slungload_ros.core.estimator import StateEstimate
from slungload_ros.core.factory import build_controller, build_model
from slungload_ros.core.ltv_mpc import linearise_along
from slungload_ros.core.model import SlungLoadModel, hover_state
from slungload_ros.core.params import ControllerParams, SolverParams
from slungload_ros.core.trajectory_planner import Plan, plan

START = np.array([0.0, 0.0, 1.0])
GOAL = np.array([0.8, 0.6, 1.0])


def _est(stamp, xi, u_hat):
    return StateEstimate(stamp, np.asarray(xi, float), np.asarray(u_hat, float), np.zeros(3),
                         np.ones(17))


@pytest.fixture(scope='module')
def cp(params):
    p = dict(params)
    p['solver.eps_abs'] = 1e-10
    p['solver.max_iter'] = 2000
    return ControllerParams.from_params(p, kind='ltv_mpc')


@pytest.fixture(scope='module')
def aggressive(vehicle, cp):
    return dataclasses.replace(vehicle, angle_max=cp.aggressive_angle_max)


@pytest.fixture(scope='module')
def leg(aggressive, cp):
    out = plan(START, GOAL, aggressive, cp.planner)
    assert out.optimal, out.status
    return out


def _central(fun, z, eps):
    cols = []
    for i in range(z.size):
        dz = np.zeros(z.size)
        dz[i] = eps
        cols.append((fun(z + dz) - fun(z - dz)) / (2.0 * eps))
    return np.array(cols).T


def test_the_linearisation_along_the_plan_matches_finite_differences(vehicle, leg, cp):
    model = SlungLoadModel(vehicle)
    idx = np.linspace(5, leg.t.size - 5, 7).astype(int)
    x, u = leg.x[idx], leg.u[idx]
    # Euler exposes the continuous Jacobians themselves: (A - I) / ts, B / ts.
    A, B, _ = linearise_along(vehicle, x, u, cp.ts, 'euler')
    for j in range(idx.size):
        fd_a = _central(lambda z: model.derivatives(z, u[j]), x[j], 1e-6)
        fd_b = _central(lambda z: model.derivatives(x[j], z), u[j], 1e-6)
        assert np.allclose((A[j] - np.eye(14)) / cp.ts, fd_a, atol=1e-6)
        assert np.allclose(B[j] / cp.ts, fd_b, atol=1e-6)
    # These points are far from hover: the Jacobians differ from those at hover.
    A0, _, _ = linearise_along(vehicle, hover_state(START)[None], vehicle.u_eq[None], cp.ts,
                               'euler')
    assert np.abs(A - A0).max() > 1e-3


def test_the_discrete_model_along_the_plan_matches_the_nonlinear_step(vehicle, leg, cp):
    model = SlungLoadModel(vehicle)
    idx = np.linspace(5, leg.t.size - 5, 5).astype(int)
    A, B, c = linearise_along(vehicle, leg.x, leg.u, cp.ts, 'zoh')

    def step(x, u):
        for _ in range(10):
            x = model.step(x, u, cp.ts / 10)
        return x
    for j in idx:
        fd_a = _central(lambda z: step(z, leg.u[j]), leg.x[j], 1e-6)
        fd_b = _central(lambda z: step(leg.x[j], z), leg.u[j], 1e-6)
        assert np.allclose(A[j], fd_a, atol=1e-6)
        assert np.allclose(B[j], fd_b, atol=1e-6)
    # The plan's samples follow the nonlinear model: the affine terms are tiny.
    assert np.abs(c).max() < 1e-3


def test_without_a_plan_ltv_mpc_is_mpc_du(vehicle, aggressive, cp):
    ltv = build_controller(vehicle, cp)
    du = build_controller(aggressive, dataclasses.replace(cp, kind='mpc_du'),
                          build_model(vehicle, cp))
    rng = np.random.default_rng(5)
    ref = Reference(np.array([0.3, -0.2, 1.0]))
    for k in range(15):
        xi = hover_state([0.0, 0.0, 1.0]) + rng.normal(0.0, 0.05, 14)
        u_hat = vehicle.u_eq + rng.normal(0.0, [0.1, 0.02, 0.02])
        a = ltv.compute(_est(0.01 * k, xi, u_hat), ref)
        b = du.compute(_est(0.01 * k, xi, u_hat), ref)
        assert np.allclose(a.u, b.u, atol=1e-6), k
    assert ltv.stats.fallbacks == du.stats.fallbacks == 0


def test_on_a_plan_at_hover_ltv_mpc_is_mpc_du(vehicle, aggressive, cp):
    ltv = build_controller(vehicle, cp)
    model = build_model(vehicle, cp)
    du = build_controller(aggressive, dataclasses.replace(cp, kind='mpc_du'), model)
    n = 60
    rest = Plan(np.arange(n) * cp.ts, np.tile(hover_state(GOAL), (n, 1)),
                np.tile(vehicle.u_eq, (n, 1)), (n - 1) * cp.ts, True, 'hover', 0.0)
    tables = ltv.prepare(rest)
    # Every table of the plan is MPC-du's condensed QP.
    assert np.allclose(tables.H, du.qp.H[None], atol=1e-6 * np.abs(du.qp.H).max())
    assert np.allclose(tables.F, du.F[None], atol=1e-6 * np.abs(du.F).max())
    assert np.abs(tables.e).max() < 1e-9
    ltv.set_plan(tables, 0.0)
    ref = Reference(GOAL.copy())
    rng = np.random.default_rng(9)
    sim = SlungLoadModel(vehicle)
    x = hover_state(GOAL + [0.05, -0.04, 0.02], 0.05, -0.03)
    for k in range(n + 10):
        u_hat = du.u_app + rng.normal(0.0, [0.05, 0.01, 0.01])
        a = ltv.compute(_est(k * cp.ts, x, u_hat), ref)
        b = du.compute(_est(k * cp.ts, x, u_hat), ref)
        assert np.allclose(a.u, b.u, atol=1e-6), k
        x = sim.step(x, a.u, cp.ts)


def test_on_the_plan_the_command_is_the_planned_input(vehicle, leg, cp):
    ltv = build_controller(vehicle, cp)
    tables = ltv.prepare(leg)
    ltv.set_plan(tables, 2.0)
    ref = Reference(GOAL.copy())
    worst = 0.0
    ltv.reset(vehicle.u_eq)
    for k in range(0, leg.t.size - 1):
        u_prev = tables.u_prev[k]
        ltv.u_app = u_prev.copy()
        cmd = ltv.compute(_est(2.0 + k * cp.ts, leg.x[k], u_prev), ref)
        worst = max(worst, float(np.abs(cmd.u - leg.u[k]).max()))
    # Exactly on the plan, only the plan's affine terms c_j (what its samples miss of the
    # nonlinear model, < 1e-4) move the command off the planned input.
    assert worst < 1e-3
    assert ltv.stats.fallbacks == 0 and ltv.stats.bound_violations == 0


def test_skipped_or_repeated_samples_keep_the_applied_input_on_the_plans(
        vehicle, leg, cp):
    # Estimates that skip, repeat or step back samples: the applied input still follows the
    # plan's input, as closely as when every sample is flown (where the plan's affine terms
    # alone move it, by millinewtons over the leg).
    ref = Reference(GOAL.copy())

    def worst(ks):
        ltv = build_controller(vehicle, cp)
        tables = ltv.prepare(leg)
        ltv.set_plan(tables, 2.0)
        ltv.reset(vehicle.u_eq)
        out = 0.0
        for k in ks:
            cmd = ltv.compute(_est(2.0 + k * cp.ts, leg.x[k], tables.u_prev[k]), ref)
            out = max(out, float(np.abs(cmd.u - leg.u[k]).max()))
        return out

    n = leg.t.size - 1
    ks = list(range(0, 20)) + list(range(20, 60, 3)) + [60, 60, 61, 61, 62, 61, 62, 63] \
        + list(range(64, n))
    every = worst(range(n))
    assert every < 0.1
    assert worst(ks) < every + 2e-3


def test_a_failed_solve_falls_back_to_the_time_varying_lq_law_and_is_counted(
        vehicle, leg, cp):
    weak = dataclasses.replace(cp, solver=SolverParams(eps_abs=1e-12, max_iter=1,
                                                       time_budget_ms=8.0, warm_start=True))
    ltv = build_controller(vehicle, weak)
    tables = ltv.prepare(leg)
    ltv.set_plan(tables, 0.0)
    k = leg.t.size // 3
    xi = leg.x[k] + np.r_[0.1, -0.1, 0.05, np.zeros(11)]
    u_hat = tables.u_prev[k] + np.array([0.2, 0.01, -0.01])
    ltv.u_app = tables.u_prev[k].copy()
    cmd = ltv.compute(_est(k * cp.ts, xi, u_hat), Reference(GOAL.copy()))
    assert cmd.fallback and cmd.status.startswith('fallback:')
    assert ltv.stats.fallbacks == 1
    z0 = np.concatenate([xi - tables.x_ref[k], u_hat - tables.u_prev[k]])
    expect = np.clip(tables.u_prev[k] - tables.K[k] @ z0 + tables.du_ff[k],
                     ltv.vehicle.u_min, ltv.vehicle.u_max)
    assert np.allclose(cmd.u, expect)


def test_ltv_mpc_flies_the_aggressive_bound_not_the_thesis_bound(vehicle, cp):
    ltv = build_controller(vehicle, cp)
    assert ltv.vehicle.angle_max == pytest.approx(math.radians(20.0))
    assert vehicle.angle_max == pytest.approx(math.radians(5.0))
