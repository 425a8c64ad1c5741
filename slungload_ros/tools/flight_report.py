"""Metrics and thesis-style figures of a recorded flight, from the bag alone (no ROS).

Works on any rosbag2 folder with the graph contract's topics (msg_docs/tools.md), recorded
here or elsewhere, namespaced or not. Times are in seconds from the first message of the bag:
the header stamps of the simulator's ground truth and of ``mission/reference`` (when the world
was sampled and the mission set the target, the clocks ``slungload fly`` reads too, so a
recorder that receives late does not move them), the receive times of everything else.

Sources, best first: the quadrotor and load positions from ``sim/ground_truth`` (+
``/load``) when the bag has them, else from ``mocap/quad/pose`` and ``mocap/load/pose``; the
swing angles from ``sim/ground_truth/swing``, else from the two positions (inverse of Eq.
2-16, :func:`swing_from_positions`), else from ``estimator/swing``; the attitude from
``drone/attitude``, else the ground-truth orientation.

Metric definitions (:func:`flight_metrics`):

* A *transport leg* is what :func:`~slungload_ros.core.transport_metrics.waypoint_phases`
  makes of the mission's phases in Auto (``mission/transitions``), as ``slungload fly`` does:
  each ``waypoint i/n`` phase starts one, which ends at the next or when Auto is left; its
  target is ``mission/reference`` in the middle of the leg. A bag without waypoint phases: a
  leg starts when ``mission/reference`` changes by more than ``min_step_m`` while the state is
  Auto (or up to ``lead_s`` before Auto is entered), and ends at the next change or when
  Auto is left. Overshoot, rise and settling time (2 % band) of a leg are
  :func:`~slungload_ros.core.metrics.step_metrics` of the quadrotor position projected on
  the leg's direction, from the leg start (none for a leg shorter than ``min_step_m``).
* The delivery leg, arrival, delivery error (the quadrotor's, 3-D), initial swing, maximum
  swing in transport, residual swing, altitude deviation and the inputs at their bounds are
  :mod:`slungload_ros.core.transport_metrics`'s, the definitions ``slungload fly`` uses, with
  the ``metrics.*`` thresholds. The load's horizontal error over the same window is given
  too (``load_delivery_error_m``).
* Latency: for each ``control/attitude_thrust``, its receive time minus its header.stamp.
  The stamp is that of the mocap frame the estimate was corrected with, so the commands whose
  stamp equals a recorded ``mocap/quad/pose`` stamp are the traced ones (mocap time of the
  frame -> command on the wire); the others were predicted steps. Also the mocap and
  estimator hops (receive time - stamp).
* Fallbacks: ``control/solver`` samples with ``fallback`` = 1, and the controller's own
  ``fallbacks_total`` at the end.
"""

from dataclasses import asdict, dataclass, field, replace
import json
import math
import os
from typing import Dict, List, Optional, Sequence, Tuple
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from ..core.metrics import cable_angle, percentiles, step_metrics
from ..core.transport_metrics import (MetricsParams, TransportLeg, bound_dict, bound_share,
                                      transport_figures, waypoint_phases)
from ..io.msg_layout import COMMAND_NAMES, SOLVER_NAMES
from ..io.bag import BagError, Messages, read_bag
from ..io.stamps import header_ns
from ..io.transition_msg import transition_of
from .common import json_safe

__all__ = ['Series', 'FlightData', 'Leg', 'FlightMetrics', 'load_flight', 'flight_from_messages',
           'flight_metrics', 'write_report', 'make_report',
           'swing_from_positions', 'rpy_from_quaternion']


@dataclass
class Series:
    """Samples of one signal: ``t`` [s from the bag start] (n,), ``v`` (n, k)."""

    t: np.ndarray
    v: np.ndarray

    @classmethod
    def empty(cls, k: int) -> 'Series':
        return cls(np.zeros(0), np.zeros((0, k)))

    def __len__(self) -> int:
        return int(self.t.size)

    def window(self, t0: float, t1: float) -> 'Series':
        """Samples with t0 <= t <= t1."""
        m = (self.t >= t0) & (self.t <= t1)
        return Series(self.t[m], self.v[m])


