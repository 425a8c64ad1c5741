"""Flight laws outside the MPC: idle, take-off/hover, landing, and the bumpless hand-over.

The thesis (Sec. 4-2) takes off with "a PI controller" on altitude and hands over to the MPC
once the load hangs free. Pure PI on a double integrator (z'' = (f - f_eq) / m_T) has no
damping (characteristic polynomial m s^3 + k_p s + k_i), so the altitude loop here is PI on
the altitude error plus damping on the estimated vertical velocity. x and y are held by a PD
law on the quadrotor position; a small feedback on the swing angle and rate (with the angle
term as phase lead for the identified attitude loop's lag) damps the pendulum while hovering,
which a pure position PD barely does (the load is 9 % of the mass).

All laws take a :class:`~slungload_ros.core.estimator.StateEstimate` and time themselves by its
``stamp``, so they run identically offline and in the controller node.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np

from .commands import Command, Reference
from .errors import ParameterError, ShapeError
from .estimator import StateEstimate
from ..params.config import schema_defaults, schema_values
from .params import VehicleParams, checked_float

__all__ = ['HoverGains', 'LandingParams', 'AltitudeLoop', 'LateralHold', 'HoverController',
           'TouchdownDetector', 'SpoolDown', 'LandingController', 'IdleLaw', 'bumpless_start',
           'LAW_IDLE', 'LAW_HOVER', 'LAW_LAND', 'LAW_TRACK']

#: Law codes of control/solver (msg_docs/topics.md).
LAW_IDLE = 0
LAW_HOVER = 1
LAW_LAND = 2
LAW_TRACK = 3


def _num(p: dict, key: str, default: float, lo: float = None, strict: bool = False) -> float:
    # ``key`` of ``p`` (else the dataclass default) through the one numeric check.
    return checked_float(key, p.get(key, default), lo, strict_lo=strict)


@dataclass(frozen=True)
@schema_defaults('hover_law.', keys={'climb_rate_mps': 'flight.takeoff_rate_mps'})
class HoverGains:
    """Gains of the take-off / hover law (and of the landing law, which reuses them).

    Attributes:
        kp_z: Altitude proportional gain [N/m].
        ki_z: Altitude integral gain [N/(m s)].
        kd_z: Vertical velocity damping [N s/m].
        kp_xy: Position gain [rad/m] (tilt reference per metre of error).
        kd_xy: Velocity damping [rad s/m].
        k_swing_rate: Swing-rate feedback [rad per rad/s].
        k_swing_angle: Swing-angle feedback (phase lead) [rad per rad].
        max_angle_rad: Tilt reference bound of this law [rad]; the vehicle bound also applies.
        climb_rate_mps: Rate at which the altitude set point moves to the reference [m/s].
    """

    kp_z: float
    ki_z: float
    kd_z: float
    kp_xy: float
    kd_xy: float
    k_swing_rate: float
    k_swing_angle: float
    max_angle_rad: float
    climb_rate_mps: float

    @classmethod
    def from_params(cls, p: dict) -> 'HoverGains':
        """From ``hover_law.*`` and ``flight.takeoff_rate_mps`` (schema ranges; missing keys
        take the schema defaults)."""
        return cls(**schema_values(cls, p))


@dataclass(frozen=True)
class LandingParams:
    """Descent and touchdown detection.

    Attributes:
        rate_mps: Descent rate of the altitude set point [m/s].
        ground_z_m: Altitude of the quadrotor standing on the ground, world z [m].
        touchdown_height_m: Touchdown once z - ground_z is at most this [m].
        touchdown_speed_mps: |vz| below which a stalled descent counts as touchdown [m/s].
        touchdown_hold_s: How long the stall must last [s].
        stall_error_m: Set point this far below the vehicle means the ground holds it [m].
        open_loop_thrust_ratio: Thrust as a fraction of hover thrust in the open-loop
            descent (no estimate) [-].
        open_loop_margin_s: Added to the free-fall estimate of the open-loop duration [s].
        open_loop_max_s: Upper bound on the expected open-loop descent time [s]; the thrust
            stays at ``open_loop_thrust_ratio`` after it (it is never cut without an
            estimate).
        spool_down_s: After touchdown the thrust falls to ``bounds.thrust_min_n`` at the rate
            that takes hover thrust there in this time [s]; 0 cuts it at once.
    """

    rate_mps: float = 0.2
    ground_z_m: float = 0.0
    touchdown_height_m: float = 0.02
    touchdown_speed_mps: float = 0.1
    touchdown_hold_s: float = 0.5
    stall_error_m: float = 0.2
    open_loop_thrust_ratio: float = 0.95
    open_loop_margin_s: float = 1.0
    open_loop_max_s: float = 6.0
    spool_down_s: float = 0.5

    def __post_init__(self):
        if not 0.0 < self.open_loop_thrust_ratio < 1.0:
            raise ParameterError('landing.open_loop_thrust_ratio: must be in (0, 1) so the '
                                 f'vehicle descends, got {self.open_loop_thrust_ratio}')

    @classmethod
    def from_params(cls, p: dict) -> 'LandingParams':
        """From ``flight.landing_rate_mps``, ``flight.ground_z_m`` and ``landing.*``."""
        return cls(rate_mps=_num(p, 'flight.landing_rate_mps', cls.rate_mps, 0.0, True),
                   ground_z_m=_num(p, 'flight.ground_z_m', cls.ground_z_m),
                   touchdown_height_m=_num(p, 'landing.touchdown_height_m',
                                           cls.touchdown_height_m, 0.0),
                   touchdown_speed_mps=_num(p, 'landing.touchdown_speed_mps',
                                            cls.touchdown_speed_mps, 0.0, True),
                   touchdown_hold_s=_num(p, 'landing.touchdown_hold_s', cls.touchdown_hold_s,
                                         0.0),
                   stall_error_m=_num(p, 'landing.stall_error_m', cls.stall_error_m, 0.0, True),
                   open_loop_thrust_ratio=_num(p, 'landing.open_loop_thrust_ratio',
                                               cls.open_loop_thrust_ratio),
                   open_loop_margin_s=_num(p, 'landing.open_loop_margin_s',
                                           cls.open_loop_margin_s, 0.0),
                   open_loop_max_s=_num(p, 'landing.open_loop_max_s', cls.open_loop_max_s,
                                        0.0, True),
                   spool_down_s=_num(p, 'landing.spool_down_s', cls.spool_down_s, 0.0))

    def open_loop_duration(self, height_m: float, g: float = 9.81) -> float:
        """Time [s] the open-loop descent lasts from ``height_m`` above the ground.

        With thrust ``ratio * f_eq`` the vehicle sinks at about ``g (1 - ratio)``, so it needs
        ``sqrt(2 h / a)`` to reach the ground; the margin covers the unknown initial velocity.
        """
        if not math.isfinite(height_m):
            return self.open_loop_max_s
        a = g * (1.0 - self.open_loop_thrust_ratio)
        h = max(0.0, float(height_m))
        return min(math.sqrt(2.0 * h / a) + self.open_loop_margin_s, self.open_loop_max_s)


class AltitudeLoop:
    """f = f_eq + kp e + ki I + kd (vz_sp - vz), with conditional integration and a clamp.

    The integral only integrates while the output is not saturated in the direction of the
    error, and its contribution stays within what the thrust bounds leave around hover
    thrust, ``[f_min - f_eq, f_max - f_eq]``: it may carry any weight the vehicle can lift
    (a fixed 1 N left a heavier vehicle with an unknown load 0.3 m low for 30 s), and a long
    stay on the ground or against a bound cannot wind it up past the thrust range.
    """

    def __init__(self, vehicle: VehicleParams, gains: HoverGains):
        self.v = vehicle
        self.g = gains
        self.integral = 0.0

    @property
    def limits(self) -> tuple:
        """(low, high) of the integral's thrust contribution [N], from the thrust bounds."""
        return self.v.f_min - self.v.f_eq, self.v.f_max - self.v.f_eq

    def reset(self, integral_n: float = 0.0) -> None:
        """Restart with the integral's thrust contribution set to ``integral_n`` [N]."""
        self.integral = float(np.clip(integral_n, *self.limits))

    def thrust(self, z_sp: float, vz_sp: float, z: float, vz: float, dt: float) -> float:
        """Thrust [N] within the vehicle's bounds."""
        g = self.g
        e = z_sp - z
        f = self.v.f_eq + g.kp_z * e + self.integral + g.kd_z * (vz_sp - vz)
        sat = min(max(f, self.v.f_min), self.v.f_max)
        if g.ki_z > 0.0 and (sat == f or (f > sat) != (e > 0.0)):
            self.integral = float(np.clip(self.integral + g.ki_z * e * dt, *self.limits))
        return sat

    def bumpless_integral(self, u_thrust: float, z_sp: float, vz_sp: float, z: float,
                          vz: float) -> float:
        """The integral [N] that makes :meth:`thrust` return ``u_thrust`` now."""
        g = self.g
        return u_thrust - self.v.f_eq - g.kp_z * (z_sp - z) - g.kd_z * (vz_sp - vz)


