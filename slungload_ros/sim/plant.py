"""Hybrid plant of the simulated world: taut or slack cable, and ground contact.

Two modes, and the transitions between them:

* **taut**: the cable is a rigid link of length l. The 14-state model of
  :mod:`slungload_ros.core.model` (Eq. 2-29) is integrated as it is, with one RK4 step of
  :meth:`SlungLoadModel.step` per plant step, so in free flight with a taut cable this plant is
  that model, bit for bit.
* **slack**: the quadrotor is a free rigid body, ``m_Q p_Q'' = f R e3 - m_Q g e3 + F_Q``, whose
  roll and pitch still follow the identified closed-loop models (Eq. 2-26, 2-27), and the load
  is a free point mass, ``m_L p_L'' = -m_L g e3 + F_L``. State:
  ``[p_Q v_Q p_L v_L x_phi1 x_phi2 x_theta1 x_theta2]`` (16), integrated with RK4.

Transitions (checked after every step):

* slack -> taut when the distance from the suspension point to the load reaches l while the
  two separate: the jerk is a perfectly inelastic impulse along the cable, which removes the
  separating relative velocity and conserves the total momentum (the impulse is internal);
  the state is then converted to swing angles with
  :func:`~slungload_ros.core.kinematics.swing_angles` and to swing rates from the tangential
  relative velocity.
* taut -> slack when the cable tension, computed from the taut-mode accelerations, would go
  negative (the cable cannot push), or when the load is pushed into the ground, or when the
  quadrotor touches the ground.

Ground contact (plane ``z = ground_z_m``, ENU, in the motion-capture frame): a body that
reaches its rest height (``ground_z_m + *_rest_height_m``) stops dead (inelastic, no bounce,
no sinking) and static friction holds it in place horizontally (the friction is not limited).
The quadrotor leaves the ground when the vertical part of its thrust plus external force
exceeds its weight; the load leaves the ground when the cable jerks it up (or an external
force exceeds its weight). While the quadrotor sits on the ground and the load swings out to
the full cable length around it, the load is kept on the sphere of radius l by projection
(the pivot is fixed, so there is no momentum to conserve).

The default ``ground_z_m = -0.5`` m puts the floor half a metre below the mocap origin: at the
thesis hover height z = 1 m a 1.12 m cable leaves the load 0.38 m above the floor.
"""

from dataclasses import dataclass, fields, replace
import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..core.errors import ParameterError, check_shape
from ..core.kinematics import swing_angles
from ..core.model import Disturbance, N_STATES, SlungLoadModel, attitude_lists
from ..core.params import VehicleParams
from ..core.rotation import rotation_factors
from ..params.config import schema_defaults

__all__ = ['PlantConfig', 'SwingAttitude', 'PlantState', 'PlantStats', 'HybridPlant', 'TAUT',
           'SLACK']

TAUT = 'taut'
SLACK = 'slack'


@dataclass(frozen=True)
@schema_defaults('sim.')
class PlantConfig:
    """Contact and mode-switch settings of :class:`HybridPlant`.

    Attributes:
        ground_z_m: Height of the ground plane in the world (mocap) frame [m].
        quad_rest_height_m: Height of the quadrotor's reference point (the tracked centre of
            mass) above the ground when it stands on its legs [m], > 0.
        load_rest_height_m: Height of the load point above the ground when it lies there [m],
            >= 0 and below ``quad_rest_height_m`` (so the two never coincide at rest).
        tension_tol_n: The cable goes slack when the tension is below ``-tension_tol_n`` [N];
            the tolerance keeps round-off at exactly zero tension (free fall) from chattering.
    """

    ground_z_m: float
    quad_rest_height_m: float
    load_rest_height_m: float
    tension_tol_n: float = 1e-9

    def __post_init__(self):
        for name in ('ground_z_m', 'quad_rest_height_m', 'load_rest_height_m', 'tension_tol_n'):
            if not math.isfinite(float(getattr(self, name))):
                raise ParameterError(f'sim.{name}: must be finite, got {getattr(self, name)}')
        if not self.quad_rest_height_m > 0.0:
            raise ParameterError(f'sim.quad_rest_height_m: must be > 0 m, '
                                 f'got {self.quad_rest_height_m}')
        if not 0.0 <= self.load_rest_height_m < self.quad_rest_height_m:
            raise ParameterError(f'sim.load_rest_height_m: must be in [0, quad_rest_height_m '
                                 f'= {self.quad_rest_height_m}) m, got {self.load_rest_height_m}')
        if not self.tension_tol_n >= 0.0:
            raise ParameterError(f'sim.tension_tol_n: must be >= 0 N, got {self.tension_tol_n}')

    @property
    def quad_rest_z(self) -> float:
        """World z of the quadrotor standing on the ground [m]."""
        return self.ground_z_m + self.quad_rest_height_m

    @property
    def load_rest_z(self) -> float:
        """World z of the load lying on the ground [m]."""
        return self.ground_z_m + self.load_rest_height_m


