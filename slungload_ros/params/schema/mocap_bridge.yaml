# Parameter schema, group 'mocap_bridge' (generate_parameter_library layout; slungload_ros/params/schema.py).
mocap_bridge:
  natnet:
    server_address:
      type: string
      default_value: 127.0.0.1
      description: Motive IPv4 address (its Local Interface)
      read_only: true
    local_address:
      type: string
      default_value: 127.0.0.1
      description: 'own IPv4: command socket bind address and multicast join interface'
      read_only: true
    command_port:
      type: int
      default_value: 1510
      description: NatNet command port of the server
      read_only: true
      validation:
        bounds<>: [1, 65535]
    data_port:
      type: int
      default_value: 1511
      description: NatNet multicast data port (unused in unicast)
      read_only: true
      validation:
        bounds<>: [1, 65535]
    multicast_group:
      type: string
      default_value: 239.255.42.99
      description: NatNet multicast group
      read_only: true
    use_multicast:
      type: bool
      default_value: false
      description: 'true: join the multicast group; false: unicast on the command socket'
      read_only: true
    natnet_version:
      type: string
      default_value: ''
      description: ''''' = the server''s bitstream; e.g. ''3.1'' requests that version'
      read_only: true
    up_axis:
      type: string
      default_value: y
      description: '''y'': Motive Y-up converted to ENU; ''z'': Motive already ENU'
      read_only: true
      validation:
        one_of<>: [[y, z]]
    connect_timeout_s:
      type: double
      default_value: 1.0
      description: wait per handshake attempt [s]
      read_only: true
    connect_attempts:
      type: int
      default_value: 3
      description: attempts per handshake step
      read_only: true
    keepalive_period_s:
      type: double
      default_value: 1.0
      description: unicast keep-alive period [s]
      read_only: true
    modeldef_refresh_s:
      type: double
      default_value: 1.0
      description: minimum interval between model definition re-requests [s]
      read_only: true
    receive_poll_s:
      type: double
      default_value: 0.05
      description: receive wait granularity; bounds shutdown time [s]
      read_only: true
    receive_buffer_bytes:
      type: int
      default_value: 4194304
      description: requested SO_RCVBUF [bytes]
      read_only: true
    server_data_port:
      type: int
      default_value: 0
      description: UDP source port of the server frames; 0 = learn from the first frame after the handshake
        and lock it
      read_only: true
      validation:
        bounds<>: [0, 65535]
    max_frame_jump:
      type: int
      default_value: 400
      description: largest frame-number step that continues the accepted sequence [frames]
      read_only: true
      validation:
        bounds<>: [1, 999]
    resync_frames:
      type: int
      default_value: 5
      description: consecutive consistent frames that confirm a new sequence (server restart) [frames]
      read_only: true
      validation:
        bounds<>: [1, 1000]
    source_timeout_s:
      type: double
      default_value: 1.0
      description: 'learnt data port: silence of the locked source before another port may start a confirmation
        [s]'
      read_only: true
      validation:
        bounds<>: [0.01, 600.0]
  mocap:
    source:
      type: string
      default_value: natnet
      description: '''natnet'' (NatNet client) or ''relay'' (republish PoseStamped)'
      read_only: true
      validation:
        one_of<>: [[natnet, relay]]
    quad_body:
      type: string
      default_value: quad
      description: NatNet rigid body name (or streaming id) of the quadrotor
      read_only: true
    load_body:
      type: string
      default_value: load
      description: NatNet rigid body name (or streaming id) of the load
      read_only: true
    reconnect_period_s:
      type: double
      default_value: 1.0
      description: wait between NatNet connection attempts [s]
      read_only: true
      validation:
        bounds<>: [0.05, 60.0]
    reconnect_after_s:
      type: double
      default_value: 3.0
      description: 'no frame for this long while connected: reconnect [s]'
      read_only: true
      validation:
        bounds<>: [0.1, 600.0]
  relay:
    quad_topic:
      type: string
      default_value: /vrpn_mocap/quad/pose
      description: input PoseStamped topic of the quadrotor
      read_only: true
    load_topic:
      type: string
      default_value: /vrpn_mocap/load/pose
      description: input PoseStamped topic of the load
      read_only: true
    frame_conversion:
      type: string
      default_value: none
      description: 'input frame: ''none'' (ENU), ''yup_to_enu'', ''ned_to_enu'''
      read_only: true
      validation:
        one_of<>: [[none, yup_to_enu, ned_to_enu]]
    stamp:
      type: string
      default_value: source
      description: '''source'' keeps the input stamp (receive time if it is zero); ''receive'' restamps
        with the receive time'
      read_only: true
      validation:
        one_of<>: [[source, receive]]
