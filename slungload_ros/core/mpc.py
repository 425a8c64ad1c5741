"""Linear MPC with integral action (MPC-I, Eq. 3-15) and in du form (MPC-du, Eq. 3-16 to 3-18).

Both are condensed: the predicted states are eliminated, ``X = Phi x0 + Gamma U``, so the QP
has only the 3N inputs (plus 3 slacks for soft MPC-du) and a Hessian that never changes. The
ProxSuite dense solver is built once; each step updates only the linear term and the bounds
and warm-starts from the previous solution shifted by one step. The terminal cost is the DARE
solution of the same augmented model (Sec. 3-7), so the unconstrained MPC equals the LQ law,
and that saturated LQ law is the fallback when a solve fails or overruns its time budget.
"""

import time
from typing import Optional

import numpy as np
import proxsuite
from scipy.linalg import block_diag

from .augmented import dlqr, du_model, integral_model
from .commands import Command, ControllerStats, Reference
from .errors import SlungLoadError
from .estimator import StateEstimate
from .linear import LinearModel
from .lqi import IntegralState
from .params import ControllerParams, VehicleParams

__all__ = ['CondensedQP', 'MPCIController', 'MPCDuController', 'condense']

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


def shift(v: np.ndarray, m: int = 3, fill: Optional[np.ndarray] = None) -> np.ndarray:
    """Shift a per-step stacked vector one step ahead, repeating the last block (or ``fill``)."""
    last = v[-m:] if fill is None else fill
    return np.concatenate([v[m:], last])


