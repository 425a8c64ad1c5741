"""The mission node's inputs checked and converted to core types; no rclpy.

Messages are read as their fields (frame id, numbers, names and values), so each check is
tested without a graph:

* :func:`pose_problem`, :func:`attitude_problem`: why a mocap pose or an attitude sample is
  refused (wrong frame, not finite, a zero quaternion), or None;
* :func:`snapshot_from_state`: estimator/state (names and positions) as the
  :class:`~slungload_ros.core.mission_states.VehicleSnapshot` the supervisor watches;
* :func:`read_drone_status`: the key/values of drone/status (diagnostic_msgs/DiagnosticStatus
  from the drone bridge) as typed flags and readings, with what was malformed.
"""

from dataclasses import dataclass
import math
from typing import Callable, Dict, Optional, Sequence, Tuple

import numpy as np

from ..core.estimator import health_from_code
from ..core.mission_states import VehicleSnapshot
from ..core.model import STATE_NAMES

__all__ = ['pose_problem', 'attitude_problem', 'snapshot_from_state', 'DroneStatusReading',
           'read_drone_status', 'status_flag']


def pose_problem(frame_id: str, world: str, pos: Sequence[float]) -> Optional[str]:
    """Why a pose (position [m] in ``frame_id``) is refused, or None if it is usable."""
    if frame_id != world or not all(math.isfinite(v) for v in pos):
        return f'frame {frame_id!r}, position {tuple(pos)}'
    return None


def attitude_problem(frame_id: str, base: str, quat: Sequence[float]) -> Optional[str]:
    """Why an attitude sample (quaternion x, y, z, w in ``frame_id``) is refused, or None."""
    if (frame_id != base or not all(math.isfinite(v) for v in quat)
            or sum(v * v for v in quat) < 1e-6):
        return f'frame {frame_id!r}, orientation {tuple(quat)}'
    return None


def snapshot_from_state(names: Sequence[str], positions: Sequence[float],
                        stamp_s: float) -> Tuple[Optional[VehicleSnapshot], str]:
    """estimator/state as a snapshot of the vehicle.

    Args:
        names: Joint names of the message (core/model.py STATE_NAMES among them).
        positions: Its values, one per name.
        stamp_s: Its header stamp [s].

    Returns:
        (snapshot, '') or (None, why it is refused). An estimate that does not say what it
        is built on (no 'health') is taken as lost.
    """
    names = list(names)
    try:
        if len(positions) != len(names):
            raise IndexError
        xi = np.array([positions[names.index(n)] for n in STATE_NAMES], dtype=float)
    except (ValueError, IndexError):
        return None, f'names {names[:4]}... with {len(positions)} values'
    if not np.all(np.isfinite(xi)):
        return None, 'state is not finite'
    code = positions[names.index('health')] if 'health' in names else math.nan
    return VehicleSnapshot.from_xi(stamp_s, xi, health_from_code(code)), ''


def status_flag(values: Dict[str, str], key: str, yes: str = 'true',
                no: str = 'false') -> Optional[bool]:
    """A drone/status flag: True, False, or None when absent or neither word."""
    return {yes: True, no: False}.get(values.get(key, '').lower())


@dataclass(frozen=True)
class DroneStatusReading:
    """One drone/status message; None where the bridge does not know (or said nonsense)."""

    armed: Optional[bool]
    #: The MAVLink link to the vehicle ('up' / 'down').
    link: Optional[bool]
    offboard: Optional[bool]
    signed: Optional[bool]
    mode: str
    #: Remaining charge [%] and pack voltage [V].
    battery_pct: Optional[float]
    battery_v: Optional[float]
    #: Age of the newest attitude telemetry [s], when read (link up, asked for).
    attitude_age_s: Optional[float]
    #: What was malformed, one text per value ('battery_pct 'x''), in reading order.
    rejected: Tuple[str, ...]


def read_drone_status(values: Dict[str, str], attitude_age: bool) -> DroneStatusReading:
    """Read drone/status key/values.

    Args:
        values: Key -> value of the status.
        attitude_age: Read 'attitude_age_s' (telemetry through the status, link up). An
            absent, infinite or negative age is no reading; an unparsable one is rejected.
    """
    rejected = []

    def reading(key: str, valid: Callable[[float], bool]) -> Optional[float]:
        raw = values.get(key, 'unknown')
        if raw == 'unknown':
            return None
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and valid(value)):
            rejected.append(f'{key} {raw!r}')
            return None
        return value

    link = status_flag(values, 'link', 'up', 'down')
    battery = reading('battery_pct', lambda v: 0.0 <= v <= 100.0)
    volts = reading('battery_v', lambda v: 0.0 < v <= 100.0)
    age = None
    if attitude_age and link:
        try:
            age = float(values.get('attitude_age_s', 'inf'))
        except ValueError:
            rejected.append(f"attitude_age_s {values.get('attitude_age_s')!r}")
        if age is not None and not (math.isfinite(age) and age >= 0.0):
            age = None
    return DroneStatusReading(status_flag(values, 'armed'), link, status_flag(values, 'offboard'),
                              status_flag(values, 'signed'), values.get('mode', ''), battery,
                              volts, age, tuple(rejected))
