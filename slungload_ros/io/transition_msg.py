"""mission/transitions as a diagnostic_msgs/DiagnosticArray: its key values and their checks.

mission/state and mission/phase are latched with depth 1, which is what a reader of the
current value wants (``ros2 topic echo --once`` prints it), but a depth-1 writer cannot
repair a sample lost on the wire once the next one has replaced it: a bag once lost the
'waypoint 2/2' phase, and its report measured the delivery against the first waypoint.
mission/transitions carries every change of the (state, phase) pair, stamped by the mission,
from a deep writer (nodes/qos.py TRANSITIONS), for readers that need the whole history: the
recorder and the probe of ``slungload fly``. One status per message, named
:data:`STATUS_NAME`, with the keys of :data:`TRANSITION_KEYS`. No rclpy here.
"""

from typing import List, Optional, Tuple

__all__ = ['STATUS_NAME', 'TRANSITION_KEYS', 'transition_values', 'transition_of']

#: The name of the one status in a mission/transitions message.
STATUS_NAME = 'mission transition'
#: Its keys, in order.
TRANSITION_KEYS = ('state', 'phase')


def transition_values(state: str, phase: str) -> List[Tuple[str, str]]:
    """(key, value) pairs of a transition to ``state`` with ``phase``."""
    return [('state', str(state)), ('phase', str(phase))]


def transition_of(msg) -> Tuple[Optional[Tuple[str, str]], str]:
    """A mission/transitions message back: ((state, phase), '') or (None, why it is refused).

    Args:
        msg: A diagnostic_msgs/DiagnosticArray, of rclpy or of a bag reader (only ``status``
            and its ``values``' ``key`` and ``value`` are read).
    """
    status = list(getattr(msg, 'status', None) or [])
    if not status:
        return None, 'no status'
    values = {str(kv.key): str(kv.value) for kv in status[0].values}
    missing = [k for k in TRANSITION_KEYS if k not in values]
    if missing:
        return None, f'keys {sorted(values)}, missing {missing}'
    if not values['state']:
        return None, 'empty state'
    return (values['state'], values['phase']), ''