class CondensedQP:
    """A ProxSuite dense QP ``min 1/2 z'Hz + g'z  s.t.  l <= C z <= u``, built once.

    Every step updates only g, l and u and warm-starts from a guess of the primal and the
    inequality duals (the previous solution shifted by one step). Bounds on z are written as
    identity rows of C rather than ProxSuite's box constraints: in ProxSuite 0.8.0 a
    ``WARM_START`` solve with ``box_constraints=True`` rejects box duals in the guess and then
    returns NaN and corrupts the heap, so rows are the form that warm-starts safely.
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
        s.initial_guess = (proxsuite.proxqp.InitialGuess.WARM_START if solver.warm_start
                           else proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS)
        self.warm = solver.warm_start
        self.qp.init(H, np.zeros(n), None, None, C, l, u)
        # Solve once right after init: a warm-started solve after update() and before any
        # first solve can crash ProxSuite 0.8.
        self.qp.solve()
        self.x = np.zeros(n)
        self.z = np.zeros(self.n_in)

    def solve(self, g, l, u, x_guess=None, z_guess=None):
        """Update g, l, u and solve; returns (x, ok, status, ms, iterations)."""
        t0 = time.perf_counter()
        self.qp.update(g=g, l=l, u=u)
        if self.warm:
            self.qp.solve(self.x if x_guess is None else x_guess, None,
                          self.z if z_guess is None else z_guess)
        else:
            self.qp.solve()
        ms = (time.perf_counter() - t0) * 1e3
        r = self.qp.results
        status = r.info.status
        ok = status == _SOLVED and bool(np.all(np.isfinite(r.x)))
        if ok:
            self.x = np.array(r.x)
            self.z = np.array(r.z)
        else:
            # Never warm-start from a failed solve.
            self.x = np.zeros(self.n)
            self.z = np.zeros(self.n_in)
        return np.array(r.x), ok, str(status).split('.')[-1], ms, int(r.info.iter)


class _MPCBase:
    kind = ''

    def __init__(self, vehicle: VehicleParams, params: ControllerParams):
        self.vehicle = vehicle
        self.params = params
        self.N = params.horizon
        self.stats = ControllerStats()

    def _finish(self, u_abs, ok, status, ms, iters, fallback_u, est, ref, reason=None):
        self.stats.steps += 1
        self.stats.solve_times_ms.append(ms)
        self.stats.iterations.append(iters)
        fallback = False
        if not ok or ms > self.params.solver.time_budget_ms:
            reason = reason or (status if not ok else 'time_budget')
            self.stats.count_fallback(reason)
            u_abs = fallback_u()
            fallback = True
            status = f'fallback:{reason}'
        if np.any(u_abs < self.vehicle.u_min - 1e-6) or np.any(u_abs > self.vehicle.u_max + 1e-6):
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
        A, B = integral_model(model)
        Q = block_diag(params.Q, params.Qi)
        self.K, P = dlqr(A, B, Q, params.R)
        _, _, H, self.F = condense(A, B, Q, params.R, P, self.N)
        self.lo = np.tile(vehicle.u_min - vehicle.u_eq, self.N)
        self.hi = np.tile(vehicle.u_max - vehicle.u_eq, self.N)
        self.qp = CondensedQP(H, np.eye(3 * self.N), self.lo, self.hi, params.solver)
        self.integral = IntegralState()

    def reset(self, u_applied: Optional[np.ndarray] = None) -> None:
        self.integral.reset()

    def compute(self, est: StateEstimate, ref: Reference) -> Command:
        """Command for the current estimate and set point."""
        x0 = self.integral.augmented(est.xi, ref, self.params.feedback, self.K)
        U, ok, status, ms, iters = self.qp.solve(self.F @ x0, self.lo, self.hi,
                                                 shift(self.qp.x), shift(self.qp.z))
        u_eq = self.vehicle.u_eq

        def fallback():
            return np.clip(-self.K @ x0 + u_eq, self.vehicle.u_min, self.vehicle.u_max)
        return self._finish(U[0:3] + u_eq, ok, status, ms, iters, fallback, est, ref)


class MPCDuController(_MPCBase):
    """MPC in du form (Eq. 3-16 to 3-18) on the state [xi - xi_ref; u_hat - u_eq].

    ``u_hat`` is the estimator's input-disturbance estimate; the applied input integrates du
    outside the model, ``u_app,k = u_app,k-1 + du_k`` (Eq. 3-18).

    Constraint handling (``params.du_constraint``):
        'first_step': the thesis's relaxation: bounds on ``u_hat + sum du`` for i = 1..N-1 only,
            so the first applied step may leave the bounds.
        'soft': bounds on the *applied* inputs ``u_app,k-1 + sum du`` for i = 0..N-1, softened by
            one slack per input channel under an exact penalty ``rho * s + s^2``. The QP is
            always feasible, and for rho above the constraint multipliers the slack is zero
            whenever a feasible input exists, so bounds are violated only where no input could
            meet them (e.g. with a slew bound du_max and a set point change too fast for it).
    """

    kind = 'mpc_du'

    def __init__(self, vehicle: VehicleParams, model: LinearModel, params: ControllerParams):
        super().__init__(vehicle, params)
        A, B = du_model(model)
        Q = block_diag(params.Q, params.Qu)
        self.K, P = dlqr(A, B, Q, params.R)
        _, _, H, self.F = condense(A, B, Q, params.R, P, self.N)
        N = self.N
        self.soft = params.du_constraint == 'soft'
        S = np.kron(np.tril(np.ones((N, N))), np.eye(3))
        rows = []
        if self.soft:
            # z = [du (3N); s (3)]: lo <= u_prev + S du + s, u_prev + S du - s <= hi, s >= 0.
            E = np.kron(np.ones((N, 1)), np.eye(3))
            rows += [np.hstack([S, E]), np.hstack([S, -E]),
                     np.hstack([np.zeros((3, 3 * N)), np.eye(3)])]
            H = block_diag(H, 2.0 * np.eye(3))
            self.g_slack = np.full(3, params.slack_weight)
            nz = 3 * N + 3
        else:
            # The thesis: bounds on u_hat + S du from the second step on.
            rows.append(S[3:])
            nz = 3 * N
        self.slew = bool(np.any(params.du_max > 0))
        if self.slew:
            rows.append(np.eye(3 * N, nz))
            lim = np.where(params.du_max > 0, params.du_max, _INF)
            self.slew_lo, self.slew_hi = np.tile(-lim, N), np.tile(lim, N)
        C = np.vstack(rows)
        self.qp = CondensedQP(H, C, np.full(C.shape[0], -_INF), np.full(C.shape[0], _INF),
                              params.solver)
        self.u_app = vehicle.u_eq.copy()

    def reset(self, u_applied: Optional[np.ndarray] = None) -> None:
        """Restart Eq. 3-18 from the input currently applied (u_eq if unknown)."""
        self.u_app = self.vehicle.u_eq.copy() if u_applied is None else \
            np.asarray(u_applied, dtype=float).copy()

    def compute(self, est: StateEstimate, ref: Reference) -> Command:
        """Command for the current estimate and set point."""
        if est.u_hat is None:
            raise SlungLoadError('MPC-du needs u_hat from an estimator with disturbance states '
                                 '(DualRateKalman(..., disturbance_states=True))')
        v = self.vehicle
        x0 = np.concatenate([est.xi - ref.xi_ref(), est.u_hat - v.u_eq])
        N = self.N
        g = self.F @ x0
        lo_abs = np.tile(v.u_min, N)
        hi_abs = np.tile(v.u_max, N)
        x, z = self.qp.x, self.qp.z
        zero = np.zeros(3)
        if self.soft:
            off = np.tile(self.u_app, N)
            g = np.concatenate([g, self.g_slack])
            ls = [lo_abs - off, np.full(3 * N, -_INF), zero]
            us = [np.full(3 * N, _INF), hi_abs - off, np.full(3, _INF)]
            xg = np.concatenate([shift(x[:3 * N], fill=zero), x[3 * N:]])
            zg = [shift(z[:3 * N]), shift(z[3 * N:6 * N]), z[6 * N:6 * N + 3]]
            used = 6 * N + 3
        else:
            off = np.tile(est.u_hat, N - 1)
            ls = [lo_abs[3:] - off]
            us = [hi_abs[3:] - off]
            xg = shift(x, fill=zero)
            zg = [shift(z[:3 * (N - 1)])]
            used = 3 * (N - 1)
        if self.slew:
            ls.append(self.slew_lo)
            us.append(self.slew_hi)
            zg.append(shift(z[used:]))
        Z, ok, status, ms, iters = self.qp.solve(g, np.concatenate(ls), np.concatenate(us),
                                                 xg, np.concatenate(zg))
        prev = self.u_app.copy()

        def fallback():
            return np.clip(prev - self.K @ x0, v.u_min, v.u_max)
        cmd = self._finish(prev + Z[0:3], ok, status, ms, iters, fallback, est, ref)
        self.u_app = cmd.u
        return cmd
