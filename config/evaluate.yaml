# Closed-loop evaluation without ROS (`slungload evaluate`, `slungload table`).
# Scenarios follow Sec. 3-8; the thesis gives no numbers for its ramp disturbance
# (Fig. 3-8 to 3-10), so the ramp below is this project's choice.
evaluate:
  ros__parameters:
    evaluate:
      plant_hz: 1000.0           # RK4 integration of the nonlinear plant
      plant_kernel: compiled     # or python: core/model.py's steps (the same numbers, slower)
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
      transport:
        # `slungload evaluate --scenario transport` (issue 16): one rest-to-rest leg with no
        # initial swing, the plant 10 % heavier (mass_mismatch) and its pivot 2 cm off.
        start_m: [0.0, 0.0, 1.0]
        direction: [1.0, 1.0, 0.0]   # diagonal, as the step of Table 3-1
        distance_m: 1.8              # the default plan's longest leg
        # Hover first, as a flight does between take-off and its first leg: the filter's
        # thrust-disturbance estimate (estimator.qd_diag) takes ~10 s to take up the 10 %
        # heavier quadrotor; moving after 1 s met it at 2 % of its value, 7-12 cm low.
        t_move_s: 15.0
        duration_s: 12.0             # simulated after the move starts [s]
        pivot_offset_m: [0.02, 0.0, 0.0]  # body FLU, unknown to the controller
      disturbance:
        start_m: [0.0, 0.0, 1.0]
        ramp_start_s: 5.0        # ramp on phi_ref begins
        ramp_end_s: 15.0         # ... reaches its amplitude
        off_s: 20.0              # ... and is removed
        amplitude_rad: 0.0349066 # 2 deg
        duration_s: 40.0
      robust:
        # `slungload evaluate --robust`: one case per mismatch below, each on top of the
        # nominal run (docs/design.md, "Robust evaluation"). This project's choice of set.
        attitude_bandwidth_factors: [0.8, 1.2]  # plant attitude 20 % slower, 20 % faster
        attitude_delay_s: 0.02                  # ... with the command 20 ms late
        mocap_latency_s: 0.02                   # mocap 20 ms old when the filter takes it
        mocap_noise_m: 0.001                    # ... with 1 mm noise per marker
        cable_length_factors: [0.8, 1.2]        # plant cable 20 % shorter, 20 % longer
        load_mass_factor: 2.0                   # plant load twice the model's
        pivot_offset_m: [0.02, 0.02, -0.05]     # suspension point off the centre of mass
    controller:
      planner:
        # The offline target: a leg plans within 1 s on this machine (the graph's
        # controller allows 4 s: its planning process gets what the real-time nodes leave).
        time_limit_s: 1.0
    metrics:
      # The definitions of the transport figures (slungload_ros/core/transport_metrics.py).
      residual_window_s: 2.0     # residual swing: largest cable angle this long after arrival
      arrival_tolerance_m: 0.05  # arrival: quadrotor this close to the target, and staying
      arrival_swing_deg: 1.0     # ... with the cable angle below this
      delivery_window_s: 1.0     # delivery error: mean position over the leg's last second
      altitude_band_m: 0.02      # altitude recovered: back within this of its set point
      bound_margin: 0.005        # an input within 0.5 % of its range of a bound is at it
