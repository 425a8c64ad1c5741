# Parameter schema, group 'drone_bridge' (generate_parameter_library layout; slungload_ros/params/schema.py).
drone_bridge:
  mavlink:
    url:
      type: string
      default_value: udpin:127.0.0.1:14540
      description: udpin:HOST:PORT binds and replies to the vehicle; udpout:HOST:PORT sends there
      read_only: true
    source_system:
      type: int
      default_value: 255
      description: own MAVLink system id (ground station)
      read_only: true
    source_component:
      type: int
      default_value: 191
      description: own MAVLink component id
      read_only: true
    target_system:
      type: int
      default_value: 1
      description: the vehicle's system id; other systems are dropped and counted
      read_only: true
    target_component:
      type: int
      default_value: 1
      description: the autopilot's component id; 0 accepts every component
      read_only: true
    profile:
      type: string
      default_value: px4
      description: 'px4 | ardupilot | generic: offboard mode entry and thrust meaning'
      read_only: true
      validation:
        one_of<>: [[px4, ardupilot, generic]]
    attitude_rate_hz:
      type: double
      default_value: 500.0
      description: ATTITUDE rate requested from the vehicle [Hz]
      read_only: true
    setpoint_rate_hz:
      type: double
      default_value: 100.0
      description: SET_ATTITUDE_TARGET keep-alive stream rate [Hz]
      read_only: true
    heartbeat_rate_hz:
      type: double
      default_value: 1.0
      description: own HEARTBEAT rate [Hz]
      read_only: true
    command_timeout_s:
      type: double
      default_value: 0.5
      description: wait for COMMAND_ACK per attempt [s]
      read_only: true
    command_retries:
      type: int
      default_value: 2
      description: command re-sends after a timeout
      read_only: true
      validation:
        bounds<>: [0, 10]
    signing_key_file:
      type: string
      default_value: ''
      description: MAVLink 2 signing key file (32 raw bytes or 64 hex digits); '' = off
      read_only: true
    signing_link_id:
      type: int
      default_value: 1
      description: link id of own signatures
      read_only: true
    ardupilot_thrust_mode:
      type: string
      default_value: thrust
      description: thrust (GUID_OPTIONS bit 3) | climb_rate (0.5 = hold)
      read_only: true
      validation:
        one_of<>: [[thrust, climb_rate]]
    climb_rate_hover_thrust_n:
      type: double
      default_value: 4.866
      description: hover thrust mapped to 0.5 in climb_rate mode [N]
      read_only: true
    climb_rate_span_n:
      type: double
      default_value: 2.0
      description: thrust error mapped to full climb/descent in climb_rate mode [N]
      read_only: true
    offboard_warmup_s:
      type: double
      default_value: 1.0
      description: stream this long before asking PX4 for OFFBOARD [s]
      read_only: true
    setpoint_timeout_s:
      type: double
      default_value: 0.5
      description: stop streaming a setpoint older than this; 0 = never [s]
      read_only: true
    heartbeat_timeout_s:
      type: double
      default_value: 3.0
      description: vehicle counts as connected while its heartbeat is younger, and the locked vehicle
        address must be silent this long before another may replace it [s]
      read_only: true
    vehicle_address:
      type: string
      default_value: ''
      description: ''''' learns the vehicle''s address from the first accepted message and locks it;
        ''HOST:PORT'' pins it (udpin only)'
      read_only: true
    heartbeat_confirm:
      type: int
      default_value: 3
      description: consecutive HEARTBEATs that must agree before an unexpected change of armed/mode is
        adopted; 1 is used with signing on
      read_only: true
      validation:
        bounds<>: [1, 10]
  bridge:
    arm_timeout_s:
      type: double
      default_value: 3.0
      description: drone/arm gives up after the warm-up plus this [s]
      validation:
        bounds<>: [0.1, 60.0]
    idle_hold_s:
      type: double
      default_value: 2.0
      description: after arming, hold idle thrust until the first command, for at most this long [s]
      validation:
        bounds<>: [0.0, 60.0]
    sys_status_rate_hz:
      type: double
      default_value: 2.0
      description: SYS_STATUS rate requested (battery) [Hz]
      read_only: true
      validation:
        bounds<>: [0.0, 100.0]
    stream_request_period_s:
      type: double
      default_value: 2.0
      description: retry period of the telemetry stream requests [s]
      read_only: true
      validation:
        bounds<>: [0.1, 60.0]
    land_confirm_timeout_s:
      type: double
      default_value: 5.0
      description: drone/land (and the command-loss watchdog) waits this long after the ACK for a HEARTBEAT
        reporting the land mode [s]
      validation:
        bounds<>: [0.1, 60.0]
    command_loss_s:
      type: double
      default_value: 1.0
      description: 'armed in offboard and streaming, no valid control/attitude_thrust for this long after
        the idle hold: ask the autopilot to land [s]'
      validation:
        bounds<>: [0.05, 10.0]
  status:
    attitude_timeout_s:
      type: double
      default_value: 0.5
      description: drone/status WARN when ATTITUDE is older [s]
      validation:
        bounds<>: [0.0, 60.0]
    battery_warn_pct:
      type: int
      default_value: 20
      description: drone/status WARN below this remaining charge [%]
      validation:
        bounds<>: [0, 100]
    period_s:
      type: double
      default_value: 0.1
      description: drone/status is republished at least this often, with attitude_age_s, so the mission
        can watch telemetry without the 500 Hz stream [s]
      read_only: true
      validation:
        bounds<>: [0.02, 10.0]
