"""A bound-constrained QP with a fixed Hessian, solved by a primal-dual active-set method.

``min 1/2 z'Hz + g'z  s.t.  lo <= z <= hi`` is what MPC-I and the soft MPC-du without a slew
bound solve every step (:mod:`slungload_ros.core.mpc`): the condensed Hessian never changes,
only g and the bounds do. ProxSuite's dense solver treats the bounds as general rows; each
change of its active set updates a factorisation of the whole KKT matrix, and at N = 200
(600 variables, up to about 180 bounds active while the step saturates the inputs) a solve
took up to 270 ms (docs/results.md, "MPC-du at N = 200").

Here H^-1 = M is computed once. For an active set A (each variable held at one of its
bounds, b_A), the minimiser over the others is ``z = z0 + M[:, A] lam`` with the
unconstrained ``z0 = -M g`` and ``M_AA lam = b_A - z0_A``; ``lam`` are the bound multipliers
(``H z + g = lam`` on A, 0 elsewhere). When more than half the variables are held, the free
block ``H_FF z_F = -(g_F + H_FA b_A)`` is the smaller system and is solved instead. The
primal-dual active-set update (Hintermüller, Ito and Kunisch 2002) holds the variables whose
multiplier has the sign of its bound and adds the free ones past a bound, all at once; it
stops when the set repeats, which is the exact optimum (KKT to round-off). From the shifted
previous plan the set is nearly right, and 1 to 6 updates were needed on the closed-loop
sequences of N = 20 to 200. The method can cycle on Hessians that are not M-matrices: a set
seen before that is not the last one ends the solve as failed (the controller falls back),
which never happened on those sequences.

ProxSuite stops at ``eps_abs`` (1e-6) on its residuals, so the two agree to about that;
``controller.solver.qp`` chooses, ProxSuite by default so that the published figures stay
ProxSuite's.

The BLAS calls run on one thread: with M 600 x 600 the library would start threads, and on
the 2-core station they only contend with the other processes (a p99 of 300 ms against
6 ms on one thread, measured while other work loaded the machine).
"""

import time
from typing import Optional

import numpy as np
from scipy.linalg import lapack
from threadpoolctl import ThreadpoolController

from .errors import ParameterError

__all__ = ['BoxQP', 'box_rows']

_SOLVED = 'SOLVED'
_CYCLING = 'CYCLING'
_MAX_ITER = 'MAX_ITER_REACHED'
_NOT_POSITIVE = 'NOT_POSITIVE_DEFINITE'

#: Found once per process: threadpoolctl inspects the loaded libraries (about 1 ms).
_THREADS = []


def _controller() -> ThreadpoolController:
    if not _THREADS:
        _THREADS.append(ThreadpoolController())
    return _THREADS[0]


def _one_thread():
    # The limit applies from here until the context exits.
    return _controller().limit(limits=1, user_api='blas')


def box_rows(C: np.ndarray) -> Optional[np.ndarray]:
    """The variable bounded by each row of C, if every row is a row of the identity.

    Returns:
        Variable index per row (each at most once), or None if C has any other row.
    """
    if C.ndim != 2 or C.shape[0] == 0:
        return None
    idx = np.argmax(np.abs(C), axis=1)
    if len(set(idx.tolist())) != idx.size:
        return None
    sel = np.zeros_like(C)
    sel[np.arange(C.shape[0]), idx] = 1.0
    return idx if np.array_equal(C, sel) else None


