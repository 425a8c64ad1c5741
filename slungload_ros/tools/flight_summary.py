"""The summary of a flight from what the harness's probe recorded (no ROS).

:func:`summarise_flight` turns a :class:`~slungload_ros.tools.flight_probe.FlightRecord`
into the figures ``slungload fly`` prints (msg_docs/bridges.md): the transport's (delivery
error, swing, altitude, inputs at a bound: :mod:`slungload_ros.core.transport_metrics`, the
definitions ``slungload plot`` uses on the bag), latency and periods, touchdown speed, the
/diagnostics reports. fly_cmd.py runs the flight; the definitions of the others live here.
"""

import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..core.metrics import percentiles
from ..core.transport_metrics import (MetricsParams, TransportFigures, TransportLeg,
                                      altitude_figures, arrival_time as leg_arrival,
                                      bound_dict, bound_share, figures_dict,
                                      transport_figures, waypoint_phases)
from .flight_probe import FlightRecord

__all__ = ['summarise_flight', 'mocap_periods', 'diagnostics_seen', 'touchdown_speed',
           'arrival_time', 'flight_legs', 'leg_transport_times', 'transport_of',
           'unmeasured_figure']


def mocap_periods(frames: Sequence[Tuple[int, float]], lo: float = -math.inf,
                  hi: float = math.inf) -> List[float]:
    """Intervals between consecutive frames sent between ``lo`` and ``hi`` [s].

    Only pairs of consecutive frame numbers count: a frame that never got a setpoint is not
    in the record, and the gap around it is not a period.
    """
    by_number = sorted((n, t) for n, t in frames if lo <= t <= hi)
    return [t1 - t0 for (n0, t0), (n1, t1) in zip(by_number, by_number[1:]) if n1 == n0 + 1]


def _percentiles_ms(values_s: Sequence[float]) -> Dict[str, Optional[float]]:
    """p50, p99 and max of durations [s] in ms, to the microsecond (None without samples)."""
    pc = percentiles(np.asarray(values_s, dtype=float) * 1e3)
    return {k: None if v is None else round(v, 3) for k, v in pc.items()}


def _auto_window(rec: FlightRecord) -> Optional[Tuple[float, float]]:
    """(entered, left) of the first Auto state (left: inf while still in it); None if never."""
    for k, (t, state) in enumerate(rec.states):
        if state == 'Auto':
            later = [u for u, st in rec.states[k + 1:] if st != 'Auto']
            return t, (later[0] if later else math.inf)
    return None


def flight_legs(rec: FlightRecord, waypoints: np.ndarray) -> List[Tuple[int, TransportLeg]]:
    """The transport legs of the flight, each with its 1-based waypoint number: each
    ``waypoint i/n`` phase in Auto, to waypoint i
    (:func:`~slungload_ros.core.transport_metrics.waypoint_phases`, as ``slungload plot``)."""
    auto = _auto_window(rec)
    if auto is None:
        return []
    return [(i, TransportLeg(t0, t1, tuple(float(c) for c in waypoints[i - 1])))
            for i, t0, t1 in waypoint_phases(rec.phases, *auto) if 1 <= i <= len(waypoints)]


def transport_of(rec: FlightRecord, waypoints: np.ndarray, metrics: MetricsParams,
                 delivery: Optional[int] = None
                 ) -> Tuple[List[Tuple[int, TransportLeg]], Optional[TransportFigures]]:
    """The numbered legs (:func:`flight_legs`) and the transport figures of the flight so far
    (None before its first leg or without ground truth); ``delivery``: the 0-based delivery
    waypoint (its first leg), None: the farthest."""
    legs = flight_legs(rec, waypoints)
    if not legs or not rec.truth:
        return legs, None
    chosen = None
    if delivery is not None:
        chosen = next((k for k, (i, _) in enumerate(legs) if i == delivery + 1), None)
        if chosen is None:
            return legs, None
    return legs, transport_figures(*_truth_arrays(rec), [leg for _, leg in legs], metrics,
                                   chosen)


