"""Static thrust map from Newtons to the autopilot's thrust scale (thesis Eq. 4-1)."""

from dataclasses import dataclass
import csv
from typing import Sequence, Tuple

import numpy as np

from .errors import ParameterError

__all__ = ['ThrustMap', 'fit_thrust_table', 'THESIS_COEFFICIENTS', 'THESIS_SCALE_MAX']

#: Eq. 4-1: f_pprz = -71.2 f^2 + 1751 f - 497.5 (f in N), highest power first.
THESIS_COEFFICIENTS = (-71.2, 1751.0, -497.5)
#: The Paparazzi thrust scale runs 0..9600.
THESIS_SCALE_MAX = 9600.0


@dataclass(frozen=True)
class ThrustMap:
    """Polynomial map from collective thrust [N] to the autopilot's thrust units.

    ``value = polyval(coefficients, f)``; the normalised command sent over MAVLink is
    ``clip(value / scale_max, 0, 1)``.

    Attributes:
        coefficients: Polynomial coefficients, highest power first (numpy.polyval order).
        scale_max: Autopilot units at full thrust (9600 for Paparazzi, 1 for a map that is
            already normalised).
        f_range_n: Thrust range [N] on which the map is valid and invertible (monotone).
    """

    coefficients: Tuple[float, ...] = THESIS_COEFFICIENTS
    scale_max: float = THESIS_SCALE_MAX
    f_range_n: Tuple[float, float] = (0.0, 8.0)

    def __post_init__(self):
        if len(self.coefficients) < 2:
            raise ParameterError(
                'thrust_map.coefficients: need at least 2 coefficients, '
                f'got {len(self.coefficients)}')
        if not self.scale_max > 0:
            raise ParameterError(f'thrust_map.scale_max: must be > 0, got {self.scale_max}')
        lo, hi = self.f_range_n
        if not hi > lo:
            raise ParameterError(f'thrust_map.f_range_n: inverted range [{lo}, {hi}]')
        grid = np.linspace(lo, hi, 200)
        if np.any(np.diff(np.polyval(self.coefficients, grid)) <= 0):
            raise ParameterError(
                'thrust_map.coefficients: map is not increasing on f_range_n '
                f'[{lo}, {hi}] N, so it cannot be inverted')

    def to_units(self, f_n: float) -> float:
        """Thrust [N] to autopilot units (unclipped)."""
        return float(np.polyval(self.coefficients, f_n))

    def to_normalised(self, f_n: float) -> float:
        """Thrust [N] to the normalised 0..1 command of SET_ATTITUDE_TARGET."""
        lo, hi = self.f_range_n
        f = min(max(float(f_n), lo), hi)
        return min(max(self.to_units(f) / self.scale_max, 0.0), 1.0)

    def from_normalised(self, cmd: float) -> float:
        """Inverse map: normalised 0..1 command to thrust [N], clipped to f_range_n.

        The simulated vehicle uses this to turn a received command back into Newtons.
        """
        lo, hi = self.f_range_n
        target = min(max(float(cmd), 0.0), 1.0) * self.scale_max
        v_lo, v_hi = self.to_units(lo), self.to_units(hi)
        if target <= v_lo:
            return lo
        if target >= v_hi:
            return hi
        # Bisection: robust for any monotone polynomial, and 50 steps reach 1e-14 of the range.
        a, b = lo, hi
        for _ in range(50):
            m = 0.5 * (a + b)
            if self.to_units(m) < target:
                a = m
            else:
                b = m
        return 0.5 * (a + b)

    @classmethod
    def from_params(cls, p: dict, prefix: str = 'thrust_map.') -> 'ThrustMap':
        """Build from flat ROS-style parameters (``thrust_map.coefficients`` ...)."""
        try:
            coeffs = tuple(float(c) for c in p[prefix + 'coefficients'])
            scale = float(p.get(prefix + 'scale_max', THESIS_SCALE_MAX))
            rng = tuple(float(v) for v in p.get(prefix + 'f_range_n', (0.0, 8.0)))
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError(f'{prefix}*: {exc}') from exc
        if len(rng) != 2:
            raise ParameterError(f'{prefix}f_range_n: expected 2 values, got {len(rng)}')
        return cls(coeffs, scale, rng)


def fit_thrust_table(path: str, degree: int = 2,
                     gravity: float = 9.81) -> Tuple[np.ndarray, float, int]:
    """Refit Eq. 4-1 from the scale measurements of Appendix B.

    The drone stood upside down on a scale; the reading in grams is taken as the thrust
    (f = m g), as the thesis's fit does.

    Args:
        path: CSV with columns ``thrust_level_pprz`` and ``scale_weight_g``.
        degree: Polynomial degree (2 in the thesis).
        gravity: g [m/s^2].

    Returns:
        (coefficients highest power first, RMS residual in autopilot units, rows used).
    """
    levels: Sequence[float] = []
    forces: Sequence[float] = []
    with open(path, newline='') as fh:
        for row in csv.DictReader(fh):
            try:
                levels.append(float(row['thrust_level_pprz']))
                forces.append(float(row['scale_weight_g']) * 1e-3 * gravity)
            except (KeyError, ValueError) as exc:
                raise ParameterError(f'{path}: bad row {row}: {exc}') from exc
    if len(levels) <= degree:
        raise ParameterError(f'{path}: {len(levels)} rows cannot fit a degree-{degree} map')
    f = np.asarray(forces)
    y = np.asarray(levels)
    coeffs = np.polyfit(f, y, degree)
    rms = float(np.sqrt(np.mean((np.polyval(coeffs, f) - y) ** 2)))
    return coeffs, rms, len(levels)
