"""MPC-du on the model linearised along a planned trajectory (LTV MPC, thesis Sec. 5-3).

The thesis's MPC-du (Eq. 3-16 to 3-18, :class:`~.mpc.MPCDuController`) predicts with the model
linearised at hover. Along a plan of :mod:`.trajectory_planner` (tilts of 20 deg, swing near
its bound) that model is wrong where it matters, so this controller predicts with the
nonlinear model linearised at each sample j of the plan (x_j, u_j)::

    dx_{j+1} = A_j dx_j + B_j du_j + c_j,   c_j = F(x_j, u_j) - x_{j+1}

in deviations from the plan, dx = x - x_j and du = u - u_j; F is the RK4 step of the
nonlinear model over the control period with the input held (its ZOH discretisation),
(A_j, B_j) its CasADi Jacobians (with ``controller.discretisation: euler``, I + ts A_c and
ts B_c of the continuous ones), and c_j what the sampled plan misses of F. As in MPC-du
the state is augmented with the previous input deviation, estimated as ``u_hat - u_{j-1}`` from the
filter's input-disturbance state, and the decision is the change of the input deviation
w_i = du_i - du_{i-1}; the applied input integrates outside the model
(``u_app,k = u_app,k-1 + w_0 + u_k - u_{k-1}``), so a constant disturbance (a mass mismatch)
leaves no offset, as Eq. 3-18 does at hover. The QP is written, as MPC-du's, in the planned
applied inputs relative to the last one, so the input bounds are plain bounds; the swing
(theta_L, phi_L of every predicted step) is bounded softly at the plan's swing bound plus
``controller.ltv.swing_margin_rad``, one slack per angle under an exact penalty.

The terminal cost is the time-varying Riccati solution of the augmented model along the plan,
ending in the DARE solution at the goal; its gains are the saturated LQ law a failed solve
falls back to (counted, as MPC-du's).

Condensing a time-varying horizon costs milliseconds in Python, so it is done for every
sample of the plan when the plan is given (:func:`prepare_plan`, a pure function a node can
run off the control thread beside the planner): each step then indexes its Hessian, linear
term and swing rows, and only solves. On a plan at hover (A_j = A, c_j = 0, constant u) every
table equals MPC-du's, and so do the commands (the tests hold them to 1e-6).
"""

from dataclasses import dataclass, replace
import time
from typing import Optional

import casadi as ca
import numpy as np
import proxsuite
from scipy.linalg import block_diag

from .augmented import dlqr, du_model
from .commands import Command, Reference
from .errors import ParameterError, SlungLoadError, SolverError, check_shape
from .estimator import StateEstimate
from .linear import LinearModel
from .model import N_INPUTS, N_STATES, hover_state
from .model_casadi import jacobian_function, rk4_function, vehicle_key
from .mpc import CondensedQP, _INF, _MPCBase, shift
from .params import ControllerParams, VehicleParams
from .trajectory_planner import Plan

__all__ = ['PlanTables', 'LTVMPCController', 'linearise_along', 'condense_along',
           'prepare_plan']

_NZ = N_STATES + N_INPUTS
#: RK4 steps per control period of the prediction model's discretisation.
_RK4_STEPS = 4


