"""The QoS profiles of the graph, chosen once here (see msg_docs/README.md).

- Streams (mocap poses, telemetry, state, commands): sensor-data profile, best effort, keep
  last. A late sample is worth less than the next one, and a reliable retransmit would add
  latency to the 100 Hz loop.
- State that a late joiner must see (mission state, reference, drone status): reliable,
  transient local, depth 1, i.e. latched.
- Events and diagnostics: reliable, volatile, keep last 10.
"""

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

__all__ = ['STREAM', 'LATCHED', 'EVENTS']

STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos_profile_sensor_data.depth,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
