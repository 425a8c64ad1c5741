"""LQI, MPC-I and MPC-du: structure, constraints, warm start, fallback."""

import dataclasses

import numpy as np
import pytest

from slungload_ros.core.commands import Reference
from slungload_ros.core.estimator import StateEstimate
from slungload_ros.core.factory import build_controller
from slungload_ros.core.mpc import MPCDuController
from slungload_ros.core.params import ControllerParams, SolverParams


def _est(xi, u_hat=None):
    return StateEstimate(0.0, np.asarray(xi, float), u_hat, np.zeros(3), np.ones(14))


@pytest.fixture
def cp(params):
    return ControllerParams.from_params(params)


def test_mpc_i_equals_lq_when_unconstrained(vehicle, cp):
    p = dataclasses.replace(cp, kind='mpc_i')
    mpc = build_controller(vehicle, p)
    lqi = build_controller(vehicle, dataclasses.replace(p, kind='lqi'))
    xi = np.zeros(14)
    xi[0:3] = [0.01, -0.02, 1.005]
    ref = Reference(np.array([0.0, 0.0, 1.0]))
    a = mpc.compute(_est(xi), ref)
    b = lqi.compute(_est(xi), ref)
    # Terminal cost = DARE solution, so the unconstrained MPC is the LQ law.
    assert np.allclose(a.u, b.u, atol=1e-4)


def test_mpc_i_respects_bounds(vehicle, cp):
    mpc = build_controller(vehicle, dataclasses.replace(cp, kind='mpc_i'))
    xi = np.zeros(14)
    xi[3:5] = [0.3, -0.3]
    cmd = mpc.compute(_est(xi), Reference(np.array([2.0, 2.0, 0.0])))
    assert np.all(cmd.u >= vehicle.u_min - 1e-6) and np.all(cmd.u <= vehicle.u_max + 1e-6)
    assert not cmd.fallback


def test_mpc_du_soft_keeps_applied_inputs_in_bounds(vehicle, cp):
    mpc = build_controller(vehicle, cp)
    assert isinstance(mpc, MPCDuController)
    mpc.reset(vehicle.u_eq)
    xi = np.zeros(14)
    for _ in range(30):
        cmd = mpc.compute(_est(xi, vehicle.u_eq), Reference(np.array([3.0, -3.0, 0.0])))
        assert np.all(cmd.u >= vehicle.u_min - 1e-5) and np.all(cmd.u <= vehicle.u_max + 1e-5)
    # Eq. 3-18: the applied input integrates du.
    assert np.allclose(mpc.u_app, cmd.u)


def test_mpc_du_first_step_relaxation_can_leave_bounds(vehicle, cp):
    mpc = build_controller(vehicle, dataclasses.replace(cp, du_constraint='first_step'))
    mpc.reset(vehicle.u_eq)
    xi = np.zeros(14)
    xi[3:5] = [0.3, -0.3]
    # u_hat already at the bound: the thesis form only bounds the plan from i = 1.
    u_hat = vehicle.u_eq + np.array([0.0, vehicle.angle_max, 0.0])
    worst = 0.0
    for _ in range(10):
        cmd = mpc.compute(_est(xi, u_hat), Reference(np.array([3.0, 3.0, 0.0])))
        worst = max(worst, np.max(np.abs(cmd.u[1:])))
    assert worst > vehicle.angle_max + 1e-3


def test_mpc_du_soft_slack_only_when_infeasible(vehicle, cp):
    # With a slew bound the hard problem can be infeasible: start far outside the bounds.
    p = dataclasses.replace(cp, du_max=np.array([0.05, 0.005, 0.005]),
                            solver=SolverParams(time_budget_ms=1e3))
    mpc = build_controller(vehicle, p)
    start = vehicle.u_eq + np.array([0.0, 0.2, 0.0])          # 11 deg, outside 5 deg
    mpc.reset(start)
    xi = np.zeros(14)
    cmd = mpc.compute(_est(xi, start), Reference(np.zeros(3)))
    # It moves back as fast as the slew bound allows, and the QP stays solvable.
    assert not cmd.fallback
    assert cmd.phi_ref == pytest.approx(0.2 - 0.005, abs=1e-4)
    # Once a feasible input exists, the slack is zero and bounds hold.
    mpc.reset(vehicle.u_eq)
    cmd = mpc.compute(_est(xi, vehicle.u_eq), Reference(np.array([1.0, 0.0, 0.0])))
    assert np.all(np.abs(cmd.u[1:]) <= vehicle.angle_max + 1e-5)
    assert mpc.qp.x[-3:].max() < 1e-4


def test_mpc_du_requires_estimated_u_hat(vehicle, cp):
    from slungload_ros.core.errors import SlungLoadError
    mpc = build_controller(vehicle, cp)
    with pytest.raises(SlungLoadError, match='u_hat'):
        mpc.compute(_est(np.zeros(14)), Reference())


def test_time_budget_counts_solver_cpu_time_not_a_preemption(vehicle, cp):
    # A solve that is descheduled (here: sleeps) for longer than the budget is late, not
    # slow: the solution is used, and the reported solve time is still the wall time.
    import time
    p = dataclasses.replace(cp, kind='mpc_i', solver=SolverParams(time_budget_ms=8.0))
    mpc = build_controller(vehicle, p)
    inner = mpc.qp.qp
    real_solve = inner.solve

    class Preempted:
        def __getattr__(self, name):
            return getattr(inner, name)

        def solve(self):
            real_solve()
            time.sleep(0.05)
    mpc.qp.qp = Preempted()
    cmd = mpc.compute(_est(np.zeros(14)), Reference(np.array([0.5, 0.0, 0.0])))
    assert not cmd.fallback and mpc.stats.fallbacks == 0 and mpc.stats.overruns == 0
    assert cmd.solve_time_ms >= 50.0 and mpc.qp.last_cpu_ms < 8.0


