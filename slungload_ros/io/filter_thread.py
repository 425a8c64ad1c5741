"""The thread that runs a phase-locked filter clock (core/filter_clock.py); no rclpy.

The estimator's filter clock is a thread of its own, not an executor timer: a mocap frame
wakes it at once (a timer queued behind 500 Hz attitude callbacks added up to a period of
latency), and between frames it keeps Ts from the last step (phase lock). A frame that is due
is stepped by the caller that brought it (:meth:`FilterClockThread.frame` says so), which
saves the hand-off to this thread (it waits for the GIL up to the switch interval).
"""

import threading
import time
from typing import Callable, Optional

from ..core.filter_clock import PhaseLockedClock

__all__ = ['FilterClockThread']


class FilterClockThread:
    """Deadline steps of a :class:`PhaseLockedClock`; frames step in their own callback.

    Args:
        clock: The clock that says when a step is due.
        step: Runs one filter step (called from this thread when a deadline passes).
        idle: Called when the thread wakes with no step due (every 0.1 s at the most before
            the first deadline), e.g. to keep polled input queues short.
        on_error: Gets what a step raised; the thread goes on (it must outlive one bad step).
        name: Thread name.
    """

    def __init__(self, clock: PhaseLockedClock, step: Callable[[], None],
                 idle: Callable[[], None], on_error: Callable[[Exception], None],
                 name: str = 'estimator-clock'):
        self._clock = clock
        self._step = step
        self._idle = idle
        self._on_error = on_error
        self._wake = threading.Condition()
        self._mocap_ready = False
        self._pending_ns: Optional[int] = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def frame(self, frame_ns: int) -> bool:
        """A motion-capture frame (stamp ``frame_ns`` [ns]) has been added to the filter.

        Returns:
            True if the step is due now and the caller runs it; else this thread steps at
            the new deadline.
        """
        with self._wake:
            self._pending_ns = frame_ns
            step = self._clock.wake(time.monotonic(), True)
            self._mocap_ready = not step
            # The deadline moved: let the thread wait for the new one.
            self._wake.notify()
        return step

    def take_frame(self) -> Optional[int]:
        """The stamp [ns] of the frame added since the last call, or None."""
        with self._wake:
            ns, self._pending_ns = self._pending_ns, None
        return ns

    def _loop(self) -> None:
        clock = self._clock
        while not self._stop.is_set():
            with self._wake:
                d = clock.deadline
                self._wake.wait(0.1 if d is None else max(0.0, d - time.monotonic()))
                if self._stop.is_set():
                    return
                step = clock.wake(time.monotonic(), self._mocap_ready)
                if step:
                    self._mocap_ready = False
            if not step:
                self._idle()
                continue
            try:
                self._step()
            except Exception as exc:  # noqa: BLE001 - the clock must outlive one bad step.
                self._on_error(exc)

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop the thread and wait up to ``timeout_s`` [s] for it to end."""
        self._stop.set()
        with self._wake:
            self._wake.notify()
        if self._thread.is_alive():
            self._thread.join(timeout=timeout_s)
