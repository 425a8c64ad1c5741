# Parameter schema, group 'scheduling' (generate_parameter_library layout; slungload_ros/params/schema.py).
scheduling:
  scheduling:
    policy:
      type: string
      default_value: other
      description: 'Linux scheduling policy of every thread of the process: other (time sharing), fifo
        or rr (real time, needs CAP_SYS_NICE or an rtprio limit)'
      read_only: true
      validation:
        one_of<>: [[other, fifo, rr]]
    priority:
      type: int
      default_value: 0
      description: Real-time priority for fifo / rr, 1 (lowest) to 99; 0 for other
      read_only: true
      validation:
        bounds<>: [0, 99]
    nice:
      type: int
      default_value: 0
      description: Niceness, -20 (most favoured) to 19; negative needs CAP_SYS_NICE
      read_only: true
      validation:
        bounds<>: [-20, 19]
    executor:
      type: string
      default_value: default
      description: 'Executor that spins the node: default (the node''s own rclpy executor, Python) or
        events (rclpy''s C++ EventsExecutor, single threaded, far less CPU per wake-up; a node that
        polls subscriptions without hiding them or has guard conditions refuses it; blocking
        services stay on a companion node with a multi-threaded executor of its own)'
      read_only: true
      validation:
        one_of<>: [[default, events]]
