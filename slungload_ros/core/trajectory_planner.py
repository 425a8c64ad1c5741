"""Rest-to-rest trajectories as an optimal control problem (thesis Sec. 5-3, future work).

The thesis steps the set point and names trajectory generation as future work; the project's
minimum-jerk shaping (:mod:`.reference_shaping`) moves only the position set point and knows
nothing of the load. This planner solves, on the nonlinear model of Eq. 2-29
(:mod:`.model_casadi`), for the fastest move from a state at rest to rest at a goal::

    min  T + w sum_j |S (u_{j+1} - u_j)|^2
    s.t. x_{j+1} = RK4(x_j, u_j, T / N)                   (multiple shooting, j < N)
         x_0 = start,  x_N = goal at rest (no speed, no swing, level attitude states)
         |f_j - f_eq| <= b f_eq,  |phi_ref,j|, |theta_ref,j| <= a' (the tilt bounds)
         cos(theta_L) cos(phi_L) >= cos(s')          (the cable angle, at each node and
                                                       halfway through each interval)
         geofence_min <= p_Q,j <= geofence_max,  z_Q,j within the altitude band

with the inputs piecewise constant over N intervals of a free length T/N. The swing bound s'
is ``swing_max_rad`` less ``swing_margin_rad``, room for the tracking error. The tilt bound a'
is ``bound_margin`` of the vehicle's: a plan on the bounds would leave the tracking
controller no authority to correct the mismatch it meets. The thrust band b
(``thrust_band``, within ``bounds.thrust_*``) keeps the plan from buying horizontal
acceleration with climbs and dives at full thrust, which a minimum-time solution otherwise
does, and the altitude band (``altitude_band_m``) from dips that use the vertical
acceleration to retune the pendulum. ``S`` scales each input change (thrust per newton,
angles per tilt bound); the small weight ``w`` [s] removes the chattering a pure
minimum-time solution has on its singular arcs. Given a duration (``duration_s``), the
minimum time is solved first and the plan takes the longer of the two (minimum time comes
first).

Ipopt (through CasADi, exact Hessians of the SX expressions) is warm-started from the
minimum-jerk path of :mod:`.reference_shaping` with the quasi-static swing and attitude of
its acceleration. The NLP is built once per vehicle and node count
(:class:`TrajectoryPlanner`; :meth:`~TrajectoryPlanner.prepare` builds the solver ahead of
the first leg, which takes seconds), so one leg costs one Ipopt call; the start, goal,
bounds and geofence enter as variable bounds. A solve that fails, or runs past
``time_limit_s``, returns the minimum-jerk path instead (:attr:`Plan.optimal` False,
:attr:`Plan.status` saying why): the flight goes on as today.

The result is sampled at the control period: each sample is the nonlinear model integrated
from its interval's node with that interval's input, so the samples are the plan's own
trajectory, not an interpolation of it.
"""

from dataclasses import dataclass, field, replace
import math
import time
from typing import Optional, Sequence, Tuple

import casadi as ca
import numpy as np

from ..params.config import schema_defaults, schema_values
from .errors import ParameterError, SolverError, check_shape
from .model import N_INPUTS, N_STATES, hover_state
from .model_casadi import load_values, parametric_rk4_function, structure_key
from .params import VehicleParams
from .reference_shaping import MinJerkSegment, ShapingParams

__all__ = ['PlannerParams', 'Plan', 'PlanningError', 'TrajectoryPlanner', 'plan',
           'min_jerk_plan', 'bound_params']


#: Fraction of the swing bound imposed at the nodes and midpoints (see TrajectoryPlanner).
_SWING_TIGHTENING = 0.99


class PlanningError(SolverError):
    """A leg that cannot be planned at all (a goal outside the geofence, a bad start)."""


@dataclass(frozen=True)
@schema_defaults('controller.planner.', keys={'geofence_min_m': 'geofence.min_m',
                                              'geofence_max_m': 'geofence.max_m'})
