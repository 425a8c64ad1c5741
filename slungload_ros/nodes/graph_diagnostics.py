"""Shared pieces of the nodes' /diagnostics: thresholds from YAML, rate meters, statuses.

Each node publishes a diagnostic_msgs/DiagnosticArray on ``/diagnostics`` every
``diagnostics.period_s``; the level of every status comes from the ``diagnostics.*``
thresholds (config/mission.yaml), never from constants in code.
"""

from dataclasses import dataclass
import threading
from typing import Dict, Iterable, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = ['OK', 'WARN', 'ERROR', 'DiagnosticThresholds', 'RateMeter', 'rate_level',
           'ratio_level', 'above_level', 'worst', 'make_status', 'make_array', 'level_name']

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
_ORDER = {OK: 0, WARN: 1, ERROR: 2, DiagnosticStatus.STALE: 3}
_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', DiagnosticStatus.STALE: 'STALE'}


def level_name(level) -> str:
    return _NAMES.get(level, str(level))


@dataclass(frozen=True)
class DiagnosticThresholds:
    """OK/WARN/ERROR limits (``diagnostics.*``)."""

    period_s: float = 1.0
    rate_warn_ratio: float = 0.8
    rate_error_ratio: float = 0.5
    rejected_warn_ratio: float = 0.0
    rejected_error_ratio: float = 0.1
    nis_warn: float = 3.0
    nis_error: float = 10.0
    solver_warn_ms: float = 5.0
    solver_error_ms: float = 8.0
    fallback_warn_ratio: float = 0.0
    fallback_error_ratio: float = 0.1

    @classmethod
    def from_params(cls, p: dict) -> 'DiagnosticThresholds':
        kw = {}
        for f in cls.__dataclass_fields__:
            key = f'diagnostics.{f}'
            if key in p:
                kw[f] = float(p[key])
        return cls(**kw)


class RateMeter:
    """Counts events and reports the rate over the time since the last :meth:`sample`.

    Thread-safe: events are counted in one callback group and sampled in another.
    """

    def __init__(self, start: Optional[float] = None):
        self.total = 0
        self._count = 0
        self._t0: Optional[float] = start
        self._lock = threading.Lock()

    def tick(self, n: int = 1) -> None:
        with self._lock:
            self.total += n
            self._count += n

    def sample(self, now: float) -> Tuple[float, int]:
        """(rate [Hz], events) since the previous sample, and start a new window.

        The first sample only starts the window (rate 0).
        """
        with self._lock:
            n, self._count = self._count, 0
            t0, self._t0 = self._t0, now
        if t0 is None or now <= t0:
            return 0.0, n
        return n / (now - t0), n


def rate_level(measured: float, expected: float, th: DiagnosticThresholds):
    """Level of a stream's rate against the rate it should have."""
    if expected <= 0:
        return OK
    r = measured / expected
    if r < th.rate_error_ratio:
        return ERROR
    if r < th.rate_warn_ratio:
        return WARN
    return OK


def ratio_level(part: float, whole: float, warn: float, error: float):
    """Level of a fraction (rejected/received, fallbacks/solves): above warn or error."""
    if whole <= 0 or part <= 0:
        return OK
    r = part / whole
    if r > error:
        return ERROR
    if r > warn:
        return WARN
    return OK


def above_level(value: float, warn: float, error: float):
    """Level of a value that should stay low (solve time, NIS)."""
    if value > error:
        return ERROR
    if value > warn:
        return WARN
    return OK


def worst(levels: Iterable) -> bytes:
    out = OK
    for lv in levels:
        if _ORDER.get(lv, 0) > _ORDER.get(out, 0):
            out = lv
    return out


def _fmt(v) -> str:
    if isinstance(v, float):
        return f'{v:.6g}'
    return str(v)


def make_status(name: str, hardware_id: str, level, message: str,
                values: Dict[str, object]) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=_fmt(v)) for k, v in values.items()])


def make_array(stamp, statuses) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg
