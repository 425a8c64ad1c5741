"""The thesis attitude R = Rz(psi) Ry(theta) Rx(phi) (Eq. 2-1), its partials and quaternion.

One set of factors serves the model (core/model.py: load position and the Jacobians of
Eq. 2-29), the plant (sim/plant.py: thrust direction and the suspension-point velocity) and
the frame conversions (links/attitude_frames.py), so all of them agree to the last bit.

The functions are written out with :mod:`math` on purpose: they run in every RK4 stage of
the 500 Hz plant and model, and once per setpoint and per motion-capture frame, where
``scipy.spatial.transform.Rotation`` costs about 60 us a call (``Rotation.from_euler``
+ ``as_quat``, measured on the 2-core ground station) against 1 us here.
"""

import math
from typing import Tuple

import numpy as np

__all__ = ['rot_x', 'rot_y', 'rot_z', 'thesis_rotation', 'rotation_factors',
           'rpy_to_quaternion']


def rot_x(a: float) -> np.ndarray:
    """Elementary rotation about x by ``a`` [rad] (3x3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Elementary rotation about y by ``a`` [rad] (3x3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Elementary rotation about z by ``a`` [rad] (3x3)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def thesis_rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """Thesis attitude matrix ``R = Rz(psi) Ry(theta) Rx(phi)`` (Eq. 2-1), body FLU -> ENU."""
    return rot_z(psi) @ rot_y(theta) @ rot_x(phi)


def rotation_factors(phi: float, theta: float, psi: float):
    """Factors of R = Rz(psi) Ry(theta) Rx(phi) and their partials in phi and theta.

    Args:
        phi, theta, psi: Roll, pitch and yaw [rad].

    Returns:
        ``(rz, ry, ry1, ry2, rx, rx1, rx2)``, 3x3 each: ``ry1 = dRy/dtheta``, ``ry2 =
        d2Ry/dtheta2``, ``rx1 = dRx/dphi``, ``rx2 = d2Rx/dphi2``. So ``dR/dphi = rz @ ry @
        rx1`` and ``dR/dtheta = rz @ ry1 @ rx``.
    """
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    rz = np.array([[cps, -sps, 0.0], [sps, cps, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cth, 0.0, sth], [0.0, 1.0, 0.0], [-sth, 0.0, cth]])
    ry1 = np.array([[-sth, 0.0, cth], [0.0, 0.0, 0.0], [-cth, 0.0, -sth]])
    ry2 = np.array([[-cth, 0.0, -sth], [0.0, 0.0, 0.0], [sth, 0.0, -cth]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cph, -sph], [0.0, sph, cph]])
    rx1 = np.array([[0.0, 0.0, 0.0], [0.0, -sph, -cph], [0.0, cph, -sph]])
    rx2 = np.array([[0.0, 0.0, 0.0], [0.0, -cph, sph], [0.0, -sph, -cph]])
    return rz, ry, ry1, ry2, rx, rx1, rx2


def rpy_to_quaternion(roll: float, pitch: float, yaw: float) -> Tuple[float, float, float,
                                                                      float]:
    """ZYX Euler angles [rad] to the Hamilton quaternion (w, x, y, z) of Rz Ry Rx, w >= 0.

    The same formula serves any frame pair: the thesis ENU/FLU attitude, or MAVLink's
    NED/FRD one (links/attitude_frames.py). Messages that order (x, y, z, w) reorder.
    """
    cr, sr = math.cos(roll / 2.0), math.sin(roll / 2.0)
    cp, sp = math.cos(pitch / 2.0), math.sin(pitch / 2.0)
    cy, sy = math.cos(yaw / 2.0), math.sin(yaw / 2.0)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    if w < 0.0:
        # q and -q are the same rotation; a fixed sign keeps streamed attitudes comparable.
        w, x, y, z = -w, -x, -y, -z
    return w, x, y, z
