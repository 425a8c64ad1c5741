"""Linear MPC with integral action (MPC-I, Eq. 3-15) and in du form (MPC-du, Eq. 3-16 to 3-18).

Both are condensed: the predicted states are eliminated, ``X = Phi x0 + Gamma U``, so the QP
has only the 3N inputs (plus 3 slacks for soft MPC-du) and a Hessian that never changes. The
ProxSuite dense solver is built once; each step updates only the linear term and the bounds
and warm-starts from the previous solution shifted by one step. The terminal cost is the DARE
solution of the same augmented model (Sec. 3-7), so the unconstrained MPC equals the LQ law,
and that saturated LQ law is the fallback when a solve fails (a solve over its time budget
is counted as an overrun and still used).
"""

import time
from typing import Optional

import numpy as np
import proxsuite
from scipy.linalg import block_diag

from .augmented import dlqr, du_model, integral_model
from .box_qp import BoxQP
from .commands import Command, ControllerStats, Reference
from .errors import SlungLoadError
from .estimator import StateEstimate
from .linear import LinearModel
from .lqi import IntegralState
from .params import ControllerParams, VehicleParams

__all__ = ['CondensedQP', 'MPCIController', 'MPCDuController', 'condense', 'make_qp']

_INF = 1e20
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED


def condense(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, P: np.ndarray,
             N: int):
    """Dense prediction matrices and cost: returns (Phi, Gamma, H, F) with ``g = F x0``.

    Cost ``sum_{i<N} x_i' Q x_i + u_i' R u_i + x_N' P x_N`` equals ``1/2 U' H U + x0' F' U``
    plus a constant.
    """
    n, m = B.shape
    Phi = np.zeros((N * n, n))
    Gamma = np.zeros((N * n, N * m))
    Ak = np.eye(n)
    powers = [Ak]
    for i in range(N):
        Ak = A @ Ak
        powers.append(Ak)
        Phi[i * n:(i + 1) * n] = Ak
    for i in range(N):
        for j in range(i + 1):
            Gamma[i * n:(i + 1) * n, j * m:(j + 1) * m] = powers[i - j] @ B
    Qbar = block_diag(*([Q] * (N - 1) + [P]))
    Rbar = block_diag(*([R] * N))
    H = 2.0 * (Gamma.T @ Qbar @ Gamma + Rbar)
    H = 0.5 * (H + H.T)
    F = 2.0 * Gamma.T @ Qbar @ Phi
    return Phi, Gamma, H, F


def shift(v: np.ndarray, m: int = 3) -> np.ndarray:
    """Shift a per-step stacked vector one step ahead, repeating the last block."""
    return np.concatenate([v[m:], v[-m:]])


