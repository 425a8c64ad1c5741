"""Field names of the graph's JointState topics, in order (msg_docs/topics.md).

No rclpy here: the nodes publish with these names and the ROS-free tools (the flight report
of ``slungload plot``) read bags with the same ones.
"""

from ..core.model import STATE_NAMES

__all__ = ['STATE_FIELDS', 'COMMAND_NAMES', 'SOLVER_NAMES']

#: estimator/state: the 14 model states, then u_hat and d (MPC-du; nan without them), then
#: what the estimate is built on: the age of its newest motion-capture correction [s] and its
#: health code (core/estimator.py HEALTH_CODES: 0 measured, 1 predicting, 2 lost).
STATE_FIELDS = tuple(STATE_NAMES) + ('u_hat_thrust', 'u_hat_phi', 'u_hat_theta',
                                     'd_thrust', 'd_phi', 'd_theta', 'mocap_age_s', 'health')
#: control/attitude_thrust.
COMMAND_NAMES = ('thrust_n', 'phi_ref_rad', 'theta_ref_rad', 'yaw_ref_rad')
#: control/solver (bags from before the set-point columns read those as nan).
SOLVER_NAMES = ('solve_time_ms', 'iterations', 'fallbacks_total', 'fallback', 'law',
                'set_point_x', 'set_point_y', 'set_point_z')