@dataclass
class FlightData:
    """The signals of one flight (see the module docstring for the sources).

    Attributes:
        t0_ns: Receive time of the first message of the bag [ns since epoch].
        t_end: Last receive time [s].
        quad, load: Positions ENU (n, 3) [m]; ``sources`` says where they came from.
        swing: (theta_L, phi_L) [rad]; swing_est: the estimator's, if recorded.
        reference: Set points (n, 3) [m], each held until the next, at their header stamps
            (their receive times if unstamped).
        states: (state, t_start, t_end) intervals of the mission's state, from the stamps
            of mission/transitions (else the receive times of mission/state).
        phases: (t, phase) of each phase change, the same way.
        attitude: (roll, pitch) [rad].
        command: (thrust_n, phi_ref, theta_ref, yaw_ref); command_stamp_ns their stamps.
        solver: SOLVER_NAMES columns.
        thrust_true: Thrust applied by the simulated plant [N], if recorded.
        mocap_lat_ms, est_lat_ms: Receive time - stamp of mocap/quad/pose, estimator/state.
        command_lat_ms: Receive time - stamp of every command; command_traced: stamp is a
            recorded mocap stamp.
        counts: Messages per topic.
        sources: Which topic each signal came from.
    """

    t0_ns: int
    t_end: float
    quad: Series
    load: Series
    swing: Series
    swing_est: Series
    reference: Series
    states: List[Tuple[str, float, float]]
    phases: List[Tuple[float, str]]
    attitude: Series
    command: Series
    command_stamp_ns: np.ndarray
    solver: Series
    thrust_true: Series
    mocap_lat_ms: np.ndarray
    est_lat_ms: np.ndarray
    command_lat_ms: np.ndarray
    command_traced: np.ndarray
    counts: Dict[str, int]
    sources: Dict[str, str]
    #: Receive times of ``reference`` [s], in its order (None: not known).
    reference_received: Optional[np.ndarray] = None


@dataclass
class Leg:
    """One transport leg and its step metrics (quadrotor, projected on the leg direction)."""

    t_start: float
    t_end: float
    start: Tuple[float, float, float]
    target: Tuple[float, float, float]
    length_m: float
    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    max_swing_deg: float


@dataclass
class FlightMetrics:
    """The numbers of report.md (nan where the bag cannot tell)."""

    duration_s: float
    states_visited: List[str]
    legs: List[Leg]
    delivery_leg: int
    delivery_error_m: float
    load_delivery_error_m: float
    initial_swing_deg: float
    max_swing_transport_deg: float
    arrival_s: float
    residual_swing_deg: float
    altitude_max_deviation_m: float
    altitude_recovery_s: float
    input_at_bound_pct: Dict[str, Optional[float]]
    max_overshoot_pct: float
    max_settling_time_s: float
    command_latency_ms: Dict[str, float]
    commands_traced: int
    commands_total: int
    mocap_latency_ms: Dict[str, float]
    estimator_latency_ms: Dict[str, float]
    solve_time_ms: Dict[str, float]
    fallback_samples: int
    fallbacks_total: float
    counts: Dict[str, int] = field(default_factory=dict)
    sources: Dict[str, str] = field(default_factory=dict)


# ---- extraction ----------------------------------------------------------------------


def rpy_from_quaternion(x, y, z, w) -> np.ndarray:
    """(roll, pitch, yaw) [rad] of R = Rz(yaw) Ry(pitch) Rx(roll) (Eq. 2-1).

    Args:
        x, y, z, w: Quaternion components, floats or arrays of one shape (need not be unit).

    Returns:
        Shape ``(..., 3)``; NaN where a quaternion is zero or not finite (an unset message),
        which has no rotation. scipy converts whole bags at once, so it is fast enough here.
    """
    q = np.stack(np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, z, w))), -1)
    flat = q.reshape(-1, 4)
    norm = np.linalg.norm(flat, axis=1)
    ok = np.isfinite(norm) & (norm > 1e-9)
    out = np.full((flat.shape[0], 3), np.nan)
    if ok.any():
        out[ok] = Rotation.from_quat(flat[ok]).as_euler('ZYX')[:, ::-1]
    return out.reshape(q.shape[:-1] + (3,))


