"""Identify the load in flight: cable length from motion capture, mass from thrust; no ROS.

A lab changes its load every day, and the files keep the last one. The configured load
(``vehicle.mass_load_kg``, ``vehicle.cable_length_m``) is therefore a prior: the graph
measures what it carries during the take-off, before Auto is allowed, and the estimator and
the controller are rebuilt on what it measured (docs/design.md, "Knowing the load").

The method needs the two mocap bodies, the commanded thrust and the attitude, and no model:

* **The vehicle alone.** From lift-off until the load leaves the floor, the cable is slack
  and the thrust carries the quadrotor alone. Over that window the vertical impulse balance
  ``integral f R33 dt = m_V (g T + dv_Q)`` gives ``m_V``, the vehicle's mass as its thrust
  sees it (a quadrotor heavier than configured, or a thrust map that is off by a factor,
  are in it). The last ``slack_margin_s`` before the load lifts are left out: the cable may
  already pull there.
* **The load hanging.** After the load has lifted off and hung for ``settle_s``, the same
  balance over the two bodies, ``integral f R33 dt = m_V (g T + dv_Q) + m_L (g T + dv_L)``,
  gives ``m_L`` for each window of ``window_s``. It holds whatever the motion, as long as
  the cable only carries the load (no drag, the load off the floor).
* **The cable.** The median quadrotor-to-load distance of the same window: a hanging load
  keeps the cable taut.

The velocity changes dv come from straight-line fits over ``fit_s`` at both ends of a window
(the impulse is taken between the fits' mid-times). The identification has converged once
the last ``windows`` windows agree (cable within ``cable_tolerance_m``, mass within
``mass_tolerance`` of their mean); the estimate is their mean, and it must lie in the
configured limits. The next lift-off from the floor starts it over: the next take-off may
carry another load.
"""

from collections import deque
from dataclasses import dataclass
import math
from typing import Deque, List, Optional, Sequence, Tuple

import numpy as np

from .errors import ParameterError
from ..params.config import schema_defaults, schema_values

__all__ = ['LoadIdParams', 'LoadEstimate', 'LoadIdentifier', 'STATUSES', 'WAITING',
           'VEHICLE_ALONE', 'LOAD_HANGING', 'CONVERGED', 'OUT_OF_LIMITS', 'FAILED']

WAITING = 'waiting'
VEHICLE_ALONE = 'vehicle_alone'
LOAD_HANGING = 'load_hanging'
CONVERGED = 'converged'
OUT_OF_LIMITS = 'out_of_limits'
FAILED = 'failed'
#: Status names in the order of their codes on ``estimator/load`` (msg_docs/topics.md).
STATUSES = (WAITING, VEHICLE_ALONE, LOAD_HANGING, CONVERGED, OUT_OF_LIMITS, FAILED)


@dataclass(frozen=True)
@schema_defaults('load_id.', keys={'ground_z_m': 'flight.ground_z_m'})
class LoadIdParams:
    """Settings of :class:`LoadIdentifier` (``load_id.*``; units in the schema).

    Attributes:
        ground_z_m: World z of the quadrotor standing on the floor [m] (flight.ground_z_m).
        liftoff_m: The quadrotor is off the floor this far above ``ground_z_m`` [m].
        load_lift_m: The load has left the floor this far above its resting z [m].
        slack_margin_s: Left out of the vehicle-alone window before the load lifts [s].
        min_alone_s: Shortest usable vehicle-alone window [s].
        settle_s: Wait after the load lifted before the first hanging window [s].
        window_s: Length of one hanging window [s].
        fit_s: Span of the straight-line velocity fits at each end of a window [s].
        max_gap_s: Longest gap between frames or thrust samples inside a window [s]: a
            stalled station delays what it measures, so a window with a longer gap is
            dropped (the vehicle-alone window keeps its longest stretch without one).
        windows: Consecutive windows that must agree [-].
        cable_tolerance_m: Their largest cable spread [m].
        mass_tolerance: Their largest mass spread over the mean [-].
        cable_min_m, cable_max_m: Limits of an accepted cable length [m].
        mass_min_kg, mass_max_kg: Limits of an accepted load mass [kg].
    """

    ground_z_m: float
    liftoff_m: float
    load_lift_m: float
    slack_margin_s: float
    min_alone_s: float
    settle_s: float
    window_s: float
    fit_s: float
    max_gap_s: float
    windows: int
    cable_tolerance_m: float
    mass_tolerance: float
    cable_min_m: float
    cable_max_m: float
    mass_min_kg: float
    mass_max_kg: float

    def __post_init__(self):
        if not self.fit_s * 2.0 < self.window_s:
            raise ParameterError(f'load_id.fit_s: two fits ({2 * self.fit_s} s) must fit in '
                                 f'load_id.window_s {self.window_s} s')
        if not 2.0 * self.fit_s < self.min_alone_s:
            raise ParameterError(f'load_id.min_alone_s: {self.min_alone_s} s must exceed two '
                                 f'fits of load_id.fit_s {self.fit_s} s')
        for lo, hi in (('cable_min_m', 'cable_max_m'), ('mass_min_kg', 'mass_max_kg')):
            if not getattr(self, lo) < getattr(self, hi):
                raise ParameterError(f'load_id.{lo}: {getattr(self, lo)} must be below '
                                     f'load_id.{hi} {getattr(self, hi)}')

    @classmethod
    def from_params(cls, p: dict) -> 'LoadIdParams':
        """From ``load_id.*`` and ``flight.ground_z_m`` (schema ranges)."""
        return cls(**schema_values(cls, p))


