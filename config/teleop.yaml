# teleop node (`ros2 run slungload_ros teleop`, msg_docs/tools.md): keyboard set points for
# Manual mode on mission/goal and the mission events. The mission refuses goals outside its
# geofence (config/mission.yaml); steps here only say how far one key press moves.
teleop:
  ros__parameters:
    teleop:
      step_xy_m: 0.1             # arrow keys: x (right/left) and y (up/down) step [m]
      step_z_m: 0.1              # r / f: z step [m]
      service_timeout_s: 5.0     # report a mission service without answer after this [s]
      frame_id: map              # frame of the published goals (world ENU)
