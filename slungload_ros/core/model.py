"""Nonlinear quadrotor + spherical-pendulum model with identified attitude (Sec. 2-2, Eq. 2-29).

The state has the same 14 components, in the same order, as the linear model of Sec. 2-4::

    xi = [x_Q y_Q z_Q theta_L phi_L  dx_Q dy_Q dz_Q dtheta_L dphi_L  x_phi1 x_phi2 x_th1 x_th2]

and the input is ``u = [f, phi_ref, theta_ref]`` in absolute units (N, rad). The translational
part follows from the Euler-Lagrange equations of two point masses joined by a rigid massless
cable (Eq. 2-20 to 2-24); written as Jacobian-transpose projections of Newton's law, the 5 x 5
mass matrix has a closed-form Schur complement because the two swing columns of the Jacobian
are orthogonal, so no linear solve is needed in the 1 kHz loop. Roll and pitch follow the
identified closed-loop models (Eq. 2-26, 2-27); yaw is held.

Beyond the thesis, :class:`Disturbance` adds forces on both bodies, an input offset (the ramp
disturbance of Sec. 3-8-4), an attitude bias and a suspension-point offset from the centre of
mass (the unmodelled effect named in Sec. 4-3). The offset moves the pivot with the attitude;
its reaction torque on the airframe is left to the identified attitude loop, which is what the
identified model describes.
"""

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np

from .errors import check_shape
from .params import VehicleParams
from .rotation import rotation_factors

__all__ = ['N_STATES', 'N_INPUTS', 'N_OUTPUTS', 'STATE_NAMES', 'INPUT_NAMES', 'OUTPUT_NAMES',
           'Disturbance', 'SlungLoadModel', 'attitude_lists', 'hover_state']

N_STATES = 14
N_INPUTS = 3
N_OUTPUTS = 7
STATE_NAMES = ('x_q', 'y_q', 'z_q', 'theta_l', 'phi_l', 'vx_q', 'vy_q', 'vz_q',
               'dtheta_l', 'dphi_l', 'x_phi1', 'x_phi2', 'x_theta1', 'x_theta2')
INPUT_NAMES = ('thrust', 'phi_ref', 'theta_ref')
OUTPUT_NAMES = ('x_q', 'y_q', 'z_q', 'theta_l', 'phi_l', 'phi', 'theta')


@dataclass
class Disturbance:
    """Effects acting on the plant that the controller's model does not know.

    Attributes:
        force_quad: External force on the quadrotor, ENU [N], shape (3,).
        force_load: External force on the load, ENU [N], shape (3,).
        input_offset: Added to u before it reaches the vehicle [N, rad, rad], shape (3,).
        attitude_bias: Added to the achieved roll and pitch [rad], shape (2,).
        pivot_offset: Suspension point in the body frame (FLU) relative to the centre of
            mass [m], shape (3,).
    """

    force_quad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    force_load: np.ndarray = field(default_factory=lambda: np.zeros(3))
    input_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    attitude_bias: np.ndarray = field(default_factory=lambda: np.zeros(2))
    pivot_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))


def attitude_lists(params: VehicleParams) -> tuple:
    """(A, B, C) of the roll model, then of the pitch model, as nested lists.

    Lists, not arrays: the RK4 stages of the model and the plant read single entries, which
    is several times faster on lists than on numpy arrays.
    """
    return (params.roll.A.tolist(), params.roll.B.tolist(), params.roll.C.tolist(),
            params.pitch.A.tolist(), params.pitch.B.tolist(), params.pitch.C.tolist())


class SlungLoadModel:
    """Continuous-time nonlinear model (Eq. 2-29) and a fixed-step RK4 integrator.

    Args:
        params: Vehicle parameters (masses, cable, attitude models, yaw).
        disturbance: Optional unmodelled effects (see :class:`Disturbance`).
    """

    def __init__(self, params: VehicleParams, disturbance: Optional[Disturbance] = None):
        self.p = params
        self.d = disturbance or Disturbance()
        (self._a_phi, self._b_phi, self._c_phi,
         self._a_th, self._b_th, self._c_th) = attitude_lists(params)

    def attitude(self, x: Sequence[float]) -> tuple:
        """Achieved (roll, pitch) [rad] of state x, including any attitude bias."""
        c1, c2 = self._c_phi
        e1, e2 = self._c_th
        return (c1 * x[10] + c2 * x[11] + float(self.d.attitude_bias[0]),
                e1 * x[12] + e2 * x[13] + float(self.d.attitude_bias[1]))

    def output(self, x: Sequence[float]) -> np.ndarray:
        """Measured output y = [x_Q y_Q z_Q theta_L phi_L phi theta] (Sec. 2-4)."""
        phi, theta = self.attitude(x)
        return np.array([x[0], x[1], x[2], x[3], x[4], phi, theta])

    def load_position(self, x: Sequence[float]) -> np.ndarray:
        """Load position, ENU [m], including the suspension-point offset."""
        pivot = np.asarray(x[0:3], dtype=float)
        if self.d.pivot_offset.any():
            # (Without an offset the rotation adds zeros: skipped, it took most of the time.)
            phi, theta = self.attitude(x)
            rz, ry, _, _, rx, _, _ = rotation_factors(phi, theta, self.p.yaw)
            pivot = pivot + rz @ ry @ rx @ self.d.pivot_offset
        ct = math.cos(x[3])
        l = self.p.l
        return pivot + np.array([l * ct * math.sin(x[4]), l * math.sin(x[3]),
                                 -l * ct * math.cos(x[4])])

    def derivatives(self, x: Sequence[float], u: Sequence[float]) -> np.ndarray:
        """dx/dt for state x (14,) and absolute input u = [f, phi_ref, theta_ref] (3,)."""
        return np.array(self._f(list(map(float, x)), [float(v) for v in u]))

    def _f(self, x, u):
        p = self.p
        d = self.d
        m_q, m_l, l, g = p.m_q, p.m_l, p.l, p.g
        m_t = m_q + m_l
        f = u[0] + d.input_offset[0]
        phi_ref = u[1] + d.input_offset[1]
        th_ref = u[2] + d.input_offset[2]
        a, b = self._a_phi, self._b_phi
        dxp1 = a[0][0] * x[10] + a[0][1] * x[11] + b[0] * phi_ref
        dxp2 = a[1][0] * x[10] + a[1][1] * x[11] + b[1] * phi_ref
        a, b = self._a_th, self._b_th
        dxt1 = a[0][0] * x[12] + a[0][1] * x[13] + b[0] * th_ref
        dxt2 = a[1][0] * x[12] + a[1][1] * x[13] + b[1] * th_ref
        phi, theta = self.attitude(x)
        psi = p.yaw
        cph, sph = math.cos(phi), math.sin(phi)
        cth, sth = math.cos(theta), math.sin(theta)
        cps, sps = math.cos(psi), math.sin(psi)
        # Thrust along the body z axis, R e3 (Eq. 2-1, 2-28).
        fx = f * (cps * sth * cph + sps * sph) + d.force_quad[0] + d.force_load[0]
        fy = f * (sps * sth * cph - cps * sph) + d.force_quad[1] + d.force_load[1]
        fz = f * (cth * cph) - m_t * g + d.force_quad[2] + d.force_load[2]
        # Force per unit mass on the load alone, gravity included.
        flx = d.force_load[0] / m_l
        fly = d.force_load[1] / m_l
        flz = d.force_load[2] / m_l - g
        tl, pl, dtl, dpl = x[3], x[4], x[8], x[9]
        ct, st = math.cos(tl), math.sin(tl)
        cp, sp = math.cos(pl), math.sin(pl)
        # Swing Jacobian columns (Eq. 2-19) and the velocity-product acceleration of the load.
        jt = (-l * st * sp, l * ct, l * st * cp)
        jp = (l * ct * cp, 0.0, l * ct * sp)
        bx = l * (-ct * sp * (dtl * dtl + dpl * dpl) - 2.0 * st * cp * dtl * dpl)
        by = l * (-st * dtl * dtl)
        bz = l * (ct * cp * (dtl * dtl + dpl * dpl) - 2.0 * st * sp * dtl * dpl)
        if d.pivot_offset.any():
            # The pivot moves with the attitude: add R'' r_off to the load's bias acceleration.
            c1, c2 = self._c_phi
            e1, e2 = self._c_th
            dphi = c1 * dxp1 + c2 * dxp2
            dth = e1 * dxt1 + e2 * dxt2
            a1, a2 = self._a_phi, self._a_th
            # Between control updates the references are constant, so phi'' = C A x'.
            ddphi = (c1 * (a1[0][0] * dxp1 + a1[0][1] * dxp2)
                     + c2 * (a1[1][0] * dxp1 + a1[1][1] * dxp2))
            ddth = (e1 * (a2[0][0] * dxt1 + a2[0][1] * dxt2)
                    + e2 * (a2[1][0] * dxt1 + a2[1][1] * dxt2))
            rz, ry, ry1, ry2, rx, rx1, rx2 = rotation_factors(phi, theta, psi)
            r = d.pivot_offset
            acc = rz @ (ry @ rx2 @ r * dphi * dphi + 2.0 * ry1 @ rx1 @ r * dphi * dth
                        + ry2 @ rx @ r * dth * dth + ry @ rx1 @ r * ddphi + ry1 @ rx @ r * ddth)
            bx += acc[0]
            by += acc[1]
            bz += acc[2]
        # Schur complement of the mass matrix (see module docstring):
        #   (m_Q/m_T) |J_i|^2 s_i'' = J_i . (F_L/m_L - F/m_T) - (m_Q/m_T) J_i . b
        wx = flx - fx / m_t
        wy = fly - fy / m_t
        wz = flz - fz / m_t
        ratio = m_q / m_t
        n_t = l * l
        n_p = l * l * ct * ct
        ddtl = ((jt[0] * wx + jt[1] * wy + jt[2] * wz) / ratio
                - (jt[0] * bx + jt[1] * by + jt[2] * bz)) / n_t
        ddpl = ((jp[0] * wx + jp[1] * wy + jp[2] * wz) / ratio
                - (jp[0] * bx + jp[1] * by + jp[2] * bz)) / n_p
        k = m_l / m_t
        ax = fx / m_t - k * (jt[0] * ddtl + jp[0] * ddpl + bx)
        ay = fy / m_t - k * (jt[1] * ddtl + jp[1] * ddpl + by)
        az = fz / m_t - k * (jt[2] * ddtl + jp[2] * ddpl + bz)
        return [x[5], x[6], x[7], dtl, dpl, ax, ay, az, ddtl, ddpl, dxp1, dxp2, dxt1, dxt2]

    def step(self, x: Sequence[float], u: Sequence[float], dt: float) -> np.ndarray:
        """One fixed RK4 step of length dt [s] with u held constant (zero-order hold)."""
        x0 = [float(v) for v in x]
        uu = [float(v) for v in u]
        k1 = self._f(x0, uu)
        k2 = self._f([a + 0.5 * dt * b for a, b in zip(x0, k1)], uu)
        k3 = self._f([a + 0.5 * dt * b for a, b in zip(x0, k2)], uu)
        k4 = self._f([a + dt * b for a, b in zip(x0, k3)], uu)
        h = dt / 6.0
        return np.array([a + h * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                         for a, b1, b2, b3, b4 in zip(x0, k1, k2, k3, k4)])

    def energy(self, x: Sequence[float]) -> float:
        """Translational kinetic plus potential energy [J] (Eq. 2-20, 2-21)."""
        p = self.p
        ct, st = math.cos(x[3]), math.sin(x[3])
        cp, sp = math.cos(x[4]), math.sin(x[4])
        l = p.l
        vl = np.array([x[5] - l * st * sp * x[8] + l * ct * cp * x[9],
                       x[6] + l * ct * x[8],
                       x[7] + l * st * cp * x[8] + l * ct * sp * x[9]])
        kin = 0.5 * p.m_q * float(np.dot(x[5:8], x[5:8])) + 0.5 * p.m_l * float(vl @ vl)
        pot = p.m_q * p.g * x[2] + p.m_l * p.g * (x[2] - l * ct * cp)
        return kin + pot


def hover_state(position: Sequence[float], theta_l: float = 0.0, phi_l: float = 0.0) -> np.ndarray:
    """A 14-state at rest at ``position`` with the given swing angles."""
    x = np.zeros(N_STATES)
    check_shape('hover_state position', np.asarray(position, dtype=float), (3,))
    x[0:3] = position
    x[3] = theta_l
    x[4] = phi_l
    return x