@dataclass(frozen=True)
class SwingAttitude:
    """Swing and attitude of the plant at one instant: part of :class:`PlantState` and of the
    world's ground truth (:class:`~slungload_ros.sim.world_report.GroundTruth`).

    Attributes:
        theta_l, phi_l: Swing angles of the cable direction (Eq. 2-16, 2-17) [rad]; in slack
            mode the angles of the pivot-to-load direction, 0 if the points coincide.
        dtheta_l, dphi_l: Their rates [rad/s].
        roll, pitch, yaw: Achieved attitude phi, theta (with any bias) and held psi [rad].
        roll_rate, pitch_rate: Euler-angle rates dphi/dt, dtheta/dt [rad/s].
    """

    theta_l: float
    phi_l: float
    dtheta_l: float
    dphi_l: float
    roll: float
    pitch: float
    yaw: float
    roll_rate: float
    pitch_rate: float

    def swing_attitude(self) -> Dict[str, float]:
        """The :class:`SwingAttitude` fields by name, to build another record from this one."""
        return {f.name: getattr(self, f.name) for f in fields(SwingAttitude)}


@dataclass(frozen=True)
class PlantState(SwingAttitude):
    """A snapshot of the plant in world ENU and the thesis angles (and :class:`SwingAttitude`).

    Attributes:
        quad_pos, quad_vel: Quadrotor centre of mass [m], [m/s], shape (3,).
        load_pos, load_vel: Load [m], [m/s], shape (3,).
        attitude_states: ``[x_phi1 x_phi2 x_theta1 x_theta2]`` of the identified models.
        thrust_n: Thrust applied in the last step [N].
        tension_n: Cable tension [N] (0 when slack).
        cable_taut: Taut-cable mode.
        quad_on_ground, load_on_ground: Ground contact.
        cable_distance_m: Distance suspension point to load [m] (l when taut).
    """

    quad_pos: np.ndarray
    quad_vel: np.ndarray
    load_pos: np.ndarray
    load_vel: np.ndarray
    attitude_states: np.ndarray
    thrust_n: float
    tension_n: float
    cable_taut: bool
    quad_on_ground: bool
    load_on_ground: bool
    cable_distance_m: float


@dataclass
class PlantStats:
    """Event counters of :class:`HybridPlant`.

    Attributes:
        steps: Plant steps taken.
        slack_to_taut: Cable jerks (inelastic impulses).
        taut_to_slack: Cable went slack (negative tension, load or quadrotor hit the ground).
        quad_liftoffs, quad_touchdowns: Quadrotor left / reached the ground.
        load_liftoffs, load_touchdowns: Load left / reached the ground.
        tethered_projections: Steps in which the load was held on the sphere around a grounded
            quadrotor.
    """

    steps: int = 0
    slack_to_taut: int = 0
    taut_to_slack: int = 0
    quad_liftoffs: int = 0
    quad_touchdowns: int = 0
    load_liftoffs: int = 0
    load_touchdowns: int = 0
    tethered_projections: int = 0


def _rot_cols(phi: float, theta: float, psi: float):
    """R = Rz Ry Rx (Eq. 2-1) and its partials dR/dphi, dR/dtheta."""
    rz, ry, ry1, _, rx, rx1, _ = rotation_factors(phi, theta, psi)
    return rz @ ry @ rx, rz @ ry @ rx1, rz @ ry1 @ rx


def _thrust_dir(phi: float, theta: float, psi: float) -> Tuple[float, float, float]:
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    return (cps * sth * cph + sps * sph, sps * sth * cph - cps * sph, cth * cph)


