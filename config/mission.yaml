# Mission, flight laws, freshness and diagnostics of the estimator, controller and mission
# nodes (msg_docs/topics.md). ROS 2 parameter file; each node takes `/**` plus its own section.
# Pass it to all three nodes (with vehicle.yaml and their own file):
#   estimator:  vehicle.yaml estimator.yaml controller.yaml mission.yaml
#   controller: vehicle.yaml controller.yaml mission.yaml
#   mission:    vehicle.yaml mission.yaml
# The estimator needs controller.type (disturbance states for mpc_du) and
# controller.discretisation (same model as the controller): both are in the `/**` block of
# controller.yaml, so pass controller.yaml to the estimator as well (the schema's defaults,
# slungload_ros/params/schema/controller.yaml, are the same values).
#
# World z: the thesis's runs hover at z = 1 m (evaluate.yaml). The load hangs
# vehicle.cable_length_m (1.12 m) below the quadrotor, so the floor must be well below the
# mocap origin: these defaults describe the arena of the simulator (config/sim.yaml), floor at
# z = -0.5 m, the quadrotor standing at -0.45 m, hovering 1.45 m above that at z = 1 m.
# In your arena set flight.ground_z_m to the z your mocap reports for the quadrotor standing
# on the floor (init is refused when it is off by more than landing.ground_check_m: a wrong
# value ends the landing in the air or in the floor). With the origin on the floor, raise
# mission.hover_height_m and the plan above cable length + clearance.
/**:
  ros__parameters:
    frames:
      world: map                 # frame_id of mocap poses, goals, references, odometry
      base: base_link            # frame_id of drone/attitude
      child: quad                # child_frame_id of estimator/odometry
    freshness:
      # Link loss while flying (Hover, Auto, Manual) -> land: mocap or estimate lost hands
      # the vehicle to the autopilot (landing.on_estimate_loss); attitude lost lands on our
      # own law. The controller stops commanding when its estimate is older than
      # estimate_timeout_s.
      mocap_timeout_s: 0.5       # no pose of either body for this long [s]
      attitude_timeout_s: 0.5    # no drone/attitude for this long [s]
      estimate_timeout_s: 0.3    # no estimator/state for this long [s]
      # The controller stops commanding (in any state but Off) when mission/heartbeat is
      # older than this: a dead mission supervises nothing (the drone bridge then asks the
      # autopilot to land).
      mission_timeout_s: 0.5     # [s]
      # The mission's own update did not run for this long while flying -> land: the whole
      # station stalled (its setpoints stopped too). A shorter stall is not taken for link
      # loss; the link timeouts then count from its end.
      station_stall_s: 0.5       # [s]
    flight:
      takeoff_rate_mps: 0.3      # climb rate of the hover law's altitude set point [m/s]
      landing_rate_mps: 0.2      # descent rate of the landing law [m/s]
      ground_z_m: -0.45          # world z of the quadrotor standing on the ground [m]
    landing:
      touchdown_height_m: 0.02   # touchdown once z - ground_z <= this (the rest is a drop) [m]
      ground_check_m: 0.05       # init refused if the quad on the floor is further off [m]
      touchdown_speed_mps: 0.1   # ... or once stalled: |vz| below this
      touchdown_hold_s: 0.5      #     for this long
      stall_error_m: 0.2         #     while this far above the descending set point [m]
      # No estimate in flight (none for freshness.estimate_timeout_s, or health 'lost'):
      # autopilot: the controller stops commanding and the drone bridge hands the vehicle to
      # the autopilot's land mode (PX4 AUTO.LAND, ArduPilot LAND: IMU and barometer);
      # open_loop: the descent below, for an autopilot without a land mode (profile generic).
      on_estimate_loss: autopilot   # autopilot | open_loop
      open_loop_thrust_ratio: 0.95  # open_loop: thrust = ratio * (m_Q + m_L) g, zero tilt
      open_loop_margin_s: 1.0    # ... expected to reach the floor in sqrt(2 h / (g (1 - ratio)))
      open_loop_max_s: 6.0       #     + margin, at most this [s]; the thrust is never cut
      spool_down_s: 0.5          # after touchdown: thrust falls hover -> minimum in this time [s]
    diagnostics:
      period_s: 1.0              # /diagnostics publication period [s]
      rate_warn_ratio: 0.8       # measured / expected rate below this -> WARN
      rate_error_ratio: 0.5      # ... below this -> ERROR
      rejected_warn_ratio: 0.0   # rejected / received inputs above this -> WARN
      rejected_error_ratio: 0.1  # ... above this -> ERROR
      nis_warn: 3.0              # mean NIS per measured value above this -> WARN
      nis_error: 10.0            # ... above this -> ERROR
      solver_warn_ms: 5.0        # p99 solve time above this -> WARN [ms]
      solver_error_ms: 8.0       # ... above this -> ERROR [ms]
      fallback_warn_ratio: 0.0   # fallbacks / solves above this -> WARN
      fallback_error_ratio: 0.1  # ... above this -> ERROR

estimator:
  ros__parameters:
    estimator_node:
      pair_tolerance_s: 0.001    # quad and load poses within this are the same mocap frame [s]
      phase_lock_ratio: 0.75     # a mocap frame triggers a step once this * Ts has passed
      command_timeout_s: 0.1     # predict with u_eq when the last command is older [s]
      # Within this of flight.ground_z_m and below hover thrust, the floor carries the rest of
      # the weight: predict with hover thrust (no free fall on the floor); 0 = off [m].
      ground_contact_m: 0.03

controller:
  ros__parameters:
    hover_law:
      # Take-off/hover: PI on altitude with velocity damping, PD on x/y (core/flight_laws.py).
      kp_z: 4.0                  # [N/m]
      ki_z: 1.0                  # [N/(m s)]
      kd_z: 3.0                  # [N s/m]
      kp_xy: 0.1                 # tilt per metre of position error [rad/m]
      kd_xy: 0.15                # tilt per m/s of velocity [rad s/m]
      k_swing_rate: 0.05         # swing damping [rad per rad/s]
      k_swing_angle: 0.2         # phase lead on the swing angle [rad per rad]
      max_angle_rad: 0.0872664626  # tilt bound of this law (bounds.angle_max_rad also applies)

mission:
  ros__parameters:
    mission:
      hover_height_m: 1.45       # take-off altitude above flight.ground_z_m (z = 1 m) [m]
      altitude_tolerance_m: 0.1  # take-off complete within this of the hover altitude [m]
      free_swing_rad: 0.1        # "load hangs free": cable angle from vertical below this [rad]
      free_hold_s: 1.0           # ... with altitude and taut cable, for this long [s]
      cable_taut_ratio: 0.9      # taut: measured quad-load distance >= ratio * cable length
      takeoff_timeout_s: 30.0    # land if the take-off has not completed by then [s]
      drone_timeout_s: 5.0       # wait this long for drone/arm and drone/kill [s]
      # 25 Hz: 40 ms against link timeouts of 0.3-0.5 s; each update is a wake-up of the
      # mission and a pass over its polled streams, so a faster one buys nothing but CPU.
      update_hz: 25.0            # state machine update and freshness checks [Hz]
      heartbeat_hz: 10.0         # mission/heartbeat from that update (controller watches it) [Hz]
      # A disarm reported over an unsigned MAVLink link while the vehicle flies is believed
      # only once motion capture has the quadrotor within this of flight.ground_z_m.
      disarm_floor_m: 0.1        # [m]
      # Telemetry freshness from drone/status (attitude_age_s, 10 Hz) or from the 500 Hz
      # drone/attitude stream itself. 'status' spares the mission the 500 Hz stream, which on
      # a 2-core ground station costs the control chain latency.
      telemetry_source: status   # status | stream
      # Remaining charge from drone/status battery_pct (the autopilot's SYS_STATUS). An
      # unknown charge (no SYS_STATUS, e.g. the simulator) skips both checks. PX4's own
      # low-battery failsafe leaves OFFBOARD, which also ends the mission (docs/design.md);
      # landing first keeps the swing damping of our landing law.
      # The voltage per cell (drone/status battery_v / cells) needs no calibrated monitor;
      # either check that is low for low_for_s lands. The thesis's AR.Drone pack is 3S:
      # thrust_table_B1.csv runs from 12.60 V (3 x 4.20 V, full, at rest) down to 10.35 V
      # (3.45 V per cell at full thrust).
      battery:
        min_start_pct: 30.0      # refuse init and takeoff below this [%]; 0 = no check
        land_pct: 20.0           # land when below this ... [%]; 0 = no check
        cells: 3                 # cells in series; 0 = no voltage checks
        min_start_cell_v: 3.7    # refuse init and takeoff below this, per cell [V]; 0 = none
        land_cell_v: 3.5         # land when below this per cell ... [V] (PX4 BAT_V_EMPTY)
        low_for_s: 3.0           # ... for this long (a hard manoeuvre sags the pack) [s]
    plan:
      # Carry the load from (0, 0, 1) to (1.5, 1.0, 1), hold, come back to (0, 0, 1), hold.
      waypoints_m: [0.0, 0.0, 1.0, 1.5, 1.0, 1.0, 0.0, 0.0, 1.0]   # x, y, z triples [m]
      dwell_s: [2.0, 5.0, 5.0]   # settled time at each waypoint [s]
      position_tolerance_m: 0.1  # arrival radius [m]
      swing_threshold_rad: 0.05  # arrival: cable angle below this for the dwell [rad]
      land_at_end: false         # true: land after the last waypoint instead of holding
    geofence:
      # z: above flight.ground_z_m + cable length (0.67 m), or the load touches the floor
      # (the mission warns at start-up).
      min_m: [-2.5, -2.5, 0.7]   # box corners, world frame [m]
      max_m: [2.5, 2.5, 2.0]
      breach_margin_m: 0.3       # land when the vehicle is this far outside [m]
