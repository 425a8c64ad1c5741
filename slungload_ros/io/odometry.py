"""The numbers of estimator/odometry (nav_msgs/Odometry) from an estimate; no rclpy.

nav_msgs/Odometry carries the pose in the header frame (world) and the twist in the child
(body) frame, each with a row-major 6x6 covariance over (x, y, z, rot x, rot y, rot z).
The estimator has no yaw or rate states, so only the position and linear-velocity blocks are
filled; the rest stays 0 (unknown), as before.
"""

from dataclasses import dataclass
from typing import List, Sequence, Tuple

import numpy as np

__all__ = ['OdometryFields', 'odometry_fields']


@dataclass(frozen=True)
class OdometryFields:
    """The filled fields of an Odometry message."""

    #: Quadrotor position in the world frame (x, y, z) [m].
    position: Tuple[float, float, float]
    #: Quadrotor velocity in the body frame [m/s].
    velocity_body: Tuple[float, float, float]
    #: pose.covariance, 36 values, position variances on the diagonal [m^2].
    pose_covariance: List[float]
    #: twist.covariance, 36 values, the body-frame velocity covariance in the top left
    #: 3x3 block [m^2/s^2].
    twist_covariance: List[float]


def odometry_fields(xi: Sequence[float], variance: Sequence[float],
                    rot: np.ndarray) -> OdometryFields:
    """Odometry of a state estimate.

    Args:
        xi: The 14-state vector of Eq. 2-29 in core/model.py STATE_NAMES order (x_q, y_q,
            z_q, theta_l, phi_l, vx_q, vy_q, vz_q, ...) [m, rad, m/s, rad/s].
        variance: Diagonal of the state covariance, same order.
        rot: Body-to-world rotation R = Rz(psi) Ry(theta) Rx(phi) (Eq. 2-1) of the latest
            attitude.

    Returns:
        The position, the body-frame velocity R^T v and their covariances (the velocity
        variances rotated the same way, R^T diag(var) R).
    """
    xi = np.asarray(xi, dtype=float)
    var = np.asarray(variance, dtype=float)
    rot = np.asarray(rot, dtype=float)
    v_body = rot.T @ xi[5:8]
    pose_cov = [0.0] * 36
    for i in range(3):
        pose_cov[i * 7] = float(var[i])
    tcov = rot.T @ np.diag(var[5:8]) @ rot
    twist_cov = [0.0] * 36
    for i in range(3):
        for j in range(3):
            twist_cov[i * 6 + j] = float(tcov[i, j])
    return OdometryFields((float(xi[0]), float(xi[1]), float(xi[2])),
                          (float(v_body[0]), float(v_body[1]), float(v_body[2])),
                          pose_cov, twist_cov)
