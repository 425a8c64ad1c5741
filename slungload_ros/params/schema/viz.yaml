# Parameter schema, group 'viz' (generate_parameter_library layout; slungload_ros/params/schema.py).
viz:
  viz:
    rate_hz:
      type: double
      default_value: 10.0
      description: rate of viz/markers and the two paths (a viewer needs no more) [Hz]
      validation:
        bounds<>: [0.5, 20.0]
    path_min_step_m:
      type: double
      default_value: 0.02
      description: a path point closer than this to the previous one is not added [m]
      validation:
        bounds<>: [0.0, 1.0]
    path_max_points:
      type: int
      default_value: 3000
      description: each path keeps at most this many points, the newest [points]
      validation:
        bounds<>: [2, 100000]
    quad_size_m:
      type: double
      default_value: 0.35
      description: edge of the quadrotor's box in viz/markers (its rotor span) [m]
      validation:
        gt<>: [0.0]
    load_size_m:
      type: double
      default_value: 0.08
      description: diameter of the load's sphere in viz/markers [m]
      validation:
        gt<>: [0.0]
    mission_node:
      type: string
      default_value: mission
      description: node whose geofence.min_m and geofence.max_m parameters draw the fence (relative names resolve in this node's namespace)
      read_only: true
