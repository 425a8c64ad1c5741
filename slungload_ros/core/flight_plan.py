"""Flight plan (waypoints with dwell, swing-damped arrival) and the geofence box.

A waypoint counts as reached only when the quadrotor has been within ``position_tolerance_m``
of it AND the cable has hung within ``swing_threshold_rad`` of vertical, without a break, for
the waypoint's dwell time: the load is delivered, not just the vehicle.
"""

from dataclasses import dataclass, field
import math
import re
from typing import List, Optional, Sequence, Tuple

import numpy as np

from .errors import ParameterError
from .metrics import cable_angle

__all__ = ['Waypoint', 'FlightPlan', 'ArrivalTest', 'PlanProgress', 'Geofence',
           'waypoint_phase', 'waypoint_index']

_WAYPOINT = re.compile(r'^waypoint (\d+)/(\d+)$')


def waypoint_phase(index: int, count: int) -> str:
    """The mission's phase while it flies to waypoint ``index`` (0-based) of ``count``."""
    return f'waypoint {index + 1}/{count}'


def waypoint_index(phase: str) -> Optional[Tuple[int, int]]:
    """(index, 0-based; count) of a :func:`waypoint_phase`, or None for another phase."""
    m = _WAYPOINT.match(str(phase))
    return None if m is None else (int(m.group(1)) - 1, int(m.group(2)))


def _finite_vector(p: dict, key: str, default, n: Optional[int] = None) -> np.ndarray:
    raw = p.get(key, default)
    try:
        v = np.asarray(raw, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'{key}: expected a list of numbers, got {raw!r}') from exc
    if n is not None and v.shape != (n,):
        raise ParameterError(f'{key}: expected {n} values (shape ({n},)), got shape {v.shape}')
    if not np.all(np.isfinite(v)):
        raise ParameterError(f'{key}: values must be finite, got {v.tolist()}')
    return v


def _positive(p: dict, key: str, default: float, allow_zero: bool = False) -> float:
    raw = p.get(key, default)
    try:
        v = float(raw)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'{key}: expected a number, got {raw!r}') from exc
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        raise ParameterError(f'{key}: must be {">=" if allow_zero else ">"} 0, got {v}')
    return v


@dataclass(frozen=True)
class Waypoint:
    """A set point of the quadrotor, world ENU [m], and how long to hold it settled [s]."""

    position: np.ndarray
    dwell_s: float


@dataclass
class Geofence:
    """Axis-aligned box in the world frame that set points and the vehicle must stay in.

    Attributes:
        lo: Minimum corner, ENU [m], shape (3,).
        hi: Maximum corner, ENU [m], shape (3,).
    """

    lo: np.ndarray = field(default_factory=lambda: np.array([-2.5, -2.5, 0.5]))
    hi: np.ndarray = field(default_factory=lambda: np.array([2.5, 2.5, 2.0]))

    def __post_init__(self):
        self.lo = np.asarray(self.lo, dtype=float).reshape(-1)
        self.hi = np.asarray(self.hi, dtype=float).reshape(-1)
        if self.lo.shape != (3,) or self.hi.shape != (3,):
            raise ParameterError(f'geofence: corners must have shape (3,), got {self.lo.shape} '
                                 f'and {self.hi.shape}')
        if np.any(self.hi <= self.lo):
            raise ParameterError(f'geofence: max_m {self.hi.tolist()} must exceed min_m '
                                 f'{self.lo.tolist()} on every axis')

    @classmethod
    def from_params(cls, p: dict) -> 'Geofence':
        """From ``geofence.min_m`` and ``geofence.max_m``."""
        return cls(_finite_vector(p, 'geofence.min_m', [-2.5, -2.5, 0.5], 3),
                   _finite_vector(p, 'geofence.max_m', [2.5, 2.5, 2.0], 3))

    def check(self, point: Sequence[float], margin: float = 0.0) -> Tuple[bool, str]:
        """Whether ``point`` lies inside the box grown by ``margin`` [m].

        Returns:
            (True, '') inside; (False, reason) otherwise, naming the axis and the bound.
        """
        q = np.asarray(point, dtype=float).reshape(-1)
        if q.shape != (3,):
            return False, f'point must have 3 coordinates, got shape {q.shape}'
        if not np.all(np.isfinite(q)):
            return False, f'point {q.tolist()} is not finite'
        for i, axis in enumerate('xyz'):
            if q[i] < self.lo[i] - margin:
                return False, (f'{axis} = {q[i]:.3f} m is below the geofence minimum '
                               f'{self.lo[i]:.3f} m')
            if q[i] > self.hi[i] + margin:
                return False, (f'{axis} = {q[i]:.3f} m is above the geofence maximum '
                               f'{self.hi[i]:.3f} m')
        return True, ''


