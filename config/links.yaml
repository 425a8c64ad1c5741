# Wire links of the ground station (msg_docs/mavlink.md). ROS 2 parameter file.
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
      heartbeat_timeout_s: 3.0     # vehicle counts as connected while its heartbeat is younger
