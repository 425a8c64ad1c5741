"""The plant/model mismatches of ``slungload evaluate --robust`` (no ROS).

The nominal offline plant (:mod:`slungload_ros.sim.offline`) has the controller's own
identified attitude model, motion capture without latency, and only the quadrotor mass wrong
(``evaluate.mass_mismatch``). A real vehicle differs in more ways. Each :class:`Mismatch`
changes the plant (or what reaches the filter) in one of them, on top of the nominal run;
the controller and the filter keep the nominal model. The set, from ``evaluate.robust.*``
(:func:`robust_cases`):

* ``attitude_bw_x0.8`` / ``attitude_bw_x1.2``: the plant's attitude loops 20 % slower / faster
  (each identified model ``x' = A x + B ref`` becomes ``x' = k A x + k B ref``: the same
  gain, time scaled by k), with the command reaching the plant 20 ms late.
* ``mocap_latency``: each motion-capture frame reaches the filter 20 ms after it was taken
  (stamped with when it was taken), with 1 mm noise per marker.
* ``cable_x0.8`` / ``cable_x1.2``: the cable 20 % shorter / longer than the model's.
* ``load_mass_x2``: the load twice the model's mass (off by 100 %).
* ``pivot_offset``: the cable hangs from a point off the centre of mass (body FLU), which the
  model assumes coincide (thesis Sec. 4-3 names it the main unmodelled effect).

:func:`worst_of` takes, for each figure, its worst value over the cases.
"""

from dataclasses import dataclass, replace
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..core.errors import ParameterError
from ..core.params import VehicleParams
from ..params.schema import load_schema

__all__ = ['Mismatch', 'robust_cases', 'worst_of', 'NOMINAL']


@dataclass(frozen=True)
class Mismatch:
    """One way the plant differs from the controller's model.

    Attributes:
        name: Case name.
        attitude_bandwidth: Time scale of the plant's attitude models [1] (1: the model's).
        command_delay_s: The command reaches the plant this late [s].
        mocap_latency_s: A mocap frame reaches the filter this long after it was taken [s].
        mocap_noise_m: Std of each marker position [m]; None: ``evaluate.mocap_noise_m``.
        cable_length_factor: Plant cable length / model's [1].
        load_mass_factor: Plant load mass / model's [1].
        pivot_offset_m: Suspension point relative to the centre of mass, body FLU [m].
    """

    name: str
    attitude_bandwidth: float = 1.0
    command_delay_s: float = 0.0
    mocap_latency_s: float = 0.0
    mocap_noise_m: Optional[float] = None
    cable_length_factor: float = 1.0
    load_mass_factor: float = 1.0
    pivot_offset_m: Tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        for name in ('attitude_bandwidth', 'cable_length_factor'):
            if not getattr(self, name) > 0.0:
                raise ParameterError(f'mismatch {self.name}: {name} must be > 0, got '
                                     f'{getattr(self, name)}')
        for name in ('command_delay_s', 'mocap_latency_s', 'load_mass_factor'):
            if not getattr(self, name) >= 0.0:
                raise ParameterError(f'mismatch {self.name}: {name} must be >= 0, got '
                                     f'{getattr(self, name)}')

    def plant_vehicle(self, v: VehicleParams) -> VehicleParams:
        """The plant's parameters: ``v`` with this mismatch's attitude, cable and load."""
        k = self.attitude_bandwidth
        roll = replace(v.roll, A=k * v.roll.A, B=k * v.roll.B)
        pitch = replace(v.pitch, A=k * v.pitch.A, B=k * v.pitch.B)
        return replace(v, roll=roll, pitch=pitch, l=v.l * self.cable_length_factor,
                       m_l=v.m_l * self.load_mass_factor)


#: The nominal plant: no mismatch beyond ``evaluate.mass_mismatch``.
NOMINAL = Mismatch('nominal')


def _value(p: dict, key: str):
    return load_schema().defs[key].check(p[key]) if key in p else load_schema().default(key)


def robust_cases(p: dict) -> List[Mismatch]:
    """The documented set of mismatches (module docstring) from ``evaluate.robust.*``."""
    pre = 'evaluate.robust.'
    delay = float(_value(p, pre + 'attitude_delay_s'))
    cases = [Mismatch(f'attitude_bw_x{k:g}', attitude_bandwidth=float(k), command_delay_s=delay)
             for k in _value(p, pre + 'attitude_bandwidth_factors')]
    cases.append(Mismatch('mocap_latency',
                          mocap_latency_s=float(_value(p, pre + 'mocap_latency_s')),
                          mocap_noise_m=float(_value(p, pre + 'mocap_noise_m'))))
    cases += [Mismatch(f'cable_x{k:g}', cable_length_factor=float(k))
              for k in _value(p, pre + 'cable_length_factors')]
    m = float(_value(p, pre + 'load_mass_factor'))
    cases.append(Mismatch(f'load_mass_x{m:g}', load_mass_factor=m))
    offset = tuple(float(c) for c in _value(p, pre + 'pivot_offset_m'))
    cases.append(Mismatch('pivot_offset', pivot_offset_m=offset))
    return cases


def worst_of(summaries: Sequence[Dict[str, Any]]) -> Dict[str, Any]:
    """Each key's worst value over ``summaries`` (dicts of the same keys).

    Every figure is worse when larger (times, errors, swings, shares, solve times); null means
    it never happened (never settled, never arrived), which is worse than any number, so a
    key is null when any case's is. Nested dicts are taken key by key.
    """
    if not summaries:
        raise ParameterError('worst_of: no cases')
    out: Dict[str, Any] = {}
    for key in summaries[0]:
        vals = [s.get(key) for s in summaries]
        if any(isinstance(v, dict) for v in vals):
            out[key] = worst_of([v if isinstance(v, dict) else {} for v in vals])
        elif any(v is None for v in vals):
            out[key] = None
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            out[key] = max(vals)
            if isinstance(out[key], float) and not np.isfinite(out[key]):
                out[key] = None
        else:
            out[key] = vals[0]
    return out