#: Height band above cable length over which the swing damping fades in [m].
SWING_FADE_M = 0.1


class LateralHold:
    """PD on x and y toward a point, plus swing damping, as (phi_ref, theta_ref) [rad].

    Positive theta accelerates +x and positive phi accelerates -y (Eq. 2-1), and
    ``phi_L > 0`` puts the load at +x, ``theta_L > 0`` at +y (Eq. 2-16).

    Swing damping needs a hanging load. Less than a cable length above the floor the load
    lies on it, and the "swing angles" measured from the two positions are those of a slack
    cable: with the quadrotor a few centimetres beside the load they grow towards 90 deg as
    it descends onto it, and damping them pushes it further sideways (in the simulator a
    landing slid 0.2-1 m in its last metre, at the 5 deg tilt bound). With ``ground_z_m``
    the damping is off below ``ground_z_m + l`` and fades in over :data:`SWING_FADE_M`.

    Args:
        vehicle: Tilt bound and cable length l.
        gains: PD and swing-damping gains.
        ground_z_m: World z of the quadrotor standing on the floor [m]; None: always damp.
    """

    def __init__(self, vehicle: VehicleParams, gains: HoverGains,
                 ground_z_m: Optional[float] = None):
        self.g = gains
        self.lim = min(gains.max_angle_rad, vehicle.angle_max)
        self.l = vehicle.l
        self.ground_z_m = ground_z_m

    def swing_weight(self, z: float) -> float:
        """Share of the swing damping at quadrotor height ``z`` [m]: 0 with the load on the
        floor, 1 once it hangs :data:`SWING_FADE_M` clear of that height."""
        if self.ground_z_m is None:
            return 1.0
        h = float(z) - self.ground_z_m - self.l
        return min(max(h / SWING_FADE_M, 0.0), 1.0)

    def angles(self, target_xy: Sequence[float], xi: np.ndarray) -> tuple:
        g = self.g
        w = self.swing_weight(xi[2])
        ax = (g.kp_xy * (target_xy[0] - xi[0]) - g.kd_xy * xi[5]
              + w * (g.k_swing_rate * xi[9] - g.k_swing_angle * xi[4]))
        ay = (g.kp_xy * (target_xy[1] - xi[1]) - g.kd_xy * xi[6]
              + w * (g.k_swing_rate * xi[8] - g.k_swing_angle * xi[3]))
        theta = min(max(ax, -self.lim), self.lim)
        phi = min(max(-ay, -self.lim), self.lim)
        return phi, theta


