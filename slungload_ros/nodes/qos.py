"""The QoS profiles of the graph, chosen once here (see msg_docs/README.md).

- Streams (mocap poses, telemetry, state, commands): sensor-data profile, best effort, keep
  last. A late sample is worth less than the next one, and a reliable retransmit would add
  latency to the 100 Hz loop.
- State that a late joiner must see (mission state, reference, drone status): reliable,
  transient local, depth 1, i.e. latched.
- The history of the mission's transitions (mission/transitions): reliable, transient local,
  depth 200. A depth-1 writer cannot repair a lost sample once the next one has replaced it;
  this writer still holds the sample when the reader asks for it, and a late joiner (a
  recorder started in Hover) gets every transition in order.
- Events and diagnostics: reliable, volatile, keep last 10.
"""

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

__all__ = ['STREAM', 'LATCHED', 'TRANSITIONS', 'EVENTS', 'profile']


def profile(depth: int, reliable: bool = False, latched: bool = False) -> QoSProfile:
    """A keep-last profile of the graph.

    Args:
        depth: History depth [samples].
        reliable: Reliable delivery (else best effort).
        latched: Transient local, so that a late joiner gets the history (else volatile).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth),
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


STREAM = profile(qos_profile_sensor_data.depth)
LATCHED = profile(1, reliable=True, latched=True)
TRANSITIONS = profile(200, reliable=True, latched=True)
EVENTS = profile(10, reliable=True)
