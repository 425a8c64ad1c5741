"""Shared pieces of the nodes' /diagnostics: thresholds from YAML, rate meters, statuses.

Each node publishes a diagnostic_msgs/DiagnosticArray on ``/diagnostics`` every
``diagnostics.period_s``; the level of every status comes from the ``diagnostics.*``
thresholds (config/mission.yaml), never from constants in code.
"""

from dataclasses import dataclass
from typing import Dict, Iterable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from ..params.config import schema_defaults, schema_values

__all__ = ['OK', 'WARN', 'ERROR', 'DiagnosticThresholds', 'rate_level',
           'ratio_level', 'above_level', 'worst', 'make_status', 'make_array', 'level_name']

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
_ORDER = {OK: 0, WARN: 1, ERROR: 2, DiagnosticStatus.STALE: 3}
_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', DiagnosticStatus.STALE: 'STALE'}


def level_name(level) -> str:
    return _NAMES.get(level, str(level))


@dataclass(frozen=True)
@schema_defaults('diagnostics.')
class DiagnosticThresholds:
    """OK/WARN/ERROR limits (``diagnostics.*``; defaults and ranges from the schema)."""

    period_s: float
    rate_warn_ratio: float
    rate_error_ratio: float
    rejected_warn_ratio: float
    rejected_error_ratio: float
    nis_warn: float
    nis_error: float
    solver_warn_ms: float
    solver_error_ms: float
    fallback_warn_ratio: float
    fallback_error_ratio: float

    @classmethod
    def from_params(cls, p: dict) -> 'DiagnosticThresholds':
        """From the ``diagnostics.*`` keys ``p`` holds (the others: schema defaults)."""
        return cls(**schema_values(cls, p))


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
    """The one way the graph builds a ``diagnostic_msgs/DiagnosticStatus``.

    Args:
        name: '<node fully qualified name>: <part>' (or a short name on a status topic).
        hardware_id: What the part talks to (a URL, 'sim', the node name).
        level: OK, WARN or ERROR (``bytes`` of one byte, as the message stores it).
        message: One line for a human.
        values: Key -> value; floats print with 6 significant digits, the rest with str().
    """
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=k, value=_fmt(v)) for k, v in values.items()])


def make_array(stamp, statuses) -> DiagnosticArray:
    """A ``DiagnosticArray`` of the statuses, stamped ``stamp`` (builtin_interfaces/Time)."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg
