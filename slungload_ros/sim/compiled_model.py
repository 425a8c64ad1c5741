"""The RK4 steps of :class:`~slungload_ros.core.model.SlungLoadModel`, compiled (numba).

The offline loop (:mod:`slungload_ros.sim.offline`) integrates the nonlinear model (Eq. 2-29)
at 1 kHz; in Python that is 4 calls of ``SlungLoadModel._f`` per millisecond of flight and
half of the loop's time. :class:`CompiledModel` runs the same arithmetic, written out in the
same order, as machine code, and takes all the plant steps between two control steps in one
call.

``core/model.py`` stays the reference (the one the live simulator runs, and the one the
docstrings explain): ``test_compiled_model.py`` checks every derivative and step against it,
and a closed-loop flight with each. With no suspension-point offset the two agree bit for
bit (IEEE arithmetic in the same order, the same libm). With an offset the 3 x 3 products
of ``R'' r_off`` are summed here in index order, where numpy's matmul may use fused
multiply-adds, so they agree to round-off (about 1e-16 relative) instead.

The kernels are compiled on first use and cached beside this file (numba's ``cache=True``),
so only the first run after an install pays the compilation (a few seconds).
"""

import math

import numpy as np
from numba import njit

from ..core.model import N_STATES, SlungLoadModel

__all__ = ['CompiledModel']

# Layout of the constants vector the kernels take (one array: one argument to check).
_M_Q, _M_L, _L, _G, _YAW = 0, 1, 2, 3, 4
_A_PHI, _B_PHI, _C_PHI = 5, 9, 11           # 2x2 row-major, 2, 2
_A_TH, _B_TH, _C_TH = 13, 17, 19
_F_QUAD, _F_LOAD, _BIAS, _PIVOT = 21, 24, 27, 29
_HAS_PIVOT = 32
_N_CONST = 33


@njit(cache=True)
def _mat3(rz, ry, rx, col, out):
    # out = rz @ ry @ rx @ col for 3x3 factors given row-major in 9-vectors, col a 3-vector.
    t = np.empty(3)
    for i in range(3):
        t[i] = rx[3 * i] * col[0] + rx[3 * i + 1] * col[1] + rx[3 * i + 2] * col[2]
    s = np.empty(3)
    for i in range(3):
        s[i] = ry[3 * i] * t[0] + ry[3 * i + 1] * t[1] + ry[3 * i + 2] * t[2]
    for i in range(3):
        out[i] = rz[3 * i] * s[0] + rz[3 * i + 1] * s[1] + rz[3 * i + 2] * s[2]


@njit(cache=True)
def _pivot_acc(phi, theta, psi, dphi, dth, ddphi, ddth, r):
    """R'' r_off of the moving suspension point [m/s^2] (core/model.py's pivot branch)."""
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    rz = np.array([cps, -sps, 0.0, sps, cps, 0.0, 0.0, 0.0, 1.0])
    ry = np.array([cth, 0.0, sth, 0.0, 1.0, 0.0, -sth, 0.0, cth])
    ry1 = np.array([-sth, 0.0, cth, 0.0, 0.0, 0.0, -cth, 0.0, -sth])
    ry2 = np.array([-cth, 0.0, -sth, 0.0, 0.0, 0.0, sth, 0.0, -cth])
    rx = np.array([1.0, 0.0, 0.0, 0.0, cph, -sph, 0.0, sph, cph])
    rx1 = np.array([0.0, 0.0, 0.0, 0.0, -sph, -cph, 0.0, cph, -sph])
    rx2 = np.array([0.0, 0.0, 0.0, 0.0, -cph, sph, 0.0, -sph, -cph])
    eye = np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    acc = np.zeros(3)
    part = np.empty(3)
    _mat3(eye, ry, rx2, r, part)
    acc += part * dphi * dphi
    _mat3(eye, ry1, rx1, r, part)
    acc += 2.0 * part * dphi * dth
    _mat3(eye, ry2, rx, r, part)
    acc += part * dth * dth
    _mat3(eye, ry, rx1, r, part)
    acc += part * ddphi
    _mat3(eye, ry1, rx, r, part)
    acc += part * ddth
    out = np.empty(3)
    _mat3(eye, eye, rz, acc, out)
    return out


