"""When the filter steps: every Ts, phase-locked to motion-capture frames (no ROS).

The estimator predicts every control period Ts and corrects with what is new (Eq. 3-5). If
its clock ran free, a mocap frame would wait up to Ts for the next step, and so would the
command computed from it. This clock puts the steps on the frames instead: with mocap no
faster than the filter (50 Hz against 100 Hz in the thesis) a frame triggers a step when it
arrives, and in between a step follows every Ts after the last one; a deadline that would
fall within a quarter period before an expected frame waits for that frame instead, and
steps a quarter period after it if the frame is lost. The period therefore stays Ts and a
frame is in an estimate as soon as it arrives. With faster mocap the filter just steps every
Ts and uses the newest frame.
"""

from typing import Optional

from .errors import ParameterError

__all__ = ['PhaseLockedClock']


class PhaseLockedClock:
    """Decides, at each wake-up, whether the filter steps now.

    Args:
        ts: Filter period [s].
        frame_period: Nominal mocap frame period [s].
        lock_ratio: A frame steps the filter only if at least this fraction of Ts has passed
            since the last frame-triggered step.
        grace_ratio: Quarter-period margin around expected frames, as a fraction of Ts.
    """

    def __init__(self, ts: float, frame_period: float, lock_ratio: float = 0.75,
                 grace_ratio: float = 0.25):
        if not ts > 0 or not frame_period > 0:
            raise ParameterError(f'PhaseLockedClock: periods must be > 0, got ts={ts}, '
                                 f'frame_period={frame_period}')
        if not 0 < lock_ratio <= 1 or not 0 < grace_ratio < 1:
            raise ParameterError(f'PhaseLockedClock: lock_ratio in (0, 1] and grace_ratio in '
                                 f'(0, 1), got {lock_ratio}, {grace_ratio}')
        self.ts = ts
        self.frame = frame_period
        self.locked = frame_period >= 0.9 * ts
        self.lock = lock_ratio * ts
        self.grace = grace_ratio * ts
        self.deadline: Optional[float] = None
        self.last: Optional[float] = None
        self.last_frame: Optional[float] = None

    def wake(self, now: float, frame_pending: bool) -> bool:
        """True if the filter should step at ``now`` [s, monotonic]; updates the schedule.

        Call it whenever a frame arrives (``frame_pending=True``) and when ``deadline`` is
        reached. A pending frame that does not step now stays pending for the next step.
        """
        on_frame = (self.locked and frame_pending
                    and (self.last_frame is None or now - self.last_frame >= self.lock)
                    and (self.last is None or now - self.last >= self.grace))
        if not (on_frame or (self.deadline is not None and now >= self.deadline)):
            return False
        if on_frame:
            self.last_frame = now
        # A deadline step schedules the next from its own deadline, not from the (late) wake,
        # so wake-up jitter does not accumulate between frames; a wake later than half a
        # period resynchronises.
        on_time = (not on_frame and self.deadline is not None
                   and now - self.deadline < 0.5 * self.ts)
        base = self.deadline if on_time else now
        self.last = now
        self.deadline = base + self.ts
        if self.locked and self.last_frame is not None:
            n = max(1, int((now - self.last_frame) / self.frame + 1e-9) + 1)
            expected = self.last_frame + self.frame * n
            if expected <= self.deadline + self.grace:
                self.deadline = expected + self.grace
        return True
