"""Closed loop faster than real time, with no ROS and no sockets (`slungload evaluate`).

The nonlinear plant (Eq. 2-29) is integrated with RK4 at ``plant_hz``; motion capture is
sampled at ``rates.mocap_hz`` and attitude telemetry at ``rates.attitude_hz``, both with
Gaussian noise; the dual-rate Kalman filter and the controller run at ``rates.control_hz``
and the command is held between control steps. This is the same core the nodes run.
"""

from collections import deque
from dataclasses import dataclass, field
import time
from typing import Callable, Dict, Optional

import numpy as np

from ..core.commands import Reference
from ..core.errors import ParameterError
from ..core.estimator import ATTITUDE, MOCAP
from ..core.factory import build_controller, build_estimator, build_model
from ..core.kinematics import swing_angles
from ..core.metrics import cable_angle, percentiles, step_metrics, windup_overshoot
from ..core.model import N_STATES, Disturbance, SlungLoadModel, hover_state
from ..core.params import ControllerParams, EstimatorParams, VehicleParams, rates
from ..core.integral_hold import IntegralHold, IntegralHoldParams
from ..core.reference_shaping import ReferenceShaper, ShapingParams
from ..core.transport_metrics import (MetricsParams, TransportLeg, altitude_figures,
                                      bound_dict, bound_share, transport_figures)
from ..core.swing_bias import cable_taut
from .robust import NOMINAL, Mismatch

__all__ = ['Scenario', 'Trace', 'run_closed_loop', 'step_scenario', 'disturbance_scenario',
           'summarise']


@dataclass
class Scenario:
    """What the plant does and what the controller is asked to do.

    Attributes:
        name: 'step' or 'disturbance'.
        x0: Initial 14-state of the plant.
        reference: Set point as a function of time [s] -> position (3,).
        duration_s: Simulated time [s].
        input_offset: Disturbance on u as a function of time -> (3,) [N, rad, rad].
        info: Scenario constants used by the metrics.
        on_step: Called with (t, controller) before each control step, outside its timing
            (the transport scenario hands the LTV MPC its plan here).
    """

    name: str
    x0: np.ndarray
    reference: Callable[[float], np.ndarray]
    duration_s: float
    input_offset: Optional[Callable[[float], np.ndarray]] = None
    info: Dict[str, float] = field(default_factory=dict)
    on_step: Optional[Callable[[float, object], None]] = None


@dataclass
class Trace:
    """Time series of one closed-loop run, one row per control step."""

    t: np.ndarray
    x: np.ndarray            # plant state (n, 14)
    load: np.ndarray         # load position (n, 3)
    attitude: np.ndarray     # achieved roll, pitch (n, 2)
    u: np.ndarray            # applied command (n, 3)
    u_hat: np.ndarray        # estimated effective input (n, 3), nan without it
    xi_hat: np.ndarray       # estimate (n, 14)
    ref: np.ndarray          # set point (n, 3)
    disturbance: np.ndarray  # input offset (n, 3)
    solve_ms: np.ndarray
    fallbacks: int
    wall_time_s: float
    u_min: np.ndarray
    u_max: np.ndarray
    u_eq: np.ndarray = None  # the model's hover input (3,)
    step_ms: np.ndarray = None  # wall time of each whole controller step [ms]
    step_cpu_ms: np.ndarray = None  # its thread CPU time [ms] (what preemption leaves out)


def _p(p, key, default):
    return p.get(key, default)


def step_scenario(p: dict, vehicle: VehicleParams) -> Scenario:
    """Hover at start with the thesis's initial swing, then a step in x_ref and y_ref."""
    start = np.asarray(_p(p, 'evaluate.step.start_m', [0.0, 0.0, 1.0]), dtype=float)
    step = np.asarray(_p(p, 'evaluate.step.step_m', [1.0, 1.0, 0.0]), dtype=float)
    t_step = float(_p(p, 'evaluate.step.t_step_s', 0.0))
    x0 = hover_state(start, float(_p(p, 'evaluate.step.theta_l0_rad', np.pi / 10)),
                     float(_p(p, 'evaluate.step.phi_l0_rad', -np.pi / 10)))
    target = start + step
    duration = float(_p(p, 'evaluate.step.duration_s', 30.0))
    if not duration > t_step:
        raise ParameterError(f'evaluate.step.duration_s: the run must outlast the step '
                             f'(t_step_s {t_step}), got {duration}')
    return Scenario('step', x0, lambda t: target if t >= t_step else start, duration,
                    info={'t_step': t_step, 'start': start, 'target': target})