@njit(cache=True)
def _deriv(x, u, off, c, out):
    """SlungLoadModel._f, operation for operation: dx/dt into ``out`` (14,)."""
    m_q, m_l, l, g = c[_M_Q], c[_M_L], c[_L], c[_G]
    m_t = m_q + m_l
    f = u[0] + off[0]
    phi_ref = u[1] + off[1]
    th_ref = u[2] + off[2]
    dxp1 = c[_A_PHI] * x[10] + c[_A_PHI + 1] * x[11] + c[_B_PHI] * phi_ref
    dxp2 = c[_A_PHI + 2] * x[10] + c[_A_PHI + 3] * x[11] + c[_B_PHI + 1] * phi_ref
    dxt1 = c[_A_TH] * x[12] + c[_A_TH + 1] * x[13] + c[_B_TH] * th_ref
    dxt2 = c[_A_TH + 2] * x[12] + c[_A_TH + 3] * x[13] + c[_B_TH + 1] * th_ref
    c1, c2 = c[_C_PHI], c[_C_PHI + 1]
    e1, e2 = c[_C_TH], c[_C_TH + 1]
    phi = c1 * x[10] + c2 * x[11] + c[_BIAS]
    theta = e1 * x[12] + e2 * x[13] + c[_BIAS + 1]
    psi = c[_YAW]
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    fq0, fq1, fq2 = c[_F_QUAD], c[_F_QUAD + 1], c[_F_QUAD + 2]
    fl0, fl1, fl2 = c[_F_LOAD], c[_F_LOAD + 1], c[_F_LOAD + 2]
    fx = f * (cps * sth * cph + sps * sph) + fq0 + fl0
    fy = f * (sps * sth * cph - cps * sph) + fq1 + fl1
    fz = f * (cth * cph) - m_t * g + fq2 + fl2
    flx = fl0 / m_l
    fly = fl1 / m_l
    flz = fl2 / m_l - g
    tl, pl, dtl, dpl = x[3], x[4], x[8], x[9]
    ct, st = math.cos(tl), math.sin(tl)
    cp, sp = math.cos(pl), math.sin(pl)
    jt0, jt1, jt2 = -l * st * sp, l * ct, l * st * cp
    jp0, jp1, jp2 = l * ct * cp, 0.0, l * ct * sp
    bx = l * (-ct * sp * (dtl * dtl + dpl * dpl) - 2.0 * st * cp * dtl * dpl)
    by = l * (-st * dtl * dtl)
    bz = l * (ct * cp * (dtl * dtl + dpl * dpl) - 2.0 * st * sp * dtl * dpl)
    if c[_HAS_PIVOT] != 0.0:
        dphi = c1 * dxp1 + c2 * dxp2
        dth = e1 * dxt1 + e2 * dxt2
        a = _A_PHI
        ddphi = (c1 * (c[a] * dxp1 + c[a + 1] * dxp2)
                 + c2 * (c[a + 2] * dxp1 + c[a + 3] * dxp2))
        a = _A_TH
        ddth = (e1 * (c[a] * dxt1 + c[a + 1] * dxt2)
                + e2 * (c[a + 2] * dxt1 + c[a + 3] * dxt2))
        acc = _pivot_acc(phi, theta, psi, dphi, dth, ddphi, ddth, c[_PIVOT:_PIVOT + 3])
        bx += acc[0]
        by += acc[1]
        bz += acc[2]
    wx = flx - fx / m_t
    wy = fly - fy / m_t
    wz = flz - fz / m_t
    ratio = m_q / m_t
    n_t = l * l
    n_p = l * l * ct * ct
    ddtl = ((jt0 * wx + jt1 * wy + jt2 * wz) / ratio
            - (jt0 * bx + jt1 * by + jt2 * bz)) / n_t
    ddpl = ((jp0 * wx + jp1 * wy + jp2 * wz) / ratio
            - (jp0 * bx + jp1 * by + jp2 * bz)) / n_p
    k = m_l / m_t
    out[0] = x[5]
    out[1] = x[6]
    out[2] = x[7]
    out[3] = dtl
    out[4] = dpl
    out[5] = fx / m_t - k * (jt0 * ddtl + jp0 * ddpl + bx)
    out[6] = fy / m_t - k * (jt1 * ddtl + jp1 * ddpl + by)
    out[7] = fz / m_t - k * (jt2 * ddtl + jp2 * ddpl + bz)
    out[8] = ddtl
    out[9] = ddpl
    out[10] = dxp1
    out[11] = dxp2
    out[12] = dxt1
    out[13] = dxt2


