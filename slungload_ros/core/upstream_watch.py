"""What the controller does when a node before it in the chain goes quiet (no ROS).

The controller flies on two upstream inputs: the estimate (estimator/state) and the mission's
supervision (mission/heartbeat). Either one missing in flight means the controller no longer
knows where the vehicle is, or no longer has anyone deciding what it should do:

- **estimate** older than ``estimate_timeout_s``, or an estimate whose health is LOST (no
  motion-capture correction for ``estimator.max_prediction_s``, core/estimator.py): the
  measurement chain is gone. With ``landing.on_estimate_loss: autopilot`` (default) the
  controller stops commanding, and the drone bridge, seeing its setpoints stop, hands the
  vehicle to the autopilot's own land mode, which lands on its IMU and barometer. With
  ``open_loop`` (a generic autopilot with no land mode) it flies the open-loop descent of the
  landing law instead, which never cuts the thrust on its own.
- **mission** heartbeat older than ``mission_timeout_s``: the supervisor is dead. Nothing
  would ever land the vehicle, check the geofence or end the plan, so the controller stops
  commanding in every state but Off, and the drone bridge asks the autopilot to land.

Neither is latched here: inputs that come back within the drone bridge's command-loss time
(``bridge.command_loss_s``) resume the flight; after it, the autopilot lands and the mission
ends the flight (it sees the vehicle leave offboard control).

Ages count from the end of the controller's own stalls (core/station_clock.py): a paused
station is not a dead link.
"""

from dataclasses import dataclass
import math
from typing import Optional

from .errors import ParameterError
from .station_clock import StationClock

__all__ = ['ESTIMATE_LOSS_ACTIONS', 'WatchLimits', 'Verdict', 'UpstreamWatch']

#: What the controller does when its estimate is lost in flight.
ESTIMATE_LOSS_ACTIONS = ('autopilot', 'open_loop')


def _positive(key: str, raw) -> float:
    try:
        v = float(raw)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'{key}: expected a number, got {raw!r}') from exc
    if not (math.isfinite(v) and v > 0.0):
        raise ParameterError(f'{key}: must be > 0, got {v}')
    return v


@dataclass(frozen=True)
class WatchLimits:
    """Timeouts and the estimate-loss action of the controller's watchdog.

    Attributes:
        estimate_timeout_s: An estimate older than this is no estimate [s]
            (``freshness.estimate_timeout_s``).
        mission_timeout_s: A mission heartbeat older than this is a dead mission [s]
            (``freshness.mission_timeout_s``).
        on_estimate_loss: 'autopilot' (stop commanding: the drone bridge asks the autopilot
            to land) or 'open_loop' (the landing law's open-loop descent).
    """

    estimate_timeout_s: float = 0.3
    mission_timeout_s: float = 0.5
    on_estimate_loss: str = 'autopilot'

    def __post_init__(self):
        if self.on_estimate_loss not in ESTIMATE_LOSS_ACTIONS:
            raise ParameterError(f'landing.on_estimate_loss: expected one of '
                                 f'{ESTIMATE_LOSS_ACTIONS}, got {self.on_estimate_loss!r}')

    @classmethod
    def from_params(cls, p: dict) -> 'WatchLimits':
        """From ``freshness.estimate_timeout_s``, ``freshness.mission_timeout_s`` and
        ``landing.on_estimate_loss`` (each required: the node declares them from YAML)."""
        for key in ('freshness.estimate_timeout_s', 'freshness.mission_timeout_s',
                    'landing.on_estimate_loss'):
            if key not in p:
                raise ParameterError(f'{key}: missing parameter')
        return cls(_positive('freshness.estimate_timeout_s', p['freshness.estimate_timeout_s']),
                   _positive('freshness.mission_timeout_s', p['freshness.mission_timeout_s']),
                   str(p['landing.on_estimate_loss']))


@dataclass(frozen=True)
class Verdict:
    """The watchdog's answer for one check.

    Attributes:
        action: 'ok' (the inputs are fresh), 'stop' (command nothing) or 'open_loop' (fly
            the open-loop descent).
        reason: Why, for the log ('' when ok).
    """

    action: str
    reason: str = ''


class UpstreamWatch:
    """Ages of the estimate and the mission heartbeat, and what to do about them.

    Args:
        limits: Timeouts and the estimate-loss action.

    Times are seconds on the caller's clock.
    """

    def __init__(self, limits: WatchLimits):
        self.limits = limits
        self.clock = StationClock(0.5 * min(limits.estimate_timeout_s,
                                            limits.mission_timeout_s))
        self._estimate: Optional[float] = None
        self._mission: Optional[float] = None
        self._lost_since: Optional[float] = None

    def estimate(self, now: float, lost: bool = False) -> None:
        """An estimate arrived at ``now``; ``lost``: its health says it has no measurements."""
        if lost:
            if self._lost_since is None:
                self._lost_since = now
            return
        self._lost_since = None
        self._estimate = now

    def mission(self, now: float) -> None:
        """A mission heartbeat arrived at ``now``."""
        self._mission = now

    def estimate_age(self, now: float) -> float:
        """Seconds since the last usable estimate (inf if none yet) [s]."""
        return self.clock.age(now, self._estimate)

    def mission_age(self, now: float) -> float:
        """Seconds since the last mission heartbeat (inf if none yet) [s]."""
        return self.clock.age(now, self._mission)

    def check(self, now: float, state: Optional[str], airborne: bool) -> Verdict:
        """What the controller should do now.

        Args:
            now: The check's time [s] (call :meth:`clock`'s ``update`` first, once per
                watchdog period).
            state: The mission state the controller holds ('Off' or None: nothing to do).
            airborne: Whether the law in use flies the vehicle (hover, tracking, landing),
                as opposed to idle thrust on the ground.
        """
        lim = self.limits
        if state in (None, 'Off'):
            return Verdict('ok')
        age = self.mission_age(now)
        if age > lim.mission_timeout_s:
            when = 'never heard' if math.isinf(age) else f'silent for {age:.2f} s'
            return Verdict('stop', f'mission {when} (freshness.mission_timeout_s '
                                   f'{lim.mission_timeout_s:.2f} s) in {state}: nobody '
                                   'supervises the flight')
        if not airborne:
            return Verdict('ok')
        e_age = self.estimate_age(now)
        if self._lost_since is not None:
            why = ('estimate lost (no motion-capture correction behind it for longer than '
                   'estimator.max_prediction_s)')
        elif e_age > lim.estimate_timeout_s:
            why = (f'no estimate for {e_age:.2f} s (freshness.estimate_timeout_s '
                   f'{lim.estimate_timeout_s:.2f} s)')
        else:
            return Verdict('ok')
        action = 'stop' if lim.on_estimate_loss == 'autopilot' else 'open_loop'
        return Verdict(action, f'{why} in {state}')
