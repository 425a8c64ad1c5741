# Parameter schema, group 'estimator' (generate_parameter_library layout; slungload_ros/params/schema.py).
estimator:
  estimator:
    q_diag:
      type: double_array
      default_value: [1.0, 1.0, 1.0, 0.1, 0.1, 100.0, 100.0, 100.0, 1.0, 1.0, 1.0e-05, 1.0e-05, 1.0e-05,
        1.0e-05]
      description: Process noise diagonal of the 14 states (or 196 matrix entries)
    r_diag:
      type: double_array
      default_value: [0.1, 0.1, 0.1, 0.01, 0.01, 0.0001, 0.0001]
      description: Measurement noise diagonal of [x y z thL phL phi theta] [m^2, rad^2]
    p0:
      type: double
      default_value: 1.0
      description: Initial covariance P0 = p0 * I
      validation:
        bounds<>: [1.0e-12, 1000000000000.0]
    qd_diag:
      type: double_array
      default_value: [1.0, 0.001, 0.001]
      description: Random-walk noise of the 3 input-disturbance states (MPC-du) [N^2, rad^2]
    swing_bias:
      tau_s:
        type: double
        default_value: 4.0
        description: 'Time constant of the average of the measured swing angles while the load must
          hang vertically, whose mean the filter takes as their bias (a cable hung off the centre of
          mass); 0 = off, the thesis [s]'
        validation:
          bounds<>: [0.0, 600.0]
      max_deg:
        type: double
        default_value: 3.0
        description: Largest swing-angle bias it may learn, per angle [deg]
        validation:
          bounds<>: [0.0, 30.0]
      max_speed_mps:
        type: double
        default_value: 0.05
        description: The suspension point counts as still below this estimated quadrotor speed [m/s]
        validation:
          bounds<>: [0.0, 10.0]
      max_rate_dps:
        type: double
        default_value: 3.0
        description: The load counts as hanging below this estimated swing rate, per angle [deg/s]
        validation:
          bounds<>: [0.0, 360.0]
      taut_ratio:
        type: double
        default_value: 0.9
        description: The cable is taut from this measured quadrotor-to-load distance over the cable
          length [-]
        validation:
          bounds<>: [0.1, 1.0]
    gain:
      type: string
      default_value: time_varying
      description: 'Kalman gain: time_varying or steady_state'
      validation:
        one_of<>: [[time_varying, steady_state]]
    max_age_s:
      type: double
      default_value: 0.1
      description: Measurements older than this w.r.t. the filter are rejected [s]
      validation:
        bounds<>: [0.0001, 10.0]
    measured_age_s:
      type: double
      default_value: 0.1
      description: Estimate health is measured while its newest motion-capture correction is at most
        this old [s]
      validation:
        bounds<>: [0.001, 10.0]
    max_prediction_s:
      type: double
      default_value: 0.5
      description: Past this without a motion-capture correction the estimate is lost [s]
      validation:
        bounds<>: [0.001, 10.0]
    gate_chi2:
      type: double
      default_value: 16.27
      description: Chi-square threshold (3 dof) of the position innovation gate; 0 = off
      validation:
        bounds<>: [0.0, 1000000.0]
    gate_sigma_m:
      type: double
      default_value: 0.03
      description: Position innovation sigma per axis right after a correction [m]
      validation:
        bounds<>: [0.0001, 10.0]
    gate_accel_mps2:
      type: double
      default_value: 1.0
      description: Unmodelled acceleration that widens the gate with the time since the last correction
        [m/s^2]
      validation:
        bounds<>: [0.0, 100.0]
  estimator_node:
    pair_tolerance_s:
      type: double
      default_value: 0.001
      description: Quad and load poses closer than this in stamp are one mocap frame [s]
      validation:
        bounds<>: [0.0, 1.0]
    phase_lock_ratio:
      type: double
      default_value: 0.75
      description: A mocap frame triggers a step once this * Ts has passed since the last step
      validation:
        bounds<>: [0.0, 1.0]
    ground_contact_m:
      type: double
      default_value: 0.03
      description: 'Standing on the floor within this of flight.ground_z_m: below hover thrust the filter
        predicts with hover thrust (0 = off) [m]'
      validation:
        bounds<>: [0.0, 1.0]
    command_timeout_s:
      type: double
      default_value: 0.1
      description: Predict with u_eq when the last command is older than this (Off, before the first
        command) [s]
      validation:
        bounds<>: [0.001, 60.0]
