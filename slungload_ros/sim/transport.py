"""The transport scenario of ``slungload evaluate --scenario transport`` (issue 16, no ROS).

One rest-to-rest leg of ``evaluate.transport.distance_m`` along ``direction`` from
``start_m``, with no initial swing, after ``t_move_s`` of hover. The plant's quadrotor is
``evaluate.mass_mismatch`` heavier than the model's and its pivot sits
``evaluate.transport.pivot_offset_m`` off the centre of mass; the controller knows neither.

The LTV MPC flies the plan of :mod:`slungload_ros.core.trajectory_planner`, made before the run
as a node makes it when the leg starts (``planner_time_ms``), and condensed along it
(``prepare_ms``) outside the control steps; the other controllers get the target at
``t_move_s``, through the minimum-jerk shaper with ``--shaping``.

The figures (:func:`summarise_transport`) come from :mod:`slungload_ros.core.transport_metrics`:
``transport_time_s`` is its arrival (within ``metrics.arrival_tolerance_m`` of the target with
the swing below ``metrics.arrival_swing_deg``, and staying) from the start of the move;
``max_swing_deg`` and ``residual_swing_deg`` are its transport and residual swings;
``max_tilt_deg`` is the largest achieved tilt of the plant, acos(cos phi cos theta);
``bound_violations`` counts the commands outside the controller's input bounds (the
aggressive tilt bound for ltv_mpc); ``solve_time_ms`` is the wall time of each whole
controller step from the start of the move (``step_cpu_ms`` its thread CPU time, which a busy
host's preemption does not inflate; ``qp_time_ms`` the QP's share); ``min_time_bound_s`` is
the planner's minimum time under the controller's bounds alone (:func:`bound_params`: none of
the plan's own margins, bands or smoothing), the limit every transport time can be read
against. ``prepare_ms`` is the time to linearise and
condense along the whole plan when it is given; ``online_condense_ms`` what linearising and
condensing one step's horizon alone costs (timed at ten samples of the plan), which each
control step would pay without the tables.
"""

from dataclasses import replace
import math
from typing import Optional, Tuple

import numpy as np

from ..core.errors import ParameterError
from ..core.metrics import cable_angle, percentiles
from ..core.model import hover_state
from ..core.params import ControllerParams, VehicleParams
from ..core.trajectory_planner import Plan, PlannerParams, TrajectoryPlanner, bound_params
from ..core.transport_metrics import MetricsParams, TransportLeg, transport_figures
from ..params.schema import load_schema
from .offline import Scenario, Trace, run_closed_loop
from .robust import Mismatch

__all__ = ['TransportRun', 'transport_scenario', 'run_transport', 'summarise_transport']


def _value(p: dict, key: str):
    return load_schema().defs[key].check(p[key]) if key in p else load_schema().default(key)


class TransportRun:
    """What one transport run produced: the trace, its scenario, the plan and the figures.

    Attributes:
        trace: The closed-loop trace.
        scenario: The scenario.
        plan: The LTV MPC's plan (None for the other controllers).
        summary: :func:`summarise_transport` of the run.
    """

    def __init__(self, trace: Trace, scenario: Scenario, plan: Optional[Plan], summary: dict):
        self.trace = trace
        self.scenario = scenario
        self.plan = plan
        self.summary = summary


def transport_scenario(p: dict, distance: Optional[float] = None) -> Scenario:
    """The leg of ``evaluate.transport.*`` (``distance`` [m] overrides ``distance_m``).

    Raises:
        ParameterError: A zero direction, or a distance that is not positive.
    """
    pre = 'evaluate.transport.'
    start = np.asarray(_value(p, pre + 'start_m'), dtype=float)
    direction = np.asarray(_value(p, pre + 'direction'), dtype=float)
    dist = float(_value(p, pre + 'distance_m') if distance is None else distance)
    if not dist > 0.0:
        raise ParameterError(f'--distance: must be > 0 m, got {dist}')
    norm = float(np.linalg.norm(direction))
    if norm == 0.0:
        raise ParameterError(f'{pre}direction: must not be zero, got {direction.tolist()}')
    target = start + dist * direction / norm
    t_move = float(_value(p, pre + 't_move_s'))
    duration = t_move + float(_value(p, pre + 'duration_s'))
    return Scenario('transport', hover_state(start),
                    lambda t: target if t >= t_move else start, duration,
                    info={'start': start, 'target': target, 't_move': t_move,
                          'distance': dist})


