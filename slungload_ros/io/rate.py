"""Event rates: the one meter behind the nodes' diagnostics and ``slungload topics/echo``.

:class:`RateMeter` counts events. :meth:`RateMeter.sample` gives the mean rate [Hz] since
the previous sample (what a diagnostics period reports); :meth:`RateMeter.stats` gives the
arrival intervals over a sliding window of the last arrivals (what ``ros2 topic hz``
prints), when the meter keeps one. ROS-free; times are seconds on the caller's clock.
"""

from collections import deque
import math
import threading
import time
from typing import Deque, Dict, Optional, Tuple

__all__ = ['RateMeter', 'format_rate']


class RateMeter:
    """Counts events, thread-safe (events are counted in one callback group, sampled in another).

    Args:
        start: Start of the first :meth:`sample` window [s] (None: the first sample only
            starts it).
        window: Arrival times kept for :meth:`stats` (``ros2 topic hz`` keeps 10000). 0 keeps
            none, so a 500 Hz callback only increments a counter.

    Attributes:
        total: Events since construction.
    """

    def __init__(self, start: Optional[float] = None, window: int = 0):
        self.total = 0
        self._count = 0
        self._t0: Optional[float] = start
        self._lock = threading.Lock()
        self._stamps: Optional[Deque[float]] = deque(maxlen=window + 1) if window > 0 else None

    def tick(self, n: int = 1, t: Optional[float] = None) -> None:
        """Count ``n`` events; with a window, at ``t`` [s] (default: now, monotonic)."""
        with self._lock:
            self.total += n
            self._count += n
            if self._stamps is not None:
                self._stamps.append(time.monotonic() if t is None else t)

    def sample(self, now: float) -> Tuple[float, int]:
        """(rate [Hz], events) since the previous sample, and start a new window.

        The first sample without ``start`` only starts the window (rate 0).
        """
        with self._lock:
            n, self._count = self._count, 0
            t0, self._t0 = self._t0, now
        if t0 is None or now <= t0:
            return 0.0, n
        return n / (now - t0), n

    def stats(self) -> Optional[Dict[str, float]]:
        """Arrival intervals over the window, as ``ros2 topic hz`` computes them.

        Returns:
            {'rate' [Hz], 'min', 'max', 'std' (intervals [s]), 'window' (arrivals)}; None
            with fewer than two arrivals, or without a window.
        """
        with self._lock:
            s = list(self._stamps or ())
        if len(s) < 2:
            return None
        d = [b - a for a, b in zip(s, s[1:])]
        mean = sum(d) / len(d)
        std = math.sqrt(sum((x - mean) ** 2 for x in d) / len(d))
        return {'rate': 1.0 / mean if mean > 0 else math.inf, 'min': min(d), 'max': max(d),
                'std': std, 'window': len(d) + 1}


def format_rate(stats: Optional[Dict[str, float]]) -> str:
    """The two lines ``ros2 topic hz`` prints for one :meth:`RateMeter.stats` report."""
    if stats is None:
        return 'no new messages'
    return (f'average rate: {stats["rate"]:.3f}\n\tmin: {stats["min"]:.3f}s max: '
            f'{stats["max"]:.3f}s std dev: {stats["std"]:.5f}s window: {stats["window"]}')
