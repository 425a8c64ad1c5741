"""Rebuild a model-based object off the control thread, then hand it over; no rclpy.

An identified load (core/load_id.py) changes the linear model: the estimator's filter (its
steady-state gains: a periodic Riccati recursion) and the controller (the DARE of its
terminal cost, the condensed QP) must be built again. That takes tens to hundreds of
milliseconds, several control periods, so neither a mocap callback nor a control step may
do it. :class:`ModelRebuilder` does it in a thread of its own: ``submit`` stores what to
build (a newer submission replaces one not yet started), the thread builds it, and ``apply``
hands the result over; ``apply`` is the only part that touches the running loop, and it
should only swap references under the loop's lock.

Python runs one thread at a time: while the build runs, a loop thread that wakes waits for
the interpreter lock up to the switch interval (5 ms by default) before the build must let
go. For the duration of a build the switch interval is therefore lowered to
:data:`BUILD_SWITCH_S`, so a control step waits at most that long.
"""

import sys
import threading
from typing import Callable, Generic, Optional, TypeVar

__all__ = ['ModelRebuilder', 'BUILD_SWITCH_S']

#: Interpreter switch interval while a build runs [s].
BUILD_SWITCH_S = 0.0005

K = TypeVar('K')
T = TypeVar('T')


class ModelRebuilder(Generic[K, T]):
    """A worker thread: ``build(key)`` off the loop, then ``apply(key, built)``.

    Args:
        build: Builds the object for ``key`` (may take long; runs in this thread).
        apply: Hands the result to the loop (short: swap under a lock).
        on_error: Gets what ``build`` or ``apply`` raised; the thread goes on.
        name: Thread name.
    """

    def __init__(self, build: Callable[[K], T], apply: Callable[[K, T], None],
                 on_error: Callable[[K, Exception], None], name: str = 'model-rebuild'):
        self._build = build
        self._apply = apply
        self._on_error = on_error
        self._cv = threading.Condition()
        self._pending: Optional[K] = None
        self._has_pending = False
        self._stop = False
        #: Builds applied so far.
        self.built = 0
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, key: K) -> None:
        """Build for ``key`` next (replaces a submission that has not started)."""
        with self._cv:
            self._pending, self._has_pending = key, True
            self._cv.notify()

    def _loop(self) -> None:
        while True:
            with self._cv:
                while not self._has_pending and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                key, self._has_pending = self._pending, False
            interval = sys.getswitchinterval()
            sys.setswitchinterval(min(interval, BUILD_SWITCH_S))
            try:
                built = self._build(key)
                sys.setswitchinterval(interval)
                self._apply(key, built)
                self.built += 1
            except Exception as exc:  # noqa: BLE001 - the worker must outlive a bad build.
                self._on_error(key, exc)
            finally:
                sys.setswitchinterval(interval)

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the thread (a build in progress finishes first, up to ``timeout_s`` [s])."""
        with self._cv:
            self._stop = True
            self._cv.notify()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout_s)
