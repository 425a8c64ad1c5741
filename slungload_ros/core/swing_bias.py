"""The bias of the measured swing angles: a cable hung off the centre of mass (no ROS).

Motion capture measures the cable angles from the quadrotor's rigid-body origin to the load
(:func:`~slungload_ros.core.kinematics.swing_angles`). The model (thesis Sec. 2-3) hangs the
cable from that origin; a real hook sits elsewhere (Sec. 4-3 names it the main unmodelled
effect). A hook 2 cm beside the origin on a 1.17 m cable reads as a constant 1 deg swing while
the load hangs still. No input disturbance explains that: a pendulum under a still pivot
hangs vertically, so MPC-du chases the reading and stops centimetres off its target.

The filter cannot learn the bias as a state: the thesis's process noise on the swing angles
(0.1 rad^2 per step) lets the swing follow each measurement, so nothing separates a constant
reading from a swing. What does separate them is physics: while the pivot is (nearly) still
and the cable is taut, the pendulum's mean angle is zero. :class:`SwingBias` therefore
averages the measured angles over such frames, with a first-order low-pass slower than the
pendulum (so that a residual swing averages out), and the filter is given the measured angles
minus the bias. The gate holds it still while the vehicle moves, the load swings, or the
cable is slack (the load on the floor).
"""

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from ..params.config import schema_defaults, schema_values
from .errors import check_shape

__all__ = ['SwingBiasParams', 'SwingBias', 'cable_taut']


def cable_taut(quad: Sequence[float], load: Sequence[float], cable_length_m: float,
               ratio: float) -> bool:
    """Whether the measured quadrotor-to-load distance [m] is at least ``ratio`` times the
    cable length [m] (a load on the floor, under a low vehicle, is closer)."""
    d = np.asarray(load, dtype=float) - np.asarray(quad, dtype=float)
    return float(np.linalg.norm(d)) >= ratio * cable_length_m


@dataclass(frozen=True)
@schema_defaults('estimator.swing_bias.')
class SwingBiasParams:
    """Settings of :class:`SwingBias` (``estimator.swing_bias.*``; units in the schema).

    Attributes:
        tau_s: Time constant of the average [s]; 0 turns the correction off (the thesis).
        max_deg: Largest bias it may learn, per angle [deg].
        max_speed_mps: The pivot counts as still below this estimated speed [m/s].
        max_rate_dps: ... and the load as hanging below this estimated swing rate [deg/s].
        taut_ratio: The cable is taut from this measured distance over the cable length [-].
    """

    tau_s: float
    max_deg: float
    max_speed_mps: float
    max_rate_dps: float
    taut_ratio: float

    @property
    def enabled(self) -> bool:
        return self.tau_s > 0.0

    @classmethod
    def from_params(cls, p: dict) -> 'SwingBiasParams':
        """From ``estimator.swing_bias.*`` (schema ranges; a missing key: its default)."""
        return cls(**schema_values(cls, p))


class SwingBias:
    """Low-pass average of the measured swing angles while the load must hang vertically.

    Args:
        params: Gate, time constant and limit.
    """

    def __init__(self, params: SwingBiasParams):
        self.params = params
        #: Bias of the measured [theta_L, phi_L] [rad].
        self.bias = np.zeros(2)
        #: Frames that moved the average.
        self.frames = 0
        self._last = -math.inf

    def reset(self) -> None:
        """Forget what was learned (a new cable, or a new flight)."""
        self.bias = np.zeros(2)
        self.frames = 0
        self._last = -math.inf

    def observe(self, stamp: float, measured: Sequence[float], speed_mps: float,
                swing_rate: Sequence[float], taut: bool) -> bool:
        """Feed the angles of one motion-capture frame; True if they moved the average.

        Args:
            stamp: Frame time [s].
            measured: Measured [theta_L, phi_L] [rad], shape (2,).
            speed_mps: Estimated speed of the quadrotor [m/s].
            swing_rate: Estimated [theta_L', phi_L'] [rad/s], shape (2,).
            taut: Whether the measured distance says the cable is taut.

        Raises:
            ShapeError: ``measured`` or ``swing_rate`` is not of shape (2,).
        """
        y = np.asarray(measured, dtype=float)
        rate = np.asarray(swing_rate, dtype=float)
        check_shape('measured', y, (2,))
        check_shape('swing_rate', rate, (2,))
        p = self.params
        dt, self._last = stamp - self._last, stamp
        limit = math.radians(p.max_deg)
        if not (p.enabled and taut and speed_mps < p.max_speed_mps
                and np.all(np.abs(rate) < math.radians(p.max_rate_dps))
                and np.all(np.abs(y) <= limit) and 0.0 < dt):
            return False
        # A frame after a gap weighs as one frame period, not as the gap.
        a = min(dt, 0.1, p.tau_s) / p.tau_s
        self.bias = np.clip(self.bias + a * (y - self.bias), -limit, limit)
        self.frames += 1
        return True
