"""Handing the vehicle to the autopilot's own landing, and link exposure checks; ROS-free.

The drone bridge's ``drone/land`` service and its command-loss watchdog are thin wrappers
around :func:`land_and_confirm` and :func:`command_loss_reason`; the start-up warning about an
unsigned link comes from :func:`unsigned_link_warning`. See ``msg_docs/bridges.md`` and
``msg_docs/mavlink.md`` ("Links a stranger cannot steer").
"""

from dataclasses import dataclass
import ipaddress
import math
import threading
import time
from typing import Callable, Optional, Tuple

from .mavlink_endpoint import MavlinkEndpoint
from .mavlink_messages import VehicleStatus

__all__ = ['LandOutcome', 'land_and_confirm', 'command_loss_reason', 'unsigned_link_warning',
           'is_loopback']

_LAND_MODE_NAMES = {'px4': 'AUTO.LAND', 'ardupilot': 'LAND'}


@dataclass(frozen=True)
class LandOutcome:
    """Result of :func:`land_and_confirm`.

    Attributes:
        ok: The vehicle reports its land mode (confirmed by HEARTBEAT), now or already before.
        already: It was in its land mode before the call; no command was sent.
        elapsed_s: From the start of the sequence to the confirmation or the failure [s].
        message: What happened, for the service answer and the log.
    """

    ok: bool
    already: bool
    elapsed_s: float
    message: str


def land_and_confirm(endpoint: MavlinkEndpoint, confirm_timeout_s: float,
                     stop: Optional[threading.Event] = None,
                     clock: Callable[[], float] = time.monotonic,
                     poll_s: float = 0.02) -> LandOutcome:
    """Stop the setpoint stream, ask the autopilot to land, wait for a HEARTBEAT to confirm.

    The stream is stopped first and stays off whatever happens: the autopilot can then never
    fall back into stale setpoints, and PX4's own offboard-loss failsafe lands even if the
    land command is lost.

    Args:
        endpoint: A started endpoint.
        confirm_timeout_s: Wait at most this long after the command's ACK for a HEARTBEAT
            that reports the land mode (adopted by the endpoint's HEARTBEAT rules) [s].
        stop: Set to give up waiting (node shutdown).
        clock: Time source [s].
        poll_s: Status poll period while waiting [s].
    """
    profile = endpoint.config.profile
    t0 = clock()
    endpoint.set_streaming(False)
    st = endpoint.vehicle_status()
    if st.landing:
        return LandOutcome(True, True, 0.0, f'already landing ({st.mode})')
    res = endpoint.land()
    if not res.ok:
        return LandOutcome(False, False, clock() - t0,
                           f'{res.result}: {res.detail} (setpoint stream stopped)')
    name = _LAND_MODE_NAMES.get(profile, 'land mode')
    deadline = clock() + confirm_timeout_s
    while True:
        st = endpoint.vehicle_status()
        now = clock()
        if st.landing:
            return LandOutcome(True, False, now - t0,
                               f'autopilot landing ({st.mode}), confirmed by HEARTBEAT after '
                               f'{now - t0:.1f} s')
        if now >= deadline or (stop is not None and stop.is_set()):
            return LandOutcome(False, False, now - t0,
                               f'{name} accepted ({res.detail}), but no HEARTBEAT reported it '
                               f'within {confirm_timeout_s:g} s (vehicle reports {st.mode}); '
                               'setpoint stream stopped')
        if stop is not None:
            stop.wait(poll_s)
        else:
            time.sleep(poll_s)


def command_loss_reason(now: float, last_command: float, idle_hold_until: float,
                        command_loss_s: float, status: VehicleStatus) -> Optional[str]:
    """Why the command-loss watchdog hands the vehicle to the autopilot, or None.

    It trips while the setpoint stream is on and the vehicle is armed in the mode that follows
    our setpoints (``status.offboard``), once the post-arm idle hold is over and no valid
    command arrived for ``command_loss_s``. The controller stops publishing on purpose when it
    loses its estimate or its mission, so this is how those faults end in a landing.

    Args:
        now: Current time [s], same clock as the other times.
        last_command: Time of the newest valid control/attitude_thrust [s] (-inf: none).
        idle_hold_until: End of the post-arm idle hold [s].
        command_loss_s: Allowed silence [s].
        status: The endpoint's :meth:`~MavlinkEndpoint.vehicle_status`.
    """
    if not (status.streaming and status.armed and status.offboard) or status.landing:
        return None
    if now < idle_hold_until:
        return None
    age = now - last_command
    if age <= command_loss_s:
        return None
    what = f'for {age:.2f} s' if math.isfinite(age) else 'since arming'
    return (f'no control/attitude_thrust {what} while armed in {status.mode}: the controller '
            'is gone or stopped commanding; asking the autopilot to land')


def is_loopback(host: str) -> bool:
    """True for a loopback IPv4/IPv6 address ('0.0.0.0' binds every interface: False)."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == 'localhost'


def unsigned_link_warning(endpoint: MavlinkEndpoint) -> Optional[Tuple[bool, str]]:
    """The start-up warning of an unsigned link: (loud, text), or None with signing on.

    ``loud`` is True when the socket is bound to, or sends to, a non-loopback address: then
    every host on that network can command or spoof the vehicle, not only local processes.
    """
    if endpoint.signed:
        return None
    host, port = endpoint.local_address[:2]
    peer = endpoint.vehicle_status().peer
    text = (f'MAVLink signing is off: any process that can reach udp {host}:{port} can '
            'command or spoof the vehicle; see msg_docs/mavlink.md (slungload mavlink-key)')
    loud = not is_loopback(host) or (peer is not None and not is_loopback(peer[0]))
    if loud:
        where = f'{host}:{port}' + (f' -> {peer[0]}:{peer[1]}' if peer is not None else '')
        text += f' -- and the link ({where}) is not on loopback: reachable from the network'
    return loud, text
