"""Attitude conversion between the thesis frames (ENU/FLU) and MAVLink's (NED/FRD).

The thesis (Eq. 2-1) writes the attitude as ``R = Rz(psi) Ry(theta) Rx(phi)``, mapping body FLU
(x forward, y left, z up) vectors into world ENU (x east, y north, z up). MAVLink and both
autopilots use world NED (x north, y east, z down) and body FRD (x forward, y right, z down),
with ``R_ned = Rz(yaw) Ry(pitch) Rx(roll)`` mapping FRD into NED.

Derivation. With ``T = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]`` (ENU <-> NED, its own inverse) and
``F = diag(1, -1, -1) = Rx(pi)`` (FLU <-> FRD, its own inverse)::

    R_ned = T R_enu F,   and   T = Rz(pi/2) F.

Because ``F Rz(a) F = Rz(-a)``, ``F Ry(a) F = Ry(-a)`` and ``F Rx(a) F = Rx(a)``::

    R_ned = Rz(pi/2) F Rz(psi) Ry(theta) Rx(phi) F = Rz(pi/2 - psi) Ry(-theta) Rx(phi),

so ``roll = phi``, ``pitch = -theta`` and ``yaw = pi/2 - psi`` exactly (no small-angle step).
Body rates follow from ``w_frd = F w_flu``: ``(p, q, r)_frd = (p, -q, -r)_flu``.

The MAVLink quaternion (w, x, y, z) of SET_ATTITUDE_TARGET and ATTITUDE_QUATERNION is the
Hamilton quaternion of ``R_ned`` (it rotates NED into the body FRD frame, i.e. its matrix maps
FRD vectors to NED), the same convention as PX4's ``Quatf(Eulerf(roll, pitch, yaw))``.
"""

import math
from typing import Tuple

import numpy as np

from ..core.errors import SlungLoadError
from ..core.rotation import rpy_to_quaternion

__all__ = [
    'AttitudeError',
    'ENU_FROM_NED',
    'FLU_FROM_FRD',
    'wrap_pi',
    'enu_rpy_to_ned_rpy',
    'ned_rpy_to_enu_rpy',
    'quaternion_to_ned_rpy',
    'quaternion_to_matrix',
    'enu_rpy_to_ned_quaternion',
    'ned_quaternion_to_enu_rpy',
    'frd_rates_to_flu',
    'flu_rates_to_frd',
]

#: ENU <-> NED axis swap (symmetric and its own inverse), ``T`` in the module docstring.
ENU_FROM_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: FLU <-> FRD (``Rx(pi)``, its own inverse), ``F`` in the module docstring.
FLU_FROM_FRD = np.diag([1.0, -1.0, -1.0])

Quaternion = Tuple[float, float, float, float]
Euler = Tuple[float, float, float]


class AttitudeError(SlungLoadError, ValueError):
    """A quaternion that describes no rotation (zero norm or not finite)."""


def wrap_pi(angle: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return (float(angle) + math.pi) % (2.0 * math.pi) - math.pi


def enu_rpy_to_ned_rpy(roll: float, pitch: float, yaw: float) -> Euler:
    """Thesis (phi, theta, psi) in ENU/FLU [rad] to MAVLink (roll, pitch, yaw) in NED/FRD [rad].

    Returns:
        ``(phi, -theta, wrap(pi/2 - psi))``.
    """
    return float(roll), -float(pitch), wrap_pi(math.pi / 2.0 - yaw)


def ned_rpy_to_enu_rpy(roll: float, pitch: float, yaw: float) -> Euler:
    """MAVLink (roll, pitch, yaw) in NED/FRD [rad], as in ATTITUDE, to thesis ENU/FLU [rad].

    The map is its own inverse: ``(roll, -pitch, wrap(pi/2 - yaw))``.
    """
    return float(roll), -float(pitch), wrap_pi(math.pi / 2.0 - yaw)


def quaternion_to_matrix(q: Quaternion) -> np.ndarray:
    """Rotation matrix of a (not necessarily unit) Hamilton quaternion (w, x, y, z).

    Raises:
        AttitudeError: If the quaternion is zero or not finite.
    """
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n) or n < 1e-9:
        raise AttitudeError(f'quaternion {tuple(q)} has no rotation (norm {n})')
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_to_ned_rpy(q: Quaternion) -> Euler:
    """Hamilton quaternion (w, x, y, z) to ZYX Euler (roll, pitch, yaw) [rad].

    Raises:
        AttitudeError: If the quaternion is zero or not finite.
    """
    r = quaternion_to_matrix(q)
    # Clip guards asin against rounding just outside [-1, 1] at pitch = +-90 deg.
    pitch = -math.asin(min(max(r[2, 0], -1.0), 1.0))
    roll = math.atan2(r[2, 1], r[2, 2])
    yaw = math.atan2(r[1, 0], r[0, 0])
    return roll, pitch, yaw


def enu_rpy_to_ned_quaternion(roll: float, pitch: float, yaw: float) -> Quaternion:
    """Thesis attitude (phi, theta, psi) [rad, ENU/FLU] to the SET_ATTITUDE_TARGET quaternion.

    Returns:
        (w, x, y, z) of ``R_ned = Rz(pi/2 - psi) Ry(-theta) Rx(phi)``, w >= 0.
    """
    return rpy_to_quaternion(*enu_rpy_to_ned_rpy(roll, pitch, yaw))


def ned_quaternion_to_enu_rpy(q: Quaternion) -> Euler:
    """MAVLink NED->FRD quaternion (w, x, y, z) to thesis (phi, theta, psi) [rad, ENU/FLU].

    Raises:
        AttitudeError: If the quaternion is zero or not finite.
    """
    return ned_rpy_to_enu_rpy(*quaternion_to_ned_rpy(q))


def frd_rates_to_flu(p: float, q: float, r: float) -> Tuple[float, float, float]:
    """Body rates [rad/s] about FRD axes (MAVLink ATTITUDE) to rates about FLU axes."""
    return float(p), -float(q), -float(r)


def flu_rates_to_frd(p: float, q: float, r: float) -> Tuple[float, float, float]:
    """Body rates [rad/s] about FLU axes to rates about FRD axes (the same involutive map)."""
    return float(p), -float(q), -float(r)
