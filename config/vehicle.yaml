# Shared vehicle parameters (thesis Sec. 2-2, 2-3, 3-4-2, 4-1-1, Eq. 4-1).
# Every node reads the `/**` block, so mass, cable and limits are defined once.
/**:
  ros__parameters:
    vehicle:
      mass_quad_kg: 0.451        # m_Q, Parrot AR.Drone 2.0 [kg]
      mass_load_kg: 0.045        # m_L [kg]
      cable_length_m: 1.12       # l, suspension point to load [m]
      gravity_mps2: 9.81         # g [m/s^2]
      yaw_rad: 0.0               # held heading psi_0, ENU [rad]
    attitude:
      # Identified closed-loop attitude (PID-FF + airframe), continuous time, Eq. 2-26/2-27.
      # a is the 2x2 A matrix row-major; b, c, k are the B, C and innovation-gain vectors.
      roll:
        a: [-1.909, 1.309, -6.528, -1.484]
        b: [-0.5616, -2.729]
        c: [-1.874, -0.007115]
        k: [-39.36, -179.7]
      pitch:
        a: [-2.188, 1.394, -5.690, 0.254]
        b: [-0.4533, -1.2230]
        c: [-2.564, -0.01674]
        k: [-38.64, -120.60]
    bounds:
      thrust_min_n: 0.4          # f_min [N]
      thrust_max_n: 8.0          # f_max [N]
      angle_max_rad: 0.0872664626  # |phi_ref|, |theta_ref| <= 5 deg [rad]
    rates:
      control_hz: 100.0          # estimator and controller, Ts = 10 ms
      mocap_hz: 50.0             # motion capture
      attitude_hz: 500.0         # attitude telemetry
    thrust_map:
      # Eq. 4-1: f_pprz = -71.2 f^2 + 1751 f - 497.5 on the Paparazzi 0..9600 scale.
      # `slungload thrust-map` refits it from thrust_table_B1.csv.
      coefficients: [-71.2, 1751.0, -497.5]
      scale_max: 9600.0
      f_range_n: [0.4, 8.0]
