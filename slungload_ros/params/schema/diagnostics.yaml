# Parameter schema, group 'diagnostics' (generate_parameter_library layout; slungload_ros/params/schema.py).
diagnostics:
  diagnostics:
    period_s:
      type: double
      default_value: 1.0
      description: /diagnostics period [s]
      validation:
        bounds<>: [0.05, 60.0]
    rate_warn_ratio:
      type: double
      default_value: 0.8
      description: 'Measured/expected rate below this: WARN'
      validation:
        bounds<>: [0.0, 1.0]
    rate_error_ratio:
      type: double
      default_value: 0.5
      description: 'Measured/expected rate below this: ERROR'
      validation:
        bounds<>: [0.0, 1.0]
    rejected_warn_ratio:
      type: double
      default_value: 0.0
      description: 'Rejected/received inputs above this: WARN'
      validation:
        bounds<>: [0.0, 1.0]
    rejected_error_ratio:
      type: double
      default_value: 0.1
      description: 'Rejected/received inputs above this: ERROR'
      validation:
        bounds<>: [0.0, 1.0]
    nis_warn:
      type: double
      default_value: 3.0
      description: 'Mean NIS per measured value above this: WARN'
      validation:
        bounds<>: [0.0, 1000000.0]
    nis_error:
      type: double
      default_value: 10.0
      description: 'Mean NIS per measured value above this: ERROR'
      validation:
        bounds<>: [0.0, 1000000.0]
    solver_warn_ms:
      type: double
      default_value: 5.0
      description: 'p99 solve time above this: WARN [ms]'
      validation:
        bounds<>: [0.0, 10000.0]
    solver_error_ms:
      type: double
      default_value: 8.0
      description: 'p99 solve time above this: ERROR [ms]'
      validation:
        bounds<>: [0.0, 10000.0]
    fallback_warn_ratio:
      type: double
      default_value: 0.0
      description: 'Fallbacks/solves above this: WARN'
      validation:
        bounds<>: [0.0, 1.0]
    fallback_error_ratio:
      type: double
      default_value: 0.1
      description: 'Fallbacks/solves above this: ERROR'
      validation:
        bounds<>: [0.0, 1.0]
    drop_warn_ratio:
      type: double
      default_value: 0.02
      description: WARN when dropped / received frames > ratio
      validation:
        bounds<>: [0.0, 1.0]
    drop_error_ratio:
      type: double
      default_value: 0.2
      description: ERROR when dropped / received frames > ratio
      validation:
        bounds<>: [0.0, 1.0]
    stale_error_s:
      type: double
      default_value: 0.5
      description: ERROR when the newest pose is older than this [s]
      validation:
        bounds<>: [0.0, 60.0]
    queue_warn_ratio:
      type: double
      default_value: 0.5
      description: WARN when the writer queue is fuller than this fraction of queue_limit (ERROR on any
        drop or write error)
      read_only: true
      validation:
        bounds<>: [0.0, 1.0]
