# Parameter schema, group 'evaluate' (generate_parameter_library layout; slungload_ros/params/schema.py).
evaluate:
  evaluate:
    plant_hz:
      type: double
      default_value: 1000.0
      description: RK4 integration rate of the nonlinear plant [Hz]
      validation:
        bounds<>: [1.0, 1000000.0]
    plant_kernel:
      type: string
      default_value: compiled
      description: 'How the plant steps are run: compiled (numba, sim/compiled_model.py) or python (core/model.py, the reference; the same numbers, about 30 times slower)'
      validation:
        one_of<>: [[compiled, python]]
    mocap_noise_m:
      type: double
      default_value: 0.001
      description: std of each mocap marker position [m]
      validation:
        bounds<>: [0.0, 1.0]
    attitude_noise_rad:
      type: double
      default_value: 0.001
      description: std of roll/pitch telemetry [rad]
      validation:
        bounds<>: [0.0, 1.0]
    seed:
      type: int
      default_value: 1
      description: noise random seed
      validation:
        bounds<>: [0, 2147483647]
    mass_mismatch:
      type: double
      default_value: 0.1
      description: plant quadrotor mass = (1 + this) * model mass
      validation:
        bounds<>: [-0.9, 10.0]
    step:
      start_m:
        type: double_array
        default_value: [0.0, 0.0, 1.0]
        description: 'step scenario: start position of the quadrotor, world [m]'
        validation:
          fixed_size<>: [3]
      step_m:
        type: double_array
        default_value: [1.0, 1.0, 0.0]
        description: 'step scenario: reference step added to the start [m]'
        validation:
          fixed_size<>: [3]
      theta_l0_rad:
        type: double
        default_value: 0.3141592654
        description: 'step scenario: initial swing theta_L [rad]'
        validation:
          bounds<>: [-1.5708, 1.5708]
      phi_l0_rad:
        type: double
        default_value: -0.3141592654
        description: 'step scenario: initial swing phi_L [rad]'
        validation:
          bounds<>: [-1.5708, 1.5708]
      t_step_s:
        type: double
        default_value: 0.0
        description: 'step scenario: time of the step [s]'
        validation:
          bounds<>: [0.0, 10000.0]
      duration_s:
        type: double
        default_value: 30.0
        description: 'step scenario: simulated time [s]'
        validation:
          bounds<>: [0.01, 100000.0]
    transport:
      start_m:
        type: double_array
        default_value: [0.0, 0.0, 1.0]
        description: 'transport scenario: start of the leg, at rest with no swing, world [m]'
        validation:
          fixed_size<>: [3]
      direction:
        type: double_array
        default_value: [1.0, 1.0, 0.0]
        description: 'transport scenario: direction of the leg (normalised), world [1]'
        validation:
          fixed_size<>: [3]
      distance_m:
        type: double
        default_value: 1.8
        description: 'transport scenario: length of the leg (--distance) [m]'
        validation:
          bounds<>: [0.01, 100.0]
      t_move_s:
        type: double
        default_value: 15.0
        description: 'transport scenario: hover before the move starts, long enough for the input-disturbance
          estimate to converge [s]'
        validation:
          bounds<>: [0.0, 100.0]
      duration_s:
        type: double
        default_value: 12.0
        description: 'transport scenario: simulated time after the move starts [s]'
        validation:
          bounds<>: [1.0, 10000.0]
      pivot_offset_m:
        type: double_array
        default_value: [0.02, 0.0, 0.0]
        description: 'transport scenario: suspension point of the plant off its centre of mass,
          body FLU, unknown to the controller [m]'
        validation:
          fixed_size<>: [3]
    disturbance:
      start_m:
        type: double_array
        default_value: [0.0, 0.0, 1.0]
        description: 'disturbance scenario: start and held position [m]'
        validation:
          fixed_size<>: [3]
      ramp_start_s:
        type: double
        default_value: 5.0
        description: 'disturbance scenario: ramp on phi_ref begins [s]'
        validation:
          bounds<>: [0.0, 10000.0]
      ramp_end_s:
        type: double
        default_value: 15.0
        description: '... reaches its amplitude [s]'
        validation:
          bounds<>: [0.0, 10000.0]
      off_s:
        type: double
        default_value: 20.0
        description: '... and is removed [s]'
        validation:
          bounds<>: [0.0, 10000.0]
      amplitude_rad:
        type: double
        default_value: 0.0349066
        description: ramp amplitude on phi_ref [rad]
        validation:
          bounds<>: [-1.0, 1.0]
      duration_s:
        type: double
        default_value: 40.0
        description: 'disturbance scenario: simulated time [s]'
        validation:
          bounds<>: [0.01, 100000.0]
    robust:
      attitude_bandwidth_factors:
        type: double_array
        default_value: [0.8, 1.2]
        description: 'robust set: one case per factor, the plant''s attitude models run this much faster (A and B scaled), with attitude_delay_s [1]'
        validation:
          element_bounds<>: [0.1, 10.0]
      attitude_delay_s:
        type: double
        default_value: 0.02
        description: 'robust set: the command reaches the plant this late in the attitude-bandwidth cases [s]'
        validation:
          bounds<>: [0.0, 1.0]
      mocap_latency_s:
        type: double
        default_value: 0.02
        description: 'robust set: motion capture reaches the filter this long after it was taken [s]'
        validation:
          bounds<>: [0.0, 1.0]
      mocap_noise_m:
        type: double
        default_value: 0.001
        description: 'robust set: std of each marker position in the mocap-latency case [m]'
        validation:
          bounds<>: [0.0, 1.0]
      cable_length_factors:
        type: double_array
        default_value: [0.8, 1.2]
        description: 'robust set: one case per factor, plant cable length = factor x model''s [1]'
        validation:
          element_bounds<>: [0.1, 10.0]
      load_mass_factor:
        type: double
        default_value: 2.0
        description: 'robust set: plant load mass = this x model''s (2: off by 100 %) [1]'
        validation:
          bounds<>: [0.0, 20.0]
      pivot_offset_m:
        type: double_array
        default_value: [0.02, 0.02, -0.05]
        description: 'robust set: suspension point relative to the centre of mass, body FLU, unknown to the model [m]'
        validation:
          element_bounds<>: [-0.5, 0.5]
          fixed_size<>: [3]
