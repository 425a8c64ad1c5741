"""The figures of one transport, with one definition each (no ROS).

``slungload fly`` (the probe's ground truth), ``slungload plot`` (a bag) and ``slungload
evaluate``/``table`` (an offline trace) all compute these figures here, from samples of their
own, so that they cannot disagree on what a figure means. The thresholds are the
``metrics.*`` parameters (:class:`MetricsParams`).

A *transport* is a sequence of legs (:class:`TransportLeg`): each flies the quadrotor to one
target, from its start until the target changes or the transport ends. The definitions:

* **Delivery leg** (:func:`delivery_leg`): the leg whose target lies farthest from where the
  quadrotor was when the transport began (its position at the first leg's start), the first
  of equals; or one chosen by index.
* **Arrival** (:func:`arrival_time`): the first sample of the delivery leg at which the
  quadrotor is within ``arrival_tolerance_m`` of the target (3-D) and the cable angle is below
  ``arrival_swing_deg``, after which the quadrotor stays within the tolerance until the leg
  ends. Staying is asked of the position only: a swing that rises again is what the residual
  swing reports.
* **Initial swing** (:func:`initial_swing`): the cable angle at the start of the transport,
  reported on its own: a swing the vehicle starts with is not one the transport caused.
* **Maximum swing in transport** (:func:`transport_max_swing`): the largest cable angle from
  the start of the transport until arrival (until the delivery leg's end without one),
  counted from the first sample at which the angle rises, so that the decay of an initial
  swing is not reported as the transport's; every later peak counts.
* **Residual swing** (:func:`residual_swing`): the largest cable angle over the
  ``residual_window_s`` after arrival, not one sample of it; None if the record does not cover
  the window (a plan that moves on within the window counts the next leg's swing).
* **Delivery error** (:func:`delivery_error`): the distance (3-D) from the target of the
  mean quadrotor position over the last ``delivery_window_s`` of the delivery leg (the plan
  commands the quadrotor; the load's error is the caller's).
* **Altitude** (:func:`altitude_figures`): the largest |z - z_ref| over the transport, z_ref
  the target altitude of the leg being flown (a leg that changes altitude counts its climb),
  and its recovery time: from that sample until |z - z_ref| stays within
  ``altitude_band_m``.
* **Inputs at their bounds** (:func:`bound_share`): the share of control steps at which each
  input (thrust, roll, pitch reference) lies within ``bound_margin`` of its range from a
  bound, and at which any does.

Every angle argument is a cable angle from the vertical [rad] (:func:`~slungload_ros.core.
metrics.cable_angle`); the figures are in degrees.
"""

from dataclasses import dataclass
import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .errors import ParameterError, ShapeError
from .flight_plan import waypoint_index
from ..params.config import schema_defaults, schema_values

__all__ = ['MetricsParams', 'TransportLeg', 'AltitudeFigures', 'BoundShare',
           'TransportFigures', 'delivery_leg', 'arrival_time', 'initial_swing',
           'transport_max_swing', 'residual_swing', 'delivery_error', 'altitude_figures',
           'bound_share', 'transport_figures', 'figures_dict', 'bound_dict',
           'waypoint_phases']


@dataclass(frozen=True)
@schema_defaults('metrics.')
class MetricsParams:
    """Thresholds of the definitions (``metrics.*``).

    Attributes:
        residual_window_s: Window of the residual swing after arrival [s].
        arrival_tolerance_m: Arrival radius around the target, 3-D [m].
        arrival_swing_deg: Arrival needs the cable angle below this [deg].
        delivery_window_s: Averaging window at the end of the delivery leg [s].
        altitude_band_m: The altitude has recovered within this of its set point [m].
        bound_margin: An input within this fraction of its range from a bound is at it [1].
    """

    residual_window_s: float
    arrival_tolerance_m: float
    arrival_swing_deg: float
    delivery_window_s: float
    altitude_band_m: float
    bound_margin: float

    @classmethod
    def from_params(cls, p: dict) -> 'MetricsParams':
        """From ``metrics.*`` (schema ranges; missing keys take the schema defaults)."""
        return cls(**schema_values(cls, p))


@dataclass(frozen=True)
class TransportLeg:
    """One leg of a transport.

    Attributes:
        t_start: When the target was set [s].
        t_end: When the next target was set, or the transport ended [s].
        target: Position the quadrotor is sent to, world [m], shape (3,).
    """

    t_start: float
    t_end: float
    target: tuple


