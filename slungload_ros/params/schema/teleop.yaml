# Parameter schema, group 'teleop' (generate_parameter_library layout; slungload_ros/params/schema.py).
teleop:
  teleop:
    step_xy_m:
      type: double
      default_value: 0.1
      description: set-point step per arrow key in x and y [m]
      validation:
        bounds<>: [0.001, 5.0]
    step_z_m:
      type: double
      default_value: 0.1
      description: set-point step per r/f key in z [m]
      validation:
        bounds<>: [0.001, 5.0]
    service_timeout_s:
      type: double
      default_value: 5.0
      description: report a mission service that has not answered after this long [s]
      validation:
        bounds<>: [0.1, 120.0]
    frame_id:
      type: string
      default_value: map
      description: frame of the published goals
      read_only: true