def swing_from_positions(quad: np.ndarray, load: np.ndarray) -> np.ndarray:
    """(theta_L, phi_L) (n, 2) from positions (n, 3): the inverse of Eq. 2-16.

    Same formula as :func:`slungload_ros.core.kinematics.swing_angles`, vectorised.
    """
    d = np.asarray(load, dtype=float) - np.asarray(quad, dtype=float)
    theta = np.arctan2(d[:, 1], np.hypot(d[:, 0], d[:, 2]))
    phi = np.arctan2(d[:, 0], -d[:, 2])
    return np.stack([theta, phi], axis=1)


def _topic(messages: Messages, name: str, ns: str) -> Optional[str]:
    """The bag topic for a contract name: '/<ns>/<name>', else '/<name>', else a unique
    '*/<name>' (a bag of one namespaced vehicle)."""
    if name.startswith('/'):
        return name if name in messages else None
    if ns:
        full = '/' + ns.strip('/') + '/' + name
        return full if full in messages else None
    if '/' + name in messages:
        return '/' + name
    hits = [t for t in messages if t.endswith('/' + name)]
    return hits[0] if len(hits) == 1 else None


def _times(items, t0_ns: int) -> np.ndarray:
    return np.array([(t - t0_ns) * 1e-9 for t, _ in items], dtype=float)


def _series(items, t0_ns: int, v: np.ndarray, stamped: bool) -> Series:
    """``v`` at the receive times of ``items``, or at their header stamps if ``stamped`` and
    every one has a stamp."""
    t = _times(items, t0_ns)
    if stamped:
        stamps = np.array([header_ns(m) for _, m in items], dtype=np.int64)
        if np.all(stamps > 0):
            t = (stamps - t0_ns) * 1e-9
            order = np.argsort(t, kind='stable')
            t, v = t[order], v[order]
    return Series(t, v)


def _points(items, t0_ns: int, get, stamped: bool = False) -> Series:
    if not items:
        return Series.empty(3)
    v = np.array([[float(c) for c in (get(m).x, get(m).y, get(m).z)] for _, m in items])
    return _series(items, t0_ns, v, stamped)


def _joint(items, t0_ns: int, names: Sequence[str], stamped: bool = False) -> Series:
    if not items:
        return Series.empty(len(names))
    rows = []
    for _, m in items:
        by = dict(zip(list(m.name), [float(p) for p in m.position]))
        rows.append([by.get(n, math.nan) for n in names])
    return _series(items, t0_ns, np.array(rows, dtype=float), stamped)


def _transitions(items, t0_ns: int) -> List[Tuple[float, str, str]]:
    """(t, state, phase) of mission/transitions, at the mission's stamps, in order.

    A recorder that joined late got the earlier transitions too (io/transition_msg.py); as
    with a latched topic, the bag starts in the last of those, at its start. A message that
    is not a transition is left out with a warning: the latched topics then still tell the
    states (see the caller).
    """
    out = []
    for t, m in items:
        got, why = transition_of(m)
        if got is None:
            warnings.warn(f'mission/transitions: message at {(t - t0_ns) * 1e-9:.3f} s '
                          f'left out: {why}', stacklevel=2)
            continue
        stamp = header_ns(m)
        out.append((((stamp if stamp > 0 else t) - t0_ns) * 1e-9,) + got)
    out.sort(key=lambda c: c[0])
    before = [c for c in out if c[0] < 0.0]
    after = [c for c in out if c[0] >= 0.0]
    return ([(0.0,) + before[-1][1:]] if before else []) + after


def _latency_ms(items) -> np.ndarray:
    return np.array([(t - header_ns(m)) * 1e-6 for t, m in items if header_ns(m) > 0])