def _swing_jacobian(theta_l: float, phi_l: float, r: float):
    """Columns d p_L / d theta_L and d p_L / d phi_L of Eq. 2-16 for radius r."""
    ct, st = math.cos(theta_l), math.sin(theta_l)
    cp, sp = math.cos(phi_l), math.sin(phi_l)
    return ((-r * st * sp, r * ct, r * st * cp), (r * ct * cp, 0.0, r * ct * sp))


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class HybridPlant:
    """Quadrotor and slung load with a cable that can go slack, and a ground plane.

    Args:
        params: Vehicle parameters of the plant (a mass mismatch is applied by the caller,
            e.g. ``params.with_masses(m_q=...)``).
        disturbance: Forces, attitude bias and suspension-point offset (see
            :class:`~slungload_ros.core.model.Disturbance`). The caller may change
            ``disturbance.force_quad`` / ``force_load`` between steps (gusts); each is held
            over a step.
        config: Ground and switching settings.

    The plant starts resting on the ground at the origin; see :meth:`reset_resting` and
    :meth:`reset_airborne`.
    """

    def __init__(self, params: VehicleParams, disturbance: Optional[Disturbance] = None,
                 config: PlantConfig = PlantConfig()):
        self.params = params
        self.disturbance = disturbance if disturbance is not None else Disturbance()
        self.config = config
        self.model = SlungLoadModel(params, self.disturbance)
        (self._a_phi, self._b_phi, self._c_phi,
         self._a_th, self._b_th, self._c_th) = attitude_lists(params)
        self._stats = PlantStats()
        self._u = [0.0, 0.0, 0.0]
        self._x: List[float] = [0.0] * N_STATES      # taut-mode state
        self._s: List[float] = [0.0] * 16            # slack-mode state
        self._mode = SLACK
        self._quad_ground = True
        self._load_ground = True
        self._tension = 0.0
        self.reset_resting((0.0, 0.0))

    # ---- set-up ------------------------------------------------------------------------

    def reset_resting(self, xy: Sequence[float]) -> None:
        """Both bodies at rest on the ground at ``xy`` [m], the load right below the quad.

        Raises:
            ShapeError: If ``xy`` is not two values.
        """
        xy = np.asarray(xy, dtype=float)
        check_shape('reset_resting xy', xy, (2,))
        c = self.config
        self._s = [float(xy[0]), float(xy[1]), c.quad_rest_z, 0.0, 0.0, 0.0,
                   float(xy[0]), float(xy[1]), c.load_rest_z, 0.0, 0.0, 0.0,
                   0.0, 0.0, 0.0, 0.0]
        self._mode = SLACK
        self._quad_ground = True
        self._load_ground = True
        self._tension = 0.0
        self._u = [0.0, 0.0, 0.0]

    def reset_airborne(self, position: Sequence[float], theta_l: float = 0.0,
                       phi_l: float = 0.0) -> None:
        """At rest in the air at ``position`` [m] with a taut cable at the given swing [rad].

        Raises:
            ParameterError: If the quadrotor or the load would be below the ground.
        """
        pos = np.asarray(position, dtype=float)
        check_shape('reset_airborne position', pos, (3,))
        x = [0.0] * N_STATES
        x[0:3] = [float(v) for v in pos]
        x[3] = float(theta_l)
        x[4] = float(phi_l)
        c = self.config
        if x[2] <= c.quad_rest_z:
            raise ParameterError(f'sim.start_position_m: quadrotor z {x[2]} m is not above '
                                 f'its rest height {c.quad_rest_z} m')
        z_l = float(self.model.load_position(x)[2])
        if z_l <= c.load_rest_z:
            raise ParameterError(f'sim.start_position_m: the load would be at z {z_l:.3f} m, '
                                 f'not above the ground ({c.load_rest_z} m)')
        self._x = x
        self._mode = TAUT
        self._quad_ground = False
        self._load_ground = False
        self._u = [0.0, 0.0, 0.0]
        self._tension = self._taut_tension(x, self._u)

    def set_slack_state(self, quad_pos: Sequence[float], quad_vel: Sequence[float],
                        load_pos: Sequence[float], load_vel: Sequence[float],
                        attitude_states: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        """Put the plant in slack mode with both bodies airborne (tests, scenarios).

        Raises:
            ShapeError: On wrongly shaped vectors.
            ParameterError: If a body is below its rest height or the cable longer than l.
        """
        vals = []
        for name, v, n in (('quad_pos', quad_pos, 3), ('quad_vel', quad_vel, 3),
                           ('load_pos', load_pos, 3), ('load_vel', load_vel, 3),
                           ('attitude_states', attitude_states, 4)):
            a = np.asarray(v, dtype=float)
            check_shape(f'set_slack_state {name}', a, (n,))
            vals.extend(float(e) for e in a)
        c = self.config
        if vals[2] <= c.quad_rest_z or vals[8] <= c.load_rest_z:
            raise ParameterError('set_slack_state: both bodies must be above the ground')
        piv, _ = self._pivot(vals[0:3], vals[3:6], vals[12:16], self._u)
        d = [vals[6 + i] - piv[i] for i in range(3)]
        if math.sqrt(_dot(d, d)) > self.params.l:
            raise ParameterError('set_slack_state: load farther than the cable length')
        self._s = vals
        self._mode = SLACK
        self._quad_ground = False
        self._load_ground = False
        self._tension = 0.0

    # ---- queries -----------------------------------------------------------------------

    @property
    def cable_taut(self) -> bool:
        """True in taut-cable mode."""
        return self._mode == TAUT

    @property
    def quad_on_ground(self) -> bool:
        """True while the quadrotor stands on the ground."""
        return self._mode == SLACK and self._quad_ground

    @property
    def load_on_ground(self) -> bool:
        """True while the load lies on the ground."""
        return self._mode == SLACK and self._load_ground

    @property
    def taut_state(self) -> Optional[np.ndarray]:
        """The 14-state (core model layout) in taut mode, else None."""
        return np.array(self._x) if self._mode == TAUT else None

    def stats(self) -> PlantStats:
        """A copy of the counters."""
        return replace(self._stats)

    def attitude(self) -> Tuple[float, float]:
        """Achieved (roll, pitch) [rad], with the attitude bias."""
        xa = self._att_states()
        return self._attitude_of(xa)

    def attitude_rates(self) -> Tuple[float, float]:
        """Euler-angle rates (dphi/dt, dtheta/dt) [rad/s] under the last input."""
        return self._attitude_rates(self._att_states(), self._u)

    def quad_kinematics(self) -> Tuple[List[float], List[float]]:
        """Quadrotor position [m] and velocity [m/s], ENU, as lists (cheap)."""
        if self._mode == TAUT:
            return list(self._x[0:3]), list(self._x[5:8])
        return list(self._s[0:3]), list(self._s[3:6])

    def momentum(self) -> np.ndarray:
        """Total linear momentum m_Q v_Q + m_L v_L [kg m/s], shape (3,)."""
        _, v_q, _, v_l = self.cartesian()
        return self.params.m_q * v_q + self.params.m_l * v_l

    def cartesian(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_Q, v_Q, p_L, v_L) in world ENU, whatever the mode."""
        if self._mode == TAUT:
            s = self._taut_to_cartesian(self._x, self._u)
        else:
            s = self._s
        return (np.array(s[0:3]), np.array(s[3:6]), np.array(s[6:9]), np.array(s[9:12]))

    def snapshot(self) -> PlantState:
        """The full state in world and thesis terms (see :class:`PlantState`)."""
        if self._mode == TAUT:
            s = self._taut_to_cartesian(self._x, self._u)
            theta_l, phi_l, dtl, dpl = self._x[3], self._x[4], self._x[8], self._x[9]
            dist = self.params.l
        else:
            s = self._s
            piv, vpiv = self._pivot(s[0:3], s[3:6], s[12:16], self._u)
            d = [s[6] - piv[0], s[7] - piv[1], s[8] - piv[2]]
            dist = math.sqrt(_dot(d, d))
            if dist > 1e-9:
                theta_l, phi_l = swing_angles(piv, s[6:9])
                jt, jp = _swing_jacobian(theta_l, phi_l, dist)
                vrel = [s[9] - vpiv[0], s[10] - vpiv[1], s[11] - vpiv[2]]
                dtl = _dot(jt, vrel) / (dist * dist)
                ctl = math.cos(theta_l)
                dpl = _dot(jp, vrel) / (dist * dist * ctl * ctl) if abs(ctl) > 1e-9 else 0.0
            else:
                theta_l = phi_l = dtl = dpl = 0.0
        xa = s[12:16]
        roll, pitch = self._attitude_of(xa)
        droll, dpitch = self._attitude_rates(xa, self._u)
        return PlantState(
            quad_pos=np.array(s[0:3]), quad_vel=np.array(s[3:6]),
            load_pos=np.array(s[6:9]), load_vel=np.array(s[9:12]),
            theta_l=float(theta_l), phi_l=float(phi_l), dtheta_l=float(dtl),
            dphi_l=float(dpl), roll=roll, pitch=pitch, yaw=float(self.params.yaw),
            roll_rate=droll, pitch_rate=dpitch, attitude_states=np.array(xa),
            thrust_n=float(self._u[0]), tension_n=float(self._tension),
            cable_taut=self._mode == TAUT, quad_on_ground=self.quad_on_ground,
            load_on_ground=self.load_on_ground, cable_distance_m=float(dist))

    # ---- stepping ----------------------------------------------------------------------

    def step(self, u: Sequence[float], dt: float, motors_on: bool = True) -> None:
        """Advance by ``dt`` [s] with ``u = [f, phi_ref, theta_ref]`` (N, rad) held.

        Args:
            u: Thrust and attitude references; thrust below 0 is taken as 0.
            dt: Step [s], > 0.
            motors_on: False (disarmed or killed) forces the thrust to 0; the attitude
                references still drive the identified attitude models.
        """
        f = max(float(u[0]), 0.0) if motors_on else 0.0
        uu = [f, float(u[1]), float(u[2])]
        self._u = uu
        self._stats.steps += 1
        if self._mode == TAUT:
            self._step_taut(uu, dt)
        else:
            self._step_slack(uu, dt)

    def _step_taut(self, u, dt) -> None:
        x = self.model.step(self._x, u, dt).tolist()
        self._x = x
        c = self.config
        quad_down = x[2] <= c.quad_rest_z
        z_l = self._taut_load_z(x)
        load_down = z_l <= c.load_rest_z
        tension = self._taut_tension(x, u)
        if quad_down or load_down or tension < -c.tension_tol_n:
            self._to_slack(quad_down, load_down)
        else:
            self._tension = tension

    def _taut_load_z(self, x) -> float:
        d = self.disturbance
        if d.pivot_offset.any():
            return float(self.model.load_position(x)[2])
        return x[2] - self.params.l * math.cos(x[3]) * math.cos(x[4])

    def _taut_tension(self, x, u) -> float:
        """Cable tension [N] from the taut-mode quadrotor acceleration.

        Newton for the quadrotor alone, ``m_Q a_Q = f R e3 - m_Q g e3 + F_Q + T n`` with n the
        unit vector from the suspension point to the load, gives
        ``T = n . (m_Q a_Q - f R e3 + m_Q g e3 - F_Q)``.
        """
        p = self.params
        d = self.disturbance
        dx = self.model.derivatives(x, u)
        f = u[0] + float(d.input_offset[0])
        phi, theta = self.model.attitude(x)
        rd = _thrust_dir(phi, theta, p.yaw)
        ct = math.cos(x[3])
        n = (ct * math.sin(x[4]), math.sin(x[3]), -ct * math.cos(x[4]))
        fq = d.force_quad
        return (n[0] * (p.m_q * dx[5] - f * rd[0] - fq[0])
                + n[1] * (p.m_q * dx[6] - f * rd[1] - fq[1])
                + n[2] * (p.m_q * dx[7] - f * rd[2] + p.m_q * p.g - fq[2]))

    def _to_slack(self, quad_down: bool, load_down: bool) -> None:
        s = self._taut_to_cartesian(self._x, self._u)
        c = self.config
        self._mode = SLACK
        self._quad_ground = False
        self._load_ground = False
        self._tension = 0.0
        self._stats.taut_to_slack += 1
        self._touch_down(s, quad_down, load_down or s[8] <= c.load_rest_z)
        self._s = s

    def _touch_down(self, s: List[float], quad: bool, load: bool) -> None:
        """Put the quadrotor and/or the load on the ground at rest (in the slack state s)."""
        c = self.config
        if quad:
            s[2] = c.quad_rest_z
            s[3:6] = [0.0, 0.0, 0.0]
            self._quad_ground = True
            self._stats.quad_touchdowns += 1
        if load:
            s[8] = c.load_rest_z
            s[9:12] = [0.0, 0.0, 0.0]
            self._load_ground = True
            self._stats.load_touchdowns += 1

    def _step_slack(self, u, dt) -> None:
        p = self.params
        d = self.disturbance
        c = self.config
        s = self._s
        xa = s[12:16]
        if self._quad_ground:
            phi, theta = self._attitude_of(xa)
            fz = u[0] * _thrust_dir(phi, theta, p.yaw)[2] + float(d.force_quad[2])
            if fz > p.m_q * p.g:
                self._quad_ground = False
                self._stats.quad_liftoffs += 1
        if self._load_ground and float(d.force_load[2]) > p.m_l * p.g:
            self._load_ground = False
            self._stats.load_liftoffs += 1
        qfree, lfree = not self._quad_ground, not self._load_ground
        k1 = self._f_slack(s, u, qfree, lfree)
        k2 = self._f_slack([a + 0.5 * dt * b for a, b in zip(s, k1)], u, qfree, lfree)
        k3 = self._f_slack([a + 0.5 * dt * b for a, b in zip(s, k2)], u, qfree, lfree)
        k4 = self._f_slack([a + dt * b for a, b in zip(s, k3)], u, qfree, lfree)
        h = dt / 6.0
        s = [a + h * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
             for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        self._touch_down(s, qfree and s[2] <= c.quad_rest_z, lfree and s[8] <= c.load_rest_z)
        self._s = s
        self._check_cable(u)

    def _f_slack(self, s, u, qfree: bool, lfree: bool):
        p = self.params
        d = self.disturbance
        xa = s[12:16]
        dxa = self._att_derivative(xa, u)
        out = [0.0] * 16
        if qfree:
            phi, theta = self._attitude_of(xa)
            rd = _thrust_dir(phi, theta, p.yaw)
            f = u[0] + float(d.input_offset[0])
            fq = d.force_quad
            out[0:3] = s[3:6]
            out[3] = (f * rd[0] + fq[0]) / p.m_q
            out[4] = (f * rd[1] + fq[1]) / p.m_q
            out[5] = (f * rd[2] + fq[2]) / p.m_q - p.g
        if lfree:
            fl = d.force_load
            out[6:9] = s[9:12]
            out[9] = fl[0] / p.m_l
            out[10] = fl[1] / p.m_l
            out[11] = fl[2] / p.m_l - p.g
        out[12:16] = dxa
        return out

    def _check_cable(self, u) -> None:
        s = self._s
        l = self.params.l
        piv, vpiv = self._pivot(s[0:3], s[3:6], s[12:16], u)
        d = [s[6] - piv[0], s[7] - piv[1], s[8] - piv[2]]
        dist = math.sqrt(_dot(d, d))
        if dist < l:
            return
        n = [v / dist for v in d]
        vrel = [s[9] - vpiv[0], s[10] - vpiv[1], s[11] - vpiv[2]]
        vn = _dot(vrel, n)
        if self._quad_ground:
            # Grounded quadrotor: a fixed pivot. Keep the load on the sphere, stop its outward
            # radial motion (there is no second body to share momentum with).
            if self._load_ground:
                return
            s[6:9] = [piv[i] + l * n[i] for i in range(3)]
            if vn > 0.0:
                s[9:12] = [s[9 + i] - vn * n[i] for i in range(3)]
            self._stats.tethered_projections += 1
            return
        if vn <= 0.0:
            return  # approaching again: the cable does not jerk
        self._s = self._jerk(s, u)
        self._mode = TAUT
        self._tension = self._taut_tension(self._x, u)
        self._stats.slack_to_taut += 1
        if self._load_ground:
            self._load_ground = False
            self._stats.load_liftoffs += 1
        self._quad_ground = False

    def _jerk(self, s: Sequence[float], u: Sequence[float]) -> List[float]:
        """Apply the cable jerk to the slack state ``s`` and set the taut state.

        The impulse ``J = mu (v_rel . n)`` with the reduced mass ``mu = m_Q m_L / (m_Q + m_L)``
        acts on the quadrotor along +n and on the load along -n (n from the suspension point
        to the load): the separating velocity along the cable vanishes, the tangential
        relative velocity and the total momentum are unchanged. A load lying on the ground is
        treated as free for the jerk (the ground pushes, it does not hold).

        Args:
            s: Slack state (16) with the distance suspension point to load >= l.
            u: Input held in the step [N, rad, rad].

        Returns:
            The slack state after the impulse (velocities changed, the load moved onto the
            sphere of radius l), for inspection; the plant's taut state is set from it.
        """
        p = self.params
        s = list(s)
        piv, vpiv = self._pivot(s[0:3], s[3:6], s[12:16], u)
        d = [s[6] - piv[0], s[7] - piv[1], s[8] - piv[2]]
        dist = math.sqrt(_dot(d, d))
        n = [v / dist for v in d]
        vrel = [s[9] - vpiv[0], s[10] - vpiv[1], s[11] - vpiv[2]]
        vn = _dot(vrel, n)
        if vn > 0.0:
            impulse = vn * p.m_q * p.m_l / (p.m_q + p.m_l)
            for i in range(3):
                s[3 + i] += impulse / p.m_q * n[i]
                s[9 + i] -= impulse / p.m_l * n[i]
        self._x = self._cartesian_to_taut(s, u)
        return self._taut_to_cartesian(self._x, u)

    # ---- conversions -------------------------------------------------------------------

    def _pivot(self, p_q, v_q, xa, u):
        """Suspension point position and velocity [m], [m/s]."""
        r = self.disturbance.pivot_offset
        if not r.any():
            return list(p_q), list(v_q)
        phi, theta = self._attitude_of(xa)
        dphi, dtheta = self._attitude_rates(xa, u)
        rot, d_phi, d_theta = _rot_cols(phi, theta, self.params.yaw)
        off = rot @ r
        doff = (d_phi * dphi + d_theta * dtheta) @ r
        return ([p_q[i] + off[i] for i in range(3)], [v_q[i] + doff[i] for i in range(3)])

    def _taut_to_cartesian(self, x, u) -> List[float]:
        xa = list(x[10:14])
        piv, vpiv = self._pivot(x[0:3], x[5:8], xa, u)
        l = self.params.l
        ct, st = math.cos(x[3]), math.sin(x[3])
        cp, sp = math.cos(x[4]), math.sin(x[4])
        jt, jp = _swing_jacobian(x[3], x[4], l)
        p_l = [piv[0] + l * ct * sp, piv[1] + l * st, piv[2] - l * ct * cp]
        v_l = [vpiv[i] + jt[i] * x[8] + jp[i] * x[9] for i in range(3)]
        return list(x[0:3]) + list(x[5:8]) + p_l + v_l + xa

    def _cartesian_to_taut(self, s, u) -> List[float]:
        xa = list(s[12:16])
        piv, vpiv = self._pivot(s[0:3], s[3:6], xa, u)
        theta_l, phi_l = swing_angles(piv, s[6:9])
        l = self.params.l
        jt, jp = _swing_jacobian(theta_l, phi_l, l)
        vrel = [s[9] - vpiv[0], s[10] - vpiv[1], s[11] - vpiv[2]]
        ct = math.cos(theta_l)
        dtl = _dot(jt, vrel) / (l * l)
        dpl = _dot(jp, vrel) / (l * l * ct * ct) if abs(ct) > 1e-9 else 0.0
        return (list(s[0:3]) + [theta_l, phi_l] + list(s[3:6]) + [dtl, dpl] + xa)

    # ---- attitude ----------------------------------------------------------------------

    def _att_states(self) -> List[float]:
        return list(self._x[10:14]) if self._mode == TAUT else list(self._s[12:16])

    def _attitude_of(self, xa) -> Tuple[float, float]:
        b = self.disturbance.attitude_bias
        return (self._c_phi[0] * xa[0] + self._c_phi[1] * xa[1] + float(b[0]),
                self._c_th[0] * xa[2] + self._c_th[1] * xa[3] + float(b[1]))

    def _att_derivative(self, xa, u) -> List[float]:
        off = self.disturbance.input_offset
        phi_ref = u[1] + float(off[1])
        th_ref = u[2] + float(off[2])
        a, b = self._a_phi, self._b_phi
        d1 = a[0][0] * xa[0] + a[0][1] * xa[1] + b[0] * phi_ref
        d2 = a[1][0] * xa[0] + a[1][1] * xa[1] + b[1] * phi_ref
        a, b = self._a_th, self._b_th
        d3 = a[0][0] * xa[2] + a[0][1] * xa[3] + b[0] * th_ref
        d4 = a[1][0] * xa[2] + a[1][1] * xa[3] + b[1] * th_ref
        return [d1, d2, d3, d4]

    def _attitude_rates(self, xa, u) -> Tuple[float, float]:
        d = self._att_derivative(xa, u)
        return (self._c_phi[0] * d[0] + self._c_phi[1] * d[1],
                self._c_th[0] * d[2] + self._c_th[1] * d[3])
