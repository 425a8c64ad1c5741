"""estimator/state and control/attitude_thrust contents to and from core types; no rclpy.

Plain logic on the field lists of :mod:`.msg_layout`, shared by the estimator (which writes
estimator/state) and the controller (which reads it), and tested without a graph. Messages
are read duck-typed (``name``, ``position``).
"""

import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from ..core.estimator import HEALTH_CODES, LOST, StateEstimate, health_from_code
from ..io.msg_layout import COMMAND_NAMES, STATE_FIELDS

__all__ = ['StateDecoder', 'state_positions', 'parse_command']


def state_positions(est: StateEstimate) -> List[float]:
    """estimator/state positions, in STATE_FIELDS order (u_hat nan without disturbance
    states; mocap_age_s -1 before the first correction)."""
    u_hat = est.u_hat if est.u_hat is not None else np.full(3, math.nan)
    age = est.mocap_age_s if math.isfinite(est.mocap_age_s) else -1.0
    return [float(v) for v in np.concatenate([est.xi, u_hat, est.disturbance])] + [
        float(age), float(HEALTH_CODES[est.health])]


class StateDecoder:
    """estimator/state -> StateEstimate, caching the index of a repeated name list."""

    def __init__(self):
        self._index: Optional[Tuple[tuple, list]] = None

    def decode(self, names: Sequence[str], positions: Sequence[float],
               stamp_s: float) -> Tuple[Optional[StateEstimate], str, str]:
        """Check and convert one message.

        Args:
            names: Its joint names. positions: Its values. stamp_s: Its stamp [s].

        Returns:
            (estimate, '', '') or (None, reason, detail) with reason 'names' or 'not_finite'.
            An estimate without a health field counts as lost: one that does not say what it
            is built on cannot be trusted.
        """
        names = tuple(names)
        if self._index is None or self._index[0] != names:
            if not set(STATE_FIELDS[:14]).issubset(names) or len(positions) != len(names):
                return None, 'names', (f'estimator/state names {list(names)[:4]}... with '
                                       f'{len(positions)} values')
            self._index = (names, [names.index(n) for n in STATE_FIELDS if n in names])
        vals = np.array([positions[i] for i in self._index[1]], dtype=float)
        xi = vals[:14]
        if not np.all(np.isfinite(xi)):
            return None, 'not_finite', f'state {np.round(xi, 3).tolist()}'
        u_hat = vals[14:17] if len(vals) >= 17 and np.all(np.isfinite(vals[14:17])) else None
        d = vals[17:20] if len(vals) >= 20 and np.all(np.isfinite(vals[17:20])) else np.zeros(3)
        health = health_from_code(vals[21]) if len(vals) >= 22 else LOST
        age = float(vals[20]) if len(vals) >= 21 and vals[20] >= 0.0 else float('inf')
        return (StateEstimate(stamp_s, xi, u_hat, d, np.zeros(14), mocap_age_s=age,
                              health=health), '', '')


def parse_command(names: Sequence[str],
                  positions: Sequence[float]) -> Tuple[Optional[np.ndarray], str, str]:
    """control/attitude_thrust -> the applied input u = (thrust [N], phi, theta [rad]).

    Returns:
        (u, '', '') or (None, reason, detail) with reason 'names' or 'not_finite'.
    """
    try:
        idx = [list(names).index(n) for n in COMMAND_NAMES[:3]]
        u = np.array([float(positions[i]) for i in idx])
    except (ValueError, IndexError):
        return None, 'names', (f'names {list(names)} with {len(positions)} values, expected '
                               f'{list(COMMAND_NAMES)}')
    if not np.all(np.isfinite(u)):
        return None, 'not_finite', f'u {u.tolist()}'
    return u, '', ''
