# Parameter schema, group 'mission' (generate_parameter_library layout; slungload_ros/params/schema.py).
mission:
  frames:
    world:
      type: string
      default_value: map
      description: frame_id of mocap poses, goals, references and odometry
    base:
      type: string
      default_value: base_link
      description: frame_id expected on drone/attitude
    child:
      type: string
      default_value: quad
      description: child_frame_id of estimator/odometry
  freshness:
    mocap_timeout_s:
      type: double
      default_value: 0.5
      description: Link loss after no pose of either body for this long [s]
      validation:
        bounds<>: [0.001, 60.0]
    attitude_timeout_s:
      type: double
      default_value: 0.5
      description: Link loss after no drone/attitude for this long [s]
      validation:
        bounds<>: [0.001, 60.0]
    estimate_timeout_s:
      type: double
      default_value: 0.3
      description: 'Estimate older than this is stale: mission lands, controller descends open-loop [s]'
      validation:
        bounds<>: [0.001, 60.0]
    mission_timeout_s:
      type: double
      default_value: 0.5
      description: The controller stops commanding when mission/heartbeat is older than this [s]
      validation:
        bounds<>: [0.001, 60.0]
    station_stall_s:
      type: double
      default_value: 0.5
      description: Mission lands when its own update did not run for this long while flying (station
        stall); shorter stalls restart the link timeouts [s]
      validation:
        bounds<>: [0.001, 60.0]
  flight:
    takeoff_rate_mps:
      type: double
      default_value: 0.3
      description: Climb rate of the hover law's altitude set point [m/s]
      validation:
        bounds<>: [0.001, 5.0]
    landing_rate_mps:
      type: double
      default_value: 0.2
      description: Descent rate of the landing law [m/s]
      validation:
        bounds<>: [0.001, 5.0]
    ground_z_m:
      type: double
      default_value: -0.45
      description: World z of the quadrotor standing on the ground [m]
      validation:
        bounds<>: [-100.0, 100.0]
  landing:
    on_estimate_loss:
      type: string
      default_value: autopilot
      description: 'No estimate in flight: autopilot (stop commanding, the drone bridge asks the autopilot
        to land) or open_loop (open-loop descent, for autopilots without a land mode)'
      validation:
        one_of<>: [[autopilot, open_loop]]
    touchdown_height_m:
      type: double
      default_value: 0.02
      description: Touchdown once z - ground_z is at most this [m]
      validation:
        bounds<>: [0.0, 10.0]
    ground_check_m:
      type: double
      default_value: 0.05
      description: 'Init refused when the quadrotor on the ground is further than this from flight.ground_z_m
        in z; 0: no check [m]'
      validation:
        bounds<>: [0.0, 10.0]
    touchdown_speed_mps:
      type: double
      default_value: 0.1
      description: 'Stalled descent: |vz| below this [m/s]'
      validation:
        bounds<>: [0.0001, 5.0]
    touchdown_hold_s:
      type: double
      default_value: 0.5
      description: Stalled descent must last this long [s]
      validation:
        bounds<>: [0.0, 60.0]
    stall_error_m:
      type: double
      default_value: 0.2
      description: 'Stalled: this far above the descending set point [m]'
      validation:
        bounds<>: [0.001, 10.0]
    open_loop_thrust_ratio:
      type: double
      default_value: 0.95
      description: Open-loop descent thrust / hover thrust
      validation:
        bounds<>: [0.01, 0.999]
    open_loop_margin_s:
      type: double
      default_value: 1.0
      description: Added to the free-fall time of the open-loop descent [s]
      validation:
        bounds<>: [0.0, 60.0]
    open_loop_max_s:
      type: double
      default_value: 6.0
      description: Longest expected open-loop descent; the thrust is kept [s]
      validation:
        bounds<>: [0.001, 120.0]
    spool_down_s:
      type: double
      default_value: 0.5
      description: After touchdown the thrust falls to bounds.thrust_min_n at the rate that takes hover
        thrust there in this time (0 = cut at once) [s]
      validation:
        bounds<>: [0.0, 10.0]
  mission:
    hover_height_m:
      type: double
      default_value: 1.45
      description: Take-off altitude above flight.ground_z_m [m]
      validation:
        bounds<>: [0.01, 100.0]
    altitude_tolerance_m:
      type: double
      default_value: 0.1
      description: Take-off complete within this of the hover altitude [m]
      validation:
        bounds<>: [0.001, 10.0]
    free_swing_rad:
      type: double
      default_value: 0.1
      description: 'Load hangs free: cable angle from vertical below this [rad]'
      validation:
        bounds<>: [0.0001, 1.5708]
    free_hold_s:
      type: double
      default_value: 1.0
      description: Hangs-free conditions must hold this long [s]
      validation:
        bounds<>: [0.0, 600.0]
    cable_taut_ratio:
      type: double
      default_value: 0.9
      description: 'Taut cable: measured quad-load distance >= ratio * cable length'
      validation:
        bounds<>: [0.01, 1.0]
    takeoff_timeout_s:
      type: double
      default_value: 30.0
      description: Land if the take-off has not completed by then [s]
      validation:
        bounds<>: [0.1, 3600.0]
    drone_timeout_s:
      type: double
      default_value: 5.0
      description: Wait this long for drone/arm, drone/disarm, drone/kill [s]
      validation:
        bounds<>: [0.01, 120.0]
    heartbeat_hz:
      type: double
      default_value: 10.0
      description: mission/heartbeat rate; the controller stops commanding when it goes silent [Hz]
      validation:
        bounds<>: [0.5, 1000.0]
    disarm_floor_m:
      type: double
      default_value: 0.1
      description: An unsigned disarm report in flight is believed only with the quadrotor this close
        to the floor [m]
      validation:
        bounds<>: [0.001, 10.0]
    update_hz:
      type: double
      default_value: 25.0
      description: State machine update and freshness check rate [Hz]
      validation:
        bounds<>: [1.0, 1000.0]
    battery:
      min_start_pct:
        type: double
        default_value: 30.0
        description: Refuse init and takeoff below this remaining charge (drone/status battery_pct; 0
          = no check) [%]
        validation:
          bounds<>: [0.0, 100.0]
      land_pct:
        type: double
        default_value: 20.0
        description: Land once the charge stays below this for mission.battery.low_for_s (0 = no check)
          [%]
        validation:
          bounds<>: [0.0, 100.0]
      low_for_s:
        type: double
        default_value: 3.0
        description: How long the charge or the cell voltage must stay below its landing limit [s]
        validation:
          bounds<>: [0.0, 600.0]
      cells:
        type: int
        default_value: 3
        description: Cells in series of the pack, for the per-cell voltage checks (drone/status battery_v;
          0 = no voltage checks)
        validation:
          bounds<>: [0, 14]
      min_start_cell_v:
        type: double
        default_value: 3.7
        description: Refuse init and takeoff below this voltage per cell (0 = no check) [V]
        validation:
          bounds<>: [0.0, 4.45]
      land_cell_v:
        type: double
        default_value: 3.5
        description: Land once the voltage per cell stays below this for mission.battery.low_for_s (0
          = no check) [V]
        validation:
          bounds<>: [0.0, 4.45]
    telemetry_source:
      type: string
      default_value: status
      description: Telemetry freshness from drone/status attitude_age_s (status) or from the drone/attitude
        stream (stream)
      read_only: true
      validation:
        one_of<>: [[status, stream]]
  plan:
    waypoints_m:
      type: double_array
      default_value: [0.0, 0.0, 1.0, 1.5, 1.0, 1.0, 0.0, 0.0, 1.0]
      description: Flight plan waypoints as flattened x, y, z triples, world frame [m]
    dwell_s:
      type: double_array
      default_value: [2.0, 5.0, 5.0]
      description: Settled time at each waypoint (1 value for all, or 1 per waypoint) [s]
    position_tolerance_m:
      type: double
      default_value: 0.1
      description: Waypoint arrival radius [m]
      validation:
        bounds<>: [0.001, 10.0]
    swing_threshold_rad:
      type: double
      default_value: 0.05
      description: 'Arrival: cable angle from vertical below this for the dwell [rad]'
      validation:
        bounds<>: [0.0001, 1.5708]
    land_at_end:
      type: bool
      default_value: false
      description: Land after the last waypoint instead of holding it
  geofence:
    min_m:
      type: double_array
      default_value: [-2.5, -2.5, 0.7]
      description: Geofence minimum corner, world frame [m]
    max_m:
      type: double_array
      default_value: [2.5, 2.5, 2.0]
      description: Geofence maximum corner, world frame [m]
    breach_margin_m:
      type: double
      default_value: 0.3
      description: Land when the vehicle is this far outside the fence [m]
      validation:
        bounds<>: [0.0, 100.0]