def linearise_along(vehicle: VehicleParams, x: np.ndarray, u: np.ndarray, ts: float,
                    method: str = 'zoh'):
    """Discrete (A_j, B_j, c_j) of the model along the samples (x_j, u_j) (see module doc).

    Args:
        vehicle: Model parameters.
        x: States (n, 14); the affine term of the last sample is taken as zero (it is
            followed by rest at the goal, where the model is at equilibrium).
        u: Absolute inputs (n, 3).
        ts: Sampling period [s].
        method: 'zoh' (Jacobians of the RK4 step over ts) or 'euler' (I + ts A_c).

    Returns:
        A (n, 14, 14), B (n, 14, 3), c (n, 14).
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    n = x.shape[0]
    check_shape('linearise_along x', x, (n, N_STATES))
    check_shape('linearise_along u', u, (n, N_INPUTS))
    if method == 'zoh':
        # The Jacobians of the RK4 step itself (input held over ts): the discretisation of the
        # nonlinear model, linearised. The matrix exponential of the continuous Jacobians at
        # the start of the step is not: along an aggressive plan the attitude turns within
        # 10 ms, and exp(A_c ts) then misses entries of the flow's Jacobian by up to 40 %
        # (vertical speed against the attitude states; measured against finite differences).
        # At hover both are the exact ZOH of Eq. 2-30 (to 1e-10, RK4's error over 2.5 ms).
        A, B = (np.array(m) for m in _functions(vehicle, ts)[0].map(n)(x.T, u.T))
        A = A.reshape(N_STATES, n, N_STATES).transpose(1, 0, 2)
        B = B.reshape(N_STATES, n, N_INPUTS).transpose(1, 0, 2)
    elif method == 'euler':
        Ac, Bc = (np.array(m) for m in _functions(vehicle, ts)[1].map(n)(x.T, u.T))
        # CasADi's map stacks the Jacobians side by side: (14, 14 n) and (14, 3 n).
        Ac = Ac.reshape(N_STATES, n, N_STATES).transpose(1, 0, 2)
        Bc = Bc.reshape(N_STATES, n, N_INPUTS).transpose(1, 0, 2)
        A = np.eye(N_STATES) + ts * Ac
        B = ts * Bc
    else:
        raise ParameterError(f'controller.discretisation: expected zoh or euler, got {method!r}')
    nxt = np.array(_functions(vehicle, ts)[2].map(n)(x.T, u.T)).T
    c = np.zeros((n, N_STATES))
    c[:-1] = nxt[:-1] - x[1:]
    return A, B, c


_FUNCTIONS = {}


def _functions(vehicle: VehicleParams, ts: float):
    """(Jacobians of the RK4 step, continuous Jacobians, RK4 step) of ``vehicle`` over ``ts``
    as CasADi functions of (x, u), built once: building them costs far more than calling
    them."""
    key = vehicle_key(vehicle) + (float(ts),)
    if key not in _FUNCTIONS:
        xs, us = ca.SX.sym('x', N_STATES), ca.SX.sym('u', N_INPUTS)
        xn = rk4_function(vehicle, _RK4_STEPS)(xs, us, ts)
        step_jac = ca.Function('slungload_step_jac', [xs, us],
                               [ca.jacobian(xn, xs), ca.jacobian(xn, us)])
        step = ca.Function('slungload_step', [xs, us], [xn])
        if len(_FUNCTIONS) >= 4:
            _FUNCTIONS.pop(next(iter(_FUNCTIONS)))
        _FUNCTIONS[key] = (step_jac, jacobian_function(vehicle), step)
    return _FUNCTIONS[key]


def _augmented(A: np.ndarray, B: np.ndarray):
    """Batched du model of Eq. 3-16: [[A, B], [0, I]], [[B], [I]] for A (n, 14, 14)."""
    n = A.shape[0]
    At = np.zeros((n, _NZ, _NZ))
    At[:, :N_STATES, :N_STATES] = A
    At[:, :N_STATES, N_STATES:] = B
    At[:, N_STATES:, N_STATES:] = np.eye(N_INPUTS)
    Bt = np.concatenate([B, np.broadcast_to(np.eye(N_INPUTS), (n, N_INPUTS, N_INPUTS))],
                        axis=1)
    return At, Bt


def _riccati(At, Bt, Qt, R, P_end):
    """Cost-to-go P_j (n + 1, 17, 17) and gains K_j (n, 3, 17) backwards from P_end."""
    n = At.shape[0]
    P = np.empty((n + 1, _NZ, _NZ))
    K = np.empty((n, N_INPUTS, _NZ))
    P[n] = P_end
    for j in range(n - 1, -1, -1):
        a, b, p = At[j], Bt[j], P[j + 1]
        pb = p @ b
        K[j] = np.linalg.solve(R + b.T @ pb, pb.T @ a)
        pj = Qt + a.T @ p @ (a - b @ K[j])
        P[j] = 0.5 * (pj + pj.T)
    return P, K


@dataclass(frozen=True)
class PlanTables:
    """The condensed QP of every step along a plan (see :func:`prepare_plan`).

    For start sample k (decision v, 3N): ``H[k]`` (3N, 3N); the linear term
    ``F[k] @ z0 + e[k]``; the predicted swing angles ``G[k] @ v + S[k] @ z0 + o[k]``, (2N,),
    theta_L then phi_L per step; the fallback gain ``K[k]`` (3, 17); and ``du_ff[k]``, the
    plan's input change u_k - u_{k-1} the applied input follows.

    Attributes:
        plan: The plan.
        x_ref: Plan states per start sample (n, 14); u_prev: plan input before it (n, 3).
    """

    plan: Plan
    H: np.ndarray
    F: np.ndarray
    e: np.ndarray
    G: np.ndarray
    S: np.ndarray
    o: np.ndarray
    K: np.ndarray
    du_ff: np.ndarray
    x_ref: np.ndarray
    u_prev: np.ndarray
    prepare_ms: float = 0.0

    @property
    def samples(self) -> int:
        return int(self.H.shape[0])


def condense_along(At, Bt, ct, x_ref, du_ff, Qt, R, P_term, N: int, starts: int):
    """Batched condensing of the horizon from each start sample (see :class:`PlanTables`).

    Args:
        At, Bt: Augmented model per sample (starts + N, 17, 17), (starts + N, 17, 3).
        ct: Augmented affine terms (starts + N, 17).
        x_ref: Plan states (starts + N + 1, 14) (for the absolute swing).
        du_ff: Plan input changes u_j - u_{j-1} (starts + N, 3).
        Qt: Stage weight (17, 17); R: du weight (3, 3).
        P_term: Terminal cost of each start (starts, 17, 17) (the cost-to-go at k + N).
        N: Horizon.
        starts: Number of start samples K.

    Returns:
        H (K, 3N, 3N), F (K, 3N, 17), e (K, 3N), G (K, 2N, 3N), S (K, 2N, 17), o (K, 2N).
    """
    K, m, nz = starts, N_INPUTS, _NZ
    Phi = np.empty((K, N, nz, nz))
    # Block row i of Gamma, (nz, N m); the recursion multiplies by A~ in batched matmuls.
    Gam = np.zeros((K, N, nz, N * m))
    E = np.empty((K, N, nz))
    prevP = np.broadcast_to(np.eye(nz), (K, nz, nz))
    prevE = np.zeros((K, nz, 1))
    for i in range(N):
        a = At[i:i + K]
        Phi[:, i] = a @ prevP
        E[:, i] = (a @ prevE)[:, :, 0] + ct[i:i + K]
        if i:
            Gam[:, i, :, :i * m] = a @ Gam[:, i - 1, :, :i * m]
        Gam[:, i, :, i * m:(i + 1) * m] = Bt[i:i + K]
        prevP, prevE = Phi[:, i], E[:, i][:, :, None]
    Gam = Gam.reshape(K, N * nz, N * m)
    Phi = Phi.reshape(K, N * nz, nz)
    E = E.reshape(K, N * nz)
    # Q-bar times Gamma and Phi: Qt on steps 1..N-1, the start's own terminal cost on N.
    QG = np.empty_like(Gam)
    QP = np.empty_like(Phi)
    QE = np.empty_like(E)
    for i in range(N):
        rows = slice(i * nz, (i + 1) * nz)
        W = np.broadcast_to(Qt, (K, nz, nz)) if i < N - 1 else P_term
        QG[:, rows] = W @ Gam[:, rows]
        QP[:, rows] = W @ Phi[:, rows]
        QE[:, rows] = (W @ E[:, rows, None])[:, :, 0]
    GT = Gam.transpose(0, 2, 1)
    Hw = 2.0 * (GT @ QG + block_diag(*([R] * N))[None])
    Hw = 0.5 * (Hw + Hw.transpose(0, 2, 1))
    D = np.eye(N * m) - np.eye(N * m, k=-m)
    Delta = np.stack([du_ff[i:i + K] for i in range(N)], axis=1).reshape(K, N * m)
    H = D.T[None] @ Hw @ D[None]
    H = 0.5 * (H + H.transpose(0, 2, 1))
    F = D.T[None] @ (2.0 * GT @ QP)
    gw = 2.0 * (GT @ QE[:, :, None])[:, :, 0] - (Hw @ Delta[:, :, None])[:, :, 0]
    e = gw @ D
    # Swing rows: theta_L (state 3) and phi_L (state 4) of z_1 .. z_N.
    sel = np.concatenate([np.arange(N) * nz + 3, np.arange(N) * nz + 4])
    Gs = Gam[:, sel]
    G = Gs @ D[None]
    S = Phi[:, sel]
    xs = np.stack([x_ref[1 + i:1 + i + K] for i in range(N)], axis=1)
    o = np.concatenate([xs[:, :, 3], xs[:, :, 4]], axis=1) + E[:, sel] \
        - (Gs @ Delta[:, :, None])[:, :, 0]
    return H, F, e, G, S, o


def prepare_plan(plan: Plan, vehicle: VehicleParams, params: ControllerParams,
                 hover_A: np.ndarray, hover_B: np.ndarray,
                 starts: Optional[int] = None) -> PlanTables:
    """Linearise along ``plan`` and condense the horizon of every step (off the control loop).

    Args:
        plan: Sampled at ``params.ts``.
        vehicle: Model parameters (the controller's, with its bounds).
        params: Weights, horizon, discretisation.
        hover_A, hover_B: The controller's model at hover (its DARE is the terminal cost at the
            goal, so that after the plan the controller is MPC-du's).
        starts: Condense the horizons of the first ``starts`` samples only (None: all).

    Raises:
        ParameterError: The plan is sampled at another period than ``params.ts``.
    """
    t0 = time.perf_counter()
    if plan.t.size > 1 and abs(plan.ts - params.ts) > 1e-9:
        raise ParameterError(f'plan sampled every {plan.ts} s, the controller runs every '
                             f'{params.ts} s')
    N = params.horizon
    n = plan.t.size
    goal = plan.x[-1]
    # The plan, then N + 1 samples of rest at its goal.
    x = np.vstack([plan.x, np.tile(goal, (N + 1, 1))])
    u = np.vstack([plan.u, np.tile(vehicle.u_eq, (N + 1, 1))])
    A, B, c = linearise_along(vehicle, x[:n], u[:n], params.ts, params.discretisation)
    A = np.concatenate([A, np.broadcast_to(hover_A, (N + 1,) + hover_A.shape)])
    B = np.concatenate([B, np.broadcast_to(hover_B, (N + 1,) + hover_B.shape)])
    c = np.concatenate([c, np.zeros((N + 1, N_STATES))])
    At, Bt = _augmented(A, B)
    ct = np.concatenate([c, np.zeros((c.shape[0], N_INPUTS))], axis=1)
    Qt = block_diag(params.Q, params.Qu)
    _, P_end = dlqr(*du_model(LinearModel(hover_A, hover_B, np.zeros((0, N_STATES)),
                                          params.ts, vehicle.u_eq)), Qt, params.R)
    P, K = _riccati(At[:n + N], Bt[:n + N], Qt, params.R, P_end)
    u_prev = np.vstack([vehicle.u_eq, u[:-1]])
    du_ff = u - u_prev
    if starts is not None:
        n = min(int(starts), n)
    H, F, e, G, S, o = condense_along(At, Bt, ct, x, du_ff, Qt, params.R, P[N:n + N], N, n)
    return PlanTables(plan, H, F, e, G, S, o, K[:n], du_ff[:n], x[:n], u_prev[:n],
                      (time.perf_counter() - t0) * 1e3)


class _LTVQP(CondensedQP):
    """:class:`~.mpc.CondensedQP` whose Hessian and constraint rows change every step."""

    def solve_with(self, H, C, g, l, u, x_guess):
        """Update H, C, g, l, u and solve; returns (x, ok, status, ms, iterations).

        Raises:
            SolverError: Recording the QPs (``record``, for ``slungload bench solver``) while
                H or C differ from the first: the record keeps g, l and u only, which holds
                at rest (no plan), not along a plan.
        """
        if self.record is not None:
            if not (np.array_equal(H, self.H) and np.array_equal(C, self.C)):
                raise SolverError(f'ltv_mpc: the QP record keeps g, l, u only, but H '
                                  f'{H.shape} and C {C.shape} changed (a plan is flown)')
            self.record.append((g, l, u, x_guess))
        t0 = time.perf_counter()
        c0 = time.thread_time()
        self.qp.update(H=H, g=g, C=C, l=l, u=u, update_preconditioner=False)
        if self.warm and x_guess is not None:
            self.qp.results.x[:] = x_guess
        self.qp.solve()
        ms = (time.perf_counter() - t0) * 1e3
        self.last_cpu_ms = (time.thread_time() - c0) * 1e3
        r = self.qp.results
        status = r.info.status
        ok = status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED and \
            bool(np.all(np.isfinite(r.x)))
        if ok:
            self.x = np.array(r.x)
        else:
            self.x = np.zeros(self.n)
            self.qp.results.x[:] = 0.0
            self.qp.results.z[:] = 0.0
        return np.array(r.x), ok, str(status).split('.')[-1], ms, int(r.info.iter)


class LTVMPCController(_MPCBase):
    """MPC-du along a plan (see the module docstring); MPC-du at hover without one.

    The bounds are ``bounds.*`` with the tilt bound replaced by
    ``controller.aggressive.angle_max_rad``. Constraint handling is the soft MPC-du's
    without a slew bound (exact input bounds on every step) plus the soft swing bound.

    Args:
        vehicle: Limits and u_eq (the tilt bound is replaced, see above).
        model: Discrete linear model at hover (the estimator's).
        params: Weights, horizon, solver and the LTV settings.

    Raises:
        ParameterError: ``du_constraint`` other than 'soft', or a slew bound (du_max).
    """

    kind = 'ltv_mpc'

    def __init__(self, vehicle: VehicleParams, model: LinearModel, params: ControllerParams):
        if params.du_constraint != 'soft' or np.any(params.du_max > 0):
            raise ParameterError('ltv_mpc: needs controller.du_constraint soft and no '
                                 'controller.du_max slew bound')
        vehicle = replace(vehicle, angle_max=params.aggressive_angle_max)
        super().__init__(vehicle, params)
        self.model = model
        N = self.N
        n = 3 * N
        self.swing_max = (params.planner.swing_max_rad if params.planner is not None
                          else float('inf')) + params.swing_margin
        self.hover = self._hover_tables(goal=np.zeros(3))
        self.K = self.hover.K[0]
        # z = [v (3N); s (2)]: bounds on v, swing rows softened by s >= 0, one per angle.
        E = np.zeros((2 * N, 2))
        E[:N, 0] = 1.0
        E[N:, 1] = 1.0
        self._E = E
        self._zeros = np.zeros((2, n))
        self._slack_rows = np.hstack([np.zeros((2, n)), np.eye(2)])
        self.g_slack = np.full(2, params.swing_slack_weight)
        H, C = self._matrices(self.hover, 0)
        nrow = C.shape[0]
        self.qp = _LTVQP(H, C, np.full(nrow, -_INF), np.full(nrow, _INF), params.solver)
        self.u_app = vehicle.u_eq.copy()
        self.tables: Optional[PlanTables] = None
        self.t_start = 0.0
        #: Wall time of each whole compute() [ms] (indexing, QP, fallback).
        self.step_times_ms = []
        #: (tables, sample) of the last step, to catch up on skipped samples.
        self._last_sample = None

    def _hover_tables(self, goal) -> PlanTables:
        """Tables of rest at ``goal``: MPC-du's condensed QP (one start sample)."""
        veh = self.vehicle
        x = hover_state(np.asarray(goal, dtype=float))
        plan = Plan(np.zeros(1), x[None], veh.u_eq[None], 0.0, False, 'hover', 0.0)
        return prepare_plan(plan, veh, self.params, self.model.A, self.model.B)

    def _matrices(self, tb: PlanTables, k: int):
        """(H, C) of the QP from sample k, written into arrays allocated once."""
        n = 3 * self.N
        if not hasattr(self, '_H'):
            self._H = np.zeros((n + 2, n + 2))
            self._H[n:, n:] = 2.0 * np.eye(2)
            rows = 3 * n // 3 + 4 * self.N + 2
            self._C = np.zeros((rows, n + 2))
            self._C[:n, :n] = np.eye(n)
            self._C[n:n + 2 * self.N, n:] = -self._E
            self._C[n + 2 * self.N:n + 4 * self.N, n:] = self._E
            self._C[n + 4 * self.N:, :] = self._slack_rows
        self._H[:n, :n] = tb.H[k]
        self._C[n:n + 2 * self.N, :n] = tb.G[k]
        self._C[n + 2 * self.N:n + 4 * self.N, :n] = tb.G[k]
        return self._H, self._C

    def reset(self, u_applied: Optional[np.ndarray] = None) -> None:
        """Restart Eq. 3-18 from the input currently applied (u_eq if unknown)."""
        self.u_app = self.vehicle.u_eq.copy() if u_applied is None else \
            np.asarray(u_applied, dtype=float).copy()
        self.qp.x = np.zeros(self.qp.n)
        self._last_sample = None

    def set_plan(self, tables: Optional[PlanTables], t_start: float) -> None:
        """Track ``tables`` (:func:`prepare_plan`) from ``t_start`` [s, the estimates' clock];
        None drops the plan (rest at the reference)."""
        self.tables = tables
        self.t_start = float(t_start)

    def prepare(self, plan: Plan) -> PlanTables:
        """:func:`prepare_plan` with this controller's vehicle, weights and hover model."""
        return prepare_plan(plan, self.vehicle, self.params, self.model.A, self.model.B)

    def time_online_step(self, plan: Plan, k: int) -> float:
        """Wall time [ms] that linearising and condensing the horizon of sample ``k`` alone
        takes: what each control step would cost without the tables (measured, not used)."""
        N = self.N
        idx = np.minimum(np.arange(k, k + N + 1), plan.t.size - 1)
        piece = Plan(plan.t[:N + 1], plan.x[idx], plan.u[idx], N * self.params.ts, True,
                     'slice', 0.0)
        t0 = time.perf_counter()
        prepare_plan(piece, self.vehicle, self.params, self.model.A, self.model.B, starts=1)
        return (time.perf_counter() - t0) * 1e3

    def _active(self, est: StateEstimate, ref: Reference):
        """(tables, start sample) for this step: the plan's, or rest at the reference."""
        tb = self.tables
        if tb is not None:
            goal = tb.plan.x[-1, 0:3]
            start = tb.plan.x[0, 0:3]
            if np.allclose(goal, ref.position, atol=1e-9, rtol=0.0):
                # Not Plan.index, which clamps: past the plan's last sample is rest at the goal.
                k = int(np.floor((est.stamp - self.t_start) / self.params.ts + 1e-9))
                if 0 <= k < tb.samples:
                    return tb, k
            elif not (est.stamp < self.t_start
                      and np.allclose(start, ref.position, atol=1e-9, rtol=0.0)):
                # A new target that came without a plan: rest at it, as MPC-du would. (Before
                # the plan starts, the reference is still its start.)
                self.tables = None
        if not np.array_equal(self.hover.x_ref[0, 0:3], ref.position):
            # At hover only the reference state depends on the position (the model, the
            # condensed cost and the swing rows do not).
            self.hover = replace(self.hover, x_ref=hover_state(ref.position)[None])
        return self.hover, 0

    def compute(self, est: StateEstimate, ref: Reference) -> Command:
        """Command for the current estimate; the plan's sample at ``est.stamp``."""
        t_step = time.perf_counter()
        if est.u_hat is None:
            raise SlungLoadError('LTV MPC needs u_hat from an estimator with disturbance '
                                 'states (DualRateKalman(..., disturbance_states=True))')
        veh = self.vehicle
        tb, k = self._active(est, ref)
        last = self._last_sample
        if last is not None and last[0] is tb and k != last[1] + 1:
            # Estimates are not one per sample: a lost or late one skips samples, two in one
            # period repeat one, a mocap-corrected one steps back. The QP plans the applied
            # input from the plan's input of the sample before this one: move it along the
            # plan's input since the last step's sample first. Otherwise a skipped bang of
            # the plan, or one taken twice, stays in u_app until u_hat corrects it (3 N of
            # thrust, measured).
            j = last[1]
            self.u_app = self.u_app + tb.u_prev[k] - (tb.u_prev[j] + tb.du_ff[j])
        self._last_sample = (tb, k)
        z0 = np.concatenate([est.xi - tb.x_ref[k], est.u_hat - tb.u_prev[k]])
        N = self.N
        n = 3 * N
        g = np.concatenate([tb.F[k] @ z0 + tb.e[k], self.g_slack])
        sw = tb.S[k] @ z0 + tb.o[k]
        lo = np.tile(veh.u_min - self.u_app, N)
        hi = np.tile(veh.u_max - self.u_app, N)
        lim = self.swing_max
        l = np.concatenate([lo, np.full(2 * N, -_INF), -lim - sw, np.zeros(2)])
        u = np.concatenate([hi, lim - sw, np.full(2 * N, _INF), np.full(2, _INF)])
        H, C = self._matrices(tb, k)
        x = self.qp.x
        v = x[:n]
        xg = np.concatenate([shift(v) - np.tile(v[:3], N), x[n:]])
        Z, ok, status, ms, iters = self.qp.solve_with(H, C, g, l, u, xg)
        prev = self.u_app.copy()
        K = tb.K[k]
        ff = tb.du_ff[k]

        def fallback():
            return np.clip(prev - K @ z0 + ff, veh.u_min, veh.u_max)
        cmd = self._finish(prev + Z[0:3], ok, status, ms, iters, fallback, est, ref)
        self.u_app = cmd.u
        self.step_times_ms.append((time.perf_counter() - t_step) * 1e3)
        return cmd