class BoxQP:
    """The QP of :class:`~slungload_ros.core.mpc.CondensedQP` when C only bounds variables.

    Same interface: ``solve(g, l, u, x_guess)`` with l, u per row of C.

    Args:
        H: Hessian (n x n), symmetric positive definite.
        C: Constraint rows, each a row of the identity (:func:`box_rows`).
        l, u: Initial bounds (unused until the first solve; kept for the interface).
        solver: ``max_iter`` bounds the active-set updates; ``warm_start`` starts from the
            active set of ``x_guess``.

    Raises:
        ParameterError: C has a row that is not a bound, or H is not positive definite.
    """

    def __init__(self, H: np.ndarray, C: np.ndarray, l: np.ndarray, u: np.ndarray, solver):
        n = H.shape[0]
        rows = box_rows(C)
        if rows is None:
            raise ParameterError('controller.solver.qp: active_set solves bounds only; this '
                                 'QP has general rows (a du_max slew bound): use proxsuite')
        self.n = n
        self.n_in = C.shape[0]
        self.rows = rows
        self.H, self.C = H, C
        with _one_thread():
            c, info = lapack.dpotrf(H, lower=False, clean=True)
            if info != 0:
                raise ParameterError('controller.solver.qp: active_set needs a positive '
                                     'definite Hessian')
            m, info = lapack.dpotri(c, lower=False)
        m = np.triu(m) + np.triu(m, 1).T
        self.M = m
        self.max_iter = int(solver.max_iter)
        self.warm = bool(solver.warm_start)
        # Variables without a row are unbounded.
        self._lo = np.full(n, -np.inf)
        self._hi = np.full(n, np.inf)
        self.x = np.zeros(n)
        self.last_cpu_ms = 0.0
        self.last_multipliers = np.zeros(n)
        #: Set to a list to keep every (g, l, u, x_guess) solved (for benchmarks).
        self.record = None
        self._tol = 1e-10
        _controller()

    def solve(self, g, l, u, x_guess=None):
        """Set g and the bounds and solve; returns (x, ok, status, ms, iterations)."""
        if self.record is not None:
            self.record.append((g.copy(), l.copy(), u.copy(),
                                None if x_guess is None else x_guess.copy()))
        t0 = time.perf_counter()
        c0 = time.thread_time()
        with _one_thread():
            z, ok, status, iters = self._solve(np.asarray(g, dtype=float), l, u,
                                               x_guess if self.warm else None)
        ms = (time.perf_counter() - t0) * 1e3
        self.last_cpu_ms = (time.thread_time() - c0) * 1e3
        self.x = z.copy() if ok else np.zeros(self.n)
        return z, ok, status, ms, iters

    def _solve(self, g, l, u, x_guess):
        lo, hi = self._lo, self._hi
        lo[self.rows] = l
        hi[self.rows] = u
        if np.any(lo > hi):
            return np.zeros(self.n), False, 'INFEASIBLE_BOUNDS', 0
        M, H = self.M, self.H
        z0 = -(M @ g)
        tol = self._tol
        if x_guess is None:
            at_lo, at_hi = z0 < lo - tol, z0 > hi + tol
        else:
            xg = np.asarray(x_guess, dtype=float)
            at_lo, at_hi = xg <= lo + tol, xg >= hi - tol
            at_hi &= ~at_lo
        seen = set()
        z = z0
        for it in range(1, self.max_iter + 1):
            held = at_lo | at_hi
            act = np.flatnonzero(held)
            mult = np.zeros(self.n)
            if act.size == 0:
                z = z0
            elif 2 * act.size <= self.n:
                b = np.where(at_lo[act], lo[act], hi[act])
                _, lam, info = lapack.dposv(M[np.ix_(act, act)], b - z0[act])
                if info != 0:
                    return z, False, _NOT_POSITIVE, it
                mult[act] = lam
                # All of M times the multipliers (zero off A): cheaper than gathering M[:, A].
                z = z0 + M @ mult
                z[act] = b   # what the solve gave them, to round-off
            else:
                free = np.flatnonzero(~held)
                z = np.where(at_lo, lo, hi)
                if free.size:
                    rhs = -(g[free] + H[np.ix_(free, act)] @ z[act])
                    _, zf, info = lapack.dposv(H[np.ix_(free, free)], rhs)
                    if info != 0:
                        return z, False, _NOT_POSITIVE, it
                    z[free] = zf
                mult[act] = (H[act] @ z + g[act])
            scale = tol * (1.0 + float(np.max(np.abs(mult))))
            free = ~held
            new_lo = (at_lo & (mult > -scale)) | (free & (z < lo - tol))
            new_hi = (at_hi & (mult < scale)) | (free & (z > hi + tol))
            if np.array_equal(new_lo, at_lo) and np.array_equal(new_hi, at_hi):
                self.last_multipliers = mult
                return z, True, _SOLVED, it
            key = (new_lo.tobytes(), new_hi.tobytes())
            if key in seen:
                return z, False, _CYCLING, it
            seen.add(key)
            at_lo, at_hi = new_lo, new_hi
        return z, False, _MAX_ITER, self.max_iter