def _check(est: StateEstimate) -> np.ndarray:
    xi = np.asarray(est.xi, dtype=float)
    if xi.shape != (14,):
        raise ShapeError(f'estimate xi: expected shape (14,), got {xi.shape}')
    return xi


class HoverController:
    """Take-off and hover: climb at ``climb_rate_mps`` to the reference altitude, hold x/y.

    Args:
        vehicle: Masses (f_eq) and bounds.
        gains: See :class:`HoverGains`.
        ts: Nominal control period [s], used for the first step after a reset.
        ground_z_m: Floor height for the swing damping (:class:`LateralHold`); None: always.
    """

    def __init__(self, vehicle: VehicleParams, gains: HoverGains, ts: float = 0.01,
                 ground_z_m: Optional[float] = None):
        self.v = vehicle
        self.gains = gains
        self.ts = ts
        self.alt = AltitudeLoop(vehicle, gains)
        self.lat = LateralHold(vehicle, gains, ground_z_m)
        self.z_sp: Optional[float] = None
        self._last: Optional[float] = None

    def reset(self, est: Optional[StateEstimate] = None) -> None:
        """Start the altitude set point at the estimated altitude, integral at zero."""
        self.alt.reset(0.0)
        self.z_sp = None if est is None else float(_check(est)[2])
        self._last = None

    def _dt(self, stamp: float) -> float:
        dt = self.ts if self._last is None else stamp - self._last
        self._last = stamp
        # A late or repeated estimate must neither integrate backwards nor jump the ramp.
        return min(max(dt, 0.0), 5.0 * self.ts)

    def compute(self, est: StateEstimate, ref: Reference) -> Command:
        """Command toward ``ref.position`` (x/y held, z approached at the climb rate)."""
        xi = _check(est)
        dt = self._dt(est.stamp)
        if self.z_sp is None:
            self.z_sp = float(xi[2])
        step = self.gains.climb_rate_mps * dt
        dz = min(max(float(ref.position[2]) - self.z_sp, -step), step)
        self.z_sp += dz
        vz_sp = dz / dt if dt > 0.0 else 0.0
        f = self.alt.thrust(self.z_sp, vz_sp, xi[2], xi[7], dt)
        phi, theta = self.lat.angles(ref.position, xi)
        return Command(f, phi, theta, ref.yaw, est.stamp, status='hover')


