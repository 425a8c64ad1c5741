# Linux scheduling of each node process (slungload_ros/io/scheduling.py; docs/design.md,
# "Node graph timing"). Every node reads its section at start-up; all keys are read-only.
#   policy: other (time sharing) | fifo | rr (real time: preempts every `other` thread)
#   priority: 1..99 for fifo / rr, 0 for other
#   nice: -20..19, for other (a positive value yields the cores to the others)
#   executor: default (the node's own rclpy executor) | events (rclpy's C++ EventsExecutor:
#     single threaded, less CPU per wake-up). The drone bridge's and the mission's blocking
#     services are on a companion node of their process, which a multi-threaded executor
#     spins beside it.
# The mocap -> estimator -> controller -> drone chain runs SCHED_FIFO so that a mocap frame is
# processed as soon as it arrives, whatever else the ground station runs. That needs
# CAP_SYS_NICE: root, `sudo setcap cap_sys_nice+ep` on the interpreter, or an rtprio limit
# (`@realtime - rtprio 60` in /etc/security/limits.conf). Without it each node logs a warning
# and runs at normal priority; its latency then depends on the load of the machine.
mocap_bridge:
  ros__parameters:
    scheduling: {policy: fifo, priority: 50, nice: 0, executor: events}
estimator:
  ros__parameters:
    scheduling: {policy: fifo, priority: 50, nice: 0, executor: events}
controller:
  ros__parameters:
    scheduling: {policy: fifo, priority: 50, nice: 0, executor: events}
drone_bridge:
  ros__parameters:
    scheduling: {policy: fifo, priority: 50, nice: 0, executor: events}
# The simulated vehicle and mocap system stand in for hardware with its own clock: real time
# below the chain keeps their 1 kHz loop and frame timing regular.
sim:
  ros__parameters:
    scheduling: {policy: fifo, priority: 40, nice: 0}
# The mission supervises the links: time-shared behind the real-time processes (two vehicles
# on one 2-core station) its freshness checks can see a healthy estimator as lost and land. Real
# time below the others, so it runs on time but never delays the chain (about 5 % of a core).
mission:
  ros__parameters:
    scheduling: {policy: fifo, priority: 30, nice: 0, executor: events}
# Logging buffers its input (deep histories, receive timestamps) and may run late.
recorder:
  ros__parameters:
    scheduling: {policy: other, priority: 0, nice: 10}
# Views for people: the lowest claim on the station's cores.
viz:
  ros__parameters:
    scheduling: {policy: other, priority: 0, nice: 15}
