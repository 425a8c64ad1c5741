"""Link ages that tell a stalled link from a stalled ground station (no ROS).

A node that watches its inputs (the mission: motion capture, telemetry, estimate; the
controller: the estimate) checks them from a periodic update. If that update itself did not
run for a while, the whole process (or the host) was stopped, and nothing could have been
received meanwhile: the silence is the station's, not the link's. Counting it against a link
timeout would land a vehicle whose links are fine. So a gap between updates longer than
``resume_gap_s`` restarts every age at the end of the gap; the links then have their full
timeout to show they are alive. What a long stall means in flight (the mission lands once it
reaches ``freshness.station_stall_s``) is the caller's rule, not this clock's.
"""

import math
from typing import Optional

from .errors import ParameterError

__all__ = ['StationClock']


class StationClock:
    """Update gaps of the caller and link ages measured from the last resume.

    Args:
        resume_gap_s: An update gap longer than this is a station stall [s]; the mission
            and controller use half their shortest link timeout.

    Times are the caller's monotonic clock in seconds (floats; nanoseconds * 1e-9 will do).
    """

    def __init__(self, resume_gap_s: float):
        if not (math.isfinite(resume_gap_s) and resume_gap_s > 0.0):
            raise ParameterError(f'StationClock: resume_gap_s must be > 0 s, got {resume_gap_s}')
        self.resume_gap_s = float(resume_gap_s)
        #: Stalls seen so far (gaps over ``resume_gap_s``).
        self.stalls = 0
        self._last_update: Optional[float] = None
        self._resumed_at = -math.inf

    @property
    def resumed_at(self) -> float:
        """End of the last stall [s] (-inf if none yet)."""
        return self._resumed_at

    def update(self, now: float) -> float:
        """Note a periodic update at ``now``; returns the gap since the previous one [s].

        The first update returns 0. A gap over ``resume_gap_s`` counts as a stall and restarts
        the ages at ``now``.
        """
        gap = 0.0 if self._last_update is None else now - self._last_update
        self._last_update = now
        if gap > self.resume_gap_s:
            self.stalls += 1
            self._resumed_at = now
        return gap

    def age(self, now: float, last_seen: Optional[float]) -> float:
        """Seconds since ``last_seen``, or since the last resume if that is later [s].

        ``last_seen`` None (never received) is an infinite age: a resume does not make up a
        link that never came.
        """
        if last_seen is None:
            return math.inf
        return now - max(last_seen, self._resumed_at)
