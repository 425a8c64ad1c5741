"""The mission's service events and outputs around core/mission.py; no rclpy.

:class:`MissionServices` answers the six mission services (init, takeoff, manual, automatic,
land, kill) with the state machine and the drone bridge's Trigger services, which it calls
through a function (the node's ROS client, a fake in tests):

* init asks drone/arm and changes Off -> Idle only if the drone says yes; an init while one
  is waiting for the drone is refused; an armed vehicle whose mission may no longer follow
  (killed or links lost meanwhile) is disarmed again.
* kill goes to Off at once (the controller stops commanding), then asks drone/kill, whose
  answer decides success.
* the other events go to the state machine alone.

:class:`OutputLatch` says which of the mission's published outputs (state, phase,
reference) changed since they were last published.
"""

import threading
from typing import Callable, Optional, Tuple

from .mission import Mission
from .mission_states import Event

__all__ = ['DroneCall', 'MissionServices', 'OutputLatch', 'drone_answer']

#: Calls a drone_bridge Trigger service by name ('drone/arm') -> (success, text).
DroneCall = Callable[[str], Tuple[bool, str]]


def drone_answer(name: str, success: bool, message: str) -> Tuple[bool, str]:
    """(success, text) of a drone_bridge Trigger answer, the text starting with ``name``.

    The bridge's own message may repeat the service name ('drone/arm: armed'); it is said
    once: 'drone/arm: armed', 'drone/arm refused: <reason>'.
    """
    text = str(message)
    if text.startswith(name + ':'):
        text = text[len(name) + 1:].strip()
    if success:
        return True, f'{name}: {text or "ok"}'
    return False, f'{name} refused: {text or "no reason given"}'


class MissionServices:
    """The mission's service events.

    Args:
        core: The state machine.
        lock: The lock that guards ``core`` (re-entrant: callbacks of the node hold it too).
        call_drone: Calls a drone_bridge Trigger (it may block up to the drone timeout; no
            lock is held meanwhile).
        now: The node clock [s].
        publish: Publishes the outputs that changed (called after each change).
    """

    def __init__(self, core: Mission, lock: threading.RLock, call_drone: DroneCall,
                 now: Callable[[], float], publish: Callable[[], None]):
        self.core = core
        self._lock = lock
        self._call = call_drone
        self._now = now
        self._publish = publish
        self._arm_pending = False

    def handle(self, event: Event) -> Tuple[bool, str]:
        """Answer one service request: (success, the reason or the drone's answer)."""
        if event == Event.INIT:
            return self._init()
        if event == Event.KILL:
            return self._kill()
        with self._lock:
            d = self.core.request(event, self._now())
        self._publish()
        return d.accepted, d.reason

    def _init(self) -> Tuple[bool, str]:
        with self._lock:
            if self._arm_pending:
                d = self.core.refuse('init refused: an init is already in progress')
                return False, d.reason
            d = self.core.check(Event.INIT, self._now())
            if not d.accepted:
                return False, self.core.refuse(d.reason).reason
            self._arm_pending = True
        try:
            ok, text = self._call('drone/arm')
        finally:
            with self._lock:
                self._arm_pending = False
        with self._lock:
            if not ok:
                return False, self.core.refuse(f'init refused: {text}').reason
            d = self.core.request(Event.INIT, self._now())
        if not d.accepted:
            # Armed, but the mission may not follow (killed or links lost meanwhile).
            _, dis_text = self._call('drone/disarm')
            return False, f'{d.reason}; {dis_text}'
        self._publish()
        return True, f'{d.reason}; {text}'

    def _kill(self) -> Tuple[bool, str]:
        with self._lock:
            d = self.core.request(Event.KILL, self._now())
        self._publish()
        ok, text = self._call('drone/kill')
        if ok:
            return True, f'{d.reason}; {text}'
        return False, (f'{d.reason} (controller stopped), but {text}; the motors may still '
                       'run')


Reference = Optional[Tuple[float, float, float]]


class OutputLatch:
    """The outputs last published: each publication sends only what changed."""

    def __init__(self):
        self._last: Tuple[Optional[str], Optional[str], Reference] = (None, None, None)

    def changes(self, state: str, phase: str,
                reference: Reference) -> Tuple[Optional[str], Optional[str], Reference]:
        """(state, phase, reference) now, each None where it has not changed (a reference
        of None, not yet set, is never a change), and remember them as published."""
        now = (state, phase, None if reference is None else tuple(reference))
        last, self._last = self._last, now
        return tuple(None if v is None or v == old else v for v, old in zip(now, last))