@njit(cache=True)
def _rk4_steps(x, us, offs, dt, c, xs):
    """RK4 steps (SlungLoadModel.step) with ``us[i]``, ``offs[i]`` held over step i.

    Writes the state after step i into ``xs[i]``.
    """
    n = x.shape[0]
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xt = np.empty(n)
    x0 = x.copy()
    half = 0.5 * dt
    h = dt / 6.0
    for i in range(us.shape[0]):
        u = us[i]
        off = offs[i]
        _deriv(x0, u, off, c, k1)
        for j in range(n):
            xt[j] = x0[j] + half * k1[j]
        _deriv(xt, u, off, c, k2)
        for j in range(n):
            xt[j] = x0[j] + half * k2[j]
        _deriv(xt, u, off, c, k3)
        for j in range(n):
            xt[j] = x0[j] + dt * k3[j]
        _deriv(xt, u, off, c, k4)
        for j in range(n):
            x0[j] = x0[j] + h * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            xs[i, j] = x0[j]


@njit(cache=True)
def _deriv_one(x, u, off, c):
    out = np.empty(x.shape[0])
    _deriv(x, u, off, c, out)
    return out


class CompiledModel:
    """Compiled RK4 steps of a :class:`SlungLoadModel` (same parameters and disturbance).

    Args:
        model: The reference model. Its parameters are read once; its
            :class:`~slungload_ros.core.model.Disturbance` at every call, so a caller may
            change the forces or the input offset between calls, as with the model.
    """

    def __init__(self, model: SlungLoadModel):
        self.model = model
        p = model.p
        c = np.zeros(_N_CONST)
        c[_M_Q], c[_M_L], c[_L], c[_G], c[_YAW] = p.m_q, p.m_l, p.l, p.g, p.yaw
        c[_A_PHI:_A_PHI + 4] = np.asarray(p.roll.A, dtype=float).reshape(4)
        c[_B_PHI:_B_PHI + 2] = np.asarray(p.roll.B, dtype=float).reshape(2)
        c[_C_PHI:_C_PHI + 2] = np.asarray(p.roll.C, dtype=float).reshape(2)
        c[_A_TH:_A_TH + 4] = np.asarray(p.pitch.A, dtype=float).reshape(4)
        c[_B_TH:_B_TH + 2] = np.asarray(p.pitch.B, dtype=float).reshape(2)
        c[_C_TH:_C_TH + 2] = np.asarray(p.pitch.C, dtype=float).reshape(2)
        self._c = c
        # Compiled (or loaded from the cache) now, so that the first step does not pay it.
        self.steps(np.zeros(N_STATES), np.zeros((0, 3)), 1e-3)

    def _constants(self) -> np.ndarray:
        d = self.model.d
        c = self._c
        c[_F_QUAD:_F_QUAD + 3] = d.force_quad
        c[_F_LOAD:_F_LOAD + 3] = d.force_load
        c[_BIAS:_BIAS + 2] = d.attitude_bias
        c[_PIVOT:_PIVOT + 3] = d.pivot_offset
        c[_HAS_PIVOT] = 1.0 if d.pivot_offset.any() else 0.0
        return c

    def derivatives(self, x, u) -> np.ndarray:
        """dx/dt as :meth:`SlungLoadModel.derivatives` (14,)."""
        return _deriv_one(np.asarray(x, dtype=float), np.asarray(u, dtype=float),
                          np.asarray(self.model.d.input_offset, dtype=float),
                          self._constants())

    def step(self, x, u, dt: float) -> np.ndarray:
        """One RK4 step of ``dt`` [s] with u held, as :meth:`SlungLoadModel.step`."""
        return self.steps(x, np.asarray(u, dtype=float).reshape(1, 3), dt)[0]

    def steps(self, x, us, dt: float, offsets=None) -> np.ndarray:
        """RK4 steps of ``dt`` [s], input ``us[i]`` (and input offset ``offsets[i]``) held
        over step i.

        Args:
            x: Start state (14,).
            us: Absolute inputs [N, rad, rad], shape (n, 3).
            dt: Step [s].
            offsets: Input offsets per step, shape (n, 3); None: the disturbance's
                ``input_offset`` for every step.

        Returns:
            The state after each step, shape (n, 14).
        """
        us = np.ascontiguousarray(us, dtype=float)
        if offsets is None:
            offsets = np.broadcast_to(np.asarray(self.model.d.input_offset, dtype=float),
                                      us.shape)
        offs = np.ascontiguousarray(offsets, dtype=float)
        xs = np.empty((us.shape[0], N_STATES))
        _rk4_steps(np.asarray(x, dtype=float), us, offs, float(dt), self._constants(), xs)
        return xs