def flight_from_messages(messages: Messages, ns: str = '') -> FlightData:
    """Build :class:`FlightData` from :func:`~slungload_ros.io.bag.read_bag` output.

    Raises:
        BagError: The bag has no quadrotor position (neither ground truth nor mocap).
    """
    every = [t for items in messages.values() for t, _ in items]
    if not every:
        raise BagError('flight report: the bag has no messages')
    t0 = min(every)
    t_end = (max(every) - t0) * 1e-9

    def items(name):
        topic = _topic(messages, name, ns)
        return (messages.get(topic) or []) if topic else []

    def src(name):
        return _topic(messages, name, ns)
    sources = {}
    if items('sim/ground_truth'):
        quad = _points(items('sim/ground_truth'), t0, lambda m: m.pose.pose.position, True)
        sources['quad'] = src('sim/ground_truth')
        load_items = items('sim/ground_truth/load')
        load = _points(load_items, t0, lambda m: m.pose.pose.position, True)
        sources['load'] = src('sim/ground_truth/load') if load_items else ''
    elif items('mocap/quad/pose'):
        quad = _points(items('mocap/quad/pose'), t0, lambda m: m.pose.position)
        sources['quad'] = src('mocap/quad/pose')
        load = _points(items('mocap/load/pose'), t0, lambda m: m.pose.position)
        sources['load'] = src('mocap/load/pose') if len(load) else ''
    else:
        raise BagError('flight report: no sim/ground_truth and no mocap/quad/pose in the bag')

    swing_est = _joint(items('estimator/swing'), t0, ('theta_l', 'phi_l'))
    if items('sim/ground_truth/swing'):
        swing = _joint(items('sim/ground_truth/swing'), t0, ('theta_l', 'phi_l'), True)
        sources['swing'] = src('sim/ground_truth/swing')
    elif len(load) and len(quad):
        at = np.column_stack([np.interp(quad.t, load.t, load.v[:, i]) for i in range(3)])
        inside = (quad.t >= load.t[0]) & (quad.t <= load.t[-1])
        swing = Series(quad.t[inside], swing_from_positions(quad.v[inside], at[inside]))
        sources['swing'] = f'{sources["quad"]} + {sources["load"]}'
    else:
        swing = swing_est
        sources['swing'] = src('estimator/swing') or ''

    ref_items = items('mission/reference')
    reference = _points(ref_items, t0, lambda m: m.point, True)
    sources['reference'] = src('mission/reference') or ''
    changes = _transitions(items('mission/transitions'), t0)
    if changes:
        sources['states'] = src('mission/transitions')
        state_changes = [(t, state) for i, (t, state, _) in enumerate(changes)
                         if i == 0 or state != changes[i - 1][1]]
        phases = [(t, phase) for i, (t, _, phase) in enumerate(changes)
                  if i == 0 or phase != changes[i - 1][2]]
    else:
        # A bag without mission/transitions (older, or recorded with other topics): the
        # latched topics, at their receive times.
        sources['states'] = src('mission/state') or ''
        state_changes = [((t - t0) * 1e-9, str(m.data)) for t, m in items('mission/state')]
        phases = [((t - t0) * 1e-9, str(m.data)) for t, m in items('mission/phase')]
    states = []
    for i, (t, state) in enumerate(state_changes):
        t1 = state_changes[i + 1][0] if i + 1 < len(state_changes) else t_end
        states.append((state, t, t1))

    att_items = items('drone/attitude')
    if att_items:
        q = np.array([[m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w]
                      for _, m in att_items], dtype=float)
        attitude = Series(_times(att_items, t0), rpy_from_quaternion(*q.T)[:, :2])
        sources['attitude'] = src('drone/attitude')
    elif items('sim/ground_truth'):
        gt = items('sim/ground_truth')
        q = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                       m.pose.pose.orientation.z, m.pose.pose.orientation.w]
                      for _, m in gt], dtype=float)
        attitude = Series(_times(gt, t0), rpy_from_quaternion(*q.T)[:, :2])
        sources['attitude'] = src('sim/ground_truth')
    else:
        attitude = Series.empty(2)
        sources['attitude'] = ''

    cmd_items = items('control/attitude_thrust')
    command = _joint(cmd_items, t0, COMMAND_NAMES)
    cmd_stamps = np.array([header_ns(m) for _, m in cmd_items], dtype=np.int64)
    cmd_recv = np.array([t for t, _ in cmd_items], dtype=np.int64)
    mocap_stamps = {header_ns(m) for _, m in items('mocap/quad/pose')}
    valid = cmd_stamps > 0
    command_lat = (cmd_recv[valid] - cmd_stamps[valid]) * 1e-6
    traced = np.array([s in mocap_stamps for s in cmd_stamps[valid]], dtype=bool)

    return FlightData(
        t0_ns=int(t0), t_end=float(t_end), quad=quad, load=load, swing=swing,
        swing_est=swing_est, reference=reference, states=states, phases=phases,
        attitude=attitude, command=command, command_stamp_ns=cmd_stamps,
        solver=_joint(items('control/solver'), t0, SOLVER_NAMES),
        thrust_true=_joint(items('sim/ground_truth/status'), t0, ('thrust_n',)),
        mocap_lat_ms=_latency_ms(items('mocap/quad/pose')),
        est_lat_ms=_latency_ms(items('estimator/state')),
        command_lat_ms=command_lat, command_traced=traced,
        counts={t: len(v) for t, v in messages.items()}, sources=sources,
        # In the order of ``reference`` (its stamps).
        reference_received=_series(ref_items, t0, _times(ref_items, t0)[:, None], True).v[:, 0]
        if ref_items else None)


def load_flight(path: str, ns: str = '') -> FlightData:
    """Read a bag folder and extract the flight (see :func:`flight_from_messages`)."""
    return flight_from_messages(read_bag(path), ns)


# ---- metrics -------------------------------------------------------------------------


def _ref_at(reference: Series, t: float) -> Optional[np.ndarray]:
    i = np.searchsorted(reference.t, t, side='right') - 1
    return None if i < 0 else reference.v[i]


#: (start [s], end [s], set point before, target) of one leg.
_RawLeg = Tuple[float, float, np.ndarray, np.ndarray]


def _legs(data: FlightData, min_step_m: float, lead_s: float) -> List[_RawLeg]:
    out = []
    ref = data.reference
    # Which set points fall in Auto is a matter of receive times (the states have no stamp);
    # when each was set, of their stamps.
    rx = _received(data)
    for state, a0, a1 in data.states:
        if state != 'Auto' or not len(ref):
            continue
        idx = np.nonzero((rx >= a0 - lead_s) & (rx < a1))[0]
        prev = ref.v[idx[0] - 1] if idx.size and idx[0] > 0 else None
        changes = []
        for i in idx:
            p = ref.v[i]
            if prev is None:
                prev = p
                continue
            if np.linalg.norm(p - prev) > min_step_m:
                changes.append((float(ref.t[i]), prev.copy(), p.copy()))
            prev = p
        for j, (tc, p0, p1) in enumerate(changes):
            te = changes[j + 1][0] if j + 1 < len(changes) else a1
            out.append((tc, float(te), p0, p1))
    return out


def _pct(samples) -> Dict[str, Optional[float]]:
    s = np.asarray(samples, dtype=float)
    return {**percentiles(s), 'n': int(s.size)}


def _phase_legs(data: FlightData, lead_s: float) -> List[_RawLeg]:
    """The legs of ``mission/phase`` (module docstring), as :func:`_legs` gives them."""
    out = []
    for state, a0, a1 in data.states:
        if state != 'Auto' or not len(data.reference):
            continue
        starts = []
        for _, t0, _t1 in waypoint_phases(data.phases, a0, a1, lead_s):
            starts.append(_set_at(data, t0))
        for k, t0 in enumerate(starts):
            t1 = starts[k + 1] if k + 1 < len(starts) else a1
            p0 = _ref_at(data.reference, t0 - lead_s)
            p1 = _ref_at(data.reference, 0.5 * (t0 + t1))
            if p1 is not None:
                out.append((t0, t1, p1 if p0 is None else p0, p1))
    return out


def _received(data: FlightData) -> np.ndarray:
    """Receive times of ``data.reference`` [s] (its own times when not known)."""
    rx = data.reference_received
    return rx if rx is not None and rx.size == len(data.reference) else data.reference.t


def _set_at(data: FlightData, t_phase: float, within_s: float = 0.1) -> float:
    """When the mission set the target of a phase received at ``t_phase``: the stamp of the
    mission/reference received with it, within ``within_s`` (the mission publishes both in
    one step; the phase itself has no stamp), else ``t_phase``."""
    rx = _received(data)
    near = np.nonzero(np.abs(rx - t_phase) <= within_s)[0]
    if near.size == 0:
        return t_phase
    return float(data.reference.t[near[np.argmin(np.abs(rx[near] - t_phase))]])


def _nearest(series: Series, t: np.ndarray) -> np.ndarray:
    """Row of ``series`` nearest in time to each of ``t`` (series not empty)."""
    i = np.clip(np.searchsorted(series.t, t), 1, len(series) - 1) if len(series) > 1 \
        else np.zeros(t.size, dtype=int)
    if len(series) > 1:
        i = np.where(np.abs(series.t[i - 1] - t) <= np.abs(series.t[i] - t), i - 1, i)
    return i


def flight_metrics(data: FlightData, tail_s: Optional[float] = None,
                   residual_s: Optional[float] = None, band: float = 0.02,
                   min_step_m: float = 0.01, lead_s: float = 0.25,
                   delivery_leg: Optional[int] = None,
                   metrics: Optional[MetricsParams] = None,
                   bounds: Optional[Dict[str, float]] = None) -> FlightMetrics:
    """The flight's metrics (definitions in the module docstring).

    Args:
        data: The flight.
        tail_s: Delivery averaging window [s]; None: ``metrics.delivery_window_s``.
        residual_s: Residual swing window [s]; None: ``metrics.residual_window_s``.
        band: Settling band of the leg table, a fraction of the leg length.
        min_step_m: A set point change larger than this starts a leg [m].
        lead_s: A leg may start this long before Auto is entered [s].
        delivery_leg: 1-based delivery leg; None: the farthest.
        metrics: Thresholds (default: the schema's).
        bounds: ``thrust_min_n``, ``thrust_max_n``, ``angle_max_rad`` for the share of
            commands at a bound (None: not counted).

    Raises:
        BagError: ``delivery_leg`` outside the legs.
    """
    mp = metrics or MetricsParams()
    over = {}
    if tail_s is not None:
        over['delivery_window_s'] = float(tail_s)
    if residual_s is not None:
        over['residual_window_s'] = float(residual_s)
    if over:
        mp = replace(mp, **over)
    raw = _phase_legs(data, lead_s) or _legs(data, min_step_m, lead_s)
    legs = []
    for tc, te, p0, p1 in raw:
        d = p1 - p0
        length = float(np.linalg.norm(d))
        q = data.quad.window(tc, te)
        rise = settle = overshoot = math.nan
        if len(q) >= 2 and length > min_step_m:
            s = (q.v - p0) @ (d / length)
            sm = step_metrics(q.t, s, 0.0, length, t_step=tc, band=band,
                              tail_s=min(mp.delivery_window_s, te - tc))
            rise, settle, overshoot = sm.rise_time_s, sm.settling_time_s, sm.overshoot_pct
        sw = data.swing.window(tc, te)
        swing = float(np.rad2deg(cable_angle(sw.v[:, 0], sw.v[:, 1]).max())) if len(sw) \
            else math.nan
        legs.append(Leg(tc, te, tuple(p0.tolist()), tuple(p1.tolist()), length, rise, settle,
                        overshoot, swing))
    if delivery_leg is not None and not 1 <= delivery_leg <= max(len(legs), 1):
        raise BagError(f'delivery leg {delivery_leg}: the flight has {len(legs)} legs')
    fig = None
    load_err = math.nan
    inputs = {'thrust': None, 'roll': None, 'pitch': None, 'any': None}
    if legs and len(data.quad) and len(data.swing):
        rows = _nearest(data.swing, data.quad.t)
        angle = cable_angle(data.swing.v[rows, 0], data.swing.v[rows, 1])
        fig = transport_figures(data.quad.t, data.quad.v, angle,
                                [TransportLeg(leg.t_start, leg.t_end, leg.target)
                                 for leg in legs], mp,
                                None if delivery_leg is None else delivery_leg - 1)
        last = legs[fig.delivery_leg]
        # The window of the delivery error: [end - window, end).
        w = data.load.window(last.t_end - mp.delivery_window_s, last.t_end)
        w = w.v[w.t < last.t_end]
        if len(w):
            load_err = float(np.linalg.norm(w[:, :2].mean(axis=0) - fig.target[:2]))
        cmd = data.command.window(legs[0].t_start, legs[-1].t_end)
        if bounds is not None:
            a = bounds['angle_max_rad']
            inputs = bound_dict(bound_share(cmd.v[:, 0:3], (bounds['thrust_min_n'], -a, -a),
                                            (bounds['thrust_max_n'], a, a), mp.bound_margin))
    solver = data.solver
    solve = solver.v[:, 0] if len(solver) else np.zeros(0)
    if len(solver) and np.any(np.isfinite(solver.v[:, 4])):
        solve = solver.v[solver.v[:, 4] == 3, 0]
    solve = solve[np.isfinite(solve)]
    fallback_samples = int(np.sum(solver.v[:, 3] >= 0.5)) if len(solver) else 0
    totals = solver.v[:, 2][np.isfinite(solver.v[:, 2])] if len(solver) else np.zeros(0)
    traced = data.command_lat_ms[data.command_traced]
    visited = []
    for state, _a, _b in data.states:
        if not visited or visited[-1] != state:
            visited.append(state)

    def figure(name):
        v = None if fig is None else getattr(fig, name)
        return math.nan if v is None else float(v)
    return FlightMetrics(
        duration_s=data.t_end, states_visited=visited, legs=legs,
        delivery_leg=0 if fig is None else fig.delivery_leg + 1,
        delivery_error_m=figure('delivery_error_m'), load_delivery_error_m=load_err,
        initial_swing_deg=figure('initial_swing_deg'),
        max_swing_transport_deg=figure('max_swing_deg'), arrival_s=figure('arrival_s'),
        residual_swing_deg=figure('residual_swing_deg'),
        altitude_max_deviation_m=math.nan if fig is None or
        fig.altitude.max_deviation_m is None else fig.altitude.max_deviation_m,
        altitude_recovery_s=math.nan if fig is None or
        fig.altitude.recovery_time_s is None else fig.altitude.recovery_time_s,
        input_at_bound_pct=inputs,
        max_overshoot_pct=max((leg.overshoot_pct for leg in legs
                               if math.isfinite(leg.overshoot_pct)), default=math.nan),
        max_settling_time_s=max((leg.settling_time_s for leg in legs
                                 if not math.isnan(leg.overshoot_pct)), default=math.nan),
        command_latency_ms=_pct(traced), commands_traced=int(traced.size),
        commands_total=int(data.command_lat_ms.size),
        mocap_latency_ms=_pct(data.mocap_lat_ms), estimator_latency_ms=_pct(data.est_lat_ms),
        solve_time_ms=_pct(solve), fallback_samples=fallback_samples,
        fallbacks_total=float(totals[-1]) if totals.size else math.nan,
        counts=dict(data.counts), sources=dict(data.sources))