def _truth_arrays(rec: FlightRecord) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ground truth as arrays: times [s] (n,), quadrotor positions [m] (n, 3), cable
    angles [rad] (n,)."""
    t = np.array([s[0] for s in rec.truth], dtype=float)
    pos = np.array([s[1] for s in rec.truth], dtype=float)
    angle = np.array([s[2] for s in rec.truth], dtype=float)
    return t, pos, angle


def leg_transport_times(rec: FlightRecord, legs: Sequence[Tuple[int, TransportLeg]],
                        metrics: MetricsParams) -> List[Dict[str, object]]:
    """Each leg's waypoint (1-based), length, transport time and altitude, on the ground truth.

    The transport time of a leg is its arrival (``metrics.arrival_tolerance_m`` of its
    waypoint with the swing below ``metrics.arrival_swing_deg``, staying within the tolerance
    until the leg ends; :func:`~slungload_ros.core.transport_metrics.arrival_time`) from the
    leg's start [s], as ``transport_time_s`` of ``slungload evaluate --scenario transport``;
    None without an arrival. A leg that is still flying has ``length_s`` None. The altitude
    figures are :func:`~slungload_ros.core.transport_metrics.altitude_figures` over the leg
    alone, against its waypoint's altitude: the flight's own figure runs until the altitude
    stays in the band for the rest of Auto, so a later leg's dip counts in an earlier one's
    recovery.
    """
    keys = ('transport_time_s', 'altitude_max_deviation_m', 'altitude_recovery_s')
    if not rec.truth:
        return [dict({'waypoint': i, 'length_s': None}, **{k: None for k in keys})
                for i, _ in legs]
    t, pos, angle = _truth_arrays(rec)
    out = []
    for i, leg in legs:
        arrived = leg_arrival(t, pos, angle, leg.target, leg.t_start, leg.t_end, metrics)
        inside = (t >= leg.t_start) & (t < leg.t_end)
        alt = altitude_figures(t[inside], pos[inside, 2],
                               np.full(int(inside.sum()), float(leg.target[2])),
                               metrics.altitude_band_m)
        out.append({'waypoint': i,
                    'length_s': round(leg.t_end - leg.t_start, 3)
                    if math.isfinite(leg.t_end) else None,
                    'transport_time_s': None if arrived is None
                    else round(arrived - leg.t_start, 4),
                    'altitude_max_deviation_m': None if alt.max_deviation_m is None
                    else round(alt.max_deviation_m, 4),
                    'altitude_recovery_s': None if alt.recovery_time_s is None
                    else round(alt.recovery_time_s, 3)})
    return out


def summarise_flight(rec: FlightRecord, waypoints: np.ndarray, metrics: MetricsParams,
                     delivery: Optional[int], success: bool, duration_s: float,
                     bounds: Optional[Tuple[Sequence[float], Sequence[float]]] = None
                     ) -> Dict[str, object]:
    """The summary object (keys of ``fly_cmd.SUMMARY_KEYS`` but ``bag``, ``scheduling``,
    ``churn`` and ``load``, which the harness adds; unknown values are None).

    Args:
        rec: What the probe recorded.
        waypoints: The plan's waypoints [m], shape (n, 3).
        metrics: The ``metrics.*`` thresholds.
        delivery: 0-based delivery waypoint; None: the leg farthest from the start.
        success: Whether the mission completed.
        duration_s: Wall time of the whole command [s].
        bounds: (u_min, u_max) of the commands [N, rad, rad], for the share at a bound.
    """
    states = []
    for _, s in rec.states:
        if not states or states[-1] != s:
            states.append(s)
    legs, fig = transport_of(rec, waypoints, metrics, delivery)
    figures = {k: None for k in ('delivery_error_m', 'initial_swing_deg', 'max_swing_deg',
                                 'arrival_s', 'residual_swing_deg', 'altitude_max_deviation_m',
                                 'altitude_recovery_s')}
    if fig is not None:
        figures = figures_dict(fig, digits=4)
    inputs = {'thrust': None, 'roll': None, 'pitch': None, 'any': None}
    if legs and bounds is not None:
        lo_t, hi_t = legs[0][1].t_start, legs[-1][1].t_end
        u = [c[1:4] for c in rec.commands if lo_t <= c[0] <= hi_t]
        inputs = bound_dict(bound_share(np.asarray(u, dtype=float).reshape(-1, 3), bounds[0],
                                        bounds[1], metrics.bound_margin), 3)
    takeoff_t = next((t for t, e in rec.events if e == 'takeoff'), None)
    land_t = next((t for t, e in rec.events if e == 'land'), math.inf)
    # The timing figures cover the flight, take-off call to land call: before it the
    # graph's processes may still be starting (imports, MPC set-up) on the same cores.
    lo, hi = (takeoff_t, land_t) if takeoff_t is not None else (-math.inf, math.inf)

    def gaps(times):
        # Publish-time gaps need a take-off to start from; without one there are none.
        sel = [t for t in times if lo <= t <= hi] if takeoff_t is not None else []
        return np.diff(sel) if len(sel) > 1 else []
    latencies = [lat for t, lat in (rec.sim_latency_s or rec.latency_s) if lo <= t <= hi]
    return {
        'success': bool(success),
        'states_visited': states,
        'delivery_waypoint': None if fig is None else legs[fig.delivery_leg][0],
        'delivery_error_m': figures['delivery_error_m'],
        'initial_swing_deg': figures['initial_swing_deg'],
        'max_swing_transport_deg': figures['max_swing_deg'],
        'arrival_s': figures['arrival_s'],
        'residual_swing_deg': figures['residual_swing_deg'],
        'altitude_max_deviation_m': figures['altitude_max_deviation_m'],
        'altitude_recovery_s': figures['altitude_recovery_s'],
        'legs': leg_transport_times(rec, legs, metrics),
        'input_at_bound_pct': inputs,
        'latency_ms': _percentiles_ms(latencies),
        'control_period_ms': _percentiles_ms(gaps(rec.command_times)),
        'estimate_period_ms': _percentiles_ms(gaps(rec.estimate_times)),
        'mocap_period_ms': _percentiles_ms(mocap_periods(rec.mocap_frames, lo, hi)),
        'fallbacks': rec.fallbacks_total,
        'touchdown_speed_mps': touchdown_speed(rec, land_t),
        'duration_s': round(float(duration_s), 2),
        'diagnostics': diagnostics_seen(rec),
    }


def diagnostics_seen(rec: FlightRecord) -> List[Dict[str, object]]:
    """Every WARN or ERROR the graph reported on /diagnostics during the flight.

    One entry per status name and message (``name``, ``level``, ``message``, ``count``: how
    many reports carried it), errors first, in the order they first appeared.
    """
    out = [{k: d[k] for k in ('name', 'level', 'message', 'count')} for d in rec.diagnostics]
    return sorted(out, key=lambda d: d['level'] != 'ERROR')


def touchdown_speed(rec: FlightRecord, land_t: float) -> Optional[float]:
    """Fastest descent of the quadrotor after ``land_t`` (ground-truth velocity), in m/s.

    None without samples after ``land_t``.
    """
    down = [-vz for t, vz in rec.vertical_speed if t >= land_t]
    return round(max(0.0, max(down)), 3) if down else None


def arrival_time(rec: FlightRecord, waypoints: np.ndarray, metrics: MetricsParams,
                 delivery: Optional[int] = None) -> Optional[float]:
    """When the quadrotor arrived at the delivery waypoint so far [s, the truth's clock]
    (:mod:`slungload_ros.core.transport_metrics`); None before."""
    legs, fig = transport_of(rec, waypoints, metrics, delivery)
    if fig is None or fig.arrival_s is None:
        return None
    return legs[fig.delivery_leg][1].t_start + fig.arrival_s


# --------------------------------------------------------------------------------------------
# The flight
# --------------------------------------------------------------------------------------------


def unmeasured_figure(summary: dict, tolerance_m: float) -> Optional[str]:
    """Why a flight without a fault fails on its figures (None when they hold).

    A figure the record cannot give fails the flight, because a success is one that was
    seen: the delivery error (no ground truth at the end of the delivery leg) and the
    touchdown speed (none after the land call). A delivery farther than ``tolerance_m``
    (``plan.position_tolerance_m``) from the waypoint fails it too.
    """
    err = summary['delivery_error_m']
    if err is None:
        return ('the delivery error was not measured: no ground truth at the end of the '
                "delivery leg in the probe's record")
    if err > tolerance_m:
        return (f'delivered {err:.3f} m from the delivery waypoint (more than '
                f'plan.position_tolerance_m, {tolerance_m:g} m)')
    if summary['touchdown_speed_mps'] is None:
        return 'the touchdown was not measured: no ground truth after the land call'
    return None
