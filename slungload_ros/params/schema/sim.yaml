# Parameter schema, group 'sim' (generate_parameter_library layout; slungload_ros/params/schema.py).
sim:
  sim:
    rate_hz:
      type: double
      default_value: 1000.0
      description: integration and loop rate [Hz]
      validation:
        bounds<>: [100.0, 2000.0]
    ground_truth_rate_hz:
      type: double
      default_value: 100.0
      description: ground-truth callback / topic rate [Hz]
      validation:
        bounds<>: [1.0, 1000.0]
    ground_z_m:
      type: double
      default_value: -0.5
      description: ground plane height in the mocap (world ENU) frame [m]
      validation:
        bounds<>: [-100.0, 100.0]
    quad_rest_height_m:
      type: double
      default_value: 0.05
      description: height of the quadrotor reference point above the ground when landed [m]
      validation:
        bounds<>: [0.001, 1.0]
    load_rest_height_m:
      type: double
      default_value: 0.0
      description: height of the load point above the ground when it lies there [m]
      validation:
        bounds<>: [0.0, 1.0]
    start_airborne:
      type: bool
      default_value: false
      description: start hovering at start_position_m with a taut cable (held until armed and offboard)
        instead of resting on the ground at start_xy_m
    start_xy_m:
      type: double_array
      default_value: [0.0, 0.0]
      description: x, y where both bodies rest at start [m]
      validation:
        element_bounds<>: [-100.0, 100.0]
        fixed_size<>: [2]
    start_position_m:
      type: double_array
      default_value: [0.0, 0.0, 1.0]
      description: quadrotor position of an airborne start, ENU [m]
      validation:
        element_bounds<>: [-100.0, 100.0]
        fixed_size<>: [3]
    initial_theta_l_rad:
      type: double
      default_value: 0.0
      description: initial swing theta_L, airborne start only [rad]
      validation:
        bounds<>: [-1.5, 1.5]
    initial_phi_l_rad:
      type: double
      default_value: 0.0
      description: initial swing phi_L, airborne start only [rad]
      validation:
        bounds<>: [-1.5, 1.5]
    mass_mismatch:
      type: double
      default_value: 0.0
      description: plant m_Q = (1 + mass_mismatch) * vehicle.mass_quad_kg [fraction]
      validation:
        bounds<>: [-0.5, 2.0]
    attitude_bias_rad:
      type: double_array
      default_value: [0.0, 0.0]
      description: added to the achieved roll, pitch [rad] (changes apply at once)
      validation:
        element_bounds<>: [-0.5, 0.5]
        fixed_size<>: [2]
    pivot_offset_m:
      type: double_array
      default_value: [0.0, 0.0, 0.0]
      description: suspension point relative to the centre of mass, body FLU [m]
      validation:
        element_bounds<>: [-0.5, 0.5]
        fixed_size<>: [3]
    force_quad_n:
      type: double_array
      default_value: [0.0, 0.0, 0.0]
      description: constant external force on the quadrotor, ENU [N] (changes apply at once)
      validation:
        element_bounds<>: [-20.0, 20.0]
        fixed_size<>: [3]
    force_load_n:
      type: double_array
      default_value: [0.0, 0.0, 0.0]
      description: 'constant external force on the load (e.g. propeller wash: negative z), ENU [N] (changes
        apply at once)'
      validation:
        element_bounds<>: [-20.0, 20.0]
        fixed_size<>: [3]
    gust:
      std_quad_n:
        type: double_array
        default_value: [0.0, 0.0, 0.0]
        description: stationary std of the gust force on the quadrotor per ENU axis [N]
        validation:
          element_bounds<>: [0.0, 20.0]
          fixed_size<>: [3]
      std_load_n:
        type: double_array
        default_value: [0.0, 0.0, 0.0]
        description: stationary std of the gust force on the load per ENU axis [N]
        validation:
          element_bounds<>: [0.0, 20.0]
          fixed_size<>: [3]
      tau_s:
        type: double
        default_value: 1.0
        description: gust correlation time [s]
        validation:
          bounds<>: [0.001, 1000.0]
      seed:
        type: int
        default_value: 0
        description: gust random seed
        validation:
          bounds<>: [0, 2147483647]
    failsafe:
      setpoint_timeout_s:
        type: double
        default_value: 0.5
        description: armed in offboard without a setpoint for this long triggers the failsafe [s]
        validation:
          bounds<>: [0.01, 60.0]
      action:
        type: string
        default_value: land
        description: '''land'': descend at land_speed_mps, disarm after touchdown; ''level_descend'':
          level attitude, descend_thrust_fraction of hover thrust, stay armed'
        validation:
          one_of<>: [[land, level_descend]]
      land_speed_mps:
        type: double
        default_value: 0.5
        description: descent speed of the land failsafe [m/s]
        validation:
          bounds<>: [0.05, 5.0]
      land_kp:
        type: double
        default_value: 2.0
        description: 'land failsafe: thrust per vertical speed error [N/(m/s)]'
        validation:
          bounds<>: [0.0, 100.0]
      land_ki:
        type: double
        default_value: 2.0
        description: 'land failsafe: thrust per integrated vertical speed error [N/m]'
        validation:
          bounds<>: [0.0, 100.0]
      descend_thrust_fraction:
        type: double
        default_value: 0.95
        description: 'level_descend: thrust as a fraction of the nominal hover thrust'
        validation:
          bounds<>: [0.0, 1.0]
      disarm_delay_s:
        type: double
        default_value: 1.0
        description: 'land failsafe: disarm after standing on the ground this long [s]'
        validation:
          bounds<>: [0.0, 60.0]
    battery:
      start_pct:
        type: double
        default_value: -1.0
        description: 'remaining charge reported in SYS_STATUS at start (-1: unknown, as a vehicle without
          a battery monitor) [%]'
        validation:
          bounds<>: [-1.0, 100.0]
      drain_pct_per_s:
        type: double
        default_value: 0.0
        description: charge used per second while the motors run [%/s]
        validation:
          bounds<>: [0.0, 100.0]
      cells:
        type: int
        default_value: 3
        description: 'LiPo cells in series; SYS_STATUS reports the resting voltage of the charge (0:
          voltage unknown)'
        validation:
          bounds<>: [0, 14]
      report_pct:
        type: bool
        default_value: true
        description: 'report the charge in SYS_STATUS (false: voltage only, as a monitor without a charge
          estimate)'
    trace:
      max_samples:
        type: int
        default_value: 100000
        description: 'latency trace: frames and setpoints kept (oldest dropped) [count]'
        validation:
          bounds<>: [100, 10000000]
    realtime:
      max_catchup_s:
        type: double
        default_value: 0.1
        description: a loop further behind than this re-anchors its clock instead of catching up [s]
        validation:
          bounds<>: [0.002, 10.0]
    mavlink:
      bind:
        type: string
        default_value: 127.0.0.1:14580
        description: local HOST:PORT the vehicle listens on (PX4 SITL offboard link)
        read_only: true
      remote:
        type: string
        default_value: 127.0.0.1:14540
        description: HOST:PORT the vehicle sends to until a ground station talks to it
        read_only: true
      system_id:
        type: int
        default_value: 1
        description: own MAVLink system id
        read_only: true
        validation:
          bounds<>: [1, 255]
      component_id:
        type: int
        default_value: 1
        description: own MAVLink component id
        read_only: true
        validation:
          bounds<>: [1, 255]
      peer_system:
        type: int
        default_value: 255
        description: ground-station system id accepted (0 = any)
        read_only: true
        validation:
          bounds<>: [0, 255]
      peer_component:
        type: int
        default_value: 191
        description: ground-station component id accepted (0 = any)
        read_only: true
        validation:
          bounds<>: [0, 255]
      profile:
        type: string
        default_value: px4
        description: 'autopilot profile: ''px4'', ''ardupilot'' or ''generic'''
      signing_key_file:
        type: string
        default_value: ''
        description: MAVLink 2 signing key file (32 raw bytes or 64 hex); '' = off
      signing_link_id:
        type: int
        default_value: 2
        description: link id of own signatures
        validation:
          bounds<>: [0, 255]
      heartbeat_rate_hz:
        type: double
        default_value: 1.0
        description: HEARTBEAT rate [Hz]
        validation:
          bounds<>: [0.01, 100.0]
      offboard_min_rate_hz:
        type: double
        default_value: 2.0
        description: PX4 OFFBOARD needs setpoints faster than this [Hz]
        validation:
          bounds<>: [0.1, 1000.0]
      offboard_warmup_s:
        type: double
        default_value: 1.0
        description: '... for at least this long [s]'
        validation:
          bounds<>: [0.0, 60.0]
      max_stream_rate_hz:
        type: double
        default_value: 1000.0
        description: requested stream rates are clamped to this [Hz]
        validation:
          bounds<>: [1.0, 10000.0]
      ardupilot_thrust_mode:
        type: string
        default_value: thrust
        description: 'ardupilot thrust field: ''thrust'' or ''climb_rate'''
      climb_rate_hover_thrust_n:
        type: double
        default_value: 0.0
        description: 'climb_rate mode: thrust that 0.5 means [N]'
        validation:
          bounds<>: [0.0, 100.0]
      climb_rate_span_n:
        type: double
        default_value: 2.0
        description: 'climb_rate mode: thrust span of full climb/descent [N]'
        validation:
          bounds<>: [0.01, 100.0]
    natnet:
      local_address:
        type: string
        default_value: 127.0.0.1
        description: interface the server binds and sends from
        read_only: true
      command_port:
        type: int
        default_value: 1510
        description: NatNet command port (0 = ephemeral)
        read_only: true
        validation:
          bounds<>: [0, 65535]
      data_port:
        type: int
        default_value: 1511
        description: NatNet data port announced and used for multicast
        read_only: true
        validation:
          bounds<>: [0, 65535]
      multicast_group:
        type: string
        default_value: 239.255.42.99
        description: multicast group of the frames
        read_only: true
      use_multicast:
        type: bool
        default_value: false
        description: 'true: frames to the group; false: unicast to connected clients'
        read_only: true
      natnet_version:
        type: string
        default_value: '4.1'
        description: bitstream version announced ('3.0', '3.1', '4.0', '4.1')
      app_name:
        type: string
        default_value: Motive
        description: application name in NAT_SERVERINFO
      app_version:
        type: string
        default_value: 3.1.0.0
        description: application version in NAT_SERVERINFO
      rate_hz:
        type: double
        default_value: 50.0
        description: mocap frame rate [Hz], at most 360
        validation:
          bounds<>: [1.0, 360.0]
      up_axis:
        type: string
        default_value: y
        description: 'streamed axes: ''y'' (Motive default, Y-up) or ''z'' (ENU as is)'
      position_noise_std_m:
        type: double
        default_value: 0.0
        description: white mocap position noise per axis [m]
        validation:
          bounds<>: [0.0, 1.0]
      seed:
        type: int
        default_value: 0
        description: mocap noise seed
        validation:
          bounds<>: [0, 2147483647]
      clock_frequency_hz:
        type: int
        default_value: 10000000
        description: server tick clock [Hz]
        validation:
          bounds<>: [1, 4611686018427387904]
      camera_latency_s:
        type: double
        default_value: 0.0
        description: camera latency written into the frame ticks [s]
        validation:
          bounds<>: [0.0, 1.0]
      software_latency_s:
        type: double
        default_value: 0.0
        description: software latency written into the frame ticks [s]
        validation:
          bounds<>: [0.0, 1.0]
      client_timeout_s:
        type: double
        default_value: 0.0
        description: drop silent unicast clients after this [s]; 0 = never
        validation:
          bounds<>: [0.0, 3600.0]
      stream_marker_sets:
        type: bool
        default_value: false
        description: also stream one marker set per body
      multicast_ttl:
        type: int
        default_value: 1
        description: multicast TTL
        validation:
          bounds<>: [0, 255]
      data_source_port:
        type: int
        default_value: 0
        description: local port frames are sent from (0 = ephemeral, as a client that learns it sees)
        read_only: true
        validation:
          bounds<>: [0, 65535]
      body_names:
        type: string_array
        default_value: [quad, load]
        description: rigid bodies streamed; must include 'quad' and 'load'
        read_only: true
      body_ids:
        type: int_array
        default_value: [1, 2]
        description: their streaming ids
        read_only: true
        validation:
          element_bounds<>: [0, 2147483647]
    faults:
      mavlink_tx:
        loss_pct:
          type: double
          default_value: 0.0
          description: 'MAVLink vehicle -> ground station: datagrams lost [%]'
          validation:
            bounds<>: [0.0, 100.0]
        delay_ms:
          type: double
          default_value: 0.0
          description: 'MAVLink vehicle -> ground station: fixed one-way delay [ms]'
          validation:
            bounds<>: [0.0, 10000.0]
        jitter_ms:
          type: double
          default_value: 0.0
          description: 'MAVLink vehicle -> ground station: uniform delay jitter half-width [ms]'
          validation:
            bounds<>: [0.0, 10000.0]
        duplicate_pct:
          type: double
          default_value: 0.0
          description: 'MAVLink vehicle -> ground station: datagrams sent twice [%]'
          validation:
            bounds<>: [0.0, 100.0]
        reorder_pct:
          type: double
          default_value: 0.0
          description: 'MAVLink vehicle -> ground station: datagrams swapped with the next one [%]'
          validation:
            bounds<>: [0.0, 100.0]
        reorder_hold_ms:
          type: double
          default_value: 50.0
          description: 'MAVLink vehicle -> ground station: longest hold of a reordered datagram [ms]'
          validation:
            bounds<>: [0.001, 10000.0]
        max_queue:
          type: int
          default_value: 10000
          description: 'MAVLink vehicle -> ground station: datagrams in flight beyond which new ones
            are dropped'
          validation:
            bounds<>: [1, 10000000]
        seed:
          type: int
          default_value: 0
          description: 'MAVLink vehicle -> ground station: fault random seed'
          validation:
            bounds<>: [0, 2147483647]
      mavlink_rx:
        loss_pct:
          type: double
          default_value: 0.0
          description: 'MAVLink ground station -> vehicle: datagrams lost [%]'
          validation:
            bounds<>: [0.0, 100.0]
        delay_ms:
          type: double
          default_value: 0.0
          description: 'MAVLink ground station -> vehicle: fixed one-way delay [ms]'
          validation:
            bounds<>: [0.0, 10000.0]
        jitter_ms:
          type: double
          default_value: 0.0
          description: 'MAVLink ground station -> vehicle: uniform delay jitter half-width [ms]'
          validation:
            bounds<>: [0.0, 10000.0]
        duplicate_pct:
          type: double
          default_value: 0.0
          description: 'MAVLink ground station -> vehicle: datagrams sent twice [%]'
          validation:
            bounds<>: [0.0, 100.0]
        reorder_pct:
          type: double
          default_value: 0.0
          description: 'MAVLink ground station -> vehicle: datagrams swapped with the next one [%]'
          validation:
            bounds<>: [0.0, 100.0]
        reorder_hold_ms:
          type: double
          default_value: 50.0
          description: 'MAVLink ground station -> vehicle: longest hold of a reordered datagram [ms]'
          validation:
            bounds<>: [0.001, 10000.0]
        max_queue:
          type: int
          default_value: 10000
          description: 'MAVLink ground station -> vehicle: datagrams in flight beyond which new ones
            are dropped'
          validation:
            bounds<>: [1, 10000000]
        seed:
          type: int
          default_value: 0
          description: 'MAVLink ground station -> vehicle: fault random seed'
          validation:
            bounds<>: [0, 2147483647]
      natnet:
        loss_pct:
          type: double
          default_value: 0.0
          description: 'NatNet frames server -> client: datagrams lost [%]'
          validation:
            bounds<>: [0.0, 100.0]
        delay_ms:
          type: double
          default_value: 0.0
          description: 'NatNet frames server -> client: fixed one-way delay [ms]'
          validation:
            bounds<>: [0.0, 10000.0]
        jitter_ms:
          type: double
          default_value: 0.0
          description: 'NatNet frames server -> client: uniform delay jitter half-width [ms]'
          validation:
            bounds<>: [0.0, 10000.0]
        duplicate_pct:
          type: double
          default_value: 0.0
          description: 'NatNet frames server -> client: datagrams sent twice [%]'
          validation:
            bounds<>: [0.0, 100.0]
        reorder_pct:
          type: double
          default_value: 0.0
          description: 'NatNet frames server -> client: datagrams swapped with the next one [%]'
          validation:
            bounds<>: [0.0, 100.0]
        reorder_hold_ms:
          type: double
          default_value: 50.0
          description: 'NatNet frames server -> client: longest hold of a reordered datagram [ms]'
          validation:
            bounds<>: [0.001, 10000.0]
        max_queue:
          type: int
          default_value: 10000
          description: 'NatNet frames server -> client: datagrams in flight beyond which new ones are
            dropped'
          validation:
            bounds<>: [1, 10000000]
        seed:
          type: int
          default_value: 0
          description: 'NatNet frames server -> client: fault random seed'
          validation:
            bounds<>: [0, 2147483647]
