# Parameter schema, group 'metrics' (generate_parameter_library layout; slungload_ros/params/schema.py).
# The definitions of the transport figures that `slungload fly`, `plot`, `evaluate` and `table`
# print (slungload_ros/core/transport_metrics.py).
metrics:
  metrics:
    residual_window_s:
      type: double
      default_value: 2.0
      description: residual swing is the largest cable angle over this window after arrival [s]
      validation:
        bounds<>: [0.01, 600.0]
    arrival_tolerance_m:
      type: double
      default_value: 0.05
      description: arrival needs the quadrotor this close to its target (3-D), and staying so [m]
      validation:
        bounds<>: [0.001, 10.0]
    arrival_swing_deg:
      type: double
      default_value: 1.0
      description: arrival needs the cable angle below this [deg]
      validation:
        bounds<>: [0.01, 90.0]
    delivery_window_s:
      type: double
      default_value: 1.0
      description: delivery error is that of the mean quadrotor position over the last this of the delivery leg [s]
      validation:
        bounds<>: [0.0, 600.0]
    altitude_band_m:
      type: double
      default_value: 0.02
      description: the altitude has recovered once it stays this close to its set point [m]
      validation:
        bounds<>: [0.0001, 10.0]
    bound_margin:
      type: double
      default_value: 0.005
      description: an input counts as at its bound within this fraction of its range (max - min) [1]
      validation:
        bounds<>: [0.0, 0.5]
