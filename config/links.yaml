# Wire links of the ground station (msg_docs/bridges.md, msg_docs/mavlink.md, msg_docs/natnet.md).
# ROS 2 parameter file; the bridges also read the `/**` keys of vehicle.yaml (bounds.*,
# thrust_map.*, rates.*, vehicle.yaw_rad) and mission.yaml (diagnostics.*).
drone_bridge:
  ros__parameters:
    mavlink:
      # udpin:HOST:PORT binds and replies to the vehicle (PX4 SITL offboard link: 14580 -> 14540);
      # udpout:HOST:PORT sends to a vehicle that listens there (e.g. udpout:192.0.2.10:14550).
      url: udpin:127.0.0.1:14540
      source_system: 255           # own system id (ground station)
      source_component: 191        # MAV_COMP_ID_ONBOARD_COMPUTER
      target_system: 1             # vehicle; messages from other systems are dropped and counted
      target_component: 1          # autopilot; 0 accepts every component of target_system
      profile: px4                 # px4 | ardupilot | generic
      attitude_rate_hz: 500.0      # ATTITUDE requested with MAV_CMD_SET_MESSAGE_INTERVAL [Hz]
      setpoint_rate_hz: 100.0      # SET_ATTITUDE_TARGET stream [Hz]
      heartbeat_rate_hz: 1.0       # own HEARTBEAT [Hz]
      command_timeout_s: 0.5       # wait for COMMAND_ACK per attempt [s]
      command_retries: 2           # re-sends after a timeout
      signing_key_file: ''         # 32 raw bytes or 64 hex digits; '' = MAVLink 2 signing off
      signing_link_id: 1
      ardupilot_thrust_mode: thrust  # thrust (GUID_OPTIONS bit 3 set) | climb_rate (0.5 = hold)
      climb_rate_hover_thrust_n: 4.866  # (m_Q + m_L) g [N], maps to 0.5 in climb_rate mode
      climb_rate_span_n: 2.0       # thrust error [N] mapping to full climb / descent
      offboard_warmup_s: 1.0       # stream this long before asking PX4 for OFFBOARD [s]
      setpoint_timeout_s: 0.5      # stop streaming a setpoint older than this [s]; 0 = never
      heartbeat_timeout_s: 3.0     # vehicle counts as connected while its heartbeat is younger;
                                   # a locked vehicle address silent this long may be replaced [s]
      vehicle_address: ''          # '' = learn the vehicle's address from its first accepted
                                   # message, then lock it; 'HOST:PORT' = pinned (udpin only)
      heartbeat_confirm: 3         # consecutive HEARTBEATs before an unexpected armed/mode change
                                   # is adopted (1..10); with signing on 1 is used
    bridge:
      arm_timeout_s: 3.0           # drone/arm gives up after the PX4 warm-up plus this [s]
      idle_hold_s: 2.0             # after arming, stream idle thrust until the first command [s]
      sys_status_rate_hz: 2.0      # SYS_STATUS (battery) rate asked from the vehicle [Hz]
      stream_request_period_s: 2.0 # retry period of the telemetry stream requests [s]
      land_confirm_timeout_s: 5.0  # drone/land: wait this long after the ACK for a HEARTBEAT in
                                   # the land mode before answering failure [s]
      command_loss_s: 1.0          # armed in offboard, streaming, idle hold over, and no valid
                                   # control/attitude_thrust this long: autopilot lands [s]
    status:
      attitude_timeout_s: 0.5      # drone/status WARN when ATTITUDE is older than this [s]
      battery_warn_pct: 20         # drone/status WARN below this remaining charge [%]
      period_s: 0.1                # republish drone/status (with attitude_age_s) this often [s]

mocap_bridge:
  ros__parameters:
    mocap:
      source: natnet               # natnet (NatNet client) | relay (republish PoseStamped)
      quad_body: quad              # NatNet rigid body name (or streaming id) of the quadrotor
      load_body: load              # ... and of the load
      reconnect_period_s: 1.0      # wait between NatNet connection attempts [s]
      reconnect_after_s: 3.0       # no frame for this long while connected: reconnect [s]
    natnet:                        # NatNet client (msg_docs/natnet.md, Configuration keys)
      server_address: 127.0.0.1    # Motive's Local Interface
      local_address: 127.0.0.1     # own address on the mocap network
      command_port: 1510
      data_port: 1511
      multicast_group: 239.255.42.99
      use_multicast: false         # unicast (Motive: Transmission Type Unicast)
      natnet_version: ''           # '' = the server's bitstream; e.g. '3.1' requests it
      up_axis: 'y'                 # 'y': Motive Y-up to ENU; 'z': already ENU (quoted: YAML 1.1 bool)
      connect_timeout_s: 1.0
      connect_attempts: 3
      keepalive_period_s: 1.0
      modeldef_refresh_s: 1.0
      receive_poll_s: 0.05
      receive_buffer_bytes: 4194304
      server_data_port: 0          # UDP source port of Motive's frames; 0 = learn it from the
                                   # first frame after the handshake and lock it (not documented
                                   # by Motive; pin it once seen, e.g. in natnet_* diagnostics)
      max_frame_jump: 400          # largest frame-number step that continues the stream [frames]
                                   # (> 1 s of lost frames at 360 Hz, 8 s at 50 Hz)
      resync_frames: 5             # consecutive consistent frames confirming a new sequence
                                   # (Motive restart) before delivery resumes [frames]
      source_timeout_s: 1.0        # learnt port only: locked source silent this long before
                                   # another port of the server may be confirmed [s]
    relay:                         # source: relay (another driver publishes PoseStamped)
      quad_topic: /vrpn_mocap/quad/pose   # vrpn_mocap: /vrpn_mocap/<body>/pose
      load_topic: /vrpn_mocap/load/pose   # mocap4r2 / natnet_ros2: set their topic names
      frame_conversion: none       # none (ENU) | yup_to_enu (raw Motive) | ned_to_enu
      stamp: source                # source: keep the driver's stamp | receive: restamp now
    diagnostics:                   # with period_s, rate_*_ratio from mission.yaml `/**`
      drop_warn_ratio: 0.02        # lost / received frames above this in a period: WARN
      drop_error_ratio: 0.2        # ... above this: ERROR
      stale_error_s: 0.5           # newest pose of a body older than this: ERROR [s]
