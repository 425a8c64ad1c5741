"""Integral hold: LQI and MPC-I stop integrating an axis while its set point moves.

An integrator that runs through a set-point move winds up: with error feedback, v of Eq. 3-10
collects the whole lag of the vehicle behind the moving set point, and it can only return to
its steady-state value (the one that cancels the model mismatch) by an equal area of error on
the other side, an overshoot. On the default plan's 1.8 m leg with the shaped set point, LQI
and MPC-I overshoot by 37 % (offline, Table 3-1 scenario with shaping) for that reason, not
because of their proportional part. Thesis Sec. 3-8-4 shows the same windup after a
disturbance ramp.

The hold is conditional integration, as in industrial PID: an axis whose set point changed
stops integrating until the vehicle is within ``zone_m`` of the set point on that axis, with
the set point at rest. An axis whose set point did not change keeps integrating, so the
altitude integral still carries the mass mismatch through a horizontal leg. If the vehicle
does not reach the zone (an offset larger than the zone, which only the integral could
remove), integration resumes ``max_hold_s`` after the set point stopped.

The hold is a property of the set-point handling of the controller node (Auto and Manual),
like :mod:`.reference_shaping`. Table 3-1 (``slungload table``) steps the set point without
it, as the thesis does. With position feedback the set point enters only through v
(Sec. 3-8-1), so the hold is never applied there.
"""

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .errors import check_shape
from .params import _float, checked_float

__all__ = ['IntegralHoldParams', 'IntegralHold']


@dataclass(frozen=True)
class IntegralHoldParams:
    """When an axis holds its integral; ``zone_m`` 0 turns the hold off (the thesis).

    Attributes:
        zone_m: An axis integrates again once the vehicle is this close to the resting set
            point on it [m]; 0 = never hold.
        max_hold_s: Integration resumes at the latest this long after the set point stopped
            [s].
    """

    zone_m: float = 0.0
    max_hold_s: float = 3.0

    def __post_init__(self):
        checked_float('controller.integral_hold.zone_m', self.zone_m, lo=0.0)
        checked_float('controller.integral_hold.max_hold_s', self.max_hold_s, lo=0.0,
                      strict_lo=True)

    @property
    def enabled(self) -> bool:
        return self.zone_m > 0.0

    @classmethod
    def from_params(cls, p: dict) -> 'IntegralHoldParams':
        """From ``controller.integral_hold.zone_m`` and ``.max_hold_s`` (missing: off, 3 s)."""
        return cls(_float(p, 'controller.integral_hold.zone_m', 0.0, lo=0.0),
                   _float(p, 'controller.integral_hold.max_hold_s', 3.0, lo=0.0))


class IntegralHold:
    """Which position axes hold their integral, updated once per control step.

    Args:
        params: Zone and time-out.
    """

    def __init__(self, params: IntegralHoldParams):
        self.params = params
        #: Number of holds that the time-out ended rather than arrival.
        self.timeouts = 0
        self.reset()

    def reset(self) -> None:
        """Forget the previous set point and release every axis."""
        self._held = np.zeros(3, dtype=bool)
        self._last: Optional[np.ndarray] = None
        self._t_still: Optional[float] = None

    @property
    def held(self) -> np.ndarray:
        """Axes (x, y, z) that hold their integral now, bool (3,)."""
        return self._held.copy()

    def update(self, stamp: float, set_point: Sequence[float], position: Sequence[float],
               moving: bool) -> np.ndarray:
        """Axes that must not integrate at this step, bool (3,).

        Args:
            stamp: Time of the estimate [s], on the caller's clock.
            set_point: The set point the law tracks at this step, ENU [m], (3,).
            position: Estimated quadrotor position, ENU [m], (3,).
            moving: Whether the set point is still on its way (``ReferenceShaper.moving``).
        """
        sp = np.asarray(set_point, dtype=float)
        pos = np.asarray(position, dtype=float)
        check_shape('set_point', sp, (3,))
        check_shape('position', pos, (3,))
        if not self.params.enabled:
            return np.zeros(3, dtype=bool)
        if self._last is not None:
            changed = sp != self._last
            self._held |= changed
            if changed.any() or moving:
                self._t_still = stamp
        elif moving:
            self._t_still = stamp
        self._last = sp.copy()
        if not moving and self._held.any():
            self._held &= ~(np.abs(pos - sp) < self.params.zone_m)
            if (self._held.any() and self._t_still is not None
                    and stamp - self._t_still >= self.params.max_hold_s):
                self._held[:] = False
                self.timeouts += 1
        return self._held.copy()
