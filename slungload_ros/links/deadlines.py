"""Periodic deadlines that do not burst after a stall; no ROS.

Every periodic sender of the project (the MAVLink endpoint's heartbeat and setpoint stream,
the simulated vehicle's heartbeat and message streams, ``slungload bench host``) schedules
its next send with :func:`next_deadline`. A sender that wakes late by less than a period
keeps its grid (the next send comes early and the average rate holds); one that wakes late by
a period or more, after a stall, restarts from now, because a burst of catch-up sends would
only deliver stale data in a heap.
"""

from typing import Optional

__all__ = ['next_deadline']


def next_deadline(previous: Optional[float], period: float, now: float) -> float:
    """The deadline after ``previous`` [s], on any one clock.

    Args:
        previous: The deadline just met; None for the first one.
        period: The period [s], > 0.
        now: The time the deadline was met [s].

    Returns:
        ``previous + period``, or ``now + period`` for the first deadline and after a stall
        (``previous + period`` not after ``now - period``).
    """
    if previous is None:
        return now + period
    nxt = previous + period
    return nxt if nxt > now - period else now + period