@dataclass
class AltitudeFigures:
    """Largest altitude deviation over the transport and its recovery.

    Attributes:
        max_deviation_m: Largest |z - z_ref| [m]; None without samples.
        recovery_time_s: From that sample until |z - z_ref| stays within the band [s]; 0 if it
            never left the band, None if it had not recovered when the record ends.
    """

    max_deviation_m: Optional[float]
    recovery_time_s: Optional[float]


@dataclass
class BoundShare:
    """Share of control steps with an input at its bound [%] (None without steps).

    Attributes:
        thrust_pct, roll_pct, pitch_pct: Per input.
        any_pct: At least one input at a bound.
        steps: Control steps counted.
    """

    thrust_pct: Optional[float]
    roll_pct: Optional[float]
    pitch_pct: Optional[float]
    any_pct: Optional[float]
    steps: int


@dataclass
class TransportFigures:
    """Every figure of one transport (see the module docstring); None where it did not happen.

    Attributes:
        delivery_leg: 0-based index of the delivery leg in the legs given.
        target: Its target, world [m], shape (3,).
        arrival_s: Arrival, from the delivery leg's start [s].
        delivery_error_m: Delivery error [m].
        initial_swing_deg: Cable angle at the start of the transport [deg].
        max_swing_deg: Maximum swing in transport [deg].
        residual_swing_deg: Residual swing [deg].
        altitude: Altitude deviation and recovery.
    """

    delivery_leg: int
    target: tuple
    arrival_s: Optional[float]
    delivery_error_m: Optional[float]
    initial_swing_deg: Optional[float]
    max_swing_deg: Optional[float]
    residual_swing_deg: Optional[float]
    altitude: AltitudeFigures


def _arrays(t, *series):
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ShapeError(f'transport metrics: times must be 1-D, got shape {t.shape}')
    out = [t]
    for s in series:
        a = np.asarray(s, dtype=float)
        if a.shape[:1] != t.shape:
            raise ShapeError(f'transport metrics: {a.shape[0] if a.ndim else 0} samples for '
                             f'{t.size} times')
        out.append(a)
    return out


def _deg(rad) -> float:
    return float(math.degrees(float(rad)))


def waypoint_phases(phases: Sequence[Tuple[float, str]], t_from: float, t_to: float,
                    lead_s: float = 0.25) -> List[Tuple[int, float, float]]:
    """The legs of a flight plan from the mission's phases (no target: the caller knows it).

    Each ``'waypoint i/n'`` phase entered within [t_from - lead_s, t_to) (the Auto state; the
    mission publishes the first waypoint's phase just before the state) starts a leg, which
    ends when the next one starts or at ``t_to`` (so the holding after the last waypoint
    belongs to the last leg).

    Args:
        phases: (t, phase) on every change of mission/phase [s].
        t_from, t_to: The Auto state [s].
        lead_s: How much earlier than ``t_from`` a phase may come [s].

    Returns:
        (waypoint number i, 1-based; t_start; t_end) of each leg, in order.
    """
    starts = []
    for t, phase in phases:
        w = waypoint_index(phase)
        if w and t_from - lead_s <= t < t_to and (not starts or starts[-1][0] != w[0] + 1):
            starts.append((w[0] + 1, float(t)))
    return [(i, t0, starts[j + 1][1] if j + 1 < len(starts) else float(t_to))
            for j, (i, t0) in enumerate(starts)]


def delivery_leg(legs: Sequence[TransportLeg], origin: Sequence[float],
                 index: Optional[int] = None) -> int:
    """The 0-based index of the delivery leg.

    Args:
        legs: The transport's legs, in order.
        origin: The quadrotor's position when the transport began, world [m], shape (3,).
        index: Choose this leg instead (0-based; negative counts from the end).

    Raises:
        ParameterError: No legs, or ``index`` outside them.
    """
    n = len(legs)
    if n == 0:
        raise ParameterError('delivery leg: the transport has no legs')
    if index is not None:
        if not -n <= index < n:
            raise ParameterError(f'delivery leg {index}: the transport has {n} legs')
        return index % n
    o = np.asarray(origin, dtype=float)
    d = [float(np.linalg.norm(np.asarray(leg.target, dtype=float) - o)) for leg in legs]
    return int(np.argmax(d))