def _bounded(vehicle: VehicleParams, ctrl: ControllerParams) -> VehicleParams:
    """The vehicle with the bounds the controller flies within."""
    if ctrl.kind == 'ltv_mpc':
        return replace(vehicle, angle_max=ctrl.aggressive_angle_max)
    return vehicle


def run_transport(p: dict, kind: str, feedback: Optional[str] = None,
                  distance: Optional[float] = None, mass_mismatch: Optional[float] = None,
                  progress=None, shaping=None) -> TransportRun:
    """Fly the transport scenario with controller ``kind`` and return the run.

    Args:
        p: Flat parameters.
        kind: ``controller.type`` to fly.
        feedback: Feedback override.
        distance: Leg length [m] (None: ``evaluate.transport.distance_m``).
        mass_mismatch: Plant quadrotor mass factor - 1 (None: ``evaluate.mass_mismatch``).
        progress: Progress callback of :func:`~slungload_ros.sim.offline.run_closed_loop`.
        shaping: Minimum-jerk shaping of the set point (not with ltv_mpc, which flies its
            plan).

    Raises:
        ParameterError: ``shaping`` with ltv_mpc.
    """
    scenario = transport_scenario(p, distance)
    vehicle = VehicleParams.from_params(p)
    ctrl_p = ControllerParams.from_params(p, kind=kind, feedback=feedback)
    if kind == 'ltv_mpc' and shaping is not None and shaping.enabled:
        raise ParameterError('--shaping: ltv_mpc flies its plan, not a shaped set point')
    pp = ctrl_p.planner or PlannerParams.from_params(p)
    bounded = _bounded(vehicle, ctrl_p)
    planner = TrajectoryPlanner(bounded, pp.intervals)
    planner.prepare(pp)
    planner.prepare(replace(pp, time_limit_s=max(pp.time_limit_s, 20.0)))
    start, target = scenario.info['start'], scenario.info['target']
    # The limit is a figure of the scenario, not of a flight: it gets time to converge on a
    # busy host (a leg's own plan keeps the configured time limit).
    limit = planner.plan(start, target, replace(bound_params(pp),
                                                time_limit_s=max(pp.time_limit_s, 20.0)))
    plan = None
    state = {}
    if kind == 'ltv_mpc':
        plan = planner.plan(start, target, pp)
        t_move = scenario.info['t_move']

        def on_step(t, ctrl):
            # The tables are made once, outside the timed steps, as a node would make them
            # beside the planner when the leg starts.
            if 'tables' not in state:
                state['tables'] = ctrl.prepare(plan)
                ctrl.set_plan(state['tables'], t_move)
                # What the tables save: one step's linearisation and condensing on line.
                state['online'] = [ctrl.time_online_step(plan, k)
                                   for k in range(0, plan.t.size, max(1, plan.t.size // 10))]
            state['ctrl'] = ctrl
    else:
        def on_step(t, ctrl):
            state['ctrl'] = ctrl
    scenario = replace(scenario, on_step=on_step)
    mismatch = Mismatch('transport', pivot_offset_m=tuple(
        float(c) for c in _value(p, 'evaluate.transport.pivot_offset_m')))
    trace = run_closed_loop(p, scenario, kind, feedback, mass_mismatch, progress, shaping,
                            None, mismatch)
    ctrl = state['ctrl']
    online = percentiles(state['online']) if 'online' in state else None
    summary = summarise_transport(trace, scenario, MetricsParams.from_params(p), ctrl, plan,
                                  limit if limit.optimal else None,
                                  state['tables'].prepare_ms if 'tables' in state else None,
                                  math.degrees(pp.swing_max_rad))
    summary['online_condense_ms'] = online
    return TransportRun(trace, scenario, plan, summary)


def _tilt_deg(attitude: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.cos(attitude[:, 0]) * np.cos(attitude[:, 1]),
                                        -1.0, 1.0)))


def summarise_transport(trace: Trace, scenario: Scenario, metrics: MetricsParams, ctrl,
                        plan: Optional[Plan], limit: Optional[Plan],
                        prepare_ms: Optional[float], swing_limit_deg: float) -> dict:
    """The figures of the module docstring, as ``slungload evaluate --json`` prints them.

    Args:
        trace: The run.
        scenario: Its scenario (start, target, t_move).
        metrics: Thresholds of the figures.
        ctrl: The controller flown (its kind, bounds and counters).
        plan: The plan it flew, or None.
        limit: The minimum-time plan under the full bounds, or None if it failed.
        prepare_ms: Time to condense along the plan [ms], or None.
        swing_limit_deg: The planner's swing bound [deg], reported beside the swing.
    """
    t = trace.t
    angle = cable_angle(trace.x[:, 3], trace.x[:, 4])
    t_move = scenario.info['t_move']
    target = scenario.info['target']
    leg = TransportLeg(t_move, float(t[-1]), tuple(float(c) for c in target))
    fig = transport_figures(t, trace.x[:, 0:3], angle, [leg], metrics)
    moving = t >= t_move
    step = percentiles(trace.step_ms[moving]) if trace.step_ms is not None else None
    cpu = percentiles(trace.step_cpu_ms[moving]) if trace.step_cpu_ms is not None else None
    out = {
        'scenario': 'transport', 'controller': ctrl.kind,
        'distance_m': float(scenario.info['distance']),
        'transport_time_s': fig.arrival_s,
        'min_time_bound_s': None if limit is None else float(limit.duration_s),
        'plan_duration_s': None if plan is None else float(plan.duration_s),
        'max_swing_deg': fig.max_swing_deg,
        'swing_limit_deg': float(swing_limit_deg),
        'residual_swing_deg': fig.residual_swing_deg,
        'max_tilt_deg': float(_tilt_deg(trace.attitude[moving]).max()),
        'angle_bound_deg': math.degrees(float(ctrl.vehicle.angle_max)),
        'bound_violations': int(ctrl.stats.bound_violations),
        'fallbacks': int(trace.fallbacks),
        'overruns': int(ctrl.stats.overruns),
        'planner_time_ms': None if plan is None else float(plan.planner_time_ms),
        'planner_status': None if plan is None else plan.status,
        'plan_optimal': None if plan is None else bool(plan.optimal),
        'prepare_ms': prepare_ms,
        'solve_time_ms': step,
        'step_cpu_ms': cpu,
        'qp_time_ms': percentiles(trace.solve_ms),
        'delivery_error_m': fig.delivery_error_m,
        'altitude_max_deviation_m': fig.altitude.max_deviation_m,
        'sim_time_s': float(t[-1] + (t[1] - t[0])),
        'wall_time_s': float(trace.wall_time_s),
    }
    if out['transport_time_s'] is not None and out['min_time_bound_s']:
        out['time_ratio_to_bound'] = out['transport_time_s'] / out['min_time_bound_s']
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
            for k, v in out.items()}


def planned_vs_flown(run: TransportRun) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, planned position (n, 3), planned cable angle [rad] (n,)) on the trace's clock; the
    plan held at its start before the move and at its goal after it."""
    t = run.trace.t
    t_move = run.scenario.info['t_move']
    plan = run.plan
    idx = np.array([plan.index(s - t_move) for s in t])
    pos = plan.x[idx, 0:3].copy()
    sw = cable_angle(plan.x[idx, 3], plan.x[idx, 4])
    before = t < t_move
    pos[before] = plan.x[0, 0:3]
    sw[before] = 0.0
    return t, pos, sw
