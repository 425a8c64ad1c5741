# recorder node and `slungload record` (msg_docs/tools.md): what goes into the rosbag2 folder.
# Each topic is name[:pkg/msg/Type[:qos]]; relative names resolve in the node's namespace.
# With type and QoS (stream = best effort, latched = reliable + transient local, events =
# reliable + volatile; nodes/qos.py) the subscription is made at once, so nothing published
# after the recorder started is missed; a bare name (or a glob pattern) waits for a publisher
# and takes the type and the QoS it offers.
recorder:
  ros__parameters:
    output: ''                   # bag folder, must not exist; '' = rosbag2_<date>-<time>
    storage: mcap                # mcap (Jazzy default) | sqlite3
    all_topics: false            # also record every other topic (ros2 bag record -a)
    duration_s: 0.0              # stop after this long; 0 = until SIGINT/SIGTERM [s]
    depth: 1000                  # history depth of every subscription
    discovery_period_s: 0.2      # graph poll period [s]
    batch_period_s: 0.1          # least time between waits; each wake takes all queued [s]
    queue_limit: 200000          # messages waiting for the writer thread before drops
    diagnostics:
      period_s: 1.0              # /diagnostics period [s]
      queue_warn_ratio: 0.5      # WARN above this fraction of queue_limit; ERROR on drops
    topics:
      - mocap/quad/pose:geometry_msgs/msg/PoseStamped:stream
      - mocap/load/pose:geometry_msgs/msg/PoseStamped:stream
      - drone/attitude:sensor_msgs/msg/Imu:stream
      - drone/status:diagnostic_msgs/msg/DiagnosticStatus:latched
      - control/attitude_thrust:sensor_msgs/msg/JointState:stream
      - control/solver:sensor_msgs/msg/JointState:stream
      - estimator/state:sensor_msgs/msg/JointState:stream
      - estimator/odometry:nav_msgs/msg/Odometry:stream
      - estimator/swing:sensor_msgs/msg/JointState:stream
      - estimator/load:sensor_msgs/msg/JointState:latched   # the identified load (core/load_id.py)
      - mission/state:std_msgs/msg/String:latched
      - mission/phase:std_msgs/msg/String:latched
      - mission/transitions:diagnostic_msgs/msg/DiagnosticArray:latched   # every change, stamped
      - mission/plan:nav_msgs/msg/Path:latched     # the flight plan's waypoints
      - control/plan:nav_msgs/msg/Path:latched     # ltv_mpc: each leg's planned path
      - mission/reference:geometry_msgs/msg/PointStamped:latched
      - mission/goal:geometry_msgs/msg/PointStamped:events
      - mission/heartbeat:std_msgs/msg/String:stream
      - /diagnostics:diagnostic_msgs/msg/DiagnosticArray:events
      # simulator only (msg_docs/sim.md); never published on a real flight
      - sim/ground_truth:nav_msgs/msg/Odometry:stream
      - sim/ground_truth/load:nav_msgs/msg/Odometry:stream
      - sim/ground_truth/swing:sensor_msgs/msg/JointState:stream
      - sim/ground_truth/status:sensor_msgs/msg/JointState:stream
      - sim/ground_truth/*         # any other companion: type and QoS from its publisher
