"""The vocabulary of the mission supervisor: states, events, phases, transitions, results.

The five states of Fig. 4-3 and the six events of Table 4-1, what the supervisor is told
(:class:`VehicleSnapshot`) and what it answers (:class:`Decision`, :class:`Notice`), shared by
core/mission.py, the mission node and teleop. No ROS.
"""

from dataclasses import dataclass
import enum
from typing import Dict, Sequence, Tuple

import numpy as np

from .estimator import MEASURED

__all__ = ['MissionState', 'Event', 'Phase', 'TRANSITIONS', 'FLYING', 'MEASUREMENT_CHAIN',
           'AUTOPILOT_LAND', 'VehicleSnapshot', 'Decision', 'Notice', 'MissionCounters']


class MissionState(str, enum.Enum):
    """The five states of Fig. 4-3; the value is what mission/state carries."""

    OFF = 'Off'
    IDLE = 'Idle'
    HOVER = 'Hover'
    AUTO = 'Auto'
    MANUAL = 'Manual'


class Event(str, enum.Enum):
    """The six events of Table 4-1; the value is the service name under mission/."""

    INIT = 'init'
    TAKEOFF = 'takeoff'
    MANUAL = 'manual'
    AUTOMATIC = 'automatic'
    LAND = 'land'
    KILL = 'kill'


class Phase:
    """Sub-phases published on mission/phase ('waypoint i/n' is built by the plan)."""

    OFF = 'off'
    IDLE = 'idle'
    TAKING_OFF = 'taking_off'
    HOVERING = 'hovering'
    HOLDING = 'holding'
    MANUAL = 'manual'
    LANDING = 'landing'
    LANDED = 'landed'


_S = MissionState
_E = Event
#: (state, event) -> next state, before guards. Kill is allowed from every state.
TRANSITIONS: Dict[Tuple[MissionState, Event], MissionState] = {
    (_S.OFF, _E.INIT): _S.IDLE,
    (_S.IDLE, _E.TAKEOFF): _S.HOVER,
    (_S.HOVER, _E.MANUAL): _S.MANUAL,
    (_S.AUTO, _E.MANUAL): _S.MANUAL,
    (_S.HOVER, _E.AUTOMATIC): _S.AUTO,
    (_S.MANUAL, _E.AUTOMATIC): _S.AUTO,
    (_S.HOVER, _E.LAND): _S.IDLE,
    (_S.AUTO, _E.LAND): _S.IDLE,
    (_S.MANUAL, _E.LAND): _S.IDLE,
    **{(s, _E.KILL): _S.OFF for s in MissionState},
}
#: States in which the vehicle is (or may be) in the air under a flight law.
FLYING = (_S.HOVER, _S.AUTO, _S.MANUAL)
#: The links that carry the vehicle's position: without any one of them no estimate exists.
MEASUREMENT_CHAIN = ('quad', 'load', 'estimate')
#: Notice action: the node asks the autopilot to land on its own (drone/land).
AUTOPILOT_LAND = 'autopilot_land'


@dataclass
class VehicleSnapshot:
    """What the mission needs from one estimate (estimator/state).

    Attributes:
        stamp: Time the estimate is valid at [s].
        position: Quadrotor position, ENU [m], shape (3,).
        velocity: Quadrotor velocity, ENU [m/s], shape (3,).
        theta_l, phi_l: Swing angles [rad].
        health: The estimate's health (core/estimator.py: 'measured', 'predicting', 'lost').
    """

    stamp: float
    position: np.ndarray
    velocity: np.ndarray
    theta_l: float = 0.0
    phi_l: float = 0.0
    health: str = MEASURED

    @classmethod
    def from_xi(cls, stamp: float, xi: Sequence[float],
                health: str = MEASURED) -> 'VehicleSnapshot':
        x = np.asarray(xi, dtype=float)
        return cls(stamp, x[0:3].copy(), x[5:8].copy(), float(x[3]), float(x[4]), health)


@dataclass
class Decision:
    """Answer to an event or a goal: accepted or not, and why."""

    accepted: bool
    reason: str
    state: MissionState
    phase: str


@dataclass
class Notice:
    """Something the mission did on its own (to be logged by the node)."""

    level: str
    message: str
    #: What the node must do about it: '' (log only) or AUTOPILOT_LAND.
    action: str = ''


@dataclass
class MissionCounters:
    """Running counts for diagnostics."""

    accepted_events: int = 0
    refused_events: int = 0
    accepted_goals: int = 0
    refused_goals: int = 0
    automatic_landings: int = 0
    station_stalls: int = 0
    offboard_losses: int = 0
    #: Flights handed to the autopilot's land mode for the loss of the measurement chain.
    autopilot_handovers: int = 0
    #: Disarm reports not believed (unsigned link, vehicle still in the air).
    unconfirmed_disarms: int = 0
    last_refusal: str = ''
    last_landing_reason: str = ''
    #: Why the mission last went to Off on its own (a disarm or a loss of offboard control).
    last_off_reason: str = ''
