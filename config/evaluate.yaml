# Closed-loop evaluation without ROS (`slungload evaluate`, `slungload table`).
# Scenarios follow Sec. 3-8; the thesis gives no numbers for its ramp disturbance
# (Fig. 3-8 to 3-10), so the ramp below is this project's choice.
evaluate:
  ros__parameters:
    evaluate:
      plant_hz: 1000.0           # RK4 integration of the nonlinear plant
      mocap_noise_m: 0.001       # std of each mocap marker position [m]
      attitude_noise_rad: 0.001  # std of roll/pitch telemetry [rad]
      seed: 1
      mass_mismatch: 0.1         # plant quadrotor mass = (1 + this) * model mass
      step:
        start_m: [0.0, 0.0, 1.0]
        step_m: [1.0, 1.0, 0.0]  # x_ref and y_ref step at constant altitude
        theta_l0_rad: 0.3141592654   # pi/10
        phi_l0_rad: -0.3141592654    # -pi/10
        t_step_s: 0.0
        duration_s: 30.0
      disturbance:
        start_m: [0.0, 0.0, 1.0]
        ramp_start_s: 5.0        # ramp on phi_ref begins
        ramp_end_s: 15.0         # ... reaches its amplitude
        off_s: 20.0              # ... and is removed
        amplitude_rad: 0.0349066 # 2 deg
        duration_s: 40.0
