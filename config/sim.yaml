# Simulated world (msg_docs/sim.md): hybrid plant, MAVLink vehicle, NatNet server, faults.
# ROS 2 parameter file of the `sim` node. `slungload sim` reads it after config/vehicle.yaml,
# whose `/**` section holds the masses, cable, attitude models and thrust map.
# Every key is optional; the defaults in slungload_ros/sim/scenario.py are these values.
# Units are in the key names: _m metres, _mps m/s, _n newtons, _rad radians, _s seconds,
# _ms milliseconds, _hz hertz, _pct percent. Frames: world ENU (the mocap frame), body FLU.
sim:
  ros__parameters:
    sim:
      rate_hz: 1000.0              # integration and loop rate [Hz]
      ground_truth_rate_hz: 100.0  # ground-truth callback and sim/ground_truth topics [Hz]
      # Ground plane in the mocap frame. -0.5 m: at the thesis hover height z = 1 m the
      # 1.12 m cable leaves the load 0.38 m above the floor.
      ground_z_m: -0.5
      quad_rest_height_m: 0.05     # quadrotor reference point above the floor when landed [m]
      load_rest_height_m: 0.0      # load point above the floor when it lies there [m]
      # Start: both bodies resting on the floor at start_xy_m (the load right below the quad),
      # or (start_airborne: true) hovering at start_position_m with a taut cable at the initial
      # swing, held in place until the vehicle is armed and in offboard with a fresh setpoint.
      start_airborne: false
      start_xy_m: [0.0, 0.0]              # [m]
      start_position_m: [0.0, 0.0, 1.0]   # quadrotor, airborne start only [m]
      initial_theta_l_rad: 0.0            # swing theta_L, airborne start only [rad]
      initial_phi_l_rad: 0.0              # swing phi_L, airborne start only [rad]
      # Model mismatch and disturbances (not known to the controller).
      mass_mismatch: 0.0                  # plant m_Q = (1 + mass_mismatch) vehicle.mass_quad_kg
      attitude_bias_rad: [0.0, 0.0]       # added to the achieved roll, pitch [rad] (live)
      pivot_offset_m: [0.0, 0.0, 0.0]     # suspension point from the centre of mass, FLU [m]
      force_quad_n: [0.0, 0.0, 0.0]       # constant force on the quadrotor, ENU [N] (live)
      force_load_n: [0.0, 0.0, 0.0]       # constant force on the load, ENU [N] (live);
                                          # propeller wash on the load: negative z
      gust:                               # Gauss-Markov force per axis: std and correlation time
        std_quad_n: [0.0, 0.0, 0.0]       # stationary std on the quadrotor, ENU [N]
        std_load_n: [0.0, 0.0, 0.0]       # stationary std on the load, ENU [N]
        tau_s: 1.0                        # correlation time [s]
        seed: 0
      failsafe:
        setpoint_timeout_s: 0.5     # armed in offboard without a setpoint this long: failsafe [s]
        action: land                # land | level_descend
        land_speed_mps: 0.5         # land: descent speed [m/s]
        land_kp: 2.0                # land: thrust per vertical speed error [N/(m/s)]
        land_ki: 2.0                # land: thrust per integrated speed error [N/m]
        disarm_delay_s: 1.0         # land: disarm after standing on the floor this long [s]
        descend_thrust_fraction: 0.95  # level_descend: thrust / nominal hover thrust
      battery:                      # SYS_STATUS battery_remaining (rehearse the mission's checks)
        start_pct: -1.0             # charge at start [%]; -1: unknown (no battery monitor)
        drain_pct_per_s: 0.0        # charge used per second while the motors run [%/s]
        cells: 3                    # LiPo cells: SYS_STATUS voltage = cells x resting voltage; 0: none
        report_pct: true            # false: voltage only (a monitor without a charge estimate)
      trace:
        max_samples: 100000         # latency trace ring: frames and setpoints kept
      realtime:
        max_catchup_s: 0.1          # further behind than this, re-anchor instead of catching up
      mavlink:                      # the simulated autopilot (msg_docs/mavlink.md)
        bind: '127.0.0.1:14580'     # vehicle listens here (PX4 SITL offboard link)
        remote: '127.0.0.1:14540'   # and sends here until a ground station talks to it
        system_id: 1
        component_id: 1
        peer_system: 255            # ground station accepted (0 = any)
        peer_component: 191
        profile: px4                # px4 | ardupilot | generic
        signing_key_file: ''        # '' = MAVLink 2 signing off
        signing_link_id: 2
        heartbeat_rate_hz: 1.0
        offboard_min_rate_hz: 2.0   # PX4: OFFBOARD needs setpoints faster than this [Hz] ...
        offboard_warmup_s: 1.0      # ... for this long [s]
        max_stream_rate_hz: 1000.0  # requested stream rates are clamped to this [Hz]
        ardupilot_thrust_mode: thrust     # thrust | climb_rate
        climb_rate_hover_thrust_n: 0.0    # climb_rate mode: thrust meant by 0.5 [N]
        climb_rate_span_n: 2.0            # climb_rate mode: thrust span of full climb [N]
      natnet:                       # the simulated Motive (msg_docs/natnet.md)
        local_address: '127.0.0.1'
        command_port: 1510
        data_port: 1511
        multicast_group: '239.255.42.99'
        use_multicast: false        # false: unicast to every client that sent NAT_CONNECT
        natnet_version: '4.1'       # 3.0 | 3.1 | 4.0 | 4.1
        app_name: Motive
        app_version: '3.1.0.0'
        rate_hz: 50.0               # mocap rate [Hz], up to 360
        up_axis: 'y'                # 'y' (Motive default, Y-up) | 'z'; quoted: YAML 1.1 reads y as true
        position_noise_std_m: 0.0   # white position noise per axis [m]
        seed: 0
        clock_frequency_hz: 10000000
        camera_latency_s: 0.0       # latencies written into the frame ticks [s]
        software_latency_s: 0.0
        client_timeout_s: 0.0       # drop silent unicast clients after this [s]; 0 = never
        stream_marker_sets: false
        multicast_ttl: 1
        data_source_port: 0         # port frames leave from; 0 = ephemeral (clients learn it)
        body_names: [quad, load]
        body_ids: [1, 2]
      faults:                       # per link: loss, delay, jitter, duplicates, reordering
        mavlink_tx:                 # vehicle -> ground station (telemetry, ACKs)
          loss_pct: 0.0
          delay_ms: 0.0
          jitter_ms: 0.0
          duplicate_pct: 0.0
          reorder_pct: 0.0
          reorder_hold_ms: 50.0
          max_queue: 10000
          seed: 0
        mavlink_rx:                 # ground station -> vehicle (setpoints, commands)
          loss_pct: 0.0
          delay_ms: 0.0
          jitter_ms: 0.0
          duplicate_pct: 0.0
          reorder_pct: 0.0
          reorder_hold_ms: 50.0
          max_queue: 10000
          seed: 0
        natnet:                     # frames server -> clients (command replies not faulted)
          loss_pct: 0.0
          delay_ms: 0.0
          jitter_ms: 0.0
          duplicate_pct: 0.0
          reorder_pct: 0.0
          reorder_hold_ms: 50.0
          max_queue: 10000
          seed: 0
