"""What the mission node counts and reports about its streams and state; no rclpy.

:class:`MissionMonitor` holds the rate meters of the streams the supervisor watches (mocap
poses of both bodies, attitude, estimate) and the count of rejected inputs, and gathers one
diagnostics window from them and the state machine (core/mission.py): the key/value content
of the node's ``state`` and ``links`` statuses. The node picks the levels and messages.
"""

from dataclasses import dataclass
import math
import threading
from typing import Dict

from ..core.mission import Mission
from ..core.mission_states import FLYING
from .rate import RateMeter

__all__ = ['STREAMS', 'MissionMonitor', 'MissionWindow']

#: The streams whose rates and ages the mission reports.
STREAMS = ('quad', 'load', 'attitude', 'estimate')


@dataclass(frozen=True)
class MissionWindow:
    """One diagnostics window of the mission.

    Attributes:
        state, phase: State value and phase, e.g. 'Auto', 'transport'.
        flying: The state is one in which the vehicle flies.
        incidents: An automatic landing or an offboard loss has happened (the state status
            warns).
        links_ok, why: core Mission.links_ok: every link fresh, else why not.
        rates, expected: Stream rates over the window and those expected [Hz] (keys of
            STREAMS).
        state_values, link_values: Key/values of the state and links statuses.
    """

    state: str
    state_values: Dict[str, object]
    phase: str
    rates: Dict[str, float]
    flying: bool
    expected: Dict[str, float]
    incidents: bool
    link_values: Dict[str, object]
    links_ok: bool
    why: str


class MissionMonitor:
    """Stream rates and rejected inputs of the mission node.

    Args:
        t0: Start time of the rate meters [s].
        expected: Expected rate of each stream [Hz] (keys of STREAMS).
    """

    def __init__(self, t0: float, expected: Dict[str, float]):
        self._lock = threading.Lock()
        self.rejected: Dict[str, int] = {}
        self.meters = {k: RateMeter(t0) for k in STREAMS}
        self.expected = {k: float(expected[k]) for k in STREAMS}

    def reject(self, what: str) -> None:
        """Count a rejected input (a stream, 'status', ...)."""
        with self._lock:
            self.rejected[what] = self.rejected.get(what, 0) + 1

    def tick(self, stream: str) -> None:
        """Count one accepted sample of a stream."""
        self.meters[stream].tick()

    def window(self, now: float, core: Mission, lock) -> MissionWindow:
        """Close the window at ``now`` [s]; ``core`` is read under ``lock``."""
        rate = {k: m.sample(now)[0] for k, m in self.meters.items()}
        with lock:
            state, phase = core.state, core.phase
            ref = None if core.reference is None else core.reference.tolist()
            links_ok, why = core.links_ok(now)
            ages = {k: core.age(now, k) for k in STREAMS}
            cnt = core.counters
            counters = dict(vars(cnt))
            dist = core.cable_distance()
        with self._lock:
            rejected = dict(self.rejected)
        state_values = {'state': state.value, 'phase': phase,
                        'reference': '' if ref is None else str([round(v, 3) for v in ref]),
                        **counters}
        vals = {}
        for k in STREAMS:
            vals[f'{k}_hz'] = rate[k]
            vals[f'{k}_expected_hz'] = self.expected[k]
            vals[f'{k}_age_s'] = ages[k] if math.isfinite(ages[k]) else -1.0
        vals['cable_distance_m'] = -1.0 if dist is None else dist
        for k, n in sorted(rejected.items()):
            vals[f'rejected_{k}'] = n
        return MissionWindow(state=state.value, state_values=state_values, phase=phase,
                             rates=rate, flying=state in FLYING, expected=dict(self.expected),
                             incidents=bool(cnt.automatic_landings or cnt.offboard_losses),
                             link_values=vals, links_ok=links_ok, why=why)
