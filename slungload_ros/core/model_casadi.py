"""The nonlinear model of Eq. 2-29 as CasADi expressions (planner and LTV MPC, no ROS).

:class:`~slungload_ros.core.model.SlungLoadModel` is written for speed in plain Python; the
trajectory planner needs the same right-hand side as a symbolic expression (Ipopt wants exact
derivatives), and the LTV MPC its Jacobians along a plan. This module writes the model once
more in CasADi SX, term for term as ``SlungLoadModel._f`` without a :class:`Disturbance`
(the controller's model knows none), and the tests hold the two to 1e-12.

The Jacobians are CasADi's algorithmic derivatives, exact to round-off, so the LTV model has
no finite-difference step to choose.
"""

from typing import Tuple

import casadi as ca
import numpy as np

from .model import N_INPUTS, N_STATES
from .params import VehicleParams

__all__ = ['symbolic_rhs', 'dynamics_function', 'jacobian_function', 'rk4_function',
           'parametric_rk4_function', 'load_values', 'vehicle_key', 'structure_key']


def symbolic_rhs(x, u, params: VehicleParams, load=None):
    """dx/dt (14,) of Eq. 2-29 for CasADi state x (14,) and absolute input u (3,).

    Args:
        x: State ``[x_Q y_Q z_Q theta_L phi_L dx_Q dy_Q dz_Q dtheta_L dphi_L x_phi1 x_phi2
            x_th1 x_th2]`` (CasADi SX or MX, 14 entries).
        u: ``[f, phi_ref, theta_ref]`` [N, rad, rad].
        params: Masses, cable length, gravity, yaw and the attitude models.
        load: None, or ``(m_q, m_l, l)`` [kg, kg, m] as CasADi symbols in place of
            ``params``'s (:func:`parametric_rk4_function`).

    Returns:
        A CasADi column (14, 1).
    """
    p = params
    m_q, m_l, l, g = p.m_q, p.m_l, p.l, p.g
    if load is not None:
        m_q, m_l, l = load[0], load[1], load[2]
    m_t = m_q + m_l
    f, phi_ref, th_ref = u[0], u[1], u[2]
    a, b = p.roll.A, p.roll.B
    dxp1 = a[0, 0] * x[10] + a[0, 1] * x[11] + b[0] * phi_ref
    dxp2 = a[1, 0] * x[10] + a[1, 1] * x[11] + b[1] * phi_ref
    a, b = p.pitch.A, p.pitch.B
    dxt1 = a[0, 0] * x[12] + a[0, 1] * x[13] + b[0] * th_ref
    dxt2 = a[1, 0] * x[12] + a[1, 1] * x[13] + b[1] * th_ref
    phi = p.roll.C[0] * x[10] + p.roll.C[1] * x[11]
    theta = p.pitch.C[0] * x[12] + p.pitch.C[1] * x[13]
    cps, sps = float(np.cos(p.yaw)), float(np.sin(p.yaw))
    cph, sph = ca.cos(phi), ca.sin(phi)
    cth, sth = ca.cos(theta), ca.sin(theta)
    # Thrust along the body z axis (Eq. 2-1, 2-28).
    fx = f * (cps * sth * cph + sps * sph)
    fy = f * (sps * sth * cph - cps * sph)
    fz = f * (cth * cph) - m_t * g
    tl, pl, dtl, dpl = x[3], x[4], x[8], x[9]
    ct, st = ca.cos(tl), ca.sin(tl)
    cp, sp = ca.cos(pl), ca.sin(pl)
    jt = (-l * st * sp, l * ct, l * st * cp)
    jp = (l * ct * cp, 0.0, l * ct * sp)
    bx = l * (-ct * sp * (dtl * dtl + dpl * dpl) - 2.0 * st * cp * dtl * dpl)
    by = l * (-st * dtl * dtl)
    bz = l * (ct * cp * (dtl * dtl + dpl * dpl) - 2.0 * st * sp * dtl * dpl)
    wx = -fx / m_t
    wy = -fy / m_t
    wz = -g - fz / m_t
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
    return ca.vertcat(x[5], x[6], x[7], dtl, dpl, ax, ay, az, ddtl, ddpl,
                      dxp1, dxp2, dxt1, dxt2)