class TouchdownDetector:
    """Touchdown when the vehicle is at ground height, or when the ground stops its descent.

    The second test does not need ``ground_z_m`` to be right: the descending set point keeps
    going down, so a vehicle standing still ``stall_error_m`` above its set point for
    ``touchdown_hold_s`` is held up by something, the ground.
    """

    def __init__(self, params: LandingParams):
        self.p = params
        self._since: Optional[float] = None
        self.touched = False
        self.reason = ''

    def reset(self) -> None:
        self._since = None
        self.touched = False
        self.reason = ''

    def update(self, stamp: float, z: float, vz: float, z_sp: float) -> bool:
        """Feed one estimate; returns True once touchdown is detected (and stays True)."""
        if self.touched:
            return True
        p = self.p
        if z - p.ground_z_m <= p.touchdown_height_m:
            self.touched = True
            self.reason = (f'at ground height (z {z:.3f} m <= {p.ground_z_m:.3f} + '
                           f'{p.touchdown_height_m:.3f} m)')
            return True
        if z_sp - z <= -p.stall_error_m and abs(vz) <= p.touchdown_speed_mps:
            if self._since is None:
                self._since = stamp
            if stamp - self._since >= p.touchdown_hold_s:
                self.touched = True
                self.reason = (f'descent stopped at z {z:.3f} m, {z - z_sp:.2f} m above the '
                               f'set point for {p.touchdown_hold_s:.2f} s')
                return True
        else:
            self._since = None
        return False


class SpoolDown:
    """Thrust ramp from the last flying command to idle thrust after touchdown.

    Touchdown is declared ``landing.touchdown_height_m`` above the floor; cutting to idle
    thrust there drops the vehicle the rest of the way (measured in the simulator: 0.5-0.6 m/s
    at the floor against a 0.2 m/s descent). Like an autopilot's spool-down after its land
    detector, the thrust instead falls at a fixed rate, hover thrust to ``f_min`` in
    ``spool_down_s``. The rate, not the duration, is fixed, so a ramp handed from the landing
    law to the idle law continues at the same slope.

    Args:
        vehicle: ``f_eq`` (hover thrust with the load) and ``f_min`` [N].
        spool_down_s: Hover thrust to ``f_min`` in this time [s]; 0 cuts at once.
    """

    def __init__(self, vehicle: VehicleParams, spool_down_s: float):
        self.f_min = vehicle.f_min
        self.rate = (math.inf if spool_down_s <= 0.0
                     else max(vehicle.f_eq - vehicle.f_min, 0.0) / spool_down_s)
        self._t0: Optional[float] = None
        self._f0 = self.f_min

    @property
    def started(self) -> bool:
        return self._t0 is not None

    def reset(self) -> None:
        self._t0 = None

    def start(self, stamp: float, thrust: float) -> None:
        """Begin the ramp at ``stamp`` [s] from ``thrust`` [N] (never from below ``f_min``)."""
        self._t0 = float(stamp)
        self._f0 = max(float(thrust), self.f_min) if math.isfinite(thrust) else self.f_min

    def thrust(self, stamp: float) -> float:
        """Thrust [N] at ``stamp``: ``f_min`` before a start and once the ramp is done."""
        if self._t0 is None or math.isinf(self.rate):
            return self.f_min
        return max(self.f_min, self._f0 - self.rate * max(0.0, stamp - self._t0))


