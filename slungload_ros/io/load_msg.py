"""estimator/load as a sensor_msgs/JointState: names, values, and their checks; no rclpy.

The identification (core/load_id.py) is published as named values, like the graph's other
JointState topics (msg_docs/topics.md): ``status`` is the index of the status in
:data:`~slungload_ros.core.load_id.STATUSES`, the rest are figures, nan while unknown. A
reader gets a :class:`~slungload_ros.core.load_id.LoadEstimate` back, or why the message is
refused: a missing or unknown name, a status code that is no status, an accepted estimate
without a finite, positive cable and mass.
"""

import math
from typing import List, Optional, Sequence, Tuple

from ..core.load_id import CONVERGED, STATUSES, LoadEstimate

__all__ = ['LOAD_NAMES', 'load_positions', 'load_from_fields', 'describe_load']

#: estimator/load joint names, in order.
LOAD_NAMES = ('status', 'cable_length_m', 'load_mass_kg', 'vehicle_mass_kg', 'cable_spread_m',
              'mass_spread_kg', 'windows')


def load_positions(est: LoadEstimate) -> List[float]:
    """The values of ``est`` in :data:`LOAD_NAMES` order."""
    return [float(STATUSES.index(est.status)), est.cable_length_m, est.load_mass_kg,
            est.vehicle_mass_kg, est.cable_spread_m, est.mass_spread_kg, float(est.windows)]


def load_from_fields(names: Sequence[str], positions: Sequence[float]
                     ) -> Tuple[Optional[LoadEstimate], str]:
    """estimator/load back as an estimate: (estimate, '') or (None, why it is refused)."""
    names = list(names)
    if len(names) != len(positions) or any(n not in names for n in LOAD_NAMES):
        return None, f'names {names} with {len(positions)} values, expected {list(LOAD_NAMES)}'
    v = {n: float(positions[names.index(n)]) for n in LOAD_NAMES}
    code = v['status']
    if not (math.isfinite(code) and code == int(code) and 0 <= code < len(STATUSES)):
        return None, f'status code {code} is not one of 0..{len(STATUSES) - 1}'
    status = STATUSES[int(code)]
    if status == CONVERGED and not all(math.isfinite(v[k]) and v[k] > 0.0
                                       for k in ('cable_length_m', 'load_mass_kg')):
        return None, (f'converged, but cable {v["cable_length_m"]} m and mass '
                      f'{v["load_mass_kg"]} kg are not both finite and positive')
    windows = int(v['windows']) if math.isfinite(v['windows']) else 0
    return LoadEstimate(status, v['cable_length_m'], v['load_mass_kg'], v['vehicle_mass_kg'],
                        v['cable_spread_m'], v['mass_spread_kg'], windows), ''


def describe_load(est: LoadEstimate) -> str:
    """One line for logs and refusals: the status and what is known."""
    text = est.status.replace('_', ' ')
    if math.isfinite(est.cable_length_m):
        text += (f': cable {est.cable_length_m:.3f} m, load {est.load_mass_kg * 1e3:.1f} g '
                 f'({est.windows} windows)')
    if math.isfinite(est.vehicle_mass_kg):
        text += f', vehicle {est.vehicle_mass_kg:.3f} kg'
    return text + (f': {est.reason}' if est.reason else '')
