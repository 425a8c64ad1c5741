"""Step-response and swing metrics used to compare controllers (Sec. 3-8, Table 3-1)."""

from dataclasses import dataclass
import math
from typing import Dict, Optional, Sequence

import numpy as np

from .errors import ShapeError

__all__ = ['StepMetrics', 'step_metrics', 'cable_angle', 'percentiles', 'windup_overshoot']


@dataclass
class StepMetrics:
    """Metrics of one step response; times from the step instant.

    Attributes:
        rise_time_s: Time from 10 % to 90 % of the step (first crossings) [s]; nan if never.
        settling_time_s: Time after which the response stays inside the 2 % band of the
            step size around the target [s]; nan if it never settles.
        overshoot_pct: Largest excursion beyond the target, in % of the step size (>= 0).
        steady_state_error: |mean(target - y)| over the final ``tail_s`` [same unit as y].
    """

    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    steady_state_error: float


def step_metrics(t: Sequence[float], y: Sequence[float], y0: float, target: float,
                 t_step: float = 0.0, band: float = 0.02, tail_s: float = 3.0) -> StepMetrics:
    """Rise (10-90 %), settling (2 % band), overshoot and steady-state error of one axis.

    Args:
        t: Times [s], increasing, shape (n,).
        y: Response, shape (n,).
        y0: Value before the step.
        target: Set point after the step.
        t_step: Time of the step [s].
        band: Settling band as a fraction of |target - y0|.
        tail_s: Window at the end used for the steady-state error [s].
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise ShapeError(f'step_metrics: t {t.shape} and y {y.shape} must be equal 1-D shapes')
    size = target - y0
    if size == 0:
        raise ShapeError('step_metrics: step size is zero')
    after = t >= t_step
    ta, ya = t[after] - t_step, y[after]
    frac = (ya - y0) / size
    i10 = np.argmax(frac >= 0.1) if np.any(frac >= 0.1) else None
    i90 = np.argmax(frac >= 0.9) if np.any(frac >= 0.9) else None
    rise = float(ta[i90] - ta[i10]) if i10 is not None and i90 is not None else math.nan
    outside = np.abs(ya - target) > band * abs(size)
    if not outside.any():
        settle = 0.0
    elif outside[-1]:
        settle = math.nan
    else:
        settle = float(ta[np.nonzero(outside)[0][-1] + 1])
    over = float(max(0.0, np.max(frac) - 1.0) * 100.0)
    tail = ya[ta >= ta[-1] - tail_s]
    sse = float(abs(np.mean(target - tail)))
    return StepMetrics(rise, settle, over, sse)


def cable_angle(theta_l, phi_l):
    """Angle between the cable and the vertical [rad]: acos(cos(theta_L) cos(phi_L)).

    Args:
        theta_l: Swing angle about y [rad], a float or an array.
        phi_l: Swing angle about x [rad], same shape as ``theta_l``.

    Returns:
        A float for float inputs, else an array of the broadcast shape.
    """
    if isinstance(theta_l, (float, int)) and isinstance(phi_l, (float, int)):
        # math is ten times faster than numpy on one sample (the mission checks every one).
        return math.acos(min(max(math.cos(theta_l) * math.cos(phi_l), -1.0), 1.0))
    c = np.clip(np.cos(theta_l) * np.cos(phi_l), -1.0, 1.0)
    return np.arccos(c)


def windup_overshoot(t, e, t_end: float, drift_sign: float) -> float:
    """Largest excursion opposite to the drift after a disturbance ends [same unit as e].

    After an input disturbance is removed, a controller with output integral action swings
    past the set point (integral windup, Sec. 3-8-4). This is that excursion, >= 0.
    """
    t = np.asarray(t)
    e = np.asarray(e)
    after = e[t >= t_end]
    if after.size == 0 or drift_sign == 0:
        return 0.0
    return float(max(0.0, np.max(-np.sign(drift_sign) * after)))


def percentiles(samples: Sequence[float], ps=(50, 99)) -> Dict[str, Optional[float]]:
    """Percentiles and maximum of samples, in their unit.

    Args:
        samples: 1-D samples (any unit; the results keep it).
        ps: Percentiles in [0, 100]; key ``f'p{p:g}'`` each (99.9 -> 'p99.9').

    Returns:
        ``{'p50': ..., 'p99': ..., 'max': ...}`` (numpy's linear interpolation). Without
        samples every value is None: nothing was measured, which a zero would hide as a
        perfect figure and a NaN would not survive JSON.
    """
    s = np.asarray(samples, dtype=float).ravel()
    if s.size == 0:
        return {**{f'p{p:g}': None for p in ps}, 'max': None}
    out: Dict[str, Optional[float]] = {f'p{p:g}': float(np.percentile(s, p)) for p in ps}
    out['max'] = float(s.max())
    return out