class LandingController:
    """Slow descent with touchdown detection; an open-loop descent without an estimate.

    Closed loop: the altitude set point starts at the altitude where landing began and falls
    at ``rate_mps``; the altitude loop tracks it (velocity feed-forward ``-rate``) while x/y
    are held where landing began. After touchdown the thrust spools down to
    ``bounds.thrust_min_n`` (:class:`SpoolDown`, ``landing.spool_down_s``).

    Open loop (:meth:`open_loop`, for when the estimate is stale): thrust
    ``open_loop_thrust_ratio * f_eq`` with zero tilt for
    :meth:`LandingParams.open_loop_duration` of the last known height, then minimum thrust.
    """

    def __init__(self, vehicle: VehicleParams, gains: HoverGains, params: LandingParams,
                 ts: float = 0.01):
        self.v = vehicle
        self.p = params
        self.ts = ts
        self.alt = AltitudeLoop(vehicle, gains)
        self.lat = LateralHold(vehicle, gains, params.ground_z_m)
        self.detector = TouchdownDetector(params)
        self.spool = SpoolDown(vehicle, params.spool_down_s)
        self._last_thrust = vehicle.f_eq
        self.hold_xy = np.zeros(2)
        self.z0 = 0.0
        self.t0: Optional[float] = None
        self._last: Optional[float] = None
        self._ol_start: Optional[float] = None
        self._ol_duration = 0.0

    @property
    def touched_down(self) -> bool:
        return self.detector.touched

    def reset(self, est: StateEstimate, u_last: Optional[Sequence[float]] = None) -> None:
        """Begin a descent from the estimate, keeping the thrust trim of the last command."""
        xi = _check(est)
        self.detector.reset()
        self.spool.reset()
        self._last_thrust = self.v.f_eq if u_last is None else float(u_last[0])
        self.hold_xy = xi[0:2].copy()
        self.z0 = float(xi[2])
        self.t0 = est.stamp
        self._last = None
        self._ol_start = None
        integral = 0.0
        if u_last is not None:
            # The integral takes over the trim of the law before; the descent's velocity
            # feed-forward is left out so that the thrust dips to start the descent instead
            # of the integral carrying (and slowly unwinding) that dip.
            integral = self.alt.bumpless_integral(float(u_last[0]), self.z0, xi[7], xi[2],
                                                  xi[7])
        self.alt.reset(integral)

    def set_point(self, stamp: float) -> float:
        """Altitude set point [m] at ``stamp``."""
        t0 = stamp if self.t0 is None else self.t0  # (a descent may begin at t = 0.0)
        return self.z0 - self.p.rate_mps * max(0.0, stamp - t0)

    def compute(self, est: StateEstimate, yaw: float = 0.0) -> Command:
        """Closed-loop descent command for this estimate."""
        xi = _check(est)
        if self.t0 is None:
            self.reset(est)
        self._ol_start = None
        dt = self.ts if self._last is None else min(max(est.stamp - self._last, 0.0),
                                                    5.0 * self.ts)
        self._last = est.stamp
        z_sp = self.set_point(est.stamp)
        if self.detector.update(est.stamp, xi[2], xi[7], z_sp):
            return self._landed(est.stamp, yaw)
        f = self.alt.thrust(z_sp, -self.p.rate_mps, xi[2], xi[7], dt)
        self._last_thrust = f
        phi, theta = self.lat.angles(self.hold_xy, xi)
        return Command(f, phi, theta, yaw, est.stamp, status='landing')

    def _landed(self, stamp: float, yaw: float) -> Command:
        if not self.spool.started:
            self.spool.start(stamp, self._last_thrust)
        return Command(self.spool.thrust(stamp), 0.0, 0.0, yaw, stamp, status='landed')

    def reset_open_loop(self) -> None:
        """Forget an earlier descent (and its touchdown) before a new open-loop one."""
        self.detector.reset()
        self.spool.reset()
        self._ol_start = None

    def open_loop(self, now: float, height_m: float, yaw: float = 0.0) -> Command:
        """Open-loop descent command at time ``now`` [s] from ``height_m`` above ground."""
        if self._ol_start is None:
            self._ol_start = now
            self._ol_duration = self.p.open_loop_duration(height_m, self.v.g)
            # A later estimate restarts the closed loop from scratch.
            self.t0 = None
        if self.detector.touched:
            # A touchdown the closed loop saw before the estimate went: that one is real.
            return self._landed(now, yaw)
        # Without an estimate nothing proves a touchdown, so the thrust is never cut here:
        # below hover thrust a vehicle on the floor stays there, and one still in the air
        # keeps sinking slowly. Only a kill (or the autopilot's land detector) stops it.
        self._last_thrust = self.p.open_loop_thrust_ratio * self.v.f_eq
        status = ('landing_open_loop' if now - self._ol_start < self._ol_duration
                  else 'landing_open_loop_hold')
        return Command(self._last_thrust, 0.0, 0.0, yaw, now, status=status)


