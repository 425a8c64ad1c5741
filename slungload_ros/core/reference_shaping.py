"""Minimum-jerk set-point transitions: the trajectory generation of the thesis's Sec. 5-3.

The thesis steps ``x_ref`` and ``y_ref`` (Sec. 3-8, 4-3). A step asks the controller for its
largest acceleration at once, and the load's swing follows the acceleration (the
quasi-static cable angle is atan(a / g)): on the 1.8 m leg of the default plan MPC-du peaks
at 9-10 deg, at the edge of the thesis's 10 deg objective. The shaper moves the set point
from where it is to each new target along a quintic (minimum-jerk) path. For a move of D
metres from rest to rest its duration is

    T = max(15/8 D / v_max, sqrt(10/sqrt(3) D / a_max)),

the shortest for which the path's peak speed (15/8 D/T) and peak acceleration
(10/sqrt(3) D/T^2) stay within ``max_speed_mps`` and ``max_accel_mps2``. A target that changes
mid-move starts the new path with the speed and acceleration the set point has then; that
path is stretched until its sampled peaks are within the limits too.

Only the position set point is shaped; ``xi_ref`` keeps zero velocity. Measured with
:mod:`slungload_ros.sim.offline` on the 1.8 m leg: feeding the path's velocity into
``xi_ref`` as well made MPC-du overshoot by 25 %, because the condensed MPC holds its
reference over the horizon, so a moving position with a non-zero velocity contradicts itself.
Position alone halves the peak swing (9.5 -> 4-5 deg) for about 1.5 s more to arrival.

The shaper is pure: time comes in as ``stamp`` [s] on the caller's clock.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np

from .errors import ParameterError, SlungLoadError, check_shape
from .params import _float

__all__ = ['ShapingParams', 'MinJerkSegment', 'ReferenceShaper']

#: Peak speed of a rest-to-rest minimum-jerk move is this times D / T.
PEAK_SPEED = 15.0 / 8.0
#: Peak acceleration of a rest-to-rest minimum-jerk move is this times D / T^2.
PEAK_ACCEL = 10.0 / math.sqrt(3.0)
#: A path bent from a moving start is stretched by this factor until within the limits ...
_STRETCH = 1.1
#: ... at most this many times (x 117 in duration).
_MAX_STRETCHES = 50
#: Sampled peaks may exceed a limit by this factor (sampling and rounding).
_LIMIT_TOLERANCE = 1.01


@dataclass(frozen=True)
class ShapingParams:
    """Limits of the shaped path; both 0 turns shaping off (the thesis's steps).

    Attributes:
        max_speed_mps: Peak speed of a rest-to-rest move [m/s]; 0 = no speed limit.
        max_accel_mps2: Peak acceleration of a rest-to-rest move [m/s^2]; 0 = no limit.
    """

    max_speed_mps: float = 0.0
    max_accel_mps2: float = 0.0

    def __post_init__(self):
        for name in ('max_speed_mps', 'max_accel_mps2'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ParameterError(f'controller.shaping.{name}: must be a finite number '
                                     f'>= 0 (0 = no limit), got {v}')

    @property
    def enabled(self) -> bool:
        return self.max_speed_mps > 0.0 or self.max_accel_mps2 > 0.0

    @classmethod
    def from_params(cls, p: dict) -> 'ShapingParams':
        """From ``controller.shaping.max_speed_mps`` and ``controller.shaping.max_accel_mps2``
        (missing keys: 0, no shaping)."""
        return cls(_float(p, 'controller.shaping.max_speed_mps', 0.0, lo=0.0),
                   _float(p, 'controller.shaping.max_accel_mps2', 0.0, lo=0.0))

    def duration(self, distance_m: float) -> float:
        """Duration [s] of a rest-to-rest move of ``distance_m`` within both limits."""
        d = abs(float(distance_m))
        t = 0.0
        if self.max_speed_mps > 0.0:
            t = max(t, PEAK_SPEED * d / self.max_speed_mps)
        if self.max_accel_mps2 > 0.0:
            t = max(t, math.sqrt(PEAK_ACCEL * d / self.max_accel_mps2))
        return t


class MinJerkSegment:
    """A quintic from (p0, v0, a0) at ``t0`` to (p1, 0, 0) at ``t0 + duration``, per axis.

    Args:
        t0: Start time [s].
        p0, v0, a0: Position [m], velocity [m/s] and acceleration [m/s^2] at the start, (3,).
        p1: End position [m], (3,); the path ends at rest.
        duration: T [s], > 0.
    """

    def __init__(self, t0: float, p0: Sequence[float], v0: Sequence[float],
                 a0: Sequence[float], p1: Sequence[float], duration: float):
        p0, v0, a0, p1 = (np.asarray(a, dtype=float) for a in (p0, v0, a0, p1))
        for name, a in (('p0', p0), ('v0', v0), ('a0', a0), ('p1', p1)):
            check_shape(name, a, (3,))
        if not (math.isfinite(duration) and duration > 0.0):
            raise ParameterError(f'MinJerkSegment: duration must be > 0 s, got {duration}')
        T = float(duration)
        h = p1 - p0
        # The boundary conditions p(T) = p1, v(T) = a(T) = 0 solved for the cubic to quintic
        # coefficients (rest to rest: 10 h, -15 h, 6 h over T^3, T^4, T^5).
        self.c = np.array([p0, v0, 0.5 * a0,
                           (20.0 * h - 12.0 * v0 * T - 3.0 * a0 * T ** 2) / (2.0 * T ** 3),
                           (-30.0 * h + 16.0 * v0 * T + 3.0 * a0 * T ** 2) / (2.0 * T ** 4),
                           (12.0 * h - 6.0 * v0 * T - a0 * T ** 2) / (2.0 * T ** 5)])
        self.t0 = float(t0)
        self.duration = T
        self.end = p1.copy()

    def sample(self, stamp: float):
        """(position, velocity, acceleration) at ``stamp``, each (3,); held outside [t0, t0+T]."""
        if stamp >= self.t0 + self.duration:
            return self.end.copy(), np.zeros(3), np.zeros(3)
        s = max(0.0, stamp - self.t0)
        c = self.c
        p = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
        return (p,) + self._rates(s)

    def peaks(self, samples: int = 128):
        """(peak speed [m/s], peak acceleration [m/s^2]) over the segment, sampled."""
        v, a = self._rates(np.linspace(0.0, self.duration, int(samples))[:, None])
        return float(np.max(np.linalg.norm(v, axis=1))), float(np.max(np.linalg.norm(a, axis=1)))

    def _rates(self, s):
        """Velocity and acceleration at time ``s`` since t0 (a scalar, or a column of them)."""
        c = self.c
        v = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])))
        a = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]))
        return v, a


class ReferenceShaper:
    """The set point a controller tracks, moving along minimum-jerk paths to each target.

    A new target starts a new segment from the shaped state at that moment (position,
    velocity and acceleration), so a target that changes mid-move (a Manual goal) bends the
    path without a jump. Disabled (:attr:`ShapingParams.enabled` False), the set point is the
    target.

    Args:
        params: Speed and acceleration limits.
    """

    def __init__(self, params: ShapingParams):
        self.params = params
        self.segment: Optional[MinJerkSegment] = None
        self.target: Optional[np.ndarray] = None
        self._p = np.zeros(3)
        self._v = np.zeros(3)
        self._a = np.zeros(3)

    def reset(self, position: Sequence[float]) -> None:
        """Start at rest at ``position`` [m]: the set point is there until a new target."""
        p = np.asarray(position, dtype=float)
        check_shape('position', p, (3,))
        if not np.all(np.isfinite(p)):
            raise ParameterError(f'ReferenceShaper.reset: position {p.tolist()} must be finite')
        self._p, self._v, self._a = p.copy(), np.zeros(3), np.zeros(3)
        self.target = p.copy()
        self.segment = None

    @property
    def moving(self) -> bool:
        """Whether the set point is still on its way to the target."""
        return self.segment is not None

    def _start(self, stamp: float, target: np.ndarray) -> None:
        dist = float(np.linalg.norm(target - self._p))
        # A target that changes mid-move finds the set point with speed left over: it needs
        # time to stop even for a short move, at least the rest-to-rest time of the distance
        # covered while braking at the limit.
        speed = float(np.linalg.norm(self._v))
        brake = speed ** 2 / (2.0 * self.params.max_accel_mps2) \
            if self.params.max_accel_mps2 > 0.0 else 0.0
        T = self.params.duration(max(dist, brake))
        if T <= 0.0:
            self._p, self._v, self._a = target.copy(), np.zeros(3), np.zeros(3)
            self.segment = None
            return
        seg = MinJerkSegment(stamp, self._p, self._v, self._a, target, T)
        if speed > 0.0 or np.any(self._a):
            # From a moving start the rest-to-rest time is only a first guess: the leftover
            # speed and acceleration can push the peaks past the limits. Take the shortest
            # stretch of it whose sampled peaks are within them; if none is (a speed limit
            # alone, with the acceleration pushing the speed up), the least excessive one.
            best, worst = seg, self._excess(seg)
            for k in range(1, _MAX_STRETCHES + 1):
                if worst <= _LIMIT_TOLERANCE:
                    break
                cand = MinJerkSegment(stamp, self._p, self._v, self._a, target,
                                      T * _STRETCH ** k)
                e = self._excess(cand)
                if e < worst:
                    best, worst = cand, e
            seg = best
        self.segment = seg

    def _excess(self, seg: 'MinJerkSegment') -> float:
        """Largest ratio of a sampled peak to its limit (limits of 0 are not limits)."""
        v_pk, a_pk = seg.peaks()
        lim = self.params
        ratios = [0.0]
        if lim.max_speed_mps > 0.0:
            ratios.append(v_pk / lim.max_speed_mps)
        if lim.max_accel_mps2 > 0.0:
            ratios.append(a_pk / lim.max_accel_mps2)
        return max(ratios)

    def update(self, stamp: float, target: Sequence[float]) -> np.ndarray:
        """The set point [m] at ``stamp`` on the way to ``target`` [m], (3,)."""
        tgt = np.asarray(target, dtype=float)
        check_shape('target', tgt, (3,))
        if not np.all(np.isfinite(tgt)):
            raise SlungLoadError(f'ReferenceShaper.update: target {tgt.tolist()} must be finite')
        if not self.params.enabled:
            self.target = tgt.copy()
            self._p = tgt.copy()
            return tgt.copy()
        if self.target is None:
            self.reset(tgt)
        if not np.array_equal(tgt, self.target):
            self.target = tgt.copy()
            if self.segment is not None:
                self._p, self._v, self._a = self.segment.sample(stamp)
            self._start(stamp, tgt)
        if self.segment is not None:
            self._p, self._v, self._a = self.segment.sample(stamp)
            if stamp >= self.segment.t0 + self.segment.duration:
                self.segment = None
        return self._p.copy()