class CondensedQP:
    """A ProxSuite dense QP ``min 1/2 z'Hz + g'z  s.t.  l <= C z <= u``, built once.

    Every step updates only g, l and u and warm-starts from the previous solution shifted by
    one step (primal) and the previous duals, reusing the previous factorisation. Bounds on z
    are written as identity rows of C rather than ProxSuite's box constraints: in ProxSuite
    0.8.0 a ``WARM_START`` solve with ``box_constraints=True`` rejects box duals in the guess,
    then returns NaN and corrupts the heap.
    """

    def __init__(self, H: np.ndarray, C: np.ndarray, l: np.ndarray, u: np.ndarray, solver):
        n = H.shape[0]
        self.n = n
        self.n_in = C.shape[0]
        self.qp = proxsuite.proxqp.dense.QP(n, 0, self.n_in, False)
        s = self.qp.settings
        s.eps_abs = solver.eps_abs
        s.eps_rel = 0.0
        s.max_iter = solver.max_iter
        s.verbose = False
        # ProxSuite 0.8's infeasibility test (default tolerance 1e-4) reports PRIMAL_INFEASIBLE
        # on some feasible, badly scaled problems (the soft MPC-du with slack). Our QPs are
        # feasible by construction, so the test is made strict; a QP that still cannot be
        # solved ends at max_iter and falls back like any other failure.
        s.eps_primal_inf = 1e-12
        s.eps_dual_inf = 1e-12
        # WARM_START_WITH_PREVIOUS_RESULT keeps the previous KKT factorisation as well as the
        # iterate; the primal iterate is replaced by the shifted plan before each solve.
        # (Plain WARM_START refactorises every time and, with box constraints, corrupts the
        # heap in 0.8.0; measured with `slungload bench solver`.)
        s.initial_guess = (proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                           if solver.warm_start
                           else proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS)
        self.warm = solver.warm_start
        self.qp.init(H, np.zeros(n), None, None, C, l, u)
        # Solve once right after init: a warm-started solve after update() and before any
        # first solve can crash ProxSuite 0.8.
        self.qp.solve()
        self.x = np.zeros(n)
        self.last_cpu_ms = 0.0
        self.H, self.C = H, C
        #: Set to a list to keep every (g, l, u, x_guess) solved (for benchmarks).
        self.record = None

    def solve(self, g, l, u, x_guess=None):
        """Update g, l, u and solve; returns (x, ok, status, ms, iterations)."""
        if self.record is not None:
            # Copies: the controllers pass the same buffers every step.
            self.record.append((g.copy(), l.copy(), u.copy(),
                                None if x_guess is None else x_guess.copy()))
        t0 = time.perf_counter()
        c0 = time.thread_time()
        self.qp.update(g=g, l=l, u=u)
        if self.warm and x_guess is not None:
            # The duals stay those of the previous solve: measured, shifting them as well
            # costs iterations rather than saving them.
            self.qp.results.x[:] = x_guess
        self.qp.solve()
        ms = (time.perf_counter() - t0) * 1e3
        #: CPU time of the last solve [ms] (the time budget's measure; ``ms`` is wall time).
        self.last_cpu_ms = (time.thread_time() - c0) * 1e3
        r = self.qp.results
        status = r.info.status
        # One copy of the solution: each read of r.x converts it anew.
        x = np.array(r.x)
        ok = status == _SOLVED and bool(np.isfinite(x).all())
        if ok:
            self.x = x.copy()
        else:
            # Never warm-start from a failed solve.
            self.x = np.zeros(self.n)
            self.qp.results.x[:] = 0.0
            self.qp.results.z[:] = 0.0
        return x, ok, str(status).split('.')[-1], ms, int(r.info.iter)


def make_qp(H: np.ndarray, C: np.ndarray, l: np.ndarray, u: np.ndarray, solver):
    """The QP of ``solver.qp``: :class:`CondensedQP` (ProxSuite) or
    :class:`~slungload_ros.core.box_qp.BoxQP` (bounds only), with the same interface.

    Raises:
        ParameterError: 'active_set' for a QP with rows that are not bounds.
    """
    if solver.qp == 'active_set':
        return BoxQP(H, C, l, u, solver)
    return CondensedQP(H, C, l, u, solver)


class _MPCBase:
    kind = ''

    def __init__(self, vehicle: VehicleParams, params: ControllerParams):
        self.vehicle = vehicle
        self.params = params
        self.N = params.horizon
        self.stats = ControllerStats()
        # The vehicle is frozen; its bounds are properties that build new arrays per read.
        self._u_eq, self._u_min, self._u_max = vehicle.u_eq, vehicle.u_min, vehicle.u_max
        self._u_lo_tol, self._u_hi_tol = self._u_min - 1e-6, self._u_max + 1e-6

    def _condense(self, A: np.ndarray, B: np.ndarray, q_extra: np.ndarray):
        """Fallback gain and condensed cost of an augmented model, weights blockdiag(Q, q_extra).

        Sets ``self.K``, the infinite-horizon LQ gain on (A, B) with weights blockdiag(Q,
        q_extra) and R (the law a failed solve falls back to), and condenses the horizon with
        the Riccati solution P as terminal cost (Eq. 3-15 and 3-16).

        Args:
            A: Augmented state matrix (integral or du model).
            B: Augmented input matrix.
            q_extra: Weights of the augmented states (Qi or Qu).

        Returns:
            (H, F) of :func:`condense`.
        """
        Q = block_diag(self.params.Q, q_extra)
        self.K, P = dlqr(A, B, Q, self.params.R)
        _, _, H, F = condense(A, B, Q, self.params.R, P, self.N)
        return H, F

    def _finish(self, u_abs, ok, status, ms, iters, fallback_u, est, ref, reason=None):
        self.stats.steps += 1
        self.stats.solve_times_ms.append(ms)
        self.stats.iterations.append(iters)
        fallback = False
        # A solve over the budget is counted, not replaced: by the time it is known to be
        # slow its solution exists and is valid, and the saturated LQ law would make the
        # command no earlier, only worse. It is checked on CPU time, so that a process the OS
        # preempts is not counted (a paused VM still is: its guest clock runs on). Only a
        # failed solve falls back (ms, the wall time, is what is reported).
        if ok and self.qp.last_cpu_ms > self.params.solver.time_budget_ms:
            self.stats.overruns += 1
        if not ok:
            reason = reason or status
            self.stats.count_fallback(reason)
            u_abs = fallback_u()
            fallback = True
            status = f'fallback:{reason}'
        if (u_abs < self._u_lo_tol).any() or (u_abs > self._u_hi_tol).any():
            self.stats.bound_violations += 1
        return Command(float(u_abs[0]), float(u_abs[1]), float(u_abs[2]), ref.yaw, est.stamp,
                       ms, iters, fallback, status)