class IdleLaw:
    """Motors armed on the ground: minimum thrust, zero tilt.

    Entered from a landing, it first finishes the landing's spool-down (:meth:`spool_from`).

    Args:
        vehicle: ``f_min`` and ``f_eq`` [N].
        spool_down_s: The landing's ``landing.spool_down_s`` [s].
    """

    def __init__(self, vehicle: VehicleParams, spool_down_s: float = 0.0):
        self.v = vehicle
        self.spool = SpoolDown(vehicle, spool_down_s)

    def spool_from(self, stamp: float, thrust: float) -> None:
        """Continue a spool-down from ``thrust`` [N] at ``stamp`` [s] (the last command)."""
        self.spool.start(stamp, thrust)

    def reset(self) -> None:
        """Idle thrust at once (entered from Off, or after a spool-down)."""
        self.spool.reset()

    def compute(self, stamp: float, yaw: float = 0.0) -> Command:
        return Command(self.spool.thrust(stamp), 0.0, 0.0, yaw, stamp, status='idle')


def bumpless_start(controller, est: StateEstimate, ref: Reference,
                   u_last: Optional[Sequence[float]]) -> None:
    """Reset an LQI/MPC-I/MPC-du/LTV MPC controller so its first command equals ``u_last``.

    MPC-du and the LTV MPC restart Eq. 3-18 from ``u_last``. LQI and MPC-I get the position
    integral v that makes the (unconstrained) law return ``u_last`` at this estimate: ``K_v v =
    -(u_last - u_eq) - K_xi x_fb``, where x_fb is ``xi - xi_ref`` (error feedback) or ``xi``
    (position feedback). v is stored one step of error early, because the next compute adds it.

    Args:
        controller: An ``LQIController``, ``MPCIController``, ``MPCDuController`` or
            ``LTVMPCController``.
        est: The estimate at the hand-over.
        ref: The reference at the hand-over.
        u_last: Last applied [f, phi_ref, theta_ref], or None (plain reset).
    """
    if controller.kind in ('mpc_du', 'ltv_mpc'):
        # Neither has an integral: the applied input they integrate restarts from u_last.
        controller.reset(None if u_last is None else np.asarray(u_last, dtype=float))
        return
    controller.reset()
    if u_last is None:
        return
    xi = _check(est)
    K = controller.K
    x_fb = xi - ref.xi_ref() if controller.params.feedback == 'error' else xi
    rhs = -(np.asarray(u_last, dtype=float) - controller.vehicle.u_eq) - K[:, :14] @ x_fb
    v = np.linalg.lstsq(K[:, 14:17], rhs, rcond=None)[0]
    controller.integral.v = v - (xi[0:3] - ref.position)
    controller.integral.started = True
