# Parameter schema, group 'recorder' (generate_parameter_library layout; slungload_ros/params/schema.py).
recorder:
  output:
    type: string
    default_value: ''
    description: bag folder to create (must not exist); '' = rosbag2_<date>-<time>
    read_only: true
  storage:
    type: string
    default_value: mcap
    description: 'storage plugin: mcap | sqlite3'
    read_only: true
    validation:
      one_of<>: [[mcap, sqlite3]]
  topics:
    type: string_array
    default_value: ['mocap/quad/pose:geometry_msgs/msg/PoseStamped:stream', 'mocap/load/pose:geometry_msgs/msg/PoseStamped:stream',
      'drone/attitude:sensor_msgs/msg/Imu:stream', 'drone/status:diagnostic_msgs/msg/DiagnosticStatus:latched',
      'control/attitude_thrust:sensor_msgs/msg/JointState:stream', 'control/solver:sensor_msgs/msg/JointState:stream',
      'estimator/state:sensor_msgs/msg/JointState:stream', 'estimator/odometry:nav_msgs/msg/Odometry:stream',
      'estimator/swing:sensor_msgs/msg/JointState:stream', 'estimator/load:sensor_msgs/msg/JointState:latched',
      'mission/state:std_msgs/msg/String:latched',
      'mission/phase:std_msgs/msg/String:latched', 'mission/transitions:diagnostic_msgs/msg/DiagnosticArray:latched',
      'mission/plan:nav_msgs/msg/Path:latched', 'control/plan:nav_msgs/msg/Path:latched',
      'mission/reference:geometry_msgs/msg/PointStamped:latched',
      'mission/goal:geometry_msgs/msg/PointStamped:events', 'mission/heartbeat:std_msgs/msg/String:stream',
      '/diagnostics:diagnostic_msgs/msg/DiagnosticArray:events', 'sim/ground_truth:nav_msgs/msg/Odometry:stream',
      'sim/ground_truth/load:nav_msgs/msg/Odometry:stream', 'sim/ground_truth/swing:sensor_msgs/msg/JointState:stream',
      'sim/ground_truth/status:sensor_msgs/msg/JointState:stream', sim/ground_truth/*]
    description: name[:pkg/msg/Type[:stream|latched|events]] to record; relative names resolve in the
      namespace
    read_only: true
  all_topics:
    type: bool
    default_value: false
    description: also record every other topic that appears (ros2 bag -a)
    read_only: true
  duration_s:
    type: double
    default_value: 0.0
    description: stop after this long; 0 = until SIGINT/SIGTERM [s]
    read_only: true
    validation:
      bounds<>: [0.0, 10000000.0]
  depth:
    type: int
    default_value: 1000
    description: history depth of every subscription (absorbs bursts and batches)
    read_only: true
    validation:
      bounds<>: [1, 100000]
  discovery_period_s:
    type: double
    default_value: 0.2
    description: graph poll period for new publishers [s]
    read_only: true
    validation:
      bounds<>: [0.01, 10.0]
  batch_period_s:
    type: double
    default_value: 0.1
    description: least time between two waits for samples; each wake takes every queued sample (0 = one
      wake per sample) [s]
    read_only: true
    validation:
      bounds<>: [0.0, 0.5]
  queue_limit:
    type: int
    default_value: 200000
    description: messages waiting for the writer before new ones are dropped (counted)
    read_only: true
    validation:
      bounds<>: [100, 10000000]
