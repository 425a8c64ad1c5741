"""What the estimator's dual-rate filter (core/estimator.py) is fed, and its steps; no rclpy.

:class:`FilterFeed` owns the filter and the lock that guards it, for a node whose callbacks
and clock thread feed it at once:

* motion capture: poses of both bodies paired by stamp (core/pose_pairing.py), turned into
  the measured output (x, y, z, theta_l, phi_l) with the swing angles of the cable
  (core/kinematics.py);
* attitude: the body-to-world rotation R = Rz(psi) Ry(theta) Rx(phi) (Eq. 2-1), whose third
  row [-s_theta, c_theta s_phi, c_theta c_phi] gives the measured (phi, theta);
* the input applied over the last period: the newest command, or u_eq before the first one
  and once commands stop for longer than the timeout; on the floor with idle thrust the
  floor carries the weight (core/ground_contact.py).
"""

import dataclasses
from dataclasses import dataclass
import math
import threading
from typing import Callable, Optional, Sequence, Tuple

import numpy as np

from .errors import SlungLoadError
from .estimator import ATTITUDE, MOCAP, DualRateKalman, StateEstimate
from .factory import build_estimator
from .ground_contact import GroundContact
from .kinematics import swing_angles
from .swing_bias import cable_taut
from .params import ControllerParams, EstimatorParams, VehicleParams, rates
from .pose_pairing import PosePairer

__all__ = ['FilterFeed', 'FilterStep', 'tilt_from_rotation']

Vec3 = Tuple[float, float, float]


def tilt_from_rotation(rot: np.ndarray) -> Tuple[float, float]:
    """Roll and pitch (phi, theta) [rad] of R = Rz(psi) Ry(theta) Rx(phi) (Eq. 2-1)."""
    phi = math.atan2(rot[2, 1], rot[2, 2])
    theta = -math.asin(min(max(rot[2, 0], -1.0), 1.0))
    return phi, theta


@dataclass(frozen=True)
class FilterStep:
    """One filter step and the attitude it was published with."""

    estimate: StateEstimate
    #: Diagonal of the covariance after the step (a copy).
    variance: np.ndarray
    #: Body-to-world rotation of the newest accepted attitude (identity before one).
    rot: np.ndarray
    #: Its quaternion (x, y, z, w), None before the first attitude.
    orientation: Optional[Tuple[float, float, float, float]]


