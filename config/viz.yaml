# viz node (`ros2 run slungload_ros viz`, msg_docs/tools.md): RViz / Foxglove views of one
# vehicle. It draws from topics the graph publishes anyway and asks the mission node for its
# geofence once; it wakes no process of the control chain.
viz:
  ros__parameters:
    viz:
      rate_hz: 10.0              # viz/markers, viz/flown_path, viz/reference_path [Hz], <= 20
      path_min_step_m: 0.02      # path decimation: skip points closer than this [m]
      path_max_points: 3000      # newest points kept per path
      quad_size_m: 0.35          # quadrotor box edge (rotor span) [m]
      load_size_m: 0.08          # load sphere diameter [m]
      mission_node: mission      # whose geofence.min_m / max_m to draw