class MPCIController(_MPCBase):
    """MPC with integral action (Eq. 3-15): box-constrained u on the integral model.

    Args:
        vehicle: Limits and u_eq.
        model: Discrete linear model.
        params: Weights, horizon, feedback kind and solver settings.
    """

    kind = 'mpc_i'

    def __init__(self, vehicle: VehicleParams, model: LinearModel, params: ControllerParams):
        super().__init__(vehicle, params)
        H, self.F = self._condense(*integral_model(model), params.Qi)
        self.lo = np.tile(vehicle.u_min - vehicle.u_eq, self.N)
        self.hi = np.tile(vehicle.u_max - vehicle.u_eq, self.N)
        self.qp = make_qp(H, np.eye(3 * self.N), self.lo, self.hi, params.solver)
        self.integral = IntegralState()

    def reset(self, u_applied: Optional[np.ndarray] = None) -> None:
        self.integral.reset()

    def compute(self, est: StateEstimate, ref: Reference) -> Command:
        """Command for the current estimate and set point."""
        x0 = self.integral.augmented(est.xi, ref, self.params.feedback, self.K)
        U, ok, status, ms, iters = self.qp.solve(self.F @ x0, self.lo, self.hi,
                                                 shift(self.qp.x))
        u_eq = self.vehicle.u_eq

        def fallback():
            return np.clip(-self.K @ x0 + u_eq, self.vehicle.u_min, self.vehicle.u_max)
        return self._finish(U[0:3] + u_eq, ok, status, ms, iters, fallback, est, ref)


