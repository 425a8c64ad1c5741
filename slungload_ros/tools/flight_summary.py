"""The summary of a flight from what the harness's probe recorded (no ROS).

:func:`summarise_flight` turns a :class:`~slungload_ros.tools.flight_probe.FlightRecord`
into the figures ``slungload fly`` prints (msg_docs/bridges.md): delivery error, swing,
latency and periods, touchdown speed, the /diagnostics reports. fly_cmd.py runs the flight;
the definitions of each figure live here.
"""

import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..core.metrics import percentiles
from .flight_probe import FlightRecord

__all__ = ['summarise_flight', 'mocap_periods', 'diagnostics_seen', 'touchdown_speed',
           'arrival_time']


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


def _first_after(items, t0, pred=lambda v: True):
    for t, v in items:
        if t >= t0 and pred(v):
            return t
    return None


def _truth_at(truth, t):
    """The ground-truth sample nearest to time t (None without samples)."""
    if not truth or t is None:
        return None
    times = [s[0] for s in truth]
    i = int(np.searchsorted(times, t))
    cands = [j for j in (i - 1, i) if 0 <= j < len(truth)]
    j = min(cands, key=lambda k: abs(times[k] - t))
    return truth[j] if abs(times[j] - t) < 0.5 else None


def summarise_flight(rec: FlightRecord, waypoints: np.ndarray, tolerance_m: float,
                     delivery: int, residual_delay_s: float, success: bool,
                     duration_s: float) -> Dict[str, object]:
    """The summary object (keys of ``fly_cmd.SUMMARY_KEYS`` but ``bag``, ``scheduling``, ``churn``,
    which the harness adds; unknown values are None)."""
    states = []
    for _, s in rec.states:
        if not states or states[-1] != s:
            states.append(s)
    n = len(waypoints)
    target = np.asarray(waypoints[delivery], dtype=float)
    phase_name = f'waypoint {delivery + 1}/{n}'
    auto_t = _first_after(rec.states, -math.inf, lambda s: s == 'Auto')
    start = _first_after(rec.phases, auto_t if auto_t is not None else math.inf,
                         lambda p: p == phase_name)
    end = None
    if start is not None:
        end = _first_after(rec.phases, start, lambda p: p != phase_name)
    arrival = None
    if start is not None:
        stop = end if end is not None else math.inf
        for t, pos, _ in rec.truth:
            if start <= t <= stop and np.linalg.norm(np.asarray(pos) - target) <= tolerance_m:
                arrival = t
                break
    delivery_error = None
    sample = _truth_at(rec.truth, end)
    if sample is not None:
        delivery_error = round(float(np.linalg.norm(np.asarray(sample[1]) - target)), 4)
    max_swing = None
    if auto_t is not None and arrival is not None:
        angles = [a for t, _, a in rec.truth if auto_t <= t <= arrival]
        if angles:
            max_swing = round(math.degrees(max(angles)), 3)
    residual = None
    sample = _truth_at(rec.truth, None if arrival is None else arrival + residual_delay_s)
    if sample is not None:
        residual = round(math.degrees(sample[2]), 3)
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
        'delivery_error_m': delivery_error,
        'max_swing_transport_deg': max_swing,
        'residual_swing_deg': residual,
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


def arrival_time(rec: FlightRecord, waypoints: np.ndarray, tolerance_m: float,
                 delivery: int) -> Optional[float]:
    """When the quadrotor arrived at the delivery waypoint (see the module docstring)."""
    phase_name = f'waypoint {delivery + 1}/{len(waypoints)}'
    target = np.asarray(waypoints[delivery], dtype=float)
    start = _first_after(rec.phases, -math.inf, lambda p: p == phase_name)
    if start is None:
        return None
    for t, pos, _ in rec.truth:
        if t >= start and np.linalg.norm(np.asarray(pos) - target) <= tolerance_m:
            return t
    return None


# --------------------------------------------------------------------------------------------
# The flight
# --------------------------------------------------------------------------------------------