@dataclass(frozen=True)
class LoadEstimate:
    """What the identification knows now.

    Attributes:
        status: One of :data:`STATUSES`.
        cable_length_m: Identified cable length [m] (nan until a hanging window).
        load_mass_kg: Identified load mass [kg] (nan until a hanging window).
        vehicle_mass_kg: The vehicle's mass as its thrust sees it [kg] (nan until measured).
        cable_spread_m: Largest cable difference of the agreeing windows [m] (nan: too few).
        mass_spread_kg: Largest mass difference of those windows [kg] (nan: too few).
        windows: Hanging windows measured since the load lifted.
        reason: Why it is not accepted ('' when converged and within the limits).
    """

    status: str
    cable_length_m: float = math.nan
    load_mass_kg: float = math.nan
    vehicle_mass_kg: float = math.nan
    cable_spread_m: float = math.nan
    mass_spread_kg: float = math.nan
    windows: int = 0
    reason: str = ''

    @property
    def accepted(self) -> bool:
        """Converged and within the configured limits: the values may be used."""
        return self.status == CONVERGED


def _fit_velocity(t: np.ndarray, x: np.ndarray) -> float:
    """Slope of the least-squares line through (t, x) [unit/s]."""
    tc = t - t.mean()
    den = float(tc @ tc)
    return float(tc @ (x - x.mean())) / den if den > 0.0 else math.nan


