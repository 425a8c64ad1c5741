# Parameter schema, group 'controller' (generate_parameter_library layout; slungload_ros/params/schema.py).
controller:
  controller:
    type:
      type: string
      default_value: mpc_du
      description: 'Formulation: lqi, mpc_i, mpc_du or ltv_mpc (the estimator adds disturbance states
        for mpc_du and ltv_mpc)'
      validation:
        one_of<>: [[lqi, mpc_i, mpc_du, ltv_mpc]]
    feedback:
      type: string
      default_value: error
      description: error (xi - xi_ref, Eq. 3-9) or position (xi)
      validation:
        one_of<>: [[error, position]]
    horizon:
      type: int
      default_value: 20
      description: MPC horizon N [steps]
      validation:
        bounds<>: [1, 200]
    discretisation:
      type: string
      default_value: zoh
      description: zoh (exact) or euler (the thesis's I + Ts Ac)
      validation:
        one_of<>: [[zoh, euler]]
    q_diag:
      type: double_array
      default_value: [50.0, 50.0, 10.0, 100.0, 100.0, 1.0, 1.0, 1.0, 10.0, 10.0, 0.001, 0.001, 0.001,
        0.001]
      description: State weight Q diagonal (14) or matrix (196) of LQI, MPC-I and the LTV MPC
    mpc_du_q_diag:
      type: double_array
      default_value: [50.0, 50.0, 10.0, 100.0, 100.0, 1.0, 1.0, 1.0, 100.0, 100.0, 0.001, 0.001, 0.001,
        0.001]
      description: State weight Q diagonal (14) or matrix (196) of MPC-du (the thesis's Q but for the
        swing rates, 100 for 10, chosen over the robust set)
    r_diag:
      type: double_array
      default_value: [1.0, 10000.0, 10000.0]
      description: Input weight R diagonal (3) or matrix (9)
    qi_diag:
      type: double_array
      default_value: [0.001, 0.001, 0.001]
      description: Integral weight Qi diagonal (3) or matrix (9)
    qu_diag:
      type: double_array
      default_value: [0.0, 1000.0, 1000.0]
      description: MPC-du weight on the input states (3) or matrix (9)
    du_constraint:
      type: string
      default_value: soft
      description: 'MPC-du bounds: soft (exact penalty) or first_step (thesis)'
      validation:
        one_of<>: [[soft, first_step]]
    slack_weight:
      type: double
      default_value: 10000.0
      description: Exact-penalty weight rho of the soft MPC-du slack
      validation:
        bounds<>: [1.0e-09, 1000000000000.0]
    du_max:
      type: double_array
      default_value: [0.0, 0.0, 0.0]
      description: Slew bound on |du| per step (3 values, 0 = none)
    shaping:
      max_speed_mps:
        type: double
        default_value: 1.0
        description: Peak speed of the minimum-jerk set-point path to each new target (0 = no limit)
          [m/s]
        validation:
          bounds<>: [0.0, 100.0]
      max_accel_mps2:
        type: double
        default_value: 1.2
        description: 'Peak acceleration of the minimum-jerk set-point path (0 = no limit; both 0: steps)
          [m/s^2]'
        validation:
          bounds<>: [0.0, 100.0]
    integral_hold:
      zone_m:
        type: double
        default_value: 0.05
        description: 'LQI/MPC-I: an axis whose set point moved integrates again once within this of it
          (0 = off, the thesis) [m]'
        validation:
          bounds<>: [0.0, 10.0]
      max_hold_s:
        type: double
        default_value: 3.0
        description: 'LQI/MPC-I: integration resumes at the latest this long after the set point stopped
          [s]'
        validation:
          bounds<>: [0.001, 60.0]
    planner:
      swing_max_rad:
        type: double
        default_value: 0.1745329252
        description: 'Trajectory planner: bound on the cable angle from the vertical along the plan
          (10 deg) [rad]'
        validation:
          bounds<>: [0.001, 1.0]
      swing_margin_rad:
        type: double
        default_value: 0.0087266463
        description: 'Trajectory planner: the plan keeps this far inside swing_max_rad, room for the
          tracking error (0.5 deg) [rad]'
        validation:
          bounds<>: [0.0, 0.5]
      intervals:
        type: int
        default_value: 40
        description: 'Trajectory planner: multiple-shooting intervals of one leg [1]'
        validation:
          bounds<>: [4, 400]
      duration_s:
        type: double
        default_value: 0.0
        description: 'Trajectory planner: given leg duration, used when not shorter than the minimum
          time (0 = minimum time) [s]'
        validation:
          bounds<>: [0.0, 600.0]
      bound_margin:
        type: double
        default_value: 0.85
        description: 'Trajectory planner: fraction of the tilt bound the plan may use; the rest is left
          to the feedback [1]'
        validation:
          bounds<>: [0.1, 1.0]
      thrust_band:
        type: double
        default_value: 0.15
        description: 'Trajectory planner: the thrust of the plan stays within this fraction of the hover thrust
          (and within bounds.thrust_*), so that it tilts to accelerate rather than climbs [1]'
        validation:
          bounds<>: [0.01, 1.0]
      altitude_band_m:
        type: double
        default_value: 0.05
        description: 'Trajectory planner: the quadrotor stays within this of the altitudes of the start
          and the goal (between them on a climb) [m]'
        validation:
          bounds<>: [0.0, 10.0]
      rate_weight:
        type: double
        default_value: 0.01
        description: 'Trajectory planner: weight beside the time of the squared input changes per
          interval (thrust in N, angles in tilt bounds), for a smooth plan [s]'
        validation:
          bounds<>: [0.0, 1000.0]
      time_limit_s:
        type: double
        default_value: 4.0
        description: 'Trajectory planner: wall-time limit of one solve; over it the leg falls back to
          minimum-jerk shaping (config/evaluate.yaml: 1 s offline; the graph allows more, its
          planning process gets what the real-time nodes leave) [s]'
        validation:
          bounds<>: [0.01, 60.0]
      max_iter:
        type: int
        default_value: 300
        description: 'Trajectory planner: Ipopt iteration limit [1]'
        validation:
          bounds<>: [1, 100000]
    plan_worker:
      timeout_s:
        type: double
        default_value: 10.0
        description: 'ltv_mpc in the graph: a leg whose plan has not come from the planning process this
          long after the request flies the minimum-jerk shaped set point instead; the set point holds
          while it waits [s]'
        validation:
          bounds<>: [0.1, 60.0]
      nice:
        type: int
        default_value: 0
        description: 'ltv_mpc in the graph: niceness of the planning process, which runs time-shared
          (SCHED_OTHER) even under a real-time controller, so that the 100 Hz nodes run first; higher
          values starve it on a busy host and its legs time out [1]'
        validation:
          bounds<>: [0, 19]
      min_distance_m:
        type: double
        default_value: 0.05
        description: 'ltv_mpc in the graph: a new target closer than this to the set point is reached
          along the minimum-jerk shaped set point, without a plan [m]'
        validation:
          bounds<>: [0.0, 100.0]
      path_period_s:
        type: double
        default_value: 0.05
        description: 'ltv_mpc in the graph: spacing of the poses of the planned path on control/plan
          (the plan itself is sampled at the control period) [s]'
        validation:
          bounds<>: [0.01, 10.0]
      plan_ahead:
        type: bool
        default_value: true
        description: 'ltv_mpc in the graph: plan the next leg of the mission''s plan (mission/plan)
          while the vehicle hovers or dwells at a waypoint, so that the leg starts on its plan
          without waiting for the planner'
      ahead_max_offset_m:
        type: double
        default_value: 0.1
        description: 'ltv_mpc in the graph: a plan made ahead is flown only when the vehicle is
          this close to the point it plans from (the plan starts at rest there) when its leg starts;
          else the leg is planned from where the vehicle is [m]'
        validation:
          bounds<>: [0.0, 1.0]
      ahead_keep_mass_ratio:
        type: double
        default_value: 0.02
        description: 'ltv_mpc in the graph: plans made ahead are kept when the load is identified
          (the LTV MPC is rebuilt) if the quadrotor and load masses differ from those planned for by
          less than this fraction and the cable by less than ahead_keep_cable_m; else they are made
          again for the identified load [1]'
        validation:
          bounds<>: [0.0, 0.5]
      ahead_keep_cable_m:
        type: double
        default_value: 0.01
        description: 'ltv_mpc in the graph: see ahead_keep_mass_ratio [m]'
        validation:
          bounds<>: [0.0, 0.5]
    aggressive:
      angle_max_rad:
        type: double
        default_value: 0.3490658504
        description: 'ltv_mpc and its planner: bound on |phi_ref| and |theta_ref| in place of
          bounds.angle_max_rad (20 deg; the thesis flew 5 deg) [rad]'
        validation:
          bounds<>: [0.001, 0.7854]
    ltv:
      swing_slack_weight:
        type: double
        default_value: 1000.0
        description: 'ltv_mpc: exact-penalty weight of the soft swing bound (controller.planner.swing_max_rad
          plus swing_margin_rad) [1/rad]'
        validation:
          bounds<>: [1.0e-09, 1000000000000.0]
      swing_margin_rad:
        type: double
        default_value: 0.0
        description: 'ltv_mpc: its soft swing bound lies this far outside controller.planner.swing_max_rad
          [rad]'
        validation:
          bounds<>: [0.0, 1.0]
  solver:
    qp:
      type: string
      default_value: proxsuite
      description: 'QP solver of MPC-I and MPC-du: proxsuite (ProxSuite dense, any constraints) or active_set (core/box_qp.py: bounds only, no du_max; the same optimum to about eps_abs, and far faster at long horizons: docs/results.md)'
      validation:
        one_of<>: [[proxsuite, active_set]]
    eps_abs:
      type: double
      default_value: 1.0e-06
      description: ProxSuite absolute tolerance
      validation:
        bounds<>: [1.0e-15, 1.0]
    max_iter:
      type: int
      default_value: 200
      description: ProxSuite iteration limit
      validation:
        bounds<>: [1, 100000]
    time_budget_ms:
      type: double
      default_value: 8.0
      description: A solve using more CPU time is counted as an overrun (solver diagnostics WARN); its
        solution is still used [ms]
      validation:
        bounds<>: [0.001, 1000.0]
    warm_start:
      type: bool
      default_value: true
      description: Warm-start each solve from the shifted previous solution
  hover_law:
    kp_z:
      type: double
      default_value: 4.0
      description: Hover law altitude gain [N/m]
      validation:
        bounds<>: [1.0e-06, 1000.0]
    ki_z:
      type: double
      default_value: 1.0
      description: Hover law altitude integral gain [N/(m s)]
      validation:
        bounds<>: [0.0, 1000.0]
    kd_z:
      type: double
      default_value: 3.0
      description: Hover law vertical velocity damping [N s/m]
      validation:
        bounds<>: [1.0e-06, 1000.0]
    kp_xy:
      type: double
      default_value: 0.1
      description: Hover law tilt per metre of position error [rad/m]
      validation:
        bounds<>: [0.0, 10.0]
    kd_xy:
      type: double
      default_value: 0.15
      description: Hover law tilt per m/s of velocity [rad s/m]
      validation:
        bounds<>: [0.0, 10.0]
    k_swing_rate:
      type: double
      default_value: 0.05
      description: Hover law swing-rate damping [rad per rad/s]
      validation:
        bounds<>: [-10.0, 10.0]
    k_swing_angle:
      type: double
      default_value: 0.2
      description: Hover law swing-angle phase lead [rad per rad]
      validation:
        bounds<>: [-10.0, 10.0]
    max_angle_rad:
      type: double
      default_value: 0.0872664626
      description: Hover law tilt bound (bounds.angle_max_rad also applies) [rad]
      validation:
        bounds<>: [0.0001, 1.5708]