def disturbance_scenario(p: dict, vehicle: VehicleParams) -> Scenario:
    """Hover; a ramp on phi_ref rises, holds and is removed (Sec. 3-8-4)."""
    start = np.asarray(_p(p, 'evaluate.disturbance.start_m', [0.0, 0.0, 1.0]), dtype=float)
    t0 = float(_p(p, 'evaluate.disturbance.ramp_start_s', 5.0))
    t1 = float(_p(p, 'evaluate.disturbance.ramp_end_s', 15.0))
    t2 = float(_p(p, 'evaluate.disturbance.off_s', 20.0))
    amp = float(_p(p, 'evaluate.disturbance.amplitude_rad', np.deg2rad(2.0)))
    duration = float(_p(p, 'evaluate.disturbance.duration_s', 40.0))
    if not t0 < t1 <= t2 < duration:
        raise ParameterError(f'evaluate.disturbance: need ramp_start_s < ramp_end_s <= off_s '
                             f'< duration_s, got {t0}, {t1}, {t2}, {duration}')

    def offset(t):
        if t < t0 or t >= t2:
            return np.zeros(3)
        return np.array([0.0, amp * min(1.0, (t - t0) / (t1 - t0)), 0.0])
    return Scenario('disturbance', hover_state(start), lambda t: start, duration, offset,
                    info={'t_on': t0, 't_off': t2, 'start': start})