@pytest.mark.parametrize('kind', ['mpc_i', 'mpc_du'])
def test_a_solve_over_budget_is_used_and_counted_as_an_overrun(vehicle, cp, kind):
    # Its solution exists and is valid: the LQ law would make the command no earlier.
    ref = Reference(np.array([0.5, 0.0, 0.0]))
    u_hat = vehicle.u_eq if kind == 'mpc_du' else None
    on_time = build_controller(vehicle, dataclasses.replace(cp, kind=kind))
    late = build_controller(vehicle, dataclasses.replace(
        cp, kind=kind, solver=SolverParams(time_budget_ms=1e-6)))
    a = on_time.compute(_est(np.zeros(14), u_hat), ref)
    b = late.compute(_est(np.zeros(14), u_hat), ref)
    assert not b.fallback and late.stats.fallbacks == 0 and late.stats.overruns == 1
    assert on_time.stats.overruns == 0
    np.testing.assert_allclose(b.u, a.u, atol=1e-9)


def test_fallback_on_solver_failure(vehicle, cp):
    p = dataclasses.replace(cp, kind='mpc_i', solver=SolverParams(max_iter=1, eps_abs=1e-12))
    mpc = build_controller(vehicle, p)
    xi = np.zeros(14)
    xi[3] = 0.3
    cmd = mpc.compute(_est(xi), Reference(np.array([2.0, 0.0, 0.0])))
    assert cmd.fallback and 'MAX_ITER' in cmd.status
    assert mpc.stats.fallbacks == 1


def test_warm_start_is_used(vehicle, cp):
    # Re-solving the problem just solved: from the previous result it is already optimal.
    iters = {}
    for warm in (True, False):
        p = dataclasses.replace(cp, kind='mpc_i', solver=SolverParams(warm_start=warm))
        mpc = build_controller(vehicle, p)
        xi = np.zeros(14)
        xi[3:5] = [0.3, -0.3]
        g = mpc.F @ np.concatenate([xi, np.zeros(3)])
        mpc.qp.solve(g, mpc.lo, mpc.hi)
        _, ok, _, _, n = mpc.qp.solve(g, mpc.lo, mpc.hi, mpc.qp.x)
        assert ok
        iters[warm] = n
    assert iters[True] <= 1 < iters[False]


def _stacked_qp_vectors(mpc, est, ref):
    """MPC-du's (g, l, u, x_guess) from the stacked expressions (Eq. 3-16 to 3-18 in applied
    offsets), which the controller writes into preallocated vectors instead."""
    veh, N = mpc.vehicle, mpc.N
    n = 3 * N
    inf = 1e20
    x0 = np.concatenate([est.xi - ref.xi_ref(), est.u_hat - veh.u_eq])
    g = mpc.F @ x0
    lo = np.tile(veh.u_min - mpc.u_app, N)
    hi = np.tile(veh.u_max - mpc.u_app, N)
    x = mpc.qp.x
    v = x[:n]
    xg = np.concatenate([v[3:], v[-3:]]) - np.tile(v[:3], N)
    if mpc.slack:
        g = np.concatenate([g, mpc.g_slack])
        ls = [lo, np.full(n, -inf), np.zeros(3)]
        us = [np.full(n, inf), hi, np.full(3, inf)]
        xg = np.concatenate([xg, x[n:]])
    elif mpc.soft:
        ls, us = [lo], [hi]
    else:
        off = np.tile(est.u_hat - mpc.u_app, N - 1)
        ls, us = [lo[3:] - off], [hi[3:] - off]
    if mpc.slew:
        ls.append(mpc.slew_lo)
        us.append(mpc.slew_hi)
    return g, np.concatenate(ls), np.concatenate(us), xg


@pytest.mark.parametrize('constraint,du_max', [('soft', None), ('soft', [0.05, 0.005, 0.005]),
                                               ('first_step', None),
                                               ('first_step', [0.05, 0.005, 0.005])])
def test_mpc_du_qp_vectors_are_the_stacked_ones(vehicle, cp, constraint, du_max):
    p = dataclasses.replace(cp, du_constraint=constraint)
    if du_max is not None:
        p = dataclasses.replace(p, du_max=np.array(du_max))
    mpc = build_controller(vehicle, p)
    mpc.reset(vehicle.u_eq)
    mpc.qp.record = []
    rng = np.random.default_rng(5)
    moved = 0
    for _ in range(25):
        xi = np.zeros(14)
        xi[0:5] = rng.normal(0.0, [0.5, 0.5, 0.2, 0.2, 0.2])
        u_hat = vehicle.u_eq + rng.normal(0.0, [0.2, 0.02, 0.02])
        est, ref = _est(xi, u_hat), Reference(np.array([1.0, -1.0, 1.0]))
        want = _stacked_qp_vectors(mpc, est, ref)
        mpc.compute(est, ref)
        for got, w in zip(mpc.qp.record[-1], want):
            np.testing.assert_array_equal(got, w)
        moved += int(np.any(want[3] != 0.0))
    # The shifted plans are not all zero, so the guess was compared, too.
    assert moved > 20
