"""The active-set solver of bound-constrained QPs (core/box_qp.py) against ProxSuite and KKT."""

import dataclasses

import numpy as np
import pytest

from slungload_ros.core.box_qp import BoxQP, box_rows
from slungload_ros.core.errors import ParameterError
from slungload_ros.core.factory import build_controller
from slungload_ros.core.mpc import CondensedQP
from slungload_ros.core.params import ControllerParams, SolverParams
from slungload_ros.sim.offline import run_closed_loop, step_scenario
from slungload_ros.tools.bench_cmd import record_qps

SOLVER = SolverParams(qp='active_set')
BIG = 1e20


def _random_qp(rng, n):
    a = rng.normal(size=(n, n))
    H = a @ a.T + 0.1 * np.eye(n)
    g = rng.normal(0.0, 5.0, n)
    lo = -rng.uniform(0.1, 1.0, n)
    hi = rng.uniform(0.1, 1.0, n)
    return H, g, lo, hi


def _assert_kkt(H, g, lo, hi, z, tol=1e-8):
    # Feasible, and the gradient H z + g is zero off the bounds, >= 0 at a lower bound and
    # <= 0 at an upper one: the optimum of a convex QP.
    grad = H @ z + g
    scale = 1.0 + np.max(np.abs(grad))
    assert np.all(z >= lo - tol) and np.all(z <= hi + tol)
    at_lo = z <= lo + tol
    at_hi = z >= hi - tol
    free = ~(at_lo | at_hi)
    assert np.all(np.abs(grad[free]) <= tol * scale)
    assert np.all(grad[at_lo] >= -tol * scale)
    assert np.all(grad[at_hi] <= tol * scale)


@pytest.mark.parametrize('n', [5, 30, 120])
def test_random_box_qps_are_solved_to_their_kkt_conditions(n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        H, g, lo, hi = _random_qp(rng, n)
        qp = BoxQP(H, np.eye(n), lo, hi, SOLVER)
        z, ok, status, _, iters = qp.solve(g, lo, hi)
        assert ok and status == 'SOLVED', status
        _assert_kkt(H, g, lo, hi, z)
        # The bounds bind: otherwise this would test only a linear solve.
        assert np.any(np.isclose(z, lo) | np.isclose(z, hi))


def test_it_agrees_with_proxsuite_on_random_qps():
    rng = np.random.default_rng(3)
    n = 40
    for _ in range(10):
        H, g, lo, hi = _random_qp(rng, n)
        box = BoxQP(H, np.eye(n), lo, hi, SOLVER).solve(g, lo, hi)[0]
        prox = CondensedQP(H, np.eye(n), lo, hi, SolverParams(eps_abs=1e-9))
        ref, ok, _, _, _ = prox.solve(g, lo, hi)
        assert ok
        np.testing.assert_allclose(box, ref, rtol=0.0, atol=1e-6)


def test_rows_that_are_not_bounds_are_refused():
    assert box_rows(np.eye(4)[[1, 3]]).tolist() == [1, 3]
    assert box_rows(np.array([[1.0, 1.0]])) is None
    assert box_rows(np.array([[2.0, 0.0]])) is None
    assert box_rows(np.eye(2)[[0, 0]]) is None
    with pytest.raises(ParameterError, match='bounds only'):
        BoxQP(np.eye(2), np.array([[1.0, -1.0]]), np.zeros(1), np.ones(1), SOLVER)


def test_too_few_iterations_is_a_failure_not_an_answer():
    rng = np.random.default_rng(9)
    H, g, lo, hi = _random_qp(rng, 30)
    qp = BoxQP(H, np.eye(30), lo, hi, dataclasses.replace(SOLVER, max_iter=1))
    z, ok, status, _, _ = qp.solve(g, lo, hi)
    assert not ok and status == 'MAX_ITER_REACHED'
    assert not np.any(qp.x)   # never warm-start from a failed solve


@pytest.fixture(scope='module', params=['soft', 'first_step'])
def closed_loop_qps(request, params):
    # The QPs of 3 s of the step (inputs at their bounds over much of the horizon) at N = 60.
    q = dict(params)
    q['controller.du_constraint'] = request.param
    return record_qps(q, 'mpc_du', 60, 3.0)


def test_it_agrees_with_proxsuite_on_the_closed_loop_sequence(closed_loop_qps):
    H, C, seq = closed_loop_qps
    prox = CondensedQP(H, C, np.full(C.shape[0], -BIG), np.full(C.shape[0], BIG),
                       SolverParams())
    box = BoxQP(H, C, None, None, SOLVER)
    rows = box_rows(C)
    active = 0
    for g, l_rows, u_rows, xg in seq:
        l, u = np.full(H.shape[0], -np.inf), np.full(H.shape[0], np.inf)
        l[rows], u[rows] = l_rows, u_rows
        a, ok_a, _, _, _ = prox.solve(g, l_rows, u_rows, xg)
        b, ok_b, _, _, iters = box.solve(g, l_rows, u_rows, xg)
        assert ok_a and ok_b
        # ProxSuite stops at eps_abs = 1e-6 on its residuals; the first input is what flies.
        np.testing.assert_allclose(b[:3], a[:3], rtol=0.0, atol=1e-5)
        _assert_kkt(H, g, l, u, b, tol=1e-7)
        active += int(np.any((b <= l + 1e-9) | (b >= u - 1e-9)))
        assert iters <= 10
    assert active > 20


@pytest.mark.parametrize('constraint', ['soft', 'first_step'])
def test_mpc_du_flies_the_same_with_either_solver(params, vehicle, constraint):
    q = dict(params)
    q['evaluate.step.duration_s'] = 3.0
    q['controller.du_constraint'] = constraint
    traces = {}
    for solver in ('proxsuite', 'active_set'):
        q['solver.qp'] = solver
        traces[solver] = run_closed_loop(q, step_scenario(q, vehicle), 'mpc_du')
    a, b = traces['proxsuite'], traces['active_set']
    assert a.fallbacks == b.fallbacks == 0
    assert np.ptp(a.x[:, 0]) > 0.3
    if constraint == 'soft':
        # Saturated at the start, so the bounds are in play (the first step of 'first_step'
        # may leave them; its planned bounds are checked on the sequence above).
        assert np.any(np.isclose(a.u[:, 1:], vehicle.u_max[1:]) |
                      np.isclose(a.u[:, 1:], vehicle.u_min[1:]))
    np.testing.assert_allclose(b.u, a.u, rtol=0.0, atol=1e-5)
    np.testing.assert_allclose(b.x, a.x, rtol=0.0, atol=1e-6)


def test_mpc_i_runs_on_it_and_a_slew_bound_is_refused(vehicle, params):
    cp = ControllerParams.from_params(params)
    solver = dataclasses.replace(cp.solver, qp='active_set')
    mpc_i = build_controller(vehicle, dataclasses.replace(cp, kind='mpc_i', solver=solver))
    assert isinstance(mpc_i.qp, BoxQP)
    with pytest.raises(ParameterError, match='du_max'):
        build_controller(vehicle, dataclasses.replace(cp, solver=solver,
                                                      du_max=np.array([0.05, 0.0, 0.0])))


def test_an_unknown_solver_is_refused():
    with pytest.raises(ParameterError, match='solver.qp'):
        SolverParams(qp='qpoases')