class PlannerParams:
    """Settings of the planner (``controller.planner.*`` and ``geofence.*``).

    Attributes:
        swing_max_rad: The swing limit: bound on the cable angle from the vertical [rad].
        swing_margin_rad: The plan keeps this far inside the limit (tracking room) [rad].
        intervals: Shooting intervals N of one leg.
        duration_s: Given duration [s]; 0: minimum time.
        bound_margin: Fraction of the tilt bound the plan uses [1].
        thrust_band: The plan's thrust stays within this fraction of hover thrust [1].
        altitude_band_m: The plan's altitude stays within this of the start's and the goal's
            (between them on a climb) [m].
        rate_weight: Weight w of the scaled input changes [s].
        time_limit_s: Wall-time limit of one Ipopt solve [s].
        max_iter: Ipopt iteration limit.
        geofence_min_m, geofence_max_m: Box the quadrotor stays in, world [m], (3,).
        ts: Sampling period of the returned references [s] (the control period).
        shaping: Limits of the minimum-jerk fallback path (``controller.shaping.*``).
    """

    swing_max_rad: float
    swing_margin_rad: float
    intervals: int
    duration_s: float
    bound_margin: float
    thrust_band: float
    altitude_band_m: float
    rate_weight: float
    time_limit_s: float
    max_iter: int
    geofence_min_m: Tuple[float, float, float]
    geofence_max_m: Tuple[float, float, float]
    ts: float = 0.01
    shaping: ShapingParams = field(default_factory=lambda: ShapingParams(1.0, 1.2))

    @classmethod
    def from_params(cls, p: dict) -> 'PlannerParams':
        """From flat parameters (schema ranges; missing keys take the schema defaults).

        Raises:
            ParameterError: A bad value, or a geofence whose minimum is not below its maximum.
        """
        from .params import _float
        v = schema_values(cls, p)
        lo, hi = np.asarray(v['geofence_min_m'], float), np.asarray(v['geofence_max_m'], float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise ParameterError(f'geofence.min_m {lo.tolist()} must be below geofence.max_m '
                                 f'{hi.tolist()} on every axis (shape (3,))')
        return cls(ts=1.0 / _float(p, 'rates.control_hz', lo=0.0, strict_lo=True),
                   shaping=ShapingParams.from_params(p), **v)


@dataclass(frozen=True)
class Plan:
    """State and input references of one leg, sampled at the control period.

    Attributes:
        t: Sample times from the start of the leg [s], (n,); ``t[-1] >= duration_s``.
        x: States (n, 14) (the 14-state of :mod:`.model`); the last is the goal at rest.
        u: Absolute inputs [f N, phi_ref rad, theta_ref rad] (n, 3), held over each sample;
            the last is hover.
        duration_s: Time from the start to rest at the goal [s].
        optimal: True for the optimal plan, False for the minimum-jerk fallback.
        status: Ipopt's return status, or why the fallback was taken.
        planner_time_ms: Wall time of the planning [ms].
        iterations: Ipopt iterations (0 for the fallback).
        min_time_s: The minimum time under the plan's bounds [s]; None for the fallback.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    duration_s: float
    optimal: bool
    status: str
    planner_time_ms: float
    iterations: int = 0
    min_time_s: Optional[float] = None

    @property
    def ts(self) -> float:
        """Sampling period [s]."""
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.0

    def index(self, tau: float) -> int:
        """The sample holding at ``tau`` [s] after the start, clamped to the plan."""
        if self.t.size < 2:
            return 0
        return int(min(max(math.floor(tau / self.ts + 1e-9), 0), self.t.size - 1))


#: A thrust or altitude band this wide is no band: the thrust bounds and the geofence bind.
_NO_BAND = 1.0e3


def bound_params(params: PlannerParams) -> PlannerParams:
    """The settings whose minimum time is the limit of a leg under the flight's bounds.

    A plan flies within the planner's own restrictions: a fraction of the tilt bound
    (``bound_margin``), a swing margin, a thrust band and an altitude band, and a smoothness
    term that trades time for calm inputs. None of these is a bound of the vehicle or of the
    task, and each makes the plan slower. The limit a transport time is read against drops
    them all: tilt and thrust up to ``bounds.*`` (the aggressive tilt for ltv_mpc), the cable
    up to ``swing_max_rad`` itself, anywhere in the geofence, and time alone as the cost.
    No controller flying those bounds can arrive sooner, except within the arrival band.
    """
    return replace(params, bound_margin=1.0, swing_margin_rad=0.0, rate_weight=0.0,
                   thrust_band=_NO_BAND, altitude_band_m=_NO_BAND)


def _check_point(name: str, p, size: int = 3) -> np.ndarray:
    a = np.asarray(p, dtype=float)
    check_shape(name, a, (size,))
    if not np.all(np.isfinite(a)):
        raise PlanningError(f'{name} {a.tolist()} must be finite')
    return a


def _accel_guess(vehicle: VehicleParams, params: PlannerParams) -> float:
    """An acceleration [m/s^2] that the bounds allow with room: the guess's and the
    fallback's when no shaping limit is set."""
    gain = min(vehicle.roll.dc_gain, vehicle.pitch.dc_gain)
    tilt = math.tan(gain * vehicle.angle_max * params.bound_margin)
    return 0.6 * vehicle.g * min(tilt, math.tan(params.swing_max_rad))


def _quasi_static(vehicle: VehicleParams, pos, vel, acc) -> Tuple[np.ndarray, np.ndarray]:
    """States and inputs (n, 14), (n, 3) of a path (n, 3) flown with the load hanging at the
    quasi-static angle of its acceleration and the attitude in steady state."""
    g = vehicle.g
    n = pos.shape[0]
    x = np.zeros((n, N_STATES))
    x[:, 0:3] = pos
    x[:, 5:8] = vel
    # The cable lines up with the specific force: the load lags behind the acceleration
    # (Eq. 2-16 signs: +x acceleration swings phi_L negative, +y swings theta_L negative).
    x[:, 3] = -np.arctan2(acc[:, 1], g)
    x[:, 4] = -np.arctan2(acc[:, 0], g)
    u = np.zeros((n, N_INPUTS))
    u[:, 0] = (vehicle.m_q + vehicle.m_l) * np.sqrt(g ** 2 + np.sum(acc[:, :2] ** 2, axis=1))
    # Pitch tilts the thrust to +x, roll to -y (Eq. 2-28 at psi = 0).
    u[:, 1] = -np.arctan2(acc[:, 1], g) / vehicle.roll.dc_gain
    u[:, 2] = np.arctan2(acc[:, 0], g) / vehicle.pitch.dc_gain
    for ref, model, cols in ((u[:, 1], vehicle.roll, slice(10, 12)),
                             (u[:, 2], vehicle.pitch, slice(12, 14))):
        x[:, cols] = -np.outer(ref, np.linalg.solve(model.A, model.B))
    u = np.clip(u, vehicle.u_min, vehicle.u_max)
    return x, u


def min_jerk_plan(start, goal, vehicle: VehicleParams, params: PlannerParams,
                  status: str = 'min_jerk', planner_time_ms: float = 0.0) -> Plan:
    """The fallback: today's minimum-jerk shaping path (:mod:`.reference_shaping`) as a plan.

    Its duration is the shaper's for the distance (``controller.shaping.*``; with shaping off,
    the acceleration :func:`_accel_guess` allows); the states are the path's position and
    velocity with the quasi-static swing, the inputs their feedforward.

    Args:
        start: Start position [m] (3,).
        goal: Goal position [m] (3,).
        vehicle: Limits and model.
        params: Planner settings (sampling period and shaping limits).
        status: Why this plan is returned, for :attr:`Plan.status`.
        planner_time_ms: Time already spent [ms], reported in the plan.
    """
    p0, p1 = _check_point('start', start), _check_point('goal', goal)
    dist = float(np.linalg.norm(p1 - p0))
    shape = params.shaping if params.shaping.enabled \
        else ShapingParams(0.0, _accel_guess(vehicle, params))
    T = max(shape.duration(dist), params.ts)
    seg = MinJerkSegment(0.0, p0, np.zeros(3), np.zeros(3), p1, T)
    n = int(math.ceil(T / params.ts - 1e-9)) + 1
    t = np.arange(n) * params.ts
    pos, vel, acc = (np.array(a) for a in zip(*(seg.sample(s) for s in t)))
    x, u = _quasi_static(vehicle, pos, vel, acc)
    x[-1] = hover_state(p1)
    u[-1] = vehicle.u_eq
    return Plan(t, x, u, T, False, status, planner_time_ms)


class TrajectoryPlanner:
    """The NLP of the module docstring, built once for a vehicle and a node count.

    Thread use: :meth:`plan` holds no state between calls except the compiled solver, so a
    node may call it from a worker thread, off the control loop (one call at a time).

    The masses and the cable length are parameters of the NLP, not constants: one planner
    (one Ipopt build, 2-3 s) plans for every load of the vehicle (``plan(..., vehicle=)``),
    so a load identified in flight is planned for at once.

    Args:
        vehicle: Model parameters and the bounds to plan within (``angle_max``, thrust).
        intervals: Shooting intervals N.
    """

    def __init__(self, vehicle: VehicleParams, intervals: int):
        if intervals < 2:
            raise ParameterError(f'controller.planner.intervals: must be >= 2, got {intervals}')
        self.vehicle = vehicle
        self.key = structure_key(vehicle)
        self.N = int(intervals)
        N, nx, nu = self.N, N_STATES, N_INPUTS
        F = parametric_rk4_function(vehicle, 1)
        X = ca.SX.sym('X', nx, N + 1)
        U = ca.SX.sym('U', nu, N)
        T = ca.SX.sym('T')
        q = ca.SX.sym('q', 3)
        self._rate = ca.SX.sym('w')
        scale = np.array([1.0, 1.0 / vehicle.angle_max, 1.0 / vehicle.angle_max])
        h = T / N
        Fm = F.map(N)
        Q = ca.repmat(q, 1, N)
        defects = Fm(X[:, :N], U, ca.repmat(h, 1, N), Q) - X[:, 1:]
        # The swing bound at the nodes alone lets the swing peak between them: it is also
        # imposed halfway through each interval, and both at _SWING_TIGHTENING of the bound,
        # which measured keeps the samples in between within it. The position box
        # (geofence, altitude band) is imposed halfway as well.
        mid = Fm(X[:, :N], U, ca.repmat(0.5 * h, 1, N), Q)
        cable = ca.horzcat(ca.cos(X[3, 1:]) * ca.cos(X[4, 1:]),
                           ca.cos(mid[3, :]) * ca.cos(mid[4, :]))
        dU = (U[:, 1:] - U[:, :-1]) * ca.repmat(ca.DM(scale), 1, N - 1)
        cost = T + self._rate * ca.sumsqr(dU)
        z = ca.vertcat(ca.vec(X), ca.vec(U), T)
        g = ca.vertcat(ca.vec(defects), ca.vec(cable), ca.vec(mid[0:3, :]))
        self._n_defects = nx * N
        nlp = {'x': z, 'f': cost, 'g': g, 'p': ca.vertcat(self._rate, q)}
        self._opts = {'ipopt.print_level': 0, 'print_time': False, 'ipopt.sb': 'yes',
                      'ipopt.tol': 1e-6, 'ipopt.acceptable_tol': 1e-4,
                      'ipopt.mu_strategy': 'adaptive', 'expand': True}
        self._nlp = nlp
        self._solvers = {}
        self._F = F

    def prepare(self, params: PlannerParams) -> None:
        """Build the Ipopt solver for ``params`` now (seconds), not at the first leg."""
        self._solver(params.max_iter, params.time_limit_s)

    def _solver(self, max_iter: int, time_limit_s: float) -> ca.Function:
        key = (int(max_iter), float(time_limit_s))
        if key not in self._solvers:
            opts = dict(self._opts)
            opts['ipopt.max_iter'] = int(max_iter)
            opts['ipopt.max_wall_time'] = float(time_limit_s)
            self._solvers[key] = ca.nlpsol('slungload_planner', 'ipopt', self._nlp, opts)
        return self._solvers[key]

    def _bounds(self, x0: np.ndarray, goal: np.ndarray, params: PlannerParams,
                t_bounds: Tuple[float, float], v: VehicleParams):
        N, nx = self.N, N_STATES
        lbX = np.full((nx, N + 1), -np.inf)
        ubX = np.full((nx, N + 1), np.inf)
        lbX[0:3, :] = np.asarray(params.geofence_min_m, float)[:, None]
        ubX[0:3, :] = np.asarray(params.geofence_max_m, float)[:, None]
        band = params.altitude_band_m
        lbX[2, :] = np.maximum(lbX[2, :], min(x0[2], goal[2]) - band)
        ubX[2, :] = np.minimum(ubX[2, :], max(x0[2], goal[2]) + band)
        swing = params.swing_max_rad - params.swing_margin_rad
        lbX[3:5, :] = -swing
        ubX[3:5, :] = swing
        box_lo, box_hi = lbX[0:3, 0:1].copy(), ubX[0:3, 0:1].copy()
        lbX[:, 0] = ubX[:, 0] = x0
        lbX[:, N] = ubX[:, N] = hover_state(goal)
        k = params.bound_margin
        band = params.thrust_band * v.f_eq
        lo_u = np.array([max(v.f_min, v.f_eq - band), -k * v.angle_max, -k * v.angle_max])
        hi_u = np.array([min(v.f_max, v.f_eq + band), k * v.angle_max, k * v.angle_max])
        lbz = np.concatenate([lbX.ravel(order='F'), np.tile(lo_u, N), [t_bounds[0]]])
        ubz = np.concatenate([ubX.ravel(order='F'), np.tile(hi_u, N), [t_bounds[1]]])
        lbg = np.concatenate([np.zeros(self._n_defects),
                              np.full(2 * N, math.cos(_SWING_TIGHTENING * swing)),
                              np.tile(box_lo, (1, N)).ravel(order='F')])
        ubg = np.concatenate([np.zeros(self._n_defects), np.full(2 * N, np.inf),
                              np.tile(box_hi, (1, N)).ravel(order='F')])
        return lbz, ubz, lbg, ubg

    def _guess(self, x0: np.ndarray, goal: np.ndarray, params: PlannerParams,
               v: VehicleParams) -> np.ndarray:
        N = self.N
        dist = float(np.linalg.norm(goal - x0[0:3]))
        T = max(ShapingParams(0.0, _accel_guess(v, params)).duration(dist), 0.2)
        seg = MinJerkSegment(0.0, x0[0:3], np.zeros(3), np.zeros(3), goal, T)
        t = np.linspace(0.0, T, N + 1)
        pos, vel, acc = (np.array(a) for a in zip(*(seg.sample(s) for s in t)))
        x, u = _quasi_static(v, pos, vel, acc)
        x[0] = x0
        x[-1] = hover_state(goal)
        return np.concatenate([x.ravel(), u[:N].ravel(), [T]])

    def _solve(self, x0, goal, params: PlannerParams, t_bounds, z0, budget_s, v):
        lbz, ubz, lbg, ubg = self._bounds(x0, goal, params, t_bounds, v)
        solver = self._solver(params.max_iter, params.time_limit_s)
        r = solver(x0=np.clip(z0, lbz, ubz), lbx=lbz, ubx=ubz, lbg=lbg, ubg=ubg,
                   p=np.concatenate([[params.rate_weight], load_values(v)]))
        st = solver.stats()
        # Ipopt relaxes each bound by 1e-8 of its value; project back onto the bounds.
        z = np.clip(np.array(r['x']).ravel(), lbz, ubz)
        return z, bool(st['success']), str(st['return_status']), int(st.get('iter_count', 0))

    def plan(self, start, goal, params: PlannerParams,
             vehicle: Optional[VehicleParams] = None) -> Plan:
        """The plan from ``start`` to rest at ``goal`` (see the module docstring).

        Args:
            start: Start position [m] (3,) (at rest, no swing), or a full 14-state at rest.
            goal: Goal position [m] (3,).
            params: Planner settings; ``intervals`` must be this planner's N.
            vehicle: The vehicle to plan for (None: the planner's own); its masses and cable
                length may differ from the planner's, nothing else (:func:`structure_key`).

        Returns:
            The optimal plan, or the minimum-jerk fallback (``optimal`` False) when Ipopt
            fails or exceeds ``params.time_limit_s``.

        Raises:
            PlanningError: Start or goal outside the geofence, or not finite.
        """
        t0 = time.perf_counter()
        v = self.vehicle if vehicle is None else vehicle
        if v is not self.vehicle and structure_key(v) != self.key:
            raise ParameterError('this planner was built for another vehicle: only the masses '
                                 'and the cable length may differ')
        if params.intervals != self.N:
            raise ParameterError(f'controller.planner.intervals: this planner has N = {self.N}, '
                                 f'got {params.intervals}')
        s = np.asarray(start, dtype=float).ravel()
        x0 = hover_state(_check_point('start', s)) if s.size == 3 \
            else _check_point('start', s, N_STATES)
        goal = _check_point('goal', goal)
        lo, hi = np.asarray(params.geofence_min_m), np.asarray(params.geofence_max_m)
        for name, p in (('start', x0[0:3]), ('goal', goal)):
            if np.any(p < lo) or np.any(p > hi):
                raise PlanningError(f'{name} {p.tolist()} is outside the geofence '
                                    f'{lo.tolist()} .. {hi.tolist()}')
        if float(np.linalg.norm(goal - x0[0:3])) < 1e-6 and not np.any(x0[3:]):
            return min_jerk_plan(x0[0:3], goal, v, params, 'at_goal')

        def spent():
            return time.perf_counter() - t0

        z0 = self._guess(x0, goal, params, v)
        z, ok, status, iters = self._solve(x0, goal, params, (0.05, 600.0), z0,
                                           params.time_limit_s - spent(), v)
        if not ok:
            return min_jerk_plan(x0[0:3], goal, v, params,
                                 f'fallback:{status}', spent() * 1e3)
        t_min = float(z[-1])
        if params.duration_s > t_min:
            # Minimum time came first; the given duration is met with the smoothest inputs.
            z2, ok2, status2, it2 = self._solve(
                x0, goal, params, (params.duration_s, params.duration_s), z,
                params.time_limit_s - spent(), v)
            iters += it2
            if not ok2:
                return min_jerk_plan(x0[0:3], goal, v, params,
                                     f'fallback:{status2}', spent() * 1e3)
            z, status = z2, status2
        plan = self._sampled(z, goal, params, status, iters, t_min, v)
        return replace(plan, planner_time_ms=spent() * 1e3)

    def _sampled(self, z, goal, params: PlannerParams, status, iters, t_min,
                 v: VehicleParams) -> Plan:
        N, nx, nu = self.N, N_STATES, N_INPUTS
        X = z[:nx * (N + 1)].reshape(N + 1, nx)
        U = z[nx * (N + 1):nx * (N + 1) + nu * N].reshape(N, nu)
        T = float(z[-1])
        h = T / N
        ts = params.ts
        n = int(math.ceil(T / ts - 1e-9)) + 1
        t = np.arange(n) * ts
        j = np.minimum((t / h).astype(int), N - 1)
        tau = t - j * h
        inside = t < T - 1e-9
        xs = np.tile(hover_state(goal), (n, 1))
        us = np.tile(v.u_eq, (n, 1))
        if inside.any():
            ji = j[inside]
            Fm = self._F.map(int(inside.sum()))
            q = np.tile(load_values(v)[:, None], (1, int(inside.sum())))
            xs[inside] = np.array(Fm(X[ji].T, U[ji].T, tau[inside][None, :], q)).T
            # Each sample holds the plan's mean input over its period: a sample that straddles
            # a node (or the end) then misses the plan's next sample by a second-order term
            # only, where the input at its start would miss it by the whole input step.
            edges = np.append(np.arange(N + 1) * h, np.inf)
            uext = np.vstack([U, v.u_eq])
            for k in np.nonzero(inside)[0]:
                a, b = t[k], t[k] + ts
                w = np.clip(np.minimum(edges[1:], b) - np.maximum(edges[:-1], a), 0.0, None)
                us[k] = w @ uext / ts
        return Plan(t, xs, us, T, True, status, 0.0, iters, t_min)


_PLANNERS = {}


def _planner(vehicle: VehicleParams, intervals: int) -> TrajectoryPlanner:
    key = structure_key(vehicle) + (int(intervals),)
    if key not in _PLANNERS:
        if len(_PLANNERS) >= 4:
            _PLANNERS.pop(next(iter(_PLANNERS)))
        _PLANNERS[key] = TrajectoryPlanner(vehicle, intervals)
    return _PLANNERS[key]


def plan(start: Sequence[float], goal: Sequence[float], vehicle: VehicleParams,
         params: PlannerParams) -> Plan:
    """One leg from ``start`` to rest at ``goal`` (:meth:`TrajectoryPlanner.plan`), with the
    NLP compiled once per vehicle (whatever its load) and node count and reused."""
    return _planner(vehicle, params.intervals).plan(start, goal, params, vehicle)