class MPCDuController(_MPCBase):
    """MPC in du form (Eq. 3-16 to 3-18) on the state [xi - xi_ref; u_hat - u_eq].

    ``u_hat`` is the estimator's input-disturbance estimate; the applied input integrates du
    outside the model, ``u_app,k = u_app,k-1 + du_k`` (Eq. 3-18).

    The cost is the thesis's (weights on the augmented state and on du), but the QP is written
    in the planned *applied* inputs relative to the last one, ``v_i = u_i - u_app,k-1 =
    sum_{j<=i} du_j``, so that ``du = D v`` with D the block difference matrix. Bounds on the
    applied inputs then become plain bounds on v, which ProxSuite solves several times faster
    than the cumulative-sum rows of the du variables (same optimum, see the tests).

    Constraint handling (``params.du_constraint``):
        'first_step': the thesis's relaxation: bounds on ``u_hat + sum du`` for i = 1..N-1 only,
            so the first applied step may leave the bounds.
        'soft': bounds on the *applied* inputs for i = 0..N-1. Without a slew bound (du_max) a
            feasible input always exists, so the bounds are imposed exactly and hold at every
            step. With a slew bound the bounds are softened by one slack per input channel under
            an exact penalty ``rho * s + s^2``: the QP is always feasible, and for rho above the
            constraint multipliers the slack is zero whenever a feasible input exists, so
            bounds are violated only where no input could meet them.
    """

    kind = 'mpc_du'

    def __init__(self, vehicle: VehicleParams, model: LinearModel, params: ControllerParams):
        super().__init__(vehicle, params)
        H, F = self._condense(*du_model(model), params.Qu)
        N = self.N
        n = 3 * N
        D = np.eye(n) - np.eye(n, k=-3)
        self.D = D
        H = D.T @ H @ D
        H = 0.5 * (H + H.T)
        self.F = D.T @ F
        self.soft = params.du_constraint == 'soft'
        self.slew = bool(np.any(params.du_max > 0))
        self.slack = self.soft and self.slew
        rows = []
        if self.slack:
            # z = [v (3N); s (3)]: lo - u_prev <= v + s, v - s <= hi - u_prev, s >= 0.
            E = np.kron(np.ones((N, 1)), np.eye(3))
            rows += [np.hstack([np.eye(n), E]), np.hstack([np.eye(n), -E]),
                     np.hstack([np.zeros((3, n)), np.eye(3)])]
            H = block_diag(H, 2.0 * np.eye(3))
            self.g_slack = np.full(3, params.slack_weight)
            nz = n + 3
        elif self.soft:
            rows.append(np.eye(n))
            nz = n
        else:
            # The thesis: bounds on u_hat + sum du from the second step on.
            rows.append(np.eye(n)[3:])
            nz = n
        if self.slew:
            rows.append(np.hstack([D, np.zeros((n, nz - n))]))
            lim = np.where(params.du_max > 0, params.du_max, _INF)
            self.slew_lo, self.slew_hi = np.tile(-lim, N), np.tile(lim, N)
        C = np.vstack(rows)
        self.qp = make_qp(H, C, np.full(C.shape[0], -_INF), np.full(C.shape[0], _INF),
                          params.solver)
        self.u_app = vehicle.u_eq.copy()
        # The QP's vectors, filled in place every step; the parts that never change are
        # written here once (see compute for the layout).
        self._g = np.zeros(nz)
        self._xg = np.zeros(nz)
        self._l = np.full(C.shape[0], -_INF)
        self._u = np.full(C.shape[0], _INF)
        rows_u = n if self.soft else n - 3
        if self.slack:
            self._g[n:] = self.g_slack
            self._l[2 * n:2 * n + 3] = 0.0
            rows_u = 2 * n + 3
        if self.slew:
            self._l[rows_u:] = self.slew_lo
            self._u[rows_u:] = self.slew_hi

    def reset(self, u_applied: Optional[np.ndarray] = None) -> None:
        """Restart Eq. 3-18 from the input currently applied (u_eq if unknown)."""
        self.u_app = self.vehicle.u_eq.copy() if u_applied is None else \
            np.asarray(u_applied, dtype=float).copy()
        self.qp.x = np.zeros(self.qp.n)

    def compute(self, est: StateEstimate, ref: Reference) -> Command:
        """Command for the current estimate and set point."""
        if est.u_hat is None:
            raise SlungLoadError('MPC-du needs u_hat from an estimator with disturbance states '
                                 '(DualRateKalman(..., disturbance_states=True))')
        x0 = np.concatenate([est.xi - ref.xi_ref(), est.u_hat - self._u_eq])
        N = self.N
        n = 3 * N
        # Written into the preallocated vectors, element for element what the stacked
        # expressions in the comments give, without building them every step.
        g, l, u, xg = self._g, self._l, self._u, self._xg
        np.matmul(self.F, x0, out=g[:n])                  # g = [F x0; g_slack]
        lo = self._u_min - self.u_app
        hi = self._u_max - self.u_app
        if self.slack:
            # l = [tile(lo); -inf; 0; slew], u = [inf; tile(hi); inf; slew]
            l[:n].reshape(N, 3)[:] = lo
            u[n:2 * n].reshape(N, 3)[:] = hi
        elif self.soft:
            l[:n].reshape(N, 3)[:] = lo
            u[:n].reshape(N, 3)[:] = hi
        else:
            # Rows 1..N-1 of tile(lo) - tile(u_hat - u_app), and of hi.
            off = est.u_hat - self.u_app
            l[:n - 3].reshape(N - 1, 3)[:] = lo - off
            u[:n - 3].reshape(N - 1, 3)[:] = hi - off
        # Shift: the previous plan relative to the input it would have applied first,
        # shift(v) - tile(v[:3]).
        x = self.qp.x
        v = x[:n]
        xg[:n - 3].reshape(N - 1, 3)[:] = v[3:].reshape(N - 1, 3) - v[:3]
        xg[n - 3:n] = v[n - 3:] - v[:3]
        xg[n:] = x[n:]
        Z, ok, status, ms, iters = self.qp.solve(g, l, u, xg)
        prev = self.u_app.copy()

        def fallback():
            return np.clip(prev - self.K @ x0, self._u_min, self._u_max)
        cmd = self._finish(prev + Z[0:3], ok, status, ms, iters, fallback, est, ref)
        self.u_app = cmd.u
        return cmd
