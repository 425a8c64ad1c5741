# Controllers (thesis Sec. 3-3, 3-4, 3-6). Weights are the thesis's.
# The formulation and the discretisation are read by the estimator too (disturbance states for
# mpc_du, the same discrete model): one `/**` block, so both nodes take them from one place.
/**:
  ros__parameters:
    controller:
      type: mpc_du               # lqi | mpc_i | mpc_du
      discretisation: zoh        # zoh (exact) | euler (the thesis's I + Ts Ac)
controller:
  ros__parameters:
    controller:
      feedback: error            # error (xi - xi_ref, Eq. 3-9) | position (xi)
      horizon: 20                # N (0.2 s at 100 Hz)
      q_diag: [50.0, 50.0, 10.0, 100.0, 100.0, 1.0, 1.0, 1.0, 10.0, 10.0, 1.0e-3, 1.0e-3, 1.0e-3, 1.0e-3]
      r_diag: [1.0, 1.0e4, 1.0e4]
      qi_diag: [1.0e-3, 1.0e-3, 1.0e-3]
      # MPC-du weight on the input states [f phi theta] (not given in the thesis; chosen so
      # that MPC-du meets its Table 3-1 step response, 7 % overshoot, 6 s settling).
      qu_diag: [0.0, 1000.0, 1000.0]
      du_constraint: soft        # soft (exact-penalty slack) | first_step (thesis relaxation)
      slack_weight: 1.0e4        # rho of the exact penalty on the slack
      du_max: [0.0, 0.0, 0.0]    # optional slew bound per step; 0 = none
      # Trajectory generation (thesis Sec. 5-3; not in the thesis's flights): in Auto and Manual
      # the set point moves to each new mission/reference target along a minimum-jerk path
      # this fast at most, instead of stepping. On the default plan's 1.8 m leg it halves the
      # swing of a step (9.5 -> 4 deg) for ~1.5 s more to arrival. Both 0: the thesis's steps.
      shaping:
        max_speed_mps: 1.0       # peak set-point speed [m/s]
        max_accel_mps2: 1.2      # peak set-point acceleration [m/s^2] (atan(a/g) = 7 deg)
      # Conditional integration (not in the thesis): LQI and MPC-I (error feedback) stop
      # integrating an axis while its set point moves and until the vehicle arrives, so v does
      # not wind up over a leg (37 % -> 5 % overshoot offline with shaping). 0: the thesis.
      integral_hold:
        zone_m: 0.05             # an axis that moved integrates again within this [m]; 0 = off
        max_hold_s: 3.0          # ... or at the latest this long after its set point stopped [s]
    solver:
      qp: proxsuite              # or active_set: bounds only, for long horizons (docs/results.md)
      eps_abs: 1.0e-6
      max_iter: 200
      time_budget_ms: 8.0        # CPU time over this: counted as an overrun (WARN), still
                                 # used; max_iter bounds the work, a failed solve falls back
      warm_start: true
