# Parameter schema, group 'vehicle' (generate_parameter_library layout; slungload_ros/params/schema.py).
vehicle:
  vehicle:
    mass_quad_kg:
      type: double
      default_value: 0.451
      description: Quadrotor mass m_Q [kg]
      validation:
        bounds<>: [0.001, 100.0]
    mass_load_kg:
      type: double
      default_value: 0.045
      description: Load mass m_L [kg]
      validation:
        bounds<>: [0.0001, 100.0]
    cable_length_m:
      type: double
      default_value: 1.12
      description: Cable length l, suspension point to load [m]
      validation:
        bounds<>: [0.01, 100.0]
    gravity_mps2:
      type: double
      default_value: 9.81
      description: Gravity g [m/s^2]
      validation:
        bounds<>: [0.1, 100.0]
    yaw_rad:
      type: double
      default_value: 0.0
      description: Held heading psi_0, ENU [rad]
      read_only: true
      validation:
        bounds<>: [-3.1416, 3.1416]
  attitude:
    roll:
      a:
        type: double_array
        default_value: [-1.909, 1.309, -6.528, -1.484]
        description: Identified roll loop A (2x2, row-major), Eq. 2-26 [1/s]
      b:
        type: double_array
        default_value: [-0.5616, -2.729]
        description: Identified roll loop B (2), Eq. 2-26
      c:
        type: double_array
        default_value: [-1.874, -0.007115]
        description: Identified roll loop C (2), Eq. 2-26
      k:
        type: double_array
        default_value: [-39.36, -179.7]
        description: Identified roll innovation gain K (2), Eq. 2-26
    pitch:
      a:
        type: double_array
        default_value: [-2.188, 1.394, -5.69, 0.254]
        description: Identified pitch loop A (2x2, row-major), Eq. 2-27 [1/s]
      b:
        type: double_array
        default_value: [-0.4533, -1.223]
        description: Identified pitch loop B (2), Eq. 2-27
      c:
        type: double_array
        default_value: [-2.564, -0.01674]
        description: Identified pitch loop C (2), Eq. 2-27
      k:
        type: double_array
        default_value: [-38.64, -120.6]
        description: Identified pitch innovation gain K (2), Eq. 2-27
  bounds:
    thrust_min_n:
      type: double
      default_value: 0.4
      description: Minimum collective thrust f_min, also the idle thrust [N]
      validation:
        bounds<>: [0.0, 1000.0]
    thrust_max_n:
      type: double
      default_value: 8.0
      description: Maximum collective thrust f_max [N]
      validation:
        bounds<>: [0.0, 1000.0]
    angle_max_rad:
      type: double
      default_value: 0.0872664626
      description: Bound on |phi_ref| and |theta_ref| [rad]
      validation:
        gt<>: [0.0]
        lt_eq<>: [1.5707963267948966]
  rates:
    control_hz:
      type: double
      default_value: 100.0
      description: Estimator and controller rate, 1/Ts [Hz]
      validation:
        bounds<>: [1.0, 1000.0]
    mocap_hz:
      type: double
      default_value: 50.0
      description: Expected motion-capture frame rate [Hz]
      validation:
        bounds<>: [1.0, 2000.0]
    attitude_hz:
      type: double
      default_value: 500.0
      description: Expected attitude telemetry rate [Hz]
      validation:
        bounds<>: [0.1, 5000.0]
  thrust_map:
    coefficients:
      type: double_array
      default_value: [-71.2, 1751.0, -497.5]
      description: Thrust map polynomial, highest power first (Eq. 4-1)
      read_only: true
    scale_max:
      type: double
      default_value: 9600.0
      description: Autopilot thrust units at full thrust
      read_only: true
      validation:
        bounds<>: [1.0e-09, 1000000000.0]
    f_range_n:
      type: double_array
      default_value: [0.4, 8.0]
      description: Thrust range [N] on which the map is valid (2 values)
      read_only: true
      validation:
        element_bounds<>: [0.0, 1000.0]
