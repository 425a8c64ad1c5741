"""The simulated world: plant, MAVLink vehicle and NatNet server; no ROS imports."""
