"""The identified load of a flight, for the fly summary (no ROS).

The estimator reports its identification (core/load_id.py) on /diagnostics as the status
``<fqn>: load``; the probe keeps the latest key/values of each status, and the last ones of a
flight are its identification (it stays on record after the landing, until the next lift-off).
"""

import math
from typing import Dict, Optional

from .flight_probe import FlightRecord

__all__ = ['identified_load', 'describe_summary_load', 'LOAD_KEYS']

#: Keys of the summary's ``load`` object.
LOAD_KEYS = ('status', 'cable_length_m', 'load_mass_kg', 'vehicle_mass_kg', 'windows')


def _number(text: Optional[str]) -> Optional[float]:
    try:
        v = float(text)
    except (TypeError, ValueError):
        return None
    return round(v, 4) if math.isfinite(v) else None


def identified_load(rec: FlightRecord) -> Optional[Dict[str, object]]:
    """``{'status', 'cable_length_m', 'load_mass_kg', 'vehicle_mass_kg', 'windows'}`` from
    the estimator's last ``load`` status (the first word of its message is the status), or
    None if the flight never reported one; unknown figures are None."""
    for name, values in rec.diagnostic_values.items():
        if name.endswith('estimator: load'):
            out = {k: _number(values.get(k)) for k in LOAD_KEYS[1:]}
            out['windows'] = None if out['windows'] is None else int(out['windows'])
            return {'status': values.get('status', ''), **out}
    return None


def describe_summary_load(load: Optional[Dict[str, object]]) -> str:
    """The summary's ``load`` as one line."""
    if not load:
        return 'none reported'

    def fmt(v, scale=1.0, unit=''):
        return 'n/a' if v is None else f'{v * scale:.3f}{unit}'
    return (f"{load['status'] or 'unknown'}: cable {fmt(load['cable_length_m'], unit=' m')}, "
            f"load {fmt(load['load_mass_kg'], 1e3, ' g')}, vehicle "
            f"{fmt(load['vehicle_mass_kg'], unit=' kg')}")