class FilterFeed:
    """The filter, its inputs, and the lock that guards them.

    Args:
        kf: The dual-rate filter (core/factory.build_estimator).
        u_eq: Hover input (thrust [N], phi_ref, theta_ref [rad]), applied without commands.
        contact: Ground contact model of the floor.
        pair_tolerance_ns: Largest stamp difference of the two bodies of one frame [ns].
        command_timeout_ns: Age after which a command no longer counts as applied [ns].
        cable_length_m: The model's cable length, which says whether a frame's cable is
            taut (the swing bias learns only from those) [m].
        builder: Builds a filter with the same settings for another vehicle (an identified
            load); None: :meth:`build_filter` is refused.
    """

    def __init__(self, kf: DualRateKalman, u_eq: Sequence[float], contact: GroundContact,
                 pair_tolerance_ns: int, command_timeout_ns: int, cable_length_m: float,
                 builder: Optional[Callable[[VehicleParams], DualRateKalman]] = None):
        self.kf = kf
        self._builder = builder
        self.lock = threading.Lock()
        self.pairer = PosePairer(pair_tolerance_ns)
        self.contact = contact
        self.command_timeout_ns = int(command_timeout_ns)
        self._cable_m = float(cable_length_m)
        self._u_eq = np.array(u_eq, dtype=float)
        #: The newest command and when it arrived [ns] (None before the first).
        self.u = self._u_eq.copy()
        self.u_ns: Optional[int] = None
        self._orientation: Optional[Tuple[float, float, float, float]] = None
        self._rot = np.eye(3)

    @classmethod
    def from_params(cls, p: dict, vehicle: VehicleParams) -> 'FilterFeed':
        """The filter and its feed of the estimator node's parameters.

        The estimator knows the controller's type and discretisation only, which is all the
        model and the disturbance states depend on.

        Raises:
            ParameterError: An unknown controller.type or an invalid value.
        """
        ctrl = ControllerParams(kind=str(p['controller.type']), ts=1.0 / rates(p)[0],
                                discretisation=str(p['controller.discretisation']))
        est = EstimatorParams.from_params(p)
        kf = build_estimator(vehicle, ctrl, est)
        contact = GroundContact(float(p['flight.ground_z_m']),
                                float(p['estimator_node.ground_contact_m']), vehicle.f_eq)
        return cls(kf, vehicle.u_eq, contact,
                   int(float(p['estimator_node.pair_tolerance_s']) * 1e9),
                   int(float(p['estimator_node.command_timeout_s']) * 1e9), vehicle.l,
                   lambda v: build_estimator(v, ctrl, est))

    def build_filter(self, vehicle: VehicleParams) -> DualRateKalman:
        """A filter with this one's settings for another vehicle (slow: linearise, gains).

        Raises:
            SlungLoadError: The feed was given no builder.
        """
        if self._builder is None:
            raise SlungLoadError('FilterFeed: no filter builder (made without from_params)')
        return self._builder(vehicle)

    def adopt(self, kf: DualRateKalman, vehicle: VehicleParams) -> None:
        """Continue on ``kf``'s model and gains, built off the loop for ``vehicle`` (an
        identified load): a swap under the lock, the state carries over."""
        with self.lock:
            self.kf.adopt(kf)
            self._u_eq = np.array(vehicle.u_eq, dtype=float)
            self._cable_m = float(vehicle.l)
            if self.u_ns is None:
                self.u = self._u_eq.copy()
            self.contact = dataclasses.replace(self.contact, hover_thrust_n=vehicle.f_eq)

    def rotation(self) -> np.ndarray:
        """Body-to-world rotation of the newest accepted attitude (identity before one)."""
        return self._rot

    def add_pose(self, body: str, ns: int, pos: Vec3) -> Optional[Tuple[int, Vec3, Vec3]]:
        """A pose of 'quad' or 'load' at stamp ``ns`` [ns]: the completed (frame_ns, quad,
        load) pair, or None while its partner is missing."""
        return self.pairer.add(body, ns, pos)

    def add_mocap(self, frame_ns: int, quad: Vec3, load: Vec3) -> bool:
        """Add a paired frame as a measurement; False if the filter refused it (stale).

        Raises:
            SlungLoadError: The load is not where a cable from the quadrotor can hold it.
        """
        theta_l, phi_l = swing_angles(quad, load)
        with self.lock:
            taut = cable_taut(quad, load, self._cable_m, self.kf.params.swing_bias.taut_ratio)
            return self.kf.add_measurement(MOCAP, frame_ns * 1e-9,
                                           [quad[0], quad[1], quad[2], theta_l, phi_l], taut)

    def add_attitude(self, ns: int, rot: np.ndarray,
                     orientation: Tuple[float, float, float, float]) -> bool:
        """Add an attitude sample (R and its quaternion x, y, z, w) at ``ns`` [ns]."""
        phi, theta = tilt_from_rotation(rot)
        with self.lock:
            ok = self.kf.add_measurement(ATTITUDE, ns * 1e-9, [phi, theta])
            if ok:
                self._orientation = tuple(orientation)
                self._rot = rot
        return ok

    def set_command(self, u: np.ndarray, arrival_ns: int) -> None:
        """The newest command u, taken at ``arrival_ns`` [ns] (commands apply in arrival
        order, as the drone applies them)."""
        self.u = u
        self.u_ns = int(arrival_ns)

    def applied_input(self, now_ns: int) -> np.ndarray:
        """The input applied at ``now_ns``: the newest command, else u_eq."""
        if self.u_ns is None or now_ns - self.u_ns > self.command_timeout_ns:
            return self._u_eq
        return self.u

    def step(self, stamp_ns: int, now_ns: int) -> FilterStep:
        """Predict and correct to ``stamp_ns`` [ns] with the input applied at ``now_ns``."""
        with self.lock:
            u = self.contact.input(self.applied_input(now_ns), self.kf.x[2])
            est = self.kf.step(stamp_ns * 1e-9, u)
            return FilterStep(est, est.covariance_diag.copy(), self._rot.copy(),
                              self._orientation)
