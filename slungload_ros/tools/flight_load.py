"""The identified load of a flight, for the fly summary (no ROS).

The probe keeps the newest ``estimator/load`` (core/load_id.py, io/load_msg.py); the last one
of a flight is its identification (it stays on record after the landing, until the next
lift-off).
"""

import math
from typing import Dict, List, Optional, Tuple

from ..io.load_msg import load_from_fields
from .flight_probe import FlightRecord

__all__ = ['identified_load', 'describe_summary_load', 'load_accepted', 'LOAD_KEYS']

#: Keys of the summary's ``load`` object.
LOAD_KEYS = ('status', 'cable_length_m', 'load_mass_kg', 'vehicle_mass_kg', 'windows')


def _number(v: float) -> Optional[float]:
    return round(float(v), 4) if math.isfinite(v) else None


def identified_load(rec: FlightRecord) -> Optional[Dict[str, object]]:
    """``{'status', 'cable_length_m', 'load_mass_kg', 'vehicle_mass_kg', 'windows'}`` of the
    newest ``estimator/load``; None if the flight never published one (or only a malformed
    one: then ``status`` says why); unknown figures are None."""
    if rec.load is None:
        return None
    est, why = load_from_fields(*rec.load)
    if est is None:
        return {'status': f'refused: {why}', **{k: None for k in LOAD_KEYS[1:]}}
    return {'status': est.status, 'cable_length_m': _number(est.cable_length_m),
            'load_mass_kg': _number(est.load_mass_kg),
            'vehicle_mass_kg': _number(est.vehicle_mass_kg), 'windows': est.windows}


def load_accepted(load: Optional[Tuple[List[str], List[float]]]) -> bool:
    """Whether a recorded ``estimator/load`` (names, values) says converged within limits."""
    if load is None:
        return False
    est, _ = load_from_fields(*load)
    return est is not None and est.accepted


def describe_summary_load(load: Optional[Dict[str, object]]) -> str:
    """The summary's ``load`` as one line."""
    if not load:
        return 'none reported'

    def fmt(v, scale=1.0, unit=''):
        return 'n/a' if v is None else f'{v * scale:.3f}{unit}'
    return (f"{load['status'] or 'unknown'}: cable {fmt(load['cable_length_m'], unit=' m')}, "
            f"load {fmt(load['load_mass_kg'], 1e3, ' g')}, vehicle "
            f"{fmt(load['vehicle_mass_kg'], unit=' kg')}")