def arrival_time(t, pos, swing, target, t_start: float, t_end: float,
                 params: MetricsParams) -> Optional[float]:
    """Arrival at ``target`` within [t_start, t_end] [s, on the samples' clock]; None if none.

    Args:
        t: Sample times [s], increasing, shape (n,).
        pos: Quadrotor positions [m], shape (n, 3).
        swing: Cable angles [rad], shape (n,).
        target: Target [m], shape (3,).
        t_start, t_end: The leg [s].
        params: Thresholds.
    """
    t, pos, swing = _arrays(t, pos, swing)
    idx = np.nonzero((t >= t_start) & (t <= t_end))[0]
    if idx.size == 0:
        return None
    near = np.linalg.norm(pos[idx] - np.asarray(target, dtype=float), axis=1) \
        <= params.arrival_tolerance_m
    if not near[-1]:
        return None
    far = np.nonzero(~near)[0]
    first = int(far[-1]) + 1 if far.size else 0
    calm = np.nonzero(swing[idx[first:]] < math.radians(params.arrival_swing_deg))[0]
    return float(t[idx[first + int(calm[0])]]) if calm.size else None


def initial_swing(t, swing, t_start: float) -> Optional[float]:
    """Cable angle at the first sample at or after ``t_start`` [deg]; None without one."""
    t, swing = _arrays(t, swing)
    i = np.nonzero(t >= t_start)[0]
    return _deg(swing[i[0]]) if i.size else None


def transport_max_swing(t, swing, t_start: float, t_stop: float) -> Optional[float]:
    """Largest cable angle over [t_start, t_stop], from its first rise on [deg].

    An angle that only decays over the window reports its last sample.
    """
    t, swing = _arrays(t, swing)
    s = swing[(t >= t_start) & (t <= t_stop)]
    if s.size == 0:
        return None
    rises = np.nonzero(np.diff(s) > 0.0)[0]
    first = int(rises[0]) if rises.size else s.size - 1
    return _deg(s[first:].max())


def residual_swing(t, swing, arrival: Optional[float], window_s: float) -> Optional[float]:
    """Largest cable angle over [arrival, arrival + window_s] [deg].

    None without an arrival, or when the samples end before the window does (more than one
    twentieth of it early): a figure over part of the window would under-report.
    """
    if arrival is None:
        return None
    t, swing = _arrays(t, swing)
    sel = (t >= arrival) & (t <= arrival + window_s)
    if not sel.any() or t[sel][-1] < arrival + 0.95 * window_s:
        return None
    return _deg(swing[sel].max())


def delivery_error(t, pos, target, t_end: float, window_s: float) -> Optional[float]:
    """|mean position over [t_end - window_s, t_end) - target| (3-D) [m]; None without samples.

    A sample at ``t_end`` belongs to the next leg. With a zero window, the last sample
    before ``t_end``.
    """
    t, pos = _arrays(t, pos)
    sel = (t >= t_end - window_s) & (t < t_end)
    if not sel.any():
        before = np.nonzero(t < t_end)[0]
        if window_s > 0.0 or before.size == 0:
            return None
        sel = before[-1:]
    return float(np.linalg.norm(pos[sel].mean(axis=0) - np.asarray(target, dtype=float)))


def altitude_figures(t, z, z_ref, band_m: float) -> AltitudeFigures:
    """Largest |z - z_ref| and its recovery time (see the module docstring).

    Args:
        t: Sample times [s], shape (n,).
        z: Altitude [m], shape (n,).
        z_ref: Altitude set point at each sample [m], shape (n,).
        band_m: Recovery band [m].
    """
    t, z, z_ref = _arrays(t, z, z_ref)
    if t.size == 0:
        return AltitudeFigures(None, None)
    dev = np.abs(z - z_ref)
    i = int(np.argmax(dev))
    if dev[i] <= band_m:
        return AltitudeFigures(float(dev[i]), 0.0)
    out = np.nonzero(dev[i:] > band_m)[0]
    last = i + int(out[-1])
    if last + 1 >= t.size:
        return AltitudeFigures(float(dev[i]), None)
    return AltitudeFigures(float(dev[i]), float(t[last + 1] - t[i]))


def bound_share(u, u_min: Sequence[float], u_max: Sequence[float],
                margin: float) -> BoundShare:
    """Share of steps with each input at a bound (see the module docstring).

    Args:
        u: Commands [thrust N, roll rad, pitch rad], shape (n, 3).
        u_min, u_max: Bounds, shape (3,).
        margin: Fraction of each range (u_max - u_min) that counts as at the bound.
    """
    u = np.asarray(u, dtype=float).reshape(-1, 3)
    lo = np.asarray(u_min, dtype=float)
    hi = np.asarray(u_max, dtype=float)
    if u.shape[0] == 0:
        return BoundShare(None, None, None, None, 0)
    tol = margin * (hi - lo)
    at = (u <= lo + tol) | (u >= hi - tol)
    pct = 100.0 * at.mean(axis=0)
    return BoundShare(float(pct[0]), float(pct[1]), float(pct[2]),
                      float(100.0 * at.any(axis=1).mean()), int(u.shape[0]))


def transport_figures(t, pos, swing, legs: Sequence[TransportLeg], params: MetricsParams,
                      index: Optional[int] = None) -> TransportFigures:
    """Every figure of a transport (see the module docstring).

    Args:
        t: Sample times [s], increasing, shape (n,).
        pos: Quadrotor positions [m], shape (n, 3).
        swing: Cable angles [rad], shape (n,).
        legs: The legs, in order.
        params: Thresholds.
        index: Choose the delivery leg (0-based) instead of the farthest.

    Raises:
        ParameterError: No legs, or ``index`` outside them.
        ShapeError: Arrays of different lengths.
    """
    t, pos, swing = _arrays(t, pos, swing)
    if not legs:
        raise ParameterError('transport metrics: the transport has no legs')
    t0 = legs[0].t_start
    first = np.nonzero(t >= t0)[0]
    origin = pos[first[0]] if first.size else np.asarray(legs[0].target, dtype=float)
    k = delivery_leg(legs, origin, index)
    leg = legs[k]
    arrived = arrival_time(t, pos, swing, leg.target, leg.t_start, leg.t_end, params)
    stop = arrived if arrived is not None else leg.t_end
    z_ref = np.full(t.size, np.nan)
    for one in legs:
        z_ref[(t >= one.t_start) & (t <= one.t_end)] = float(one.target[2])
    inside = np.isfinite(z_ref)
    return TransportFigures(
        delivery_leg=k, target=tuple(float(c) for c in leg.target),
        arrival_s=None if arrived is None else float(arrived - leg.t_start),
        delivery_error_m=delivery_error(t, pos, leg.target, leg.t_end,
                                        params.delivery_window_s),
        initial_swing_deg=initial_swing(t, swing, t0),
        max_swing_deg=transport_max_swing(t, swing, t0, stop),
        residual_swing_deg=residual_swing(t, swing, arrived, params.residual_window_s),
        altitude=altitude_figures(t[inside], pos[inside, 2], z_ref[inside],
                                  params.altitude_band_m))


def figures_dict(f: TransportFigures, inputs: Optional[BoundShare] = None,
                 digits: Optional[int] = None) -> Dict[str, object]:
    """The flat JSON keys the commands print for ``f`` (and ``inputs``), rounded to
    ``digits`` decimals if given."""
    def r(v):
        return v if v is None or digits is None else round(float(v), digits)
    out = {'delivery_error_m': r(f.delivery_error_m), 'initial_swing_deg': r(f.initial_swing_deg),
           'max_swing_deg': r(f.max_swing_deg), 'arrival_s': r(f.arrival_s),
           'residual_swing_deg': r(f.residual_swing_deg),
           'altitude_max_deviation_m': r(f.altitude.max_deviation_m),
           'altitude_recovery_s': r(f.altitude.recovery_time_s)}
    if inputs is not None:
        out['input_at_bound_pct'] = bound_dict(inputs, digits)
    return out


def bound_dict(b: BoundShare, digits: Optional[int] = None) -> Dict[str, Optional[float]]:
    """``{'thrust', 'roll', 'pitch', 'any'}`` of ``b`` [%], rounded to ``digits`` if given."""
    vals = {'thrust': b.thrust_pct, 'roll': b.roll_pct, 'pitch': b.pitch_pct, 'any': b.any_pct}
    return {k: v if v is None or digits is None else round(v, digits) for k, v in vals.items()}
