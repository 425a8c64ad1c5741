# Which keys of the schema each reader takes (names, or prefixes ending in '.' or '_'), which
# of them it takes at run time (`ros2 param set`; the others are refused with a reason),
# defaults of its own where they differ from the key's, and the file sections it reads
# besides `/**` (its own name unless given). `evaluate` is the offline tools' reader
# (`slungload evaluate`, `table`, `bench`): the estimator's and the controller's keys.
estimator:
  keys: [vehicle., attitude., bounds., rates., thrust_map., estimator., controller.type,
         controller.discretisation, frames., estimator_node., flight.ground_z_m, load_id.,
         diagnostics.period_s, diagnostics.rate_, diagnostics.rejected_, diagnostics.nis_,
         scheduling.]
  dynamic: [diagnostics.rate_, diagnostics.rejected_, diagnostics.nis_]
  defaults: {scheduling.policy: fifo, scheduling.priority: 50, scheduling.executor: events}
controller:
  keys: [vehicle., attitude., bounds., rates.control_hz, thrust_map., controller., solver.,
         frames.world, freshness.estimate_timeout_s, freshness.mission_timeout_s, flight.,
         landing., hover_law., diagnostics.period_s, diagnostics.rate_,
         diagnostics.rejected_, diagnostics.solver_, diagnostics.fallback_, scheduling.]
  dynamic: [diagnostics.rate_, diagnostics.rejected_, diagnostics.solver_,
            diagnostics.fallback_]
  defaults: {scheduling.policy: fifo, scheduling.priority: 50, scheduling.executor: events}
mission:
  keys: [vehicle.cable_length_m, rates., frames.world, frames.base, freshness.,
         flight.landing_rate_mps, flight.ground_z_m, landing.touchdown_, landing.stall_error_m,
         landing.open_loop_max_s, landing.ground_check_m, diagnostics.period_s,
         diagnostics.rate_, mission., plan., geofence., scheduling.]
  dynamic: [diagnostics.rate_]
  defaults: {scheduling.policy: fifo, scheduling.priority: 30, scheduling.executor: events}
drone_bridge:
  keys: [mavlink., thrust_map., bounds., vehicle.yaw_rad, rates.attitude_hz, bridge., status.,
         diagnostics.period_s, diagnostics.rate_warn_ratio, controller.type,
         controller.aggressive.angle_max_rad, scheduling.]
  dynamic: [bounds., rates.attitude_hz, bridge.arm_timeout_s, bridge.idle_hold_s,
            bridge.land_confirm_timeout_s, bridge.command_loss_s, status.attitude_timeout_s,
            status.battery_warn_pct, diagnostics.rate_warn_ratio]
  defaults: {scheduling.policy: fifo, scheduling.priority: 50, scheduling.executor: events}
mocap_bridge:
  keys: [mocap., natnet., relay., rates.mocap_hz, diagnostics.period_s, diagnostics.rate_,
         diagnostics.drop_, diagnostics.stale_error_s, scheduling.]
  dynamic: [rates.mocap_hz, diagnostics.period_s, diagnostics.rate_, diagnostics.drop_,
            diagnostics.stale_error_s]
  defaults: {scheduling.policy: fifo, scheduling.priority: 50, scheduling.executor: events}
sim:
  keys: [sim., vehicle., attitude., bounds., rates., thrust_map., scheduling.]
  dynamic: [sim.attitude_bias_rad, sim.force_quad_n, sim.force_load_n]
  defaults: {scheduling.policy: fifo, scheduling.priority: 40}
recorder:
  keys: [output, storage, topics, all_topics, duration_s, depth, discovery_period_s,
         batch_period_s, queue_limit, diagnostics.period_s, diagnostics.queue_warn_ratio,
         scheduling.]
  defaults: {scheduling.nice: 10}
teleop:
  keys: [teleop., scheduling.]
  dynamic: [teleop.step_xy_m, teleop.step_z_m, teleop.service_timeout_s]
viz:
  keys: [viz., frames.world, scheduling.]
  dynamic: []
  defaults: {scheduling.policy: other, scheduling.priority: 0, scheduling.nice: 15}
evaluate:
  keys: [vehicle., attitude., bounds., rates., thrust_map., estimator., controller., solver.,
         frames., estimator_node., flight., landing., freshness.estimate_timeout_s,
         freshness.mission_timeout_s, hover_law., diagnostics.period_s, diagnostics.rate_,
         diagnostics.rejected_, diagnostics.nis_, diagnostics.solver_, diagnostics.fallback_,
         evaluate., metrics., scheduling.]
  sections: [estimator, controller, evaluate]