def _symbols() -> Tuple[ca.SX, ca.SX]:
    return ca.SX.sym('x', N_STATES), ca.SX.sym('u', N_INPUTS)


def dynamics_function(params: VehicleParams) -> ca.Function:
    """CasADi ``f(x (14), u (3)) -> dx/dt (14)`` of Eq. 2-29."""
    x, u = _symbols()
    return ca.Function('slungload_f', [x, u], [symbolic_rhs(x, u, params)])


def jacobian_function(params: VehicleParams) -> ca.Function:
    """CasADi ``J(x, u) -> (A_c (14 x 14), B_c (14 x 3))``, the continuous-time Jacobians of
    Eq. 2-29 at (x, u), as Eq. 2-30 is at hover."""
    x, u = _symbols()
    f = symbolic_rhs(x, u, params)
    return ca.Function('slungload_jac', [x, u], [ca.jacobian(f, x), ca.jacobian(f, u)])


def _rk4(f, x, h, steps: int):
    """``steps`` RK4 steps of dx/dt = f(x) over h, as CasADi expressions."""
    dt = h / steps
    xk = x
    for _ in range(steps):
        k1 = f(xk)
        k2 = f(xk + 0.5 * dt * k1)
        k3 = f(xk + 0.5 * dt * k2)
        k4 = f(xk + dt * k3)
        xk = xk + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return xk


def rk4_function(params: VehicleParams, steps: int = 1) -> ca.Function:
    """CasADi ``F(x, u, h) -> x(h)``: ``steps`` RK4 steps over h [s] with u held (ZOH).

    The same integrator as :meth:`~slungload_ros.core.model.SlungLoadModel.step`.
    """
    x, u = _symbols()
    h = ca.SX.sym('h')
    f = dynamics_function(params)
    return ca.Function('slungload_rk4', [x, u, h], [_rk4(lambda xk: f(xk, u), x, h, steps)])


def vehicle_key(params: VehicleParams) -> tuple:
    """The numbers the expressions are built from, as a hashable key (VehicleParams holds
    arrays): for caches of compiled functions."""
    att = tuple(float(a) for m in (params.roll, params.pitch)
                for a in np.concatenate([m.A.ravel(), m.B, m.C]))
    return (params.m_q, params.m_l, params.l, params.g, params.yaw, params.f_min,
            params.f_max, params.angle_max, att)


def parametric_rk4_function(params: VehicleParams, steps: int = 1) -> ca.Function:
    """CasADi ``F(x, u, h, q) -> x(h)``: :func:`rk4_function` with ``q = (m_q, m_l, l)``
    [kg, kg, m] an input instead of a constant, so that one function (and the solver built
    on it) serves every load of the same vehicle (an identified load needs no rebuild).
    """
    x, u = _symbols()
    h = ca.SX.sym('h')
    q = ca.SX.sym('q', 3)
    f = ca.Function('slungload_fq', [x, u, q], [symbolic_rhs(x, u, params, (q[0], q[1], q[2]))])
    return ca.Function('slungload_rk4q', [x, u, h, q],
                       [_rk4(lambda xk: f(xk, u, q), x, h, steps)])


def load_values(params: VehicleParams) -> np.ndarray:
    """``q = (m_q, m_l, l)`` [kg, kg, m] of :func:`parametric_rk4_function`, shape (3,)."""
    return np.array([params.m_q, params.m_l, params.l], dtype=float)


def structure_key(params: VehicleParams) -> tuple:
    """:func:`vehicle_key` without the masses and the cable length: the numbers a
    :func:`parametric_rk4_function` is built from."""
    return vehicle_key(params)[3:]
