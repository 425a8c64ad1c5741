# Parameter schema, group 'load_id' (generate_parameter_library layout; slungload_ros/params/schema.py).
# The in-flight identification of the load (core/load_id.py, docs/design.md "Knowing the load"):
# read by the estimator, which publishes estimator/load.
load_id:
  load_id:
    liftoff_m:
      type: double
      default_value: 0.1
      description: The quadrotor is off the floor this far above flight.ground_z_m [m]
      validation:
        bounds<>: [0.01, 1.0]
    load_lift_m:
      type: double
      default_value: 0.02
      description: The load has left the floor this far above its resting z [m]
      validation:
        bounds<>: [0.005, 0.5]
    slack_margin_s:
      type: double
      default_value: 0.3
      description: Left out of the vehicle-alone window before the load lifts (the cable may pull) [s]
      validation:
        bounds<>: [0.0, 5.0]
    min_alone_s:
      type: double
      default_value: 0.8
      description: Shortest usable vehicle-alone window, lift-off to load lift-off [s]
      validation:
        bounds<>: [0.2, 30.0]
    settle_s:
      type: double
      default_value: 1.5
      description: Wait after the load lifted before the first hanging window [s]
      validation:
        bounds<>: [0.0, 30.0]
    window_s:
      type: double
      default_value: 1.5
      description: Length of one hanging window (one cable and one mass value) [s]
      validation:
        bounds<>: [0.2, 30.0]
    fit_s:
      type: double
      default_value: 0.3
      description: Span of the straight-line velocity fits at each end of a window [s]
      validation:
        bounds<>: [0.05, 5.0]
    max_gap_s:
      type: double
      default_value: 0.1
      description: Longest gap between frames or thrust samples inside a window; a window with a longer one (a stalled station) is dropped [s]
      validation:
        bounds<>: [0.02, 5.0]
    windows:
      type: int
      default_value: 3
      description: Consecutive hanging windows that must agree for convergence [-]
      validation:
        bounds<>: [1, 20]
    cable_tolerance_m:
      type: double
      default_value: 0.01
      description: Largest cable spread of the agreeing windows [m]
      validation:
        bounds<>: [0.0001, 0.5]
    mass_tolerance:
      type: double
      default_value: 0.1
      description: Largest load-mass spread of the agreeing windows over their mean [fraction]
      validation:
        bounds<>: [0.001, 1.0]
    cable_min_m:
      type: double
      default_value: 0.3
      description: Shortest accepted cable; Auto is refused outside the limits [m]
      validation:
        bounds<>: [0.01, 10.0]
    cable_max_m:
      type: double
      default_value: 2.0
      description: Longest accepted cable [m]
      validation:
        bounds<>: [0.01, 10.0]
    mass_min_kg:
      type: double
      default_value: 0.005
      description: Lightest accepted load [kg]
      validation:
        bounds<>: [0.0001, 10.0]
    mass_max_kg:
      type: double
      default_value: 0.3
      description: Heaviest accepted load [kg]
      validation:
        bounds<>: [0.0001, 10.0]