class LoadIdentifier:
    """The identification of the module docstring, fed sample by sample.

    Args:
        params: Settings and limits.
        g: Gravity [m/s^2].
    """

    def __init__(self, params: LoadIdParams, g: float = 9.81):
        self.p = params
        self.g = float(g)
        self.rejected = 0
        #: Hanging windows dropped for a gap (a stalled station).
        self.dropped = 0
        self._thrust: Deque[Tuple[float, float]] = deque()
        self._load_rest_z: Optional[float] = None
        self._last_t = -math.inf
        self._on_floor = False
        self._reset()

    def _reset(self) -> None:
        self.status = WAITING
        self._frames: List[Tuple[float, np.ndarray, np.ndarray]] = []
        self._vehicle_mass = math.nan
        self._lift_t: Optional[float] = None
        self._results: List[Tuple[float, float]] = []
        self._count = 0
        self._reason = 'waiting for the take-off (the vehicle alone is measured first)'

    # ------------------------------------------------------------------ inputs
    def on_thrust(self, t: float, thrust_n: float, r33: float) -> bool:
        """The thrust commanded from ``t`` [s] on, and the third diagonal entry of the
        body-to-world rotation (its vertical share); False (and counted) if not usable."""
        if not (math.isfinite(t) and math.isfinite(thrust_n) and math.isfinite(r33)
                and thrust_n >= 0.0 and 0.0 < r33 <= 1.0):
            self.rejected += 1
            return False
        if self._thrust and t < self._thrust[-1][0]:
            self.rejected += 1
            return False
        self._thrust.append((float(t), float(thrust_n) * float(r33)))
        return True

    def on_mocap(self, t: float, quad: Sequence[float], load: Sequence[float]) -> bool:
        """A motion-capture frame at ``t`` [s] with both positions (world, z up) [m];
        False (and counted) if not usable."""
        q = np.asarray(quad, dtype=float)
        ld = np.asarray(load, dtype=float)
        if (q.shape != (3,) or ld.shape != (3,) or not math.isfinite(t)
                or not np.all(np.isfinite(q)) or not np.all(np.isfinite(ld))
                or t <= self._last_t):
            self.rejected += 1
            return False
        self._last_t = float(t)
        p = self.p
        if q[2] - p.ground_z_m < p.liftoff_m:
            # On the floor: the load lies where it rests. The last identification stays
            # (the flight's record); the next lift-off starts over.
            self._on_floor = True
            self._load_rest_z = float(ld[2])
            self._trim_thrust(t)
            return True
        if self._on_floor:
            self._on_floor = False
            self._reset()
        if self._load_rest_z is None:
            # Airborne without having seen the floor: nothing to tell slack from taut by.
            self._reason = 'the quadrotor was never seen on the floor: no take-off to measure'
            return True
        lifted = ld[2] - self._load_rest_z >= p.load_lift_m
        if self.status == WAITING:
            self.status = VEHICLE_ALONE
            self._reason = 'measuring the vehicle alone (load on the floor)'
        if self.status == VEHICLE_ALONE:
            if not lifted:
                self._frames.append((t, q, ld))
                return True
            self._lift_t = t
            self._finish_alone()
            return True
        if self.status in (FAILED, CONVERGED):
            # Converged values stay until the next take-off: the models were rebuilt on them.
            self._trim_thrust(t)
            return True
        if not lifted:
            # The load is back on the floor (a landing, or it never really hung): the
            # windows so far cannot be trusted for the next hang.
            self._frames = []
            self._lift_t = None
            return True
        if self._lift_t is None:
            self._lift_t = t
        if t - self._lift_t < p.settle_s:
            self._trim_thrust(t)
            return True
        self._frames.append((t, q, ld))
        if t - self._frames[0][0] >= p.window_s:
            self._finish_window()
        return True

    # ------------------------------------------------------------------ windows
    def _trim_thrust(self, t_keep: float) -> None:
        # Keep the sample in force at t_keep and everything after it.
        while len(self._thrust) > 1 and self._thrust[1][0] <= t_keep:
            self._thrust.popleft()

    def _impulse(self, t0: float, t1: float) -> float:
        """integral of the vertical thrust over [t0, t1] [N s] (each sample held until the
        next); nan if the samples do not cover the interval."""
        th = self._thrust
        if not th or th[0][0] > t0:
            return math.nan
        total = 0.0
        for i, (ti, fi) in enumerate(th):
            tn = th[i + 1][0] if i + 1 < len(th) else math.inf
            a, b = max(ti, t0), min(tn, t1)
            if b > a:
                total += fi * (b - a)
            if tn >= t1:
                break
        if th[-1][0] < t1 - 0.2:
            return math.nan  # commands stopped before the window ended
        return total

    def _gap_free(self, frames) -> list:
        """The longest run of ``frames`` with no frame or thrust gap over max_gap_s."""
        gap = self.p.max_gap_s
        th = [t for t, _ in self._thrust]
        holes = [(a, b) for a, b in zip(th, th[1:]) if b - a > gap]
        best, start = (0, 0), 0
        for i in range(1, len(frames) + 1):
            broken = i == len(frames)
            if not broken:
                a, b = frames[i - 1][0], frames[i][0]
                broken = b - a > gap or any(h0 < b and h1 > a for h0, h1 in holes)
            if broken:
                if i - start > best[1] - best[0]:
                    best = (start, i)
                start = i
        return frames[best[0]:best[1]]

    def _thrust_span(self) -> str:
        if not self._thrust:
            return 'none received'
        return f'{len(self._thrust)} from {self._thrust[0][0]:.2f} to {self._thrust[-1][0]:.2f} s'

    def _ends(self, frames) -> Optional[Tuple[float, float, np.ndarray, np.ndarray]]:
        """(t_a, t_b, velocity of quad and load at a, at b): fits over fit_s at both ends,
        or None with too few frames."""
        t = np.array([f[0] for f in frames])
        fit = self.p.fit_s
        # The frames within fit_s of each end, at least three (frames may come late).
        na = max(3, int(np.count_nonzero(t <= t[0] + fit)))
        nb = max(3, int(np.count_nonzero(t >= t[-1] - fit)))
        if na + nb > len(t):
            return None
        a, b = slice(0, na), slice(len(t) - nb, len(t))
        z = np.array([[f[1][2], f[2][2]] for f in frames])
        va = np.array([_fit_velocity(t[a], z[a, i]) for i in (0, 1)])
        vb = np.array([_fit_velocity(t[b], z[b, i]) for i in (0, 1)])
        return float(t[a].mean()), float(t[b].mean()), va, vb

    def _finish_alone(self) -> None:
        p = self.p
        frames = self._gap_free([f for f in self._frames
                                 if f[0] <= self._lift_t - p.slack_margin_s])
        self._frames = []
        span = frames[-1][0] - frames[0][0] if len(frames) > 1 else 0.0
        ends = self._ends(frames) if span >= p.min_alone_s else None
        imp = math.nan if ends is None else self._impulse(ends[0], ends[1])
        if ends is None or not math.isfinite(imp):
            self.status = FAILED
            if span < p.min_alone_s:
                why = (f'the vehicle alone was measured for {span:.2f} s without a gap of '
                       f'load_id.max_gap_s {p.max_gap_s:.2f} s, less than '
                       f'load_id.min_alone_s {p.min_alone_s:.2f} s')
            elif ends is None:
                why = (f'the vehicle alone was measured on {len(frames)} frames: too few for '
                       f'velocity fits over load_id.fit_s {p.fit_s:.2f} s')
            else:
                why = (f'no thrust commands cover the vehicle-alone window '
                       f'{ends[0]:.2f}..{ends[1]:.2f} s ({self._thrust_span()})')
            self._reason = f'{why}: land and take off again'
            return
        ta, tb, va, vb = ends
        self._vehicle_mass = imp / (self.g * (tb - ta) + (vb[0] - va[0]))
        self.status = LOAD_HANGING
        self._reason = 'the load hangs: measuring cable and mass'

    def _finish_window(self) -> None:
        frames, self._frames = self._frames, []
        ends = self._ends(frames)
        if ends is None or len(self._gap_free(frames)) < len(frames):
            self.dropped += 1
            self._trim_thrust(frames[-1][0])
            return
        ta, tb, va, vb = ends
        imp = self._impulse(ta, tb)
        self._trim_thrust(tb)
        if not math.isfinite(imp):
            return
        dt = tb - ta
        mass = (imp - self._vehicle_mass * (self.g * dt + vb[0] - va[0])) / (
            self.g * dt + vb[1] - va[1])
        dist = [float(np.linalg.norm(f[1] - f[2])) for f in frames]
        self._results.append((float(np.median(dist)), float(mass)))
        del self._results[:-4 * self.p.windows]
        self._count += 1
        self._judge()

    def _judge(self) -> None:
        p = self.p
        last = self._results[-p.windows:]
        if len(last) < p.windows:
            self._reason = (f'measuring cable and mass: {self._count} of '
                            f'{p.windows} windows')
            return
        cables = [c for c, _ in last]
        masses = [m for _, m in last]
        cable, mass = float(np.mean(cables)), float(np.mean(masses))
        c_spread, m_spread = max(cables) - min(cables), max(masses) - min(masses)
        if c_spread > p.cable_tolerance_m or m_spread > p.mass_tolerance * abs(mass):
            self.status = LOAD_HANGING
            self._reason = (f'not converged: the last {p.windows} windows spread '
                            f'{c_spread * 100:.1f} cm in cable (load_id.cable_tolerance_m '
                            f'{p.cable_tolerance_m * 100:.1f} cm) and {m_spread * 1e3:.1f} g '
                            f'in mass ({p.mass_tolerance * 100:.0f} % of {mass * 1e3:.1f} g)')
            return
        why = []
        if not p.cable_min_m <= cable <= p.cable_max_m:
            why.append(f'cable {cable:.3f} m outside load_id.cable_min_m..cable_max_m '
                       f'[{p.cable_min_m:.2f}, {p.cable_max_m:.2f}] m')
        if not p.mass_min_kg <= mass <= p.mass_max_kg:
            why.append(f'load mass {mass:.3f} kg outside load_id.mass_min_kg..mass_max_kg '
                       f'[{p.mass_min_kg:.3f}, {p.mass_max_kg:.3f}] kg')
        self.status = OUT_OF_LIMITS if why else CONVERGED
        self._reason = '; '.join(why)

    # ------------------------------------------------------------------ output
    def estimate(self) -> LoadEstimate:
        """The identification now (the mean of the last windows once there are enough)."""
        last = self._results[-self.p.windows:]
        cable = mass = c_spread = m_spread = math.nan
        if last:
            cables = [c for c, _ in last]
            masses = [m for _, m in last]
            cable, mass = float(np.mean(cables)), float(np.mean(masses))
            if len(last) == self.p.windows:
                c_spread, m_spread = max(cables) - min(cables), max(masses) - min(masses)
        return LoadEstimate(self.status, cable, mass, self._vehicle_mass, c_spread, m_spread,
                            self._count, self._reason)