class ArrivalTest:
    """Within tolerance AND swing below threshold, continuously, for the dwell time.

    Args:
        position_tolerance_m: Radius around the waypoint [m].
        swing_threshold_rad: Largest cable angle from vertical that counts as settled [rad].
    """

    def __init__(self, position_tolerance_m: float, swing_threshold_rad: float):
        self.tol = position_tolerance_m
        self.swing = swing_threshold_rad
        self.since: Optional[float] = None

    def reset(self) -> None:
        self.since = None

    def settled(self, target: np.ndarray, position: Sequence[float], theta_l: float,
                phi_l: float) -> bool:
        """Whether the vehicle is inside the tolerance with the cable settled right now."""
        d = float(np.linalg.norm(np.asarray(position, dtype=float) - target))
        return d <= self.tol and cable_angle(theta_l, phi_l) <= self.swing

    def update(self, now: float, target: np.ndarray, position: Sequence[float],
               theta_l: float, phi_l: float, dwell_s: float) -> bool:
        """Feed one sample; True once settled without a break for ``dwell_s``."""
        if not self.settled(target, position, theta_l, phi_l):
            self.since = None
            return False
        if self.since is None:
            self.since = now
        return now - self.since >= dwell_s


class FlightPlan:
    """Waypoints with dwell times and the arrival thresholds, from ``plan.*`` parameters.

    Args:
        waypoints: The waypoints in flight order.
        position_tolerance_m: Arrival radius [m].
        swing_threshold_rad: Settled-cable threshold [rad].
        land_at_end: Land after the last waypoint instead of holding it.
    """

    def __init__(self, waypoints: List[Waypoint], position_tolerance_m: float = 0.1,
                 swing_threshold_rad: float = 0.05, land_at_end: bool = False):
        if not waypoints:
            raise ParameterError('plan.waypoints_m: a flight plan needs at least one waypoint')
        self.waypoints = list(waypoints)
        self.position_tolerance_m = position_tolerance_m
        self.swing_threshold_rad = swing_threshold_rad
        self.land_at_end = land_at_end

    def __len__(self) -> int:
        return len(self.waypoints)

    @classmethod
    def from_params(cls, p: dict) -> 'FlightPlan':
        """From ``plan.waypoints_m`` (x, y, z triples, flattened: ROS 2 parameters have no
        nested lists), ``plan.dwell_s`` (one per waypoint, or one for all),
        ``plan.position_tolerance_m``, ``plan.swing_threshold_rad`` and ``plan.land_at_end``.
        """
        flat = _finite_vector(p, 'plan.waypoints_m', [0.0, 0.0, 1.0])
        if flat.size == 0 or flat.size % 3:
            raise ParameterError(f'plan.waypoints_m: expected x, y, z triples, got '
                                 f'{flat.size} values')
        pts = flat.reshape(-1, 3)
        dwell = _finite_vector(p, 'plan.dwell_s', [2.0])
        if dwell.size == 1:
            dwell = np.full(len(pts), dwell[0])
        if dwell.size != len(pts):
            raise ParameterError(f'plan.dwell_s: expected 1 or {len(pts)} values (one per '
                                 f'waypoint), got {dwell.size}')
        if np.any(dwell < 0.0):
            raise ParameterError(f'plan.dwell_s: must be >= 0, got {dwell.tolist()}')
        land = p.get('plan.land_at_end', False)
        if not isinstance(land, (bool, np.bool_)):
            raise ParameterError(f'plan.land_at_end: expected true or false, got {land!r}')
        return cls([Waypoint(pt.copy(), float(d)) for pt, d in zip(pts, dwell)],
                   _positive(p, 'plan.position_tolerance_m', 0.1),
                   _positive(p, 'plan.swing_threshold_rad', 0.05),
                   bool(land))

    def check_inside(self, fence: Geofence) -> None:
        """Raise :class:`ParameterError` if any waypoint lies outside ``fence``."""
        for i, wp in enumerate(self.waypoints):
            ok, why = fence.check(wp.position)
            if not ok:
                raise ParameterError(f'plan.waypoints_m: waypoint {i + 1} '
                                     f'{wp.position.tolist()} is outside the geofence: {why}')


class PlanProgress:
    """Where the vehicle is in a :class:`FlightPlan`; pure, time comes in as ``now``.

    ``phase`` is ``'waypoint i/n'`` (1-based) while flying to and settling at waypoint i,
    ``'holding'`` at the last waypoint once it is reached, and ``done`` turns True then.
    """

    def __init__(self, plan: FlightPlan):
        self.plan = plan
        self.index = 0
        self.done = False
        self.arrival = ArrivalTest(plan.position_tolerance_m, plan.swing_threshold_rad)

    def restart(self) -> None:
        self.index = 0
        self.done = False
        self.arrival.reset()

    @property
    def target(self) -> np.ndarray:
        return self.plan.waypoints[self.index].position

    @property
    def phase(self) -> str:
        if self.done:
            return 'holding'
        return waypoint_phase(self.index, len(self.plan))

    def update(self, now: float, position: Sequence[float], theta_l: float,
               phi_l: float) -> bool:
        """Feed one estimate; True when this sample completed a waypoint."""
        if self.done:
            return False
        wp = self.plan.waypoints[self.index]
        if not self.arrival.update(now, wp.position, position, theta_l, phi_l, wp.dwell_s):
            return False
        self.arrival.reset()
        if self.index + 1 < len(self.plan):
            self.index += 1
        else:
            self.done = True
        return True
