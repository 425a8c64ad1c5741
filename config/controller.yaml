# Controllers (thesis Sec. 3-3, 3-4, 3-6). Weights are the thesis's.
# The formulation and the discretisation are read by the estimator too (disturbance states for
# mpc_du, the same discrete model): one `/**` block, so both nodes take them from one place.
/**:
  ros__parameters:
    controller:
      type: mpc_du               # lqi | mpc_i | mpc_du | ltv_mpc
      discretisation: zoh        # zoh (exact) | euler (the thesis's I + Ts Ac)
      aggressive:
        # ltv_mpc's tilt bound (phi_ref, theta_ref) in place of bounds.angle_max_rad: 20 deg,
        # against the 5 deg the thesis flew. Its achieved tilt is lower (the identified
        # attitude loops' DC gains are 0.73 roll, 0.55 pitch). Here for the drone bridge as
        # well: under ltv_mpc it clamps the commands to this bound, not to bounds.*.
        angle_max_rad: 0.3490658504
controller:
  ros__parameters:
    controller:
      feedback: error            # error (xi - xi_ref, Eq. 3-9) | position (xi)
      horizon: 20                # N (0.2 s at 100 Hz)
      # State weights [x y z thL phL dx dy dz dthL dphL xphi1 xphi2 xth1 xth2] of LQI, MPC-I
      # and the LTV MPC.
      q_diag: [50.0, 50.0, 10.0, 100.0, 100.0, 1.0, 1.0, 1.0, 10.0, 10.0, 1.0e-3, 1.0e-3, 1.0e-3, 1.0e-3]
      # MPC-du's: the thesis's, but 100 (not 10) on the swing rates. With 10 its swing after
      # settling is 2.6-2.8 deg with a faster attitude loop or a 20 % shorter cable; with 100
      # at most 0.53 deg over the whole robust set (docs/design.md, "Robust evaluation").
      mpc_du_q_diag: [50.0, 50.0, 10.0, 100.0, 100.0, 1.0, 1.0, 1.0, 100.0, 100.0, 1.0e-3, 1.0e-3, 1.0e-3, 1.0e-3]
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
      # swing of a step (MPC-du 8.1 -> 3.5 deg) for ~1 s more to arrival. Both 0: the
      # thesis's steps.
      shaping:
        max_speed_mps: 1.0       # peak set-point speed [m/s]
        max_accel_mps2: 1.2      # peak set-point acceleration [m/s^2] (atan(a/g) = 7 deg)
      # Conditional integration (not in the thesis): LQI and MPC-I (error feedback) stop
      # integrating an axis while its set point moves and until the vehicle arrives, so v does
      # not wind up over a leg (37 % -> 5 % overshoot offline with shaping). 0: the thesis.
      integral_hold:
        zone_m: 0.05             # an axis that moved integrates again within this [m]; 0 = off
        max_hold_s: 3.0          # ... or at the latest this long after its set point stopped [s]
      # Time-optimal transport (thesis Sec. 5-3, issue 16; docs/design.md "Time-optimal
      # transport"): ltv_mpc flies a plan of core/trajectory_planner.py with MPC-du
      # linearised along it. The other controllers ignore these keys.
      planner:
        swing_max_rad: 0.1745329252  # the swing limit: cable angle <= 10 deg (the thesis's goal)
        swing_margin_rad: 0.0087266463  # the plan keeps 0.5 deg inside it: the flown swing
                                 # peaks ~0.4 deg above the plan under the mismatched plant
        intervals: 40            # multiple-shooting intervals per leg
        duration_s: 0.0          # 0: minimum time; longer: that duration (never shorter)
        bound_margin: 0.85       # the plan tilts to 85 % of the bound; the rest is feedback's
        thrust_band: 0.15        # plan thrust within +-15 % of hover (tilts, does not climb)
        altitude_band_m: 0.05    # plan altitude within 5 cm of the start's and goal's
        rate_weight: 0.01        # smoothness beside the time [s]
        # Ipopt over this: the leg falls back to minimum-jerk shaping. Offline (evaluate) a
        # leg plans in 0.2-0.4 s within the schema's 1 s; in the graph the planning process
        # gets what the real-time nodes leave, on the 2-core station with the simulator
        # 25-40 % of a core, and the same solve took 0.65-1.7 s (measured).
        time_limit_s: 4.0
        max_iter: 300
      # In the graph the planning and condensing run in a process of their own
      # (io/plan_worker.py): in a thread they stalled the 100 Hz loop by 8-13 ms. Starved as
      # above, a plan came 2.1-3.9 s after its request (the set point holds meanwhile).
      plan_worker:
        timeout_s: 10.0          # no plan this long after the request: the leg is shaped
        nice: 0                  # time-shared, so every real-time node preempts it; nice 0
                                 # puts it ahead of the recorder (nice 10)
        min_distance_m: 0.05     # shorter moves go by the shaped set point, unplanned
        path_period_s: 0.05      # pose spacing of control/plan [s]
        plan_ahead: true         # plan the next leg of mission/plan during the hover or dwell
        ahead_max_offset_m: 0.1  # ... flown only if the leg starts this close to its start
        ahead_keep_mass_ratio: 0.02  # an identified load this close to the one planned for
        ahead_keep_cable_m: 0.01     # keeps the plans made ahead (else they are made again)
      ltv:
        swing_slack_weight: 1000.0   # exact penalty of the soft swing bound [1/rad]
        swing_margin_rad: 0.0        # soft swing bound = planner.swing_max_rad + this
    solver:
      qp: proxsuite              # or active_set: bounds only, for long horizons (docs/results.md)
      eps_abs: 1.0e-6
      max_iter: 200
      time_budget_ms: 8.0        # CPU time over this: counted as an overrun (WARN), still
                                 # used; max_iter bounds the work, a failed solve falls back
      warm_start: true
