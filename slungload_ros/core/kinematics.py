"""Swing-angle kinematics of the slung load (thesis Eq. 2-15 to 2-18)."""

import math
from typing import Sequence, Tuple

import numpy as np

from .errors import ParameterError

__all__ = ['load_position', 'swing_angles', 'thrust_direction']


def load_position(p_q: Sequence[float], theta_l: float, phi_l: float, l: float) -> np.ndarray:
    """Load position from the quadrotor position and the swing angles (Eq. 2-16).

    Args:
        p_q: Suspension point (quadrotor) position, ENU [m], shape (3,).
        theta_l: Swing about x of frame S [rad].
        phi_l: Swing about y of frame S [rad].
        l: Cable length [m].

    Returns:
        Load position, ENU [m], shape (3,).
    """
    ct = math.cos(theta_l)
    return np.array([p_q[0] + l * ct * math.sin(phi_l),
                     p_q[1] + l * math.sin(theta_l),
                     p_q[2] - l * ct * math.cos(phi_l)])


def swing_angles(p_q: Sequence[float], p_l: Sequence[float],
                 l: float = None) -> Tuple[float, float]:
    """Swing angles from the measured quadrotor and load positions (inverse of Eq. 2-16).

    Eq. 2-17 and 2-18 use atan and asin of ratios that break down when the load swings above
    the suspension point or when the measured distance is not exactly l (marker noise). Here
    ``phi_l = atan2(dx, -dz)`` and ``theta_l = atan2(dy, hypot(dx, dz))``: identical to the
    thesis on its working range, continuous over the whole lower hemisphere and beyond, and
    independent of the cable length (the measured distance is used, so a stretched or noisy
    measurement does not saturate asin).

    Args:
        p_q: Quadrotor position, ENU [m].
        p_l: Load position, ENU [m].
        l: Unused; kept for symmetry with :func:`load_position`.

    Returns:
        (theta_l, phi_l) [rad].

    Raises:
        ParameterError: the two points coincide, so no angle is defined.
    """
    dx = p_l[0] - p_q[0]
    dy = p_l[1] - p_q[1]
    dz = p_l[2] - p_q[2]
    horiz = math.hypot(dx, dz)
    if horiz == 0.0 and dy == 0.0:
        raise ParameterError('swing_angles: load and quadrotor positions coincide')
    return math.atan2(dy, horiz), math.atan2(dx, -dz)


def thrust_direction(phi: float, theta: float, psi: float = 0.0) -> np.ndarray:
    """World direction of the body thrust axis, R(phi, theta, psi) e3 (Eq. 2-1, 2-28)."""
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    return np.array([cps * sth * cph + sps * sph, sps * sth * cph - cps * sph, cth * cph])