def run_closed_loop(p: dict, scenario: Scenario, kind: str = None, feedback: str = None,
                    mass_mismatch: float = None,
                    progress: Optional[Callable[[float], None]] = None,
                    shaping: Optional[ShapingParams] = None,
                    integral_hold: Optional[IntegralHoldParams] = None,
                    mismatch: Optional[Mismatch] = None) -> Trace:
    """Run one scenario and return its trace.

    Args:
        p: Flat parameters (vehicle, estimator, controller, evaluate).
        scenario: See :func:`step_scenario`, :func:`disturbance_scenario`.
        kind: Controller override ('lqi', 'mpc_i', 'mpc_du').
        feedback: Feedback override ('error', 'position').
        mass_mismatch: Plant quadrotor mass is (1 + this) times the model's.
        progress: Called with the fraction done, about 20 times per run.
        shaping: Move the set point to each new scenario reference along the controller
            node's minimum-jerk path (:mod:`slungload_ros.core.reference_shaping`); None
            (default) steps it, as the thesis's Sec. 3-8 scenarios do.
        integral_hold: Hold the position integral of LQI and MPC-I on the axes whose set
            point moves, as the controller node does (:mod:`slungload_ros.core.integral_hold`);
            None (default) integrates throughout, as the thesis.
        mismatch: How else the plant differs from the model (:mod:`slungload_ros.sim.robust`);
            None: only in the quadrotor mass.
    """
    mis = NOMINAL if mismatch is None else mismatch
    vehicle = VehicleParams.from_params(p)
    ctrl_p = ControllerParams.from_params(p, kind=kind, feedback=feedback)
    est_p = EstimatorParams.from_params(p)
    control_hz, mocap_hz, att_hz = rates(p)
    plant_hz = float(_p(p, 'evaluate.plant_hz', 1000.0))
    mm = float(_p(p, 'evaluate.mass_mismatch', 0.1)) if mass_mismatch is None else mass_mismatch
    if mm <= -1.0:
        raise ParameterError(f'mass_mismatch: plant mass must stay positive, got {mm}')
    sub = int(round(plant_hz / control_hz))
    if sub < 1 or abs(sub * control_hz - plant_hz) > 1e-6:
        raise ParameterError(f'evaluate.plant_hz: must be a multiple of rates.control_hz '
                             f'({plant_hz} vs {control_hz})')
    dt = 1.0 / plant_hz
    ts = 1.0 / control_hz
    mocap_every = max(1, int(round(plant_hz / mocap_hz)))
    att_every = max(1, int(round(plant_hz / att_hz)))
    rng = np.random.default_rng(int(_p(p, 'evaluate.seed', 1)))
    sig_m = float(_p(p, 'evaluate.mocap_noise_m', 0.001)) if mis.mocap_noise_m is None \
        else mis.mocap_noise_m
    sig_a = float(_p(p, 'evaluate.attitude_noise_rad', 0.001))

    model = build_model(vehicle, ctrl_p)
    ctrl = build_controller(vehicle, ctrl_p, model)
    kf = build_estimator(vehicle, ctrl_p, est_p, model)
    dist = Disturbance(pivot_offset=np.asarray(mis.pivot_offset_m, dtype=float))
    plant = SlungLoadModel(mis.plant_vehicle(vehicle.with_masses(m_q=vehicle.m_q * (1.0 + mm))),
                           dist)
    kernel = str(_p(p, 'evaluate.plant_kernel', 'compiled'))
    if kernel == 'compiled':
        # Imported here: numba's import costs about 0.4 s, which no other command should pay.
        from .compiled_model import CompiledModel
        compiled = CompiledModel(plant)

        def step_plant(x0, us, offs):
            return compiled.steps(x0, us, dt, offs)
    elif kernel == 'python':
        def step_plant(x0, us, offs):
            xs = np.empty((us.shape[0], N_STATES))
            for j in range(us.shape[0]):
                if scenario.input_offset is not None:
                    dist.input_offset = offs[j].copy()
                x0 = xs[j] = plant.step(x0, us[j], dt)
            return xs
    else:
        raise ParameterError(f'evaluate.plant_kernel: compiled or python, got {kernel!r}')

    x = scenario.x0.copy()
    u = vehicle.u_eq.copy()
    shaper = None
    if shaping is not None and shaping.enabled:
        shaper = ReferenceShaper(shaping)
        # As the controller node does: the set point starts where the vehicle is.
        shaper.reset(scenario.x0[0:3])
    hold = IntegralHold(integral_hold) \
        if integral_hold is not None and integral_hold.enabled else None
    ctrl.reset(u) if ctrl.kind in ('mpc_du', 'ltv_mpc') else ctrl.reset()
    n_ctrl = int(round(scenario.duration_s * control_hz))
    rec_t = np.empty(n_ctrl)
    rec_x = np.empty((n_ctrl, N_STATES))
    rec_load = np.empty((n_ctrl, 3))
    rec_att = np.empty((n_ctrl, 2))
    rec_u = np.empty((n_ctrl, 3))
    rec_uh = np.full((n_ctrl, 3), np.nan)
    rec_xh = np.empty((n_ctrl, N_STATES))
    rec_ref = np.empty((n_ctrl, 3))
    rec_d = np.zeros((n_ctrl, 3))
    rec_step_ms = np.empty(n_ctrl)
    rec_step_cpu_ms = np.empty(n_ctrl)

    # The measurement noise of the whole run, drawn at once in the order the samples are
    # taken (per plant step: the mocap frame's 3 + 3, then the attitude's 2), which is the
    # sequence rng.normal(0, sigma, n) per sample gave: normal is loc + scale * z.
    lat = mis.mocap_latency_s
    n_plant = n_ctrl * sub
    n_draws = 6 * (n_plant // mocap_every + 1 + (lat > 0.0)) + 2 * (n_plant // att_every + 1)
    noise = rng.standard_normal(n_draws)
    cursor = [0]

    # Mocap frames on their way to the filter: (arrival time, stamp, values).
    frames = deque()
    # Commands on their way to the plant: (when sent, u); the plant applies the newest one
    # sent at least command_delay_s ago.
    sent = deque([(-np.inf, u.copy())])

    def measure(tp, xp, mocap=True, attitude=True, newest=True):
        # What the motion capture and the attitude telemetry report of the plant state xp
        # at tp. An attitude sample that is not the newest before the next filter step is
        # drawn but not handed over: the filter keeps only the newest of each kind
        # (DualRateKalman.add_measurement), so it would be replaced unread.
        k = cursor[0]
        if mocap:
            pq = xp[0:3] + sig_m * noise[k:k + 3]
            pl = plant.load_position(xp) + sig_m * noise[k + 3:k + 6]
            k += 6
            th, ph = swing_angles(pq, pl)
            taut = cable_taut(pq, pl, vehicle.l, est_p.swing_bias.taut_ratio)
            frames.append((tp + lat, tp, [pq[0], pq[1], pq[2], th, ph], taut))
        while frames and frames[0][0] <= tp + 1e-12:
            _, stamp, values, taut = frames.popleft()
            kf.add_measurement(MOCAP, stamp, values, taut)
        if attitude:
            if newest:
                kf.add_measurement(ATTITUDE, tp,
                                   np.asarray(plant.attitude(xp)) + sig_a * noise[k:k + 2])
            k += 2
        cursor[0] = k
    # As the estimator node does, the filter starts from the first measurements (here those
    # of the state the loop starts in, as though the vehicle had been there before), not
    # from zero, which put it 1 m below its estimate and the first commands at the bound.
    if lat > 0.0:
        # The frame that reaches the filter at the start was taken mocap_latency_s earlier.
        measure(-lat, x, attitude=False)
    measure(0.0, x)
    us = np.empty((sub, 3))
    offs = np.zeros((sub, 3))
    wall0 = time.perf_counter()
    i_plant = 0
    for k in range(n_ctrl):
        t = k * ts
        est = kf.step(t, u)
        target = np.asarray(scenario.reference(t), dtype=float)
        sp = target if shaper is None else shaper.update(t, target)
        held = None
        if hold is not None:
            held = hold.update(t, sp, est.xi[0:3], shaper is not None and shaper.moving)
        ref = Reference(sp, vehicle.yaw, held)
        if scenario.on_step is not None:
            scenario.on_step(t, ctrl)
        t_ctrl, c_ctrl = time.perf_counter(), time.thread_time()
        cmd = ctrl.compute(est, ref)
        rec_step_ms[k] = (time.perf_counter() - t_ctrl) * 1e3
        rec_step_cpu_ms[k] = (time.thread_time() - c_ctrl) * 1e3
        u = cmd.u
        sent.append((t, u.copy()))
        rec_t[k] = t
        rec_x[k] = x
        rec_load[k] = plant.load_position(x)
        rec_att[k] = plant.attitude(x)
        rec_u[k] = u
        if est.u_hat is not None:
            rec_uh[k] = est.u_hat
        rec_xh[k] = est.xi
        rec_ref[k] = ref.position
        if scenario.input_offset is not None:
            rec_d[k] = scenario.input_offset(t)
        # The inputs (and input offsets) of the plant steps up to the next control step.
        if mis.command_delay_s == 0.0 and scenario.input_offset is None:
            # Without a delay the command sent at t applies from t on, to every step.
            sent.popleft()
            us[:] = u
        else:
            for j in range(sub):
                tp = (i_plant + j) * dt
                if scenario.input_offset is not None:
                    offs[j] = scenario.input_offset(tp)
                while len(sent) > 1 and sent[1][0] <= tp - mis.command_delay_s + 1e-12:
                    sent.popleft()
                us[j] = sent[0][1]
        if scenario.input_offset is not None:
            dist.input_offset = offs[-1].copy()
        xs = step_plant(x, us, offs)
        i_end = i_plant + sub
        i_att = i_end - i_end % att_every   # the newest attitude sample before the next step
        for j in range(sub):
            i_plant += 1
            mocap = i_plant % mocap_every == 0
            if mocap or frames or i_plant == i_att:
                measure(i_plant * dt, xs[j], mocap, i_plant % att_every == 0, i_plant == i_att)
            elif i_plant % att_every == 0:
                cursor[0] += 2   # an older attitude sample: its noise is drawn, not used
        x = xs[-1].copy()
        if progress is not None and k % max(1, n_ctrl // 20) == 0:
            progress(k / n_ctrl)
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(1.0)
    solve = np.asarray(ctrl.stats.solve_times_ms, dtype=float)
    return Trace(rec_t, rec_x, rec_load, rec_att, rec_u, rec_uh, rec_xh, rec_ref, rec_d, solve,
                 ctrl.stats.fallbacks, wall, vehicle.u_min, vehicle.u_max, vehicle.u_eq,
                 rec_step_ms, rec_step_cpu_ms)


def summarise(trace: Trace, scenario: Scenario, metrics: Optional[MetricsParams] = None,
              startup_s: float = 0.1) -> dict:
    """The metrics `slungload evaluate --json` prints.

    For the step scenario, rise, settling and overshoot are the worse of x and y
    (:mod:`slungload_ros.core.metrics`); the steady-state error is the norm of the mean 3-D
    position error over the last 3 s. The step is one transport leg, from the step to the
    end of the run, and the swing and altitude figures are those of
    :mod:`slungload_ros.core.transport_metrics` (``metrics``: default the schema's):
    ``initial_swing_deg`` (the swing the run starts with), ``max_swing_deg`` (from the first
    rise of the swing to arrival, so not the initial swing's decay), ``arrival_s`` and
    ``residual_swing_deg`` (the largest swing over ``metrics.residual_window_s`` after it).

    For the disturbance scenario, ``max_deviation_m`` is the largest y excursion while the
    ramp acts, ``windup_overshoot_m`` the excursion past the set point after it is removed
    (integral windup), ``settling_time_s`` the time after removal until y stays within 2 cm;
    rise time, percentage overshoot, arrival and residual swing are null (no transport) and
    ``max_swing_deg`` covers the whole run.

    Both: ``swing_after_settling_deg`` is the largest swing after settling;
    ``altitude_max_deviation_m`` and ``altitude_recovery_s`` the largest |z - z_ref| and the
    time until z stays within ``metrics.altitude_band_m``; ``input_at_bound_pct`` the share of
    control steps with each input at its bound; ``startup_thrust_excess_n`` the largest
    thrust command above the model's hover thrust over the first ``startup_s``. Swing is the
    cable angle from the vertical. Metrics that never happened (no settling) are null.
    """
    mp = metrics or MetricsParams()
    t = trace.t
    angle = cable_angle(trace.x[:, 3], trace.x[:, 4])
    swing = np.rad2deg(angle)
    out = {}
    if scenario.name == 'step':
        t_step = scenario.info['t_step']
        start, target = scenario.info['start'], scenario.info['target']
        ms = [step_metrics(t, trace.x[:, i], start[i], target[i], t_step)
              for i in (0, 1) if target[i] != start[i]]
        rise = max(m.rise_time_s for m in ms)
        settle = max(m.settling_time_s for m in ms)
        over = max(m.overshoot_pct for m in ms)
        tail = t >= t[-1] - 3.0
        sse = float(np.linalg.norm(np.mean(trace.x[tail, 0:3] - target, axis=0)))
        after = t >= (t_step + settle) if np.isfinite(settle) else np.zeros_like(t, bool)
        fig = transport_figures(t, trace.x[:, 0:3], angle,
                                [TransportLeg(t_step, float(t[-1]), tuple(target))], mp)
        out.update(rise_time_s=rise, settling_time_s=settle, overshoot_pct=over,
                   steady_state_error_m=sse, initial_swing_deg=fig.initial_swing_deg,
                   max_swing_deg=fig.max_swing_deg, arrival_s=fig.arrival_s,
                   residual_swing_deg=fig.residual_swing_deg)
        alt = fig.altitude
    else:
        t_on, t_off = scenario.info['t_on'], scenario.info['t_off']
        start = scenario.info['start']
        e = trace.x[:, 1] - start[1]
        during = (t >= t_on) & (t < t_off)
        i_max = np.argmax(np.abs(e[during]))
        dev = float(e[during][i_max])
        wind = windup_overshoot(t, e, t_off, np.sign(dev))
        # Back inside a 2 cm band around the set point after removal, and staying there.
        back = np.abs(e) <= 0.02
        after_off = t >= t_off
        bad = np.nonzero(after_off & ~back)[0]
        settle = 0.0 if bad.size == 0 else (
            float(t[bad[-1] + 1] - t_off) if bad[-1] + 1 < t.size else float('nan'))
        tail = t >= t[-1] - 3.0
        sse = float(np.linalg.norm(np.mean(trace.x[tail, 0:3] - start, axis=0)))
        after = t >= t_off + settle if np.isfinite(settle) else np.zeros_like(t, bool)
        # Rise and percentage overshoot describe a step; a disturbance has neither.
        out.update(rise_time_s=None, settling_time_s=settle, overshoot_pct=None,
                   steady_state_error_m=sse, max_deviation_m=abs(dev),
                   windup_overshoot_m=wind, initial_swing_deg=float(swing[0]),
                   max_swing_deg=float(swing.max()), arrival_s=None, residual_swing_deg=None)
        alt = altitude_figures(t, trace.x[:, 2], trace.ref[:, 2], mp.altitude_band_m)
    out['swing_after_settling_deg'] = float(swing[after].max()) if after.any() else float('nan')
    out['altitude_max_deviation_m'] = alt.max_deviation_m
    out['altitude_recovery_s'] = alt.recovery_time_s
    out['input_at_bound_pct'] = bound_dict(bound_share(trace.u, trace.u_min, trace.u_max,
                                                       mp.bound_margin))
    early = t < t[0] + startup_s
    hover = trace.u_eq[0] if trace.u_eq is not None else float('nan')
    out['startup_thrust_excess_n'] = float(np.max(trace.u[early, 0]) - hover)
    out['solve_time_ms'] = percentiles(trace.solve_ms)
    out['fallbacks'] = int(trace.fallbacks)
    out['sim_time_s'] = float(t[-1] + (t[1] - t[0]))
    out['wall_time_s'] = float(trace.wall_time_s)
    # JSON has no NaN: a metric that never happened (never settled) is null.
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
            for k, v in out.items()}
