"""The floor in the estimator's prediction (no ROS).

The model (Eq. 2-29) has no floor. With the idle thrust of an armed vehicle standing on the
ground it predicts a free fall, and only the motion-capture correction holds z in place, so
the filter settles with a vertical velocity of about -0.9 m/s, and the thrust-disturbance
state of MPC-du climbs to absorb the floor's push (4.4 N after 30 s, measured offline with the
default tuning). At take-off that disturbance then predicts a climb that is not there, and
MPC-du would start from a wrong ``u_hat``.

While the vehicle stands on the floor (estimated z within ``contact_m`` of
``flight.ground_z_m``) and the commanded thrust is below the hover thrust, the floor's normal
force carries the rest of the weight: the prediction uses the hover thrust, and the model
stays at rest. The floor can only push, so a thrust above hover (lift-off) is predicted as
commanded, and so is everything in the air.
"""

from dataclasses import dataclass

import numpy as np

from .errors import check_shape
from .params import checked_float

__all__ = ['GroundContact']


@dataclass(frozen=True)
class GroundContact:
    """Replaces the thrust the floor tops up, in the input the filter predicts with.

    Attributes:
        ground_z_m: World z of the quadrotor standing on the floor (``flight.ground_z_m``) [m].
        contact_m: Standing while z - ground_z_m is at most this [m]; 0 turns contact off.
        hover_thrust_n: Thrust that holds the vehicle and its load, f_eq [N].
    """

    ground_z_m: float
    contact_m: float
    hover_thrust_n: float

    def __post_init__(self):
        checked_float('flight.ground_z_m', self.ground_z_m)
        checked_float('estimator_node.ground_contact_m', self.contact_m, lo=0.0)
        checked_float('GroundContact.hover_thrust_n', self.hover_thrust_n, lo=0.0,
                      strict_lo=True)

    def supported(self, z: float, thrust_n: float) -> bool:
        """Whether the floor carries part of the weight at height ``z`` [m] and ``thrust_n``."""
        return (self.contact_m > 0.0 and z - self.ground_z_m <= self.contact_m
                and thrust_n < self.hover_thrust_n)

    def input(self, u, z: float) -> np.ndarray:
        """The input ``[f, phi_ref, theta_ref]`` to predict with at estimated height ``z``."""
        u = np.asarray(u, dtype=float)
        check_shape('u', u, (3,))
        if not self.supported(float(z), float(u[0])):
            return u
        out = u.copy()
        out[0] = self.hover_thrust_n
        return out