# ---- report --------------------------------------------------------------------------


def _f(v, digits):
    return 'n/a' if v is None or not math.isfinite(v) else f'{v:.{digits}f}'


def write_report(metrics: FlightMetrics, outdir: str, pngs: Sequence[str],
                 bag: str = '') -> str:
    """Write report.md and metrics.json into ``outdir``; returns the report's path."""
    m = metrics
    cl, ml, el, st = (m.command_latency_ms, m.mocap_latency_ms, m.estimator_latency_ms,
                      m.solve_time_ms)
    rows = [
        ('flight duration', _f(m.duration_s, 3), 's'),
        ('transport legs', str(len(m.legs)), ''),
        ('delivery leg', str(m.delivery_leg) if m.legs else 'n/a', ''),
        ('delivery error', _f(m.delivery_error_m, 4), 'm'),
        ('load delivery error (horizontal)', _f(m.load_delivery_error_m, 4), 'm'),
        ('initial swing', _f(m.initial_swing_deg, 3), 'deg'),
        ('max swing during transport', _f(m.max_swing_transport_deg, 3), 'deg'),
        ('arrival after leg start', _f(m.arrival_s, 3), 's'),
        ('residual swing', _f(m.residual_swing_deg, 3), 'deg'),
        ('altitude max deviation', _f(m.altitude_max_deviation_m, 4), 'm'),
        ('altitude recovery time', _f(m.altitude_recovery_s, 3), 's'),
        *[(f'commands at a bound ({k})', _f(v, 2), '%')
          for k, v in m.input_at_bound_pct.items()],
        ('max overshoot', _f(m.max_overshoot_pct, 2), '%'),
        ('max settling time', _f(m.max_settling_time_s, 3), 's'),
        ('command latency p50', _f(cl['p50'], 3), 'ms'),
        ('command latency p99', _f(cl['p99'], 3), 'ms'),
        ('command latency max', _f(cl['max'], 3), 'ms'),
        ('commands traced to a mocap frame', f'{m.commands_traced} / {m.commands_total}', ''),
        ('mocap latency p50', _f(ml['p50'], 3), 'ms'),
        ('mocap latency p99', _f(ml['p99'], 3), 'ms'),
        ('estimator latency p50', _f(el['p50'], 3), 'ms'),
        ('estimator latency p99', _f(el['p99'], 3), 'ms'),
        ('solve time p50', _f(st['p50'], 3), 'ms'),
        ('solve time p99', _f(st['p99'], 3), 'ms'),
        ('solve time max', _f(st['max'], 3), 'ms'),
        ('fallback samples', str(m.fallback_samples), ''),
        ('fallbacks total (controller)', _f(m.fallbacks_total, 0), ''),
    ]
    lines = ['# Flight report', '']
    if bag:
        lines += [f'Bag: `{bag}`', '']
    lines += [f'Mission states: {" -> ".join(m.states_visited) or "n/a"}', '',
              'Sources: ' + ', '.join(f'{k} `{v}`' for k, v in m.sources.items() if v), '',
              '| metric | value | unit |', '|---|---|---|']
    lines += [f'| {name} | {value} | {unit} |' for name, value, unit in rows]
    lines += ['', '## Transport legs', '',
              '| leg | start [s] | end [s] | from [m] | to [m] | length [m] | rise [s] | '
              'settling [s] | overshoot [%] | max swing [deg] |',
              '|---|---|---|---|---|---|---|---|---|---|']
    for i, leg in enumerate(m.legs, 1):
        lines.append(
            f'| {i} | {leg.t_start:.3f} | {leg.t_end:.3f} | '
            f'{", ".join(f"{c:.2f}" for c in leg.start)} | '
            f'{", ".join(f"{c:.2f}" for c in leg.target)} | {leg.length_m:.3f} | '
            f'{_f(leg.rise_time_s, 3)} | {_f(leg.settling_time_s, 3)} | '
            f'{_f(leg.overshoot_pct, 2)} | {_f(leg.max_swing_deg, 3)} |')
    lines += ['', 'Definitions: msg_docs/tools.md (flight report). Times are bag receive '
              'times from the first message.', '', '## Figures', '']
    lines += [f'![{os.path.basename(p)}]({os.path.basename(p)})' for p in pngs]
    lines += ['', '## Messages per topic', '', '| topic | messages |', '|---|---|']
    lines += [f'| {t} | {n} |' for t, n in sorted(m.counts.items())]
    os.makedirs(outdir, exist_ok=True)
    path = os.path.join(outdir, 'report.md')
    with open(path, 'w') as fh:
        fh.write('\n'.join(lines) + '\n')
    with open(os.path.join(outdir, 'metrics.json'), 'w') as fh:
        json.dump(json_safe(asdict(m)), fh, indent=2, allow_nan=False)
    return path


def make_report(bag: str, outdir: str, bounds: Dict[str, float], ns: str = '',
                **metric_options) -> Tuple[FlightMetrics, List[str]]:
    """Read ``bag``, write the PNGs, report.md and metrics.json into ``outdir``.

    Returns:
        (metrics, [report path, png paths...]).
    """
    data = load_flight(bag, ns)
    metrics = flight_metrics(data, bounds=bounds, **metric_options)
    from .flight_plots import plot_flight  # matplotlib only when figures are drawn
    pngs = plot_flight(data, outdir, bounds, title=os.path.basename(os.path.normpath(bag)))
    report = write_report(metrics, outdir, pngs, bag)
    return metrics, [report, *pngs]
