"""MAVLink 2 link of the ground station to the drone (onboard-controller role), ROS-free.

The endpoint streams SET_ATTITUDE_TARGET (attitude quaternion + normalised collective thrust)
and a HEARTBEAT, receives HEARTBEAT, ATTITUDE, SYS_STATUS, COMMAND_ACK and STATUSTEXT from the
vehicle, and runs MAVLink commands (arm, disarm, kill, mode, message interval) synchronously
with COMMAND_ACK confirmation. Frames, ports, profiles and signing are described in
``msg_docs/mavlink.md``.

Design choices:

* The generated MAVLink 2 dialect module ``pymavlink.dialects.v20.common`` is used directly,
  not ``mavutil``: no ``MAVLINK20`` environment variable and no process-wide dialect state, and
  every frame sent is MAVLink 2 (0xFD), which signing needs.
* The endpoint owns its UDP socket, so each datagram is parsed on its own: a frame cut off at
  the end of a datagram is counted and discarded instead of swallowing the next datagram, and
  the reply address is learnt only from messages that passed the signing and system/component
  checks (pymavlink's ``udpin`` sends to every address that ever sent it anything), and it is
  then locked: accepted-looking messages from any other address are dropped
  (``rx_wrong_endpoint``) until the locked peer has been silent for ``heartbeat_timeout_s``.
* A change of the armed flag or the flight mode seen in HEARTBEATs is adopted only once
  ``heartbeat_confirm`` consecutive HEARTBEATs agree (one with signing on), unless it is the
  result of a command of ours that the vehicle just acknowledged: a single spoofed or corrupted
  HEARTBEAT cannot flip the vehicle's state as the rest of the graph sees it.
"""

from dataclasses import dataclass, field, fields, replace
import hashlib
import hmac
import logging
import math
import select
import socket
import threading
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from pymavlink.dialects.v20 import common as mavlink2

from ..core.errors import ParameterError, SlungLoadError
from ..core.thrust_map import ThrustMap
from .attitude_frames import (enu_rpy_to_ned_quaternion, frd_rates_to_flu, ned_rpy_to_enu_rpy)
from .deadlines import next_deadline

__all__ = [
    'PROFILES',
    'ARDUPILOT_THRUST_MODES',
    'PX4_MAIN_MODES',
    'PX4_AUTO_SUB_MODES',
    'PX4_MAIN_MODE_OFFBOARD',
    'COPTER_MODES',
    'COPTER_MODE_GUIDED_NOGPS',
    'COPTER_MODE_LAND',
    'PX4_MAIN_MODE_AUTO',
    'PX4_AUTO_SUB_MODE_LAND',
    'FORCE_DISARM_MAGIC',
    'SETPOINT_TYPE_MASK',
    'SetpointError',
    'MavlinkConfig',
    'AttitudeSetpoint',
    'AttitudeSample',
    'BatteryStatus',
    'VehicleStatus',
    'CommandResult',
    'RxCounters',
    'MavlinkStats',
    'DatagramResult',
    'MavlinkCodec',
    'MavlinkEndpoint',
    'config_from_params',
    'load_signing_key',
    'offboard_mode',
    'land_mode',
    'parse_host_port',
    'mode_name',
    'parse_udp_url',
    'thrust_to_command',
    'command_to_thrust',
]

_log = logging.getLogger(__name__)

PROFILES = ('px4', 'ardupilot', 'generic')
ARDUPILOT_THRUST_MODES = ('thrust', 'climb_rate')

#: PX4 ``custom_mode`` main modes (bits 16-23 of HEARTBEAT.custom_mode).
PX4_MAIN_MODES = {1: 'MANUAL', 2: 'ALTCTL', 3: 'POSCTL', 4: 'AUTO', 5: 'ACRO', 6: 'OFFBOARD',
                  7: 'STABILIZED', 8: 'RATTITUDE', 9: 'SIMPLE', 10: 'TERMINATION'}
#: PX4 AUTO sub-modes (bits 24-31 of HEARTBEAT.custom_mode).
PX4_AUTO_SUB_MODES = {1: 'READY', 2: 'TAKEOFF', 3: 'LOITER', 4: 'MISSION', 5: 'RTL', 6: 'LAND',
                      8: 'FOLLOW_TARGET', 9: 'PRECLAND'}
PX4_MAIN_MODE_OFFBOARD = 6
PX4_MAIN_MODE_AUTO = 4
PX4_AUTO_SUB_MODE_LAND = 6
#: ArduCopter flight mode numbers (HEARTBEAT.custom_mode, MAV_CMD_DO_SET_MODE param2).
COPTER_MODES = {0: 'STABILIZE', 1: 'ACRO', 2: 'ALT_HOLD', 3: 'AUTO', 4: 'GUIDED', 5: 'LOITER',
                6: 'RTL', 7: 'CIRCLE', 9: 'LAND', 11: 'DRIFT', 13: 'SPORT', 14: 'FLIP',
                15: 'AUTOTUNE', 16: 'POSHOLD', 17: 'BRAKE', 18: 'THROW', 19: 'AVOID_ADSB',
                20: 'GUIDED_NOGPS', 21: 'SMART_RTL', 22: 'FLOWHOLD', 23: 'FOLLOW', 24: 'ZIGZAG',
                25: 'SYSTEMID', 26: 'AUTOROTATE', 27: 'AUTO_RTL'}
COPTER_MODE_GUIDED_NOGPS = 20
COPTER_MODE_LAND = 9
#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm in flight (motor kill).
FORCE_DISARM_MAGIC = 21196
#: SET_ATTITUDE_TARGET.type_mask: use the quaternion and the thrust, ignore the body rates.
SETPOINT_TYPE_MASK = (mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                      | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                      | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)

_SIGNING_EPOCH = 1420070400  # 2015-01-01T00:00:00Z, the MAVLink signing time origin
_UINT16_MAX = 65535


class SetpointError(SlungLoadError, ValueError):
    """An attitude/thrust setpoint with a non-finite field."""


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------

def parse_udp_url(url: str, name: str = 'mavlink.url') -> Tuple[str, str, int]:
    """Split ``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` into (mode, host, port).

    ``udp:`` is accepted as a synonym of ``udpin:`` (pymavlink's spelling).

    Raises:
        ParameterError: Naming ``name`` if the URL is malformed.
    """
    parts = str(url).split(':')
    if len(parts) != 3 or parts[0] not in ('udpin', 'udpout', 'udp') or not parts[1]:
        raise ParameterError(f"{name}: expected 'udpin:HOST:PORT' or 'udpout:HOST:PORT', "
                             f'got {url!r}')
    try:
        port = int(parts[2])
    except ValueError:
        raise ParameterError(f'{name}: port {parts[2]!r} is not an integer') from None
    mode = 'udpin' if parts[0] == 'udp' else parts[0]
    if not 0 <= port <= 65535 or (mode == 'udpout' and port == 0):
        raise ParameterError(f'{name}: port {port} out of range for {mode}')
    return mode, parts[1], port


def parse_host_port(value: str, name: str) -> Tuple[str, int]:
    """Split 'HOST:PORT' (port 1..65535) into (host, port).

    Raises:
        ParameterError: Naming ``name`` if the value is malformed.
    """
    host, sep, port = str(value).rpartition(':')
    try:
        port_i = int(port)
    except ValueError:
        port_i = -1
    if not sep or not host or ':' in host or not 1 <= port_i <= 65535:
        raise ParameterError(f"{name}: expected 'HOST:PORT' with a port in 1..65535, "
                             f'got {value!r}')
    return host, port_i


def load_signing_key(path: str, name: str = 'mavlink.signing_key_file') -> bytes:
    """Read a 32-byte MAVLink 2 signing key: 32 raw bytes, or 64 hex digits (text).

    Raises:
        ParameterError: Naming ``name`` if the file is unreadable or holds something else.
    """
    try:
        with open(path, 'rb') as fh:
            content = fh.read(4096)
    except OSError as exc:
        raise ParameterError(f'{name}: cannot read {path!r}: {exc}') from None
    if len(content) == 32:
        return content
    text = content.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode('ascii'))
        except (UnicodeDecodeError, ValueError):
            pass
    raise ParameterError(f'{name}: {path!r} must hold 32 raw bytes or 64 hex digits, '
                         f'got {len(content)} bytes')


def config_from_params(cls, p: dict, prefix: str):
    """Build the dataclass ``cls`` from flat ROS-style parameters ``prefix + field``.

    Missing keys keep their defaults. Unknown keys under ``prefix`` are an error, so a typo
    cannot silently leave a default in place. Values are converted to the field's type
    (str, int, float); a bool is never taken for a number.

    Raises:
        ParameterError: Naming the parameter that is unknown or has a bad value.
    """
    types = {f.name: f.type for f in fields(cls)}
    kwargs = {}
    for key, value in p.items():
        if not key.startswith(prefix):
            continue
        fname = key[len(prefix):]
        if fname not in types:
            raise ParameterError(f'{key}: unknown parameter')
        ftype = types[fname]
        ftype = ftype if isinstance(ftype, str) else getattr(ftype, '__name__', str(ftype))
        if ftype == 'str':
            if not isinstance(value, str):
                raise ParameterError(f'{key}: expected a string, got {value!r}')
            kwargs[fname] = value
        elif ftype == 'int':
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(f'{key}: expected an integer, got {value!r}')
            kwargs[fname] = int(value)
        elif ftype == 'float':
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f'{key}: expected a number, got {value!r}')
            kwargs[fname] = float(value)
        else:
            kwargs[fname] = value
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        msg = str(exc)
        default = getattr(cls, '_PREFIX', '')
        if default and msg.startswith(default):
            msg = prefix + msg[len(default):]
        raise ParameterError(msg) from None


def _check_id(name: str, value: int, lo: int) -> None:
    if not lo <= value <= 255:
        raise ParameterError(f'{name}: must be in [{lo}, 255], got {value}')


def _check_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ParameterError(f'{name}: must be > 0, got {value}')


@dataclass(frozen=True)
class MavlinkConfig:
    """Configuration of :class:`MavlinkEndpoint` (ROS parameters ``mavlink.<field>``).

    Attributes:
        url: ``udpin:HOST:PORT`` binds there and replies to the vehicle's address (PX4 SITL's
            offboard link sends from 14580 to 14540); ``udpout:HOST:PORT`` sends there from an
            ephemeral port.
        source_system: Own MAVLink system id (255: a ground station).
        source_component: Own component id (191: MAV_COMP_ID_ONBOARD_COMPUTER).
        target_system: The vehicle's system id; other systems are dropped and counted.
        target_component: The autopilot's component id; 0 accepts every component of the
            target system.
        profile: 'px4', 'ardupilot' or 'generic' (mode commands and thrust meaning).
        attitude_rate_hz: ATTITUDE rate that :meth:`MavlinkEndpoint.request_attitude_stream`
            asks for [Hz].
        setpoint_rate_hz: SET_ATTITUDE_TARGET stream rate [Hz].
        heartbeat_rate_hz: Own HEARTBEAT rate [Hz].
        command_timeout_s: Wait for COMMAND_ACK per attempt [s].
        command_retries: Re-sends after a timeout (COMMAND_LONG.confirmation counts them).
        signing_key_file: File with the 32-byte signing key (raw or 64 hex digits); '' = off.
        signing_link_id: Link id put into own signatures (0..255).
        ardupilot_thrust_mode: 'thrust' (GUID_OPTIONS bit 3 set: thrust is collective thrust)
            or 'climb_rate' (thrust is a climb-rate command, 0.5 = hold).
        climb_rate_hover_thrust_n: Hover thrust [N] that maps to 0.5 in climb_rate mode.
        climb_rate_span_n: Thrust error [N] that maps to full climb (1.0) / descent (0.0).
        offboard_warmup_s: Setpoint stream time [s] required before PX4 OFFBOARD is asked.
        setpoint_timeout_s: A setpoint older than this [s] is not streamed any more, so that a
            dead controller triggers the autopilot's own offboard-loss failsafe; 0 = never.
        heartbeat_timeout_s: Vehicle counts as connected while its HEARTBEAT is younger [s];
            also how long the locked vehicle address must be silent before another address
            may take its place.
        vehicle_address: '' learns the vehicle's address from the first accepted message
            (udpin) and locks it; 'HOST:PORT' pins it from the start and never re-learns.
            In udpout mode the address sent to is pinned in any case.
        heartbeat_confirm: Consecutive HEARTBEATs that must agree before an unexpected change
            of the armed flag or of custom_mode is adopted (1..10); with signing on, 1 is used
            (signed frames are authenticated and replay-checked).
    """

    _PREFIX = 'mavlink.'

    url: str = 'udpin:127.0.0.1:14540'
    source_system: int = 255
    source_component: int = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: int = 1
    target_component: int = 1
    profile: str = 'px4'
    attitude_rate_hz: float = 500.0
    setpoint_rate_hz: float = 100.0
    heartbeat_rate_hz: float = 1.0
    command_timeout_s: float = 0.5
    command_retries: int = 2
    signing_key_file: str = ''
    signing_link_id: int = 1
    ardupilot_thrust_mode: str = 'thrust'
    climb_rate_hover_thrust_n: float = 0.0
    climb_rate_span_n: float = 2.0
    offboard_warmup_s: float = 1.0
    setpoint_timeout_s: float = 0.5
    heartbeat_timeout_s: float = 3.0
    vehicle_address: str = ''
    heartbeat_confirm: int = 3

    def __post_init__(self):
        pre = self._PREFIX
        parse_udp_url(self.url, pre + 'url')
        _check_id(pre + 'source_system', self.source_system, 1)
        _check_id(pre + 'source_component', self.source_component, 0)
        _check_id(pre + 'target_system', self.target_system, 1)
        _check_id(pre + 'target_component', self.target_component, 0)
        _check_id(pre + 'signing_link_id', self.signing_link_id, 0)
        if self.profile not in PROFILES:
            raise ParameterError(f'{pre}profile: expected one of {PROFILES}, '
                                 f'got {self.profile!r}')
        if self.ardupilot_thrust_mode not in ARDUPILOT_THRUST_MODES:
            raise ParameterError(f'{pre}ardupilot_thrust_mode: expected one of '
                                 f'{ARDUPILOT_THRUST_MODES}, got {self.ardupilot_thrust_mode!r}')
        for name in ('attitude_rate_hz', 'setpoint_rate_hz', 'heartbeat_rate_hz',
                     'command_timeout_s', 'climb_rate_span_n', 'heartbeat_timeout_s'):
            _check_positive(pre + name, getattr(self, name))
        for name in ('offboard_warmup_s', 'setpoint_timeout_s'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f'{pre}{name}: must be >= 0, got {value}')
        if self.setpoint_rate_hz > 1000.0:
            raise ParameterError(f'{pre}setpoint_rate_hz: at most 1000 Hz, '
                                 f'got {self.setpoint_rate_hz}')
        if not 0 <= self.command_retries <= 10:
            raise ParameterError(f'{pre}command_retries: must be in [0, 10], '
                                 f'got {self.command_retries}')
        if not 1 <= self.heartbeat_confirm <= 10:
            raise ParameterError(f'{pre}heartbeat_confirm: must be in [1, 10], '
                                 f'got {self.heartbeat_confirm}')
        if self.vehicle_address:
            parse_host_port(self.vehicle_address, pre + 'vehicle_address')
            if parse_udp_url(self.url, pre + 'url')[0] != 'udpin':
                raise ParameterError(f'{pre}vehicle_address: only for udpin URLs (udpout '
                                     f'sends to, and accepts only, the URL address), got '
                                     f'{self.vehicle_address!r} with {self.url!r}')
        if self.uses_climb_rate and not self.climb_rate_hover_thrust_n > 0.0:
            raise ParameterError(f'{pre}climb_rate_hover_thrust_n: must be > 0 N when '
                                 "ardupilot_thrust_mode is 'climb_rate', got "
                                 f'{self.climb_rate_hover_thrust_n}')

    @property
    def uses_climb_rate(self) -> bool:
        """True when the thrust field is an ArduPilot climb-rate command."""
        return self.profile == 'ardupilot' and self.ardupilot_thrust_mode == 'climb_rate'

    @classmethod
    def from_params(cls, p: dict, prefix: str = 'mavlink.') -> 'MavlinkConfig':
        """Build from flat ROS-style parameters (``mavlink.url`` ...).

        Raises:
            ParameterError: Naming the parameter that is unknown or has a bad value.
        """
        return config_from_params(cls, p, prefix)


def thrust_to_command(thrust_n: float, thrust_map: ThrustMap, climb_rate: bool = False,
                      hover_n: float = 0.0, span_n: float = 1.0) -> float:
    """Collective thrust [N] to the normalised SET_ATTITUDE_TARGET.thrust (0..1).

    PX4, generic and ArduPilot with GUID_OPTIONS bit 3 read the field as collective thrust, so
    the thrust map (Eq. 4-1) gives it. ArduPilot without that bit reads it as a climb rate,
    0.5 = hold altitude; there the thrust error around hover maps linearly,
    ``0.5 + 0.5 (f - hover_n) / span_n``, clipped to 0..1: more thrust than hover asks for a
    climb in proportion, which keeps the sign of the vertical command, not its size.
    """
    if climb_rate:
        return min(max(0.5 + 0.5 * (float(thrust_n) - hover_n) / span_n, 0.0), 1.0)
    return thrust_map.to_normalised(thrust_n)


def command_to_thrust(cmd: float, thrust_map: ThrustMap, climb_rate: bool = False,
                      hover_n: float = 0.0, span_n: float = 1.0) -> float:
    """Inverse of :func:`thrust_to_command` [N], clipped to the map's thrust range."""
    if climb_rate:
        lo, hi = thrust_map.f_range_n
        f = hover_n + (min(max(float(cmd), 0.0), 1.0) - 0.5) * 2.0 * span_n
        return min(max(f, lo), hi)
    return thrust_map.from_normalised(cmd)


def mode_name(profile: str, custom_mode: int) -> str:
    """Readable flight mode from HEARTBEAT.custom_mode for a profile."""
    custom_mode = int(custom_mode)
    if profile == 'px4':
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        name = PX4_MAIN_MODES.get(main, f'PX4_MAIN_{main}')
        if main == 4 and sub:
            return f'{name}.{PX4_AUTO_SUB_MODES.get(sub, sub)}'
        return name
    if profile == 'ardupilot':
        return COPTER_MODES.get(custom_mode, f'MODE_{custom_mode}')
    return f'CUSTOM_{custom_mode}'


def offboard_mode(profile: str, custom_mode: int) -> bool:
    """Whether HEARTBEAT.custom_mode is the mode in which the vehicle follows our setpoints.

    px4: OFFBOARD (main mode 6); ardupilot: GUIDED_NOGPS (copter mode 20), the modes that
    drone/arm asks for. A generic autopilot has no such mode, so it always follows.
    """
    if profile == 'px4':
        return (int(custom_mode) >> 16) & 0xFF == PX4_MAIN_MODE_OFFBOARD
    if profile == 'ardupilot':
        return int(custom_mode) == COPTER_MODE_GUIDED_NOGPS
    return True


def land_mode(profile: str, custom_mode: int) -> bool:
    """Whether HEARTBEAT.custom_mode is the autopilot's own landing mode.

    px4: AUTO.LAND (main mode 4, sub mode 6); ardupilot: LAND (copter mode 9). A generic
    autopilot has no land mode we know of: always False.
    """
    if profile == 'px4':
        cm = int(custom_mode)
        return ((cm >> 16) & 0xFF == PX4_MAIN_MODE_AUTO
                and (cm >> 24) & 0xFF == PX4_AUTO_SUB_MODE_LAND)
    if profile == 'ardupilot':
        return int(custom_mode) == COPTER_MODE_LAND
    return False


def _mode_key(profile: str, custom_mode: int) -> int:
    # PX4 keeps main and sub mode in the upper 16 bits; the low 16 are reserved.
    cm = int(custom_mode) & 0xFFFFFFFF
    return cm & 0xFFFF0000 if profile == 'px4' else cm


# --------------------------------------------------------------------------------------------
# Samples, commands, counters
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class AttitudeSetpoint:
    """Attitude and thrust reference for the autopilot (thesis frames).

    Attributes:
        roll: phi [rad], about body x, ENU/FLU (positive accelerates -y).
        pitch: theta [rad], about body y (positive accelerates +x).
        yaw: psi [rad], heading from east, counter-clockwise (thesis holds 0).
        thrust_n: Collective thrust f [N].
        stamp: Caller's time stamp [s] of the data that produced it (latency tracing).
    """

    roll: float
    pitch: float
    yaw: float
    thrust_n: float
    stamp: float = 0.0


@dataclass(frozen=True)
class AttitudeSample:
    """One ATTITUDE message, converted to the thesis frames.

    Attributes:
        roll, pitch, yaw: phi, theta, psi [rad], ENU/FLU (Eq. 2-1).
        roll_rate, pitch_rate, yaw_rate: Body rates about FLU x, y, z [rad/s].
        time_boot_ms: Vehicle time since boot [ms] (ATTITUDE.time_boot_ms).
        recv_time: Local receive time [s] on the endpoint's clock.
    """

    roll: float
    pitch: float
    yaw: float
    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    time_boot_ms: int
    recv_time: float


@dataclass(frozen=True)
class BatteryStatus:
    """Battery part of SYS_STATUS; None where the vehicle reports "unknown".

    Attributes:
        voltage_v: Battery voltage [V].
        current_a: Battery current [A].
        remaining_pct: Remaining capacity [%].
        recv_time: Local receive time [s].
    """

    voltage_v: Optional[float]
    current_a: Optional[float]
    remaining_pct: Optional[int]
    recv_time: float


@dataclass(frozen=True)
class VehicleStatus:
    """What the endpoint knows about the vehicle (snapshot).

    Attributes:
        connected: A HEARTBEAT arrived within ``heartbeat_timeout_s``.
        heartbeat_age_s: Time since the last HEARTBEAT [s] (inf if none).
        armed: MAV_MODE_FLAG_SAFETY_ARMED of the last HEARTBEAT.
        base_mode, custom_mode, system_status, autopilot: Raw HEARTBEAT fields.
        mode: Readable mode, see :func:`mode_name`.
        offboard: The vehicle is in the mode that follows our setpoints
            (:func:`offboard_mode`); False before the first HEARTBEAT.
        battery: Last SYS_STATUS battery fields, or None.
        attitude: Last ATTITUDE sample, or None.
        streaming: Setpoint streaming is enabled.
        stream_running_s: How long setpoints have been streamed without a gap [s].
        peer: Address the endpoint sends to, or None while unknown (udpin before the first
            accepted message).
        signed: MAVLink 2 signing is on for this link.
        landing: The vehicle reports its land mode (:func:`land_mode`).
    """

    connected: bool
    heartbeat_age_s: float
    armed: bool
    base_mode: int
    custom_mode: int
    system_status: int
    autopilot: int
    mode: str
    offboard: bool
    battery: Optional[BatteryStatus]
    attitude: Optional[AttitudeSample]
    streaming: bool
    stream_running_s: float
    peer: Optional[Tuple[str, int]]
    signed: bool = False
    landing: bool = False


@dataclass(frozen=True)
class CommandResult:
    """Outcome of a command.

    Attributes:
        ok: True only if the vehicle acknowledged with MAV_RESULT_ACCEPTED, or nothing had to
            be sent ('not_required').
        result: 'accepted', 'temporarily_rejected', 'denied', 'unsupported', 'failed',
            'cancelled', 'command_long_only', 'command_int_only' (from COMMAND_ACK), or
            'timeout', 'refused_locally', 'superseded', 'closed', 'not_required'.
        detail: Human-readable reason (includes any STATUSTEXT that came with a rejection).
    """

    ok: bool
    result: str
    detail: str = ''


@dataclass
class RxCounters:
    """Receive-side counters shared by the endpoint and the simulated vehicle.

    Every datagram either parses into messages or increments at least one of rx_bad,
    rx_unknown, rx_unsigned_rejected and rx_bad_signature (``msg_docs/mavlink.md``).

    Attributes:
        rx_datagrams, rx_bytes: UDP datagrams and bytes received.
        rx_messages: Well-formed, known messages (any source).
        rx_accepted: Of those, from the configured peer system/component, and handled.
        rx_foreign: Well-formed messages from another system/component (dropped).
        rx_bad: Parse errors: bad prefix runs, CRC/length errors, frames cut off at the end
            of a datagram (also in rx_truncated), parser exceptions.
        rx_truncated: Frames cut off at the end of a datagram (included in rx_bad).
        rx_unknown: Frames with a message id outside the common dialect (CRC not checkable).
        rx_unsigned_rejected: Unsigned frames rejected because signing is on.
        rx_bad_signature: Signed frames with a wrong signature or a replayed timestamp.
        rx_invalid: Well-formed accepted messages with unusable values (NaN, bad quaternion,
            unsupported type_mask); dropped.
        rx_not_for_us: Accepted messages addressed to another system/component.
        rx_handler_errors: Unexpected exceptions while handling a datagram (logged).
        rx_wrong_endpoint: Messages with the right system/component (and signature) from an
            address other than the locked peer; dropped (ground endpoint only).
    """

    rx_datagrams: int = 0
    rx_bytes: int = 0
    rx_messages: int = 0
    rx_accepted: int = 0
    rx_foreign: int = 0
    rx_bad: int = 0
    rx_truncated: int = 0
    rx_unknown: int = 0
    rx_unsigned_rejected: int = 0
    rx_bad_signature: int = 0
    rx_invalid: int = 0
    rx_not_for_us: int = 0
    rx_handler_errors: int = 0
    rx_wrong_endpoint: int = 0


@dataclass
class MavlinkStats(RxCounters):
    """Counters of a :class:`MavlinkEndpoint` (see :class:`RxCounters` for rx_*).

    Attributes:
        attitude_received, heartbeats_received, acks_received, sys_status_received,
        statustext_received: Accepted messages by type.
        acks_unmatched: COMMAND_ACK for a command that is not pending.
        callback_errors: Exceptions raised by ``on_attitude`` (logged, reader keeps running).
        tx_messages: Datagrams sent.
        tx_heartbeats, tx_setpoints, tx_commands: Sent by type (commands with retries).
        tx_setpoints_stale: Stream ticks skipped because the setpoint was older than
            ``setpoint_timeout_s``.
        tx_no_peer: Sends skipped because no vehicle address is known yet.
        tx_errors: Socket send failures.
        heartbeat_unconfirmed: HEARTBEAT state changes (armed flag, custom_mode) contradicted
            before ``heartbeat_confirm`` HEARTBEATs agreed; discarded.
        peer_relearned: Times another address took the place of a silent locked peer.
    """

    attitude_received: int = 0
    heartbeats_received: int = 0
    acks_received: int = 0
    acks_unmatched: int = 0
    sys_status_received: int = 0
    statustext_received: int = 0
    callback_errors: int = 0
    tx_messages: int = 0
    tx_heartbeats: int = 0
    tx_setpoints: int = 0
    tx_setpoints_stale: int = 0
    tx_commands: int = 0
    tx_no_peer: int = 0
    tx_errors: int = 0
    heartbeat_unconfirmed: int = 0
    peer_relearned: int = 0


# --------------------------------------------------------------------------------------------
# Codec: MAVLink 2 frames <-> datagrams, with signing
# --------------------------------------------------------------------------------------------

@dataclass
class DatagramResult:
    """What one datagram held.

    Attributes:
        messages: Well-formed known messages, in order (signature checked if signing is on).
        bad: Parse errors (including ``truncated``).
        truncated: 1 if the datagram ended inside a frame, else 0.
        unknown: Frames with an unknown message id.
        unsigned_rejected: Unsigned frames rejected by signing.
        bad_signature: Signed frames with a bad signature or replayed timestamp.
    """

    messages: List[Any] = field(default_factory=list)
    bad: int = 0
    truncated: int = 0
    unknown: int = 0
    unsigned_rejected: int = 0
    bad_signature: int = 0

    def add_to(self, counters: RxCounters) -> None:
        """Accumulate into receive counters (not rx_accepted/rx_foreign: the caller decides)."""
        counters.rx_messages += len(self.messages)
        counters.rx_bad += self.bad
        counters.rx_truncated += self.truncated
        counters.rx_unknown += self.unknown
        counters.rx_unsigned_rejected += self.unsigned_rejected
        counters.rx_bad_signature += self.bad_signature


class _VerifyFirstMAVLink(mavlink2.MAVLink):
    """pymavlink parser that checks a signature before trusting its timestamp.

    pymavlink's ``check_signature`` stores a frame's timestamp as the stream's newest before it
    compares the signature, so one forged frame with a far-future timestamp would make every
    later genuine frame of that stream look like a replay. Verifying the HMAC first closes that
    hole; the replay rule itself is unchanged.
    """

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        h = hashlib.sha256()
        h.update(self.signing.secret_key)
        h.update(msgbuf[:-6])
        if not hmac.compare_digest(h.digest()[:6], bytes(msgbuf[-6:])):
            return False
        return super().check_signature(msgbuf, srcSystem, srcComponent)


class _Capture:
    """File stand-in for pymavlink's MAVLink.send: keeps the last frame instead of writing."""

    def __init__(self):
        self.frame = b''

    def write(self, buf: bytes) -> None:
        self.frame = bytes(buf)


class MavlinkCodec:
    """MAVLink 2 (common dialect) encoder/decoder for one link end.

    ``encode`` is thread-safe (sequence number and signing timestamp are shared state);
    ``decode_datagram`` must be called from one thread only.

    Args:
        source_system: Own system id put into every frame.
        source_component: Own component id.
        signing_key: 32-byte key; when given, every frame sent is signed and unsigned frames
            received are rejected.
        link_id: Link id of own signatures.
    """

    def __init__(self, source_system: int, source_component: int,
                 signing_key: Optional[bytes] = None, link_id: int = 0):
        self._sink = _Capture()
        self.mav = mavlink2.MAVLink(self._sink, srcSystem=source_system,
                                    srcComponent=source_component)
        self._rx = _VerifyFirstMAVLink(None)
        self._rx.robust_parsing = True
        self._lock = threading.Lock()
        self.signing = signing_key is not None
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ParameterError(f'signing key: expected 32 bytes, got {len(signing_key)}')
            # Signing timestamps count 10 us since 2015; starting from the wall clock keeps
            # them increasing across restarts, which the receivers' replay check requires.
            stamp = int(max(time.time() - _SIGNING_EPOCH, 0.0) * 1e5)
            self.mav.signing.secret_key = bytes(signing_key)
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = int(link_id)
            self.mav.signing.timestamp = stamp
            self._rx.signing.secret_key = bytes(signing_key)
            self._rx.signing.timestamp = stamp
            # No allow_unsigned_callback: every unsigned frame is rejected.

    def encode(self, msg: Any) -> bytes:
        """Frame a message built with ``codec.mav.<name>_encode(...)``; returns the bytes."""
        with self._lock:
            self.mav.send(msg)
            return self._sink.frame

    def decode_datagram(self, data: bytes) -> DatagramResult:
        """Parse one UDP datagram; never raises on malformed input.

        The parser is reset afterwards: MAVLink over UDP never splits a frame across
        datagrams, so leftover bytes are a truncated frame, not the start of the next one.
        """
        res = DatagramResult()
        if not data:
            res.bad += 1  # an empty datagram carries no frame
            return res
        rx = self._rx
        try:
            msg = rx.parse_char(data)
            while msg is not None:
                self._classify(msg, res)
                msg = rx.parse_char(b'')
            if rx.buf_len() > 0:
                res.bad += 1
                res.truncated += 1
        except Exception as exc:  # noqa: BLE001 - malformed bytes must never escape
            _log.debug('mavlink parser raised on a datagram: %r', exc)
            res.bad += 1
        finally:
            self._reset_parser()
        return res

    def _classify(self, msg: Any, res: DatagramResult) -> None:
        msg_id = msg.get_msgId()
        if msg_id == mavlink2.MAVLINK_MSG_ID_BAD_DATA:
            if getattr(msg, 'reason', '') == 'Invalid signature':
                buf = msg.get_msgbuf()
                signed = (len(buf) > 2 and buf[0] == mavlink2.PROTOCOL_MARKER_V2
                          and buf[2] & mavlink2.MAVLINK_IFLAG_SIGNED)
                if signed:
                    res.bad_signature += 1
                else:
                    res.unsigned_rejected += 1
            else:
                res.bad += 1
        elif msg_id == mavlink2.MAVLINK_MSG_ID_UNKNOWN:
            res.unknown += 1
        else:
            res.messages.append(msg)

    def _reset_parser(self) -> None:
        rx = self._rx
        rx.buf = bytearray()
        rx.buf_index = 0
        rx.expected_length = mavlink2.HEADER_LEN_V1 + 2
        rx.have_prefix_error = False


# --------------------------------------------------------------------------------------------
# Endpoint
# --------------------------------------------------------------------------------------------

_ACK_NAMES = {
    mavlink2.MAV_RESULT_ACCEPTED: 'accepted',
    mavlink2.MAV_RESULT_TEMPORARILY_REJECTED: 'temporarily_rejected',
    mavlink2.MAV_RESULT_DENIED: 'denied',
    mavlink2.MAV_RESULT_UNSUPPORTED: 'unsupported',
    mavlink2.MAV_RESULT_FAILED: 'failed',
    6: 'cancelled',  # MAV_RESULT_CANCELLED, not in every generated dialect
    mavlink2.MAV_RESULT_COMMAND_LONG_ONLY: 'command_long_only',
    mavlink2.MAV_RESULT_COMMAND_INT_ONLY: 'command_int_only',
}


def _command_name(command: int) -> str:
    entry = mavlink2.enums['MAV_CMD'].get(command)
    return entry.name if entry is not None else f'MAV_CMD_{command}'


class _Pending:
    """A command waiting for its COMMAND_ACK."""

    def __init__(self, command: int, sent_at: float, params: Sequence[float] = ()):
        self.command = command
        self.sent_at = sent_at
        self.params = tuple(params)
        self.final: Optional[CommandResult] = None
        self.progress_events = 0


class MavlinkEndpoint:
    """Ground-station MAVLink 2 endpoint (MAV_TYPE_ONBOARD_CONTROLLER).

    Threads: a reader (receives and dispatches every datagram) and a streamer (HEARTBEAT and
    the SET_ATTITUDE_TARGET stream). Commands block the calling thread until COMMAND_ACK,
    timeout or local refusal; they may be called from any thread, concurrently.

    Args:
        config: Link configuration.
        thrust_map: Newtons -> normalised thrust (Eq. 4-1).
        on_attitude: Called from the reader thread with each :class:`AttitudeSample`. It must
            be quick; exceptions are logged and counted, never propagated.
        clock: Time source [s] for receive stamps and ages (``time.monotonic``).

    Raises:
        ParameterError: If the signing key file is unusable or the URL cannot be bound.
    """

    def __init__(self, config: MavlinkConfig, thrust_map: ThrustMap,
                 on_attitude: Optional[Callable[[AttitudeSample], None]] = None,
                 clock: Callable[[], float] = time.monotonic):
        self.config = config
        self.thrust_map = thrust_map
        self.on_attitude = on_attitude
        self._clock = clock
        key = load_signing_key(config.signing_key_file) if config.signing_key_file else None
        self._codec = MavlinkCodec(config.source_system, config.source_component, key,
                                   config.signing_link_id)
        self._mav = self._codec.mav
        mode, host, port = parse_udp_url(config.url)
        self._mode = mode
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if mode == 'udpin':
                self._sock.bind((host, port))
                self._peer: Optional[Tuple[str, int]] = None
            else:
                self._sock.bind(('0.0.0.0', 0))
                self._peer = (socket.gethostbyname(host), port)
        except OSError as exc:
            self._sock.close()
            raise ParameterError(f'mavlink.url: cannot use {config.url!r}: {exc}') from None
        # udpout talks to one address only; udpin learns it once (or has it pinned).
        self._peer_pinned = mode == 'udpout'
        if config.vehicle_address:
            vhost, vport = parse_host_port(config.vehicle_address, 'mavlink.vehicle_address')
            try:
                self._peer = (socket.gethostbyname(vhost), vport)
            except OSError as exc:
                self._sock.close()
                raise ParameterError(f'mavlink.vehicle_address: cannot resolve {vhost!r}: '
                                     f'{exc}') from None
            self._peer_pinned = True
        self._peer_heard: Optional[float] = None  # last accepted message from the peer
        self._sock.setblocking(False)
        self._stats = MavlinkStats()
        self._stats_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: List[threading.Thread] = []
        self._started = False
        self._closed = False
        self._boot = time.monotonic()
        # Setpoint state, guarded by _sp_lock.
        self._sp_lock = threading.Lock()
        self._sp_fields: Optional[Tuple[Tuple[float, float, float, float], float]] = None
        self._sp_obj: Optional[AttitudeSetpoint] = None
        self._sp_set_at = 0.0
        self._streaming = False
        self._stream_start: Optional[float] = None
        self._sp_boot_ms: Optional[int] = None  # time_boot_ms given with the setpoint
        # Serialises immediate and keep-alive sends, so their bookkeeping agrees.
        self._tx_lock = threading.Lock()
        self._last_immediate: Optional[float] = None
        self._immediate_sends = 0
        self._keepalive_sends = 0
        # Vehicle state, written by the reader thread only.
        self._hb_time: Optional[float] = None
        self._hb = (0, 0, 0, 0)  # base_mode, custom_mode, system_status, autopilot (adopted)
        self._hb_adopted = False
        self._hb_candidate: Optional[Tuple[int, int, int, int]] = None
        self._hb_candidate_n = 0
        # Signed frames are authenticated and replay-checked: one HEARTBEAT is proof enough.
        self._confirm_n = 1 if key is not None else config.heartbeat_confirm
        # What our own acknowledged commands changed: (value, deadline on the clock [s]).
        self._expect_lock = threading.Lock()
        self._expect_armed: Optional[Tuple[bool, float]] = None
        self._expect_mode: Optional[Tuple[int, float]] = None
        self._battery: Optional[BatteryStatus] = None
        self._attitude: Optional[AttitudeSample] = None
        self._statustexts: List[Tuple[float, str]] = []
        # Pending commands by MAV_CMD id.
        self._cmd_cond = threading.Condition()
        self._pending: Dict[int, _Pending] = {}

    # ---- lifecycle ---------------------------------------------------------------------

    @property
    def local_address(self) -> Tuple[str, int]:
        """(host, port) the endpoint's socket is bound to."""
        return self._sock.getsockname()

    def start(self) -> None:
        """Start the reader and streamer threads.

        Raises:
            SlungLoadError: If already started or closed.
        """
        if self._started or self._closed:
            raise SlungLoadError('MavlinkEndpoint.start: already started or closed')
        self._started = True
        for name, target in (('mavlink-reader', self._reader_loop),
                             ('mavlink-streamer', self._stream_loop)):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)

    def close(self) -> None:
        """Stop and join the threads, fail pending commands with 'closed', close the socket.

        Safe to call more than once.
        """
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5.0)
        with self._cmd_cond:
            for slot in self._pending.values():
                if slot.final is None:
                    slot.final = CommandResult(False, 'closed', 'endpoint closed')
            self._cmd_cond.notify_all()
        self._sock.close()

    def __enter__(self) -> 'MavlinkEndpoint':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def threads_alive(self) -> bool:
        """True while both worker threads run."""
        return bool(self._threads) and all(t.is_alive() for t in self._threads)

    # ---- setpoints ---------------------------------------------------------------------

    def set_setpoint(self, sp: AttitudeSetpoint, time_boot_ms: Optional[int] = None) -> None:
        """Replace the setpoint that is streamed (takes effect at the next stream tick).

        Args:
            sp: The setpoint.
            time_boot_ms: Sent as SET_ATTITUDE_TARGET.time_boot_ms with this setpoint (low 32
                bits kept) [ms], e.g. the command's stamp in epoch ms so that the vehicle side
                can trace latency back to its source; None sends the time since the
                endpoint was created.

        Raises:
            SetpointError: If a field is not finite.
        """
        values = (sp.roll, sp.pitch, sp.yaw, sp.thrust_n)
        if not all(math.isfinite(float(v)) for v in values):
            raise SetpointError(f'setpoint has a non-finite field: {values}')
        q = enu_rpy_to_ned_quaternion(sp.roll, sp.pitch, sp.yaw)
        thrust = self.thrust_command(sp.thrust_n)
        with self._sp_lock:
            self._sp_fields = (q, thrust)
            self._sp_obj = sp
            self._sp_set_at = self._clock()
            self._sp_boot_ms = None if time_boot_ms is None else int(time_boot_ms) & 0xFFFFFFFF

    def send_setpoint_now(self) -> bool:
        """Send the newest setpoint now, from the caller's thread, if streaming is on.

        The streamer then skips its keep-alive until one stream period after this send, so a
        steady command flow is not doubled on the wire.

        Returns:
            True if a SET_ATTITUDE_TARGET went out.
        """
        with self._tx_lock:
            now = time.monotonic()
            sent = self._send_setpoint(now)
            if sent:
                self._last_immediate = now
                self._immediate_sends += 1
            return sent

    @property
    def immediate_sends(self) -> int:
        """SET_ATTITUDE_TARGETs sent by :meth:`send_setpoint_now`."""
        return self._immediate_sends

    @property
    def keepalive_sends(self) -> int:
        """SET_ATTITUDE_TARGETs sent by the streamer (no new setpoint for a period)."""
        return self._keepalive_sends

    def latest_setpoint(self) -> Optional[AttitudeSetpoint]:
        """The setpoint being streamed (with the caller's stamp, for latency tracing), or None."""
        with self._sp_lock:
            return self._sp_obj

    def thrust_command(self, thrust_n: float) -> float:
        """Normalised SET_ATTITUDE_TARGET.thrust for a thrust [N] under this profile."""
        cfg = self.config
        return thrust_to_command(thrust_n, self.thrust_map, cfg.uses_climb_rate,
                                 cfg.climb_rate_hover_thrust_n, cfg.climb_rate_span_n)

    def set_streaming(self, enabled: bool) -> None:
        """Enable or disable the SET_ATTITUDE_TARGET stream (HEARTBEAT always runs)."""
        with self._sp_lock:
            self._streaming = bool(enabled)
            if not enabled:
                self._stream_start = None

    def stream_running_s(self) -> float:
        """How long setpoints have been streamed without a skipped tick [s]."""
        with self._sp_lock:
            start = self._stream_start
        return 0.0 if start is None else max(time.monotonic() - start, 0.0)

    # ---- commands ----------------------------------------------------------------------

    def send_command(self, command: int, params: Sequence[float] = (),
                     timeout_s: Optional[float] = None,
                     retries: Optional[int] = None) -> CommandResult:
        """Send COMMAND_LONG and wait for its COMMAND_ACK.

        Re-sends (confirmation + 1) after each ``timeout_s`` without an answer, up to
        ``retries`` times. MAV_RESULT_IN_PROGRESS extends the wait without re-sending. A newer
        call with the same command id supersedes a pending one, so a kill never waits behind
        an arm.

        Args:
            command: MAV_CMD id.
            params: Up to 7 parameters (missing ones are 0).
            timeout_s: Per-attempt wait [s]; default ``command_timeout_s``.
            retries: Re-sends; default ``command_retries``.
        """
        cfg = self.config
        timeout_s = cfg.command_timeout_s if timeout_s is None else float(timeout_s)
        retries = cfg.command_retries if retries is None else int(retries)
        name = _command_name(command)
        if len(params) > 7:
            return CommandResult(False, 'refused_locally', f'{name}: more than 7 parameters')
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        if self._closed or not self._started:
            return CommandResult(False, 'refused_locally', f'{name}: endpoint not running')
        if self._peer is None:
            return CommandResult(False, 'refused_locally',
                                 f'{name}: no vehicle address yet (nothing accepted from '
                                 f'system {cfg.target_system})')
        slot = _Pending(command, self._clock(), p)
        with self._cmd_cond:
            old = self._pending.get(command)
            if old is not None and old.final is None:
                old.final = CommandResult(False, 'superseded',
                                          f'{name}: superseded by a newer {name}')
            self._pending[command] = slot
            self._cmd_cond.notify_all()
        try:
            for attempt in range(retries + 1):
                msg = self._mav.command_long_encode(cfg.target_system, cfg.target_component,
                                                    command, min(attempt, 255), *p)
                if not self._send(msg):
                    return CommandResult(False, 'refused_locally',
                                         f'{name}: could not send (see tx_errors)')
                with self._stats_lock:
                    self._stats.tx_commands += 1
                result = self._wait_ack(slot, timeout_s)
                if result is not None:
                    return result
            return CommandResult(False, 'timeout',
                                 f'{name}: no COMMAND_ACK after {retries + 1} attempt(s) of '
                                 f'{timeout_s:g} s')
        finally:
            with self._cmd_cond:
                if self._pending.get(command) is slot:
                    del self._pending[command]

    def _wait_ack(self, slot: _Pending, timeout_s: float) -> Optional[CommandResult]:
        deadline = time.monotonic() + timeout_s
        with self._cmd_cond:
            seen = slot.progress_events
            while slot.final is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    return None
                self._cmd_cond.wait(remaining)
                if slot.progress_events != seen:
                    seen = slot.progress_events
                    deadline = time.monotonic() + timeout_s
            return slot.final

    def request_message_interval(self, message: Any, rate_hz: float) -> CommandResult:
        """Ask the vehicle to stream a message at ``rate_hz`` (MAV_CMD_SET_MESSAGE_INTERVAL).

        Args:
            message: Message id (int) or name ('ATTITUDE').
            rate_hz: Rate [Hz]; <= 0 stops the stream (interval -1).
        """
        if isinstance(message, str):
            msg_id = getattr(mavlink2, 'MAVLINK_MSG_ID_' + message.upper(), None)
            if msg_id is None:
                return CommandResult(False, 'refused_locally', f'unknown message {message!r}')
        else:
            msg_id = int(message)
        interval_us = -1.0 if rate_hz <= 0.0 else 1e6 / float(rate_hz)
        return self.send_command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_us))

    def request_attitude_stream(self) -> CommandResult:
        """Ask for ATTITUDE at ``attitude_rate_hz`` (500 Hz by default)."""
        return self.request_message_interval(mavlink2.MAVLINK_MSG_ID_ATTITUDE,
                                             self.config.attitude_rate_hz)

    def arm(self) -> CommandResult:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 1."""
        return self.send_command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0))

    def disarm(self) -> CommandResult:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 0 (the autopilot may refuse in flight)."""
        return self.send_command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 0.0))

    def kill(self) -> CommandResult:
        """Force disarm now, in flight too: param1 = 0, param2 = 21196."""
        return self.send_command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
                                 (0.0, float(FORCE_DISARM_MAGIC)))

    def set_mode(self) -> CommandResult:
        """Enter the profile's external-attitude mode.

        * px4: OFFBOARD (MAV_CMD_DO_SET_MODE, custom main mode 6), only once the setpoint
          stream has run ``offboard_warmup_s``; before that it is refused locally, because
          PX4 rejects OFFBOARD without a prior stream.
        * ardupilot: GUIDED_NOGPS (copter mode 20).
        * generic: no mode exists; nothing is sent and the result is 'not_required'.
        """
        cfg = self.config
        flag = float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if cfg.profile == 'px4':
            with self._sp_lock:
                streaming, have_sp = self._streaming, self._sp_fields is not None
            running = self.stream_running_s()
            if not streaming or not have_sp:
                return CommandResult(False, 'refused_locally',
                                     'OFFBOARD: setpoint streaming is off or no setpoint set')
            if running < cfg.offboard_warmup_s:
                return CommandResult(False, 'refused_locally',
                                     f'OFFBOARD: setpoints streamed for {running:.2f} s, PX4 '
                                     f'needs {cfg.offboard_warmup_s:g} s first')
            return self.send_command(mavlink2.MAV_CMD_DO_SET_MODE,
                                     (flag, float(PX4_MAIN_MODE_OFFBOARD), 0.0))
        if cfg.profile == 'ardupilot':
            return self.send_command(mavlink2.MAV_CMD_DO_SET_MODE,
                                     (flag, float(COPTER_MODE_GUIDED_NOGPS)))
        return CommandResult(True, 'not_required',
                             'generic profile: the autopilot takes SET_ATTITUDE_TARGET as is')

    def land(self) -> CommandResult:
        """Ask the autopilot to land on its own (its land mode; no setpoints needed).

        * px4: MAV_CMD_DO_SET_MODE(custom, main mode 4 AUTO, sub mode 6 LAND).
        * ardupilot: MAV_CMD_DO_SET_MODE(custom, copter mode 9 LAND).
        * Either: when the mode command is not accepted (rejected or no ACK), MAV_CMD_NAV_LAND
          at the current position.
        * generic: no land mode is known; nothing is sent, result 'unsupported'.

        The caller should stop the setpoint stream first, so that the autopilot cannot fall
        back into stale setpoints (and PX4's own offboard-loss failsafe lands if the command
        is lost).
        """
        cfg = self.config
        if cfg.profile == 'generic':
            return CommandResult(False, 'unsupported',
                                 'land: the generic profile knows no land mode; the '
                                 "autopilot's own setpoint timeout decides")
        flag = float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if cfg.profile == 'px4':
            name = 'AUTO.LAND'
            res = self.send_command(mavlink2.MAV_CMD_DO_SET_MODE,
                                    (flag, float(PX4_MAIN_MODE_AUTO),
                                     float(PX4_AUTO_SUB_MODE_LAND)))
        else:
            name = 'LAND'
            res = self.send_command(mavlink2.MAV_CMD_DO_SET_MODE,
                                    (flag, float(COPTER_MODE_LAND)))
        if res.ok:
            return CommandResult(True, res.result, f'{name} (MAV_CMD_DO_SET_MODE): accepted')
        if res.result in ('refused_locally', 'closed'):
            return res
        # Yaw, latitude, longitude, altitude NaN: land here, keep the heading.
        nan = math.nan
        res2 = self.send_command(mavlink2.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, nan, nan, nan, nan))
        detail = (f'{name} (MAV_CMD_DO_SET_MODE): {res.result} ({res.detail}); '
                  f'MAV_CMD_NAV_LAND: {res2.result}')
        if not res2.ok and res2.detail:
            detail += f' ({res2.detail})'
        return CommandResult(res2.ok, res2.result, detail)

    # ---- status ------------------------------------------------------------------------

    @property
    def signed(self) -> bool:
        """MAVLink 2 signing is on for this link."""
        return self._codec.signing

    @property
    def heartbeat_confirmations(self) -> int:
        """HEARTBEATs that must agree before an unexpected state change is adopted."""
        return self._confirm_n

    def stats(self) -> MavlinkStats:
        """A copy of the counters."""
        with self._stats_lock:
            return replace(self._stats)

    def vehicle_status(self) -> VehicleStatus:
        """Snapshot of the vehicle as last heard."""
        now = self._clock()
        age = math.inf if self._hb_time is None else max(now - self._hb_time, 0.0)
        base_mode, custom_mode, system_status, autopilot = self._hb
        with self._sp_lock:
            streaming = self._streaming
        return VehicleStatus(
            connected=age < self.config.heartbeat_timeout_s,
            heartbeat_age_s=age,
            armed=bool(base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
            base_mode=base_mode, custom_mode=custom_mode, system_status=system_status,
            autopilot=autopilot,
            mode=mode_name(self.config.profile, custom_mode) if self._hb_time else 'UNKNOWN',
            offboard=self._hb_time is not None and offboard_mode(self.config.profile, custom_mode),
            battery=self._battery, attitude=self._attitude, streaming=streaming,
            stream_running_s=self.stream_running_s(), peer=self._peer, signed=self.signed,
            landing=self._hb_time is not None and land_mode(self.config.profile, custom_mode))

    def latest_attitude(self) -> Optional[AttitudeSample]:
        """The newest ATTITUDE sample, or None."""
        return self._attitude

    # ---- internals: sending ------------------------------------------------------------

    def _send(self, msg: Any) -> bool:
        peer = self._peer
        if peer is None:
            with self._stats_lock:
                self._stats.tx_no_peer += 1
            return False
        data = self._codec.encode(msg)
        try:
            self._sock.sendto(data, peer)
        except OSError as exc:
            with self._stats_lock:
                self._stats.tx_errors += 1
            _log.debug('mavlink send to %s failed: %s', peer, exc)
            return False
        with self._stats_lock:
            self._stats.tx_messages += 1
        return True

    def _time_boot_ms(self) -> int:
        return int((time.monotonic() - self._boot) * 1000.0) & 0xFFFFFFFF

    def _send_heartbeat(self) -> None:
        msg = self._mav.heartbeat_encode(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                                         mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                         mavlink2.MAV_STATE_ACTIVE)
        if self._send(msg):
            with self._stats_lock:
                self._stats.tx_heartbeats += 1

    def _stream_tick(self, now: float) -> None:
        period = 1.0 / self.config.setpoint_rate_hz
        with self._tx_lock:
            # Only a setpoint sent at once makes the keep-alive redundant; the streamer's own
            # sends must not, or its wake-up jitter would skip every other tick.
            last = self._last_immediate
            if last is not None and now - last < period:
                return
            if self._send_setpoint(now):
                self._keepalive_sends += 1

    def _send_setpoint(self, now: float) -> bool:
        """One SET_ATTITUDE_TARGET of the newest setpoint if streaming; True if sent."""
        with self._sp_lock:
            fields_ = self._sp_fields
            boot_ms = self._sp_boot_ms
            streaming = self._streaming
            age = self._clock() - self._sp_set_at
        if not streaming:
            return False
        timeout = self.config.setpoint_timeout_s
        stale = fields_ is None or (timeout > 0.0 and age > timeout)
        if stale:
            if fields_ is not None:
                with self._stats_lock:
                    self._stats.tx_setpoints_stale += 1
            with self._sp_lock:
                self._stream_start = None
            return False
        q, thrust = fields_
        stamp_ms = self._time_boot_ms() if boot_ms is None else boot_ms
        msg = self._mav.set_attitude_target_encode(
            stamp_ms, self.config.target_system, self.config.target_component,
            SETPOINT_TYPE_MASK, list(q), 0.0, 0.0, 0.0, thrust)
        if self._send(msg):
            with self._stats_lock:
                self._stats.tx_setpoints += 1
            with self._sp_lock:
                if self._stream_start is None and self._streaming:
                    self._stream_start = now
            return True
        with self._sp_lock:
            self._stream_start = None
        return False

    def _stream_loop(self) -> None:
        hb_period = 1.0 / self.config.heartbeat_rate_hz
        sp_period = 1.0 / self.config.setpoint_rate_hz
        now = time.monotonic()
        next_hb = now
        next_sp = now
        while not self._stop.is_set():
            now = time.monotonic()
            try:
                if now >= next_hb:
                    self._send_heartbeat()
                    next_hb = next_deadline(next_hb, hb_period, now)
                if now >= next_sp:
                    self._stream_tick(now)
                    next_sp = next_deadline(next_sp, sp_period, now)
            except Exception:  # noqa: BLE001 - the stream must survive a bad send
                _log.exception('mavlink streamer tick failed')
            self._stop.wait(max(min(next_hb, next_sp) - time.monotonic(), 0.0))

    # ---- internals: receiving ----------------------------------------------------------

    def _reader_loop(self) -> None:
        sock = self._sock
        while not self._stop.is_set():
            try:
                ready = select.select([sock], [], [], 0.05)[0]
            except (OSError, ValueError):
                break
            if not ready:
                continue
            for _ in range(1000):
                try:
                    data, addr = sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError as exc:
                    # Linux reports an ICMP port-unreachable of an earlier send here.
                    _log.debug('mavlink recvfrom: %s', exc)
                    break
                try:
                    self._handle_datagram(data, addr)
                except Exception:  # noqa: BLE001 - nothing may kill the reader
                    with self._stats_lock:
                        self._stats.rx_handler_errors += 1
                    _log.exception('mavlink datagram handling failed')

    def _handle_datagram(self, data: bytes, addr: Tuple[str, int]) -> None:
        res = self._codec.decode_datagram(data)
        cfg = self.config
        with self._stats_lock:
            st = self._stats
            st.rx_datagrams += 1
            st.rx_bytes += len(data)
            res.add_to(st)
        for msg in res.messages:
            if (msg.get_srcSystem() != cfg.target_system
                    or (cfg.target_component and msg.get_srcComponent() != cfg.target_component)):
                with self._stats_lock:
                    self._stats.rx_foreign += 1
                continue
            if not self._accept_from(addr):
                with self._stats_lock:
                    self._stats.rx_wrong_endpoint += 1
                continue
            with self._stats_lock:
                self._stats.rx_accepted += 1
            self._dispatch(msg)

    def _accept_from(self, addr: Tuple[str, int]) -> bool:
        """Peer lock: learn the vehicle's address once, then accept only that address."""
        now = self._clock()
        peer = self._peer
        if peer is None:
            self._peer = addr
            self._peer_heard = now
            _log.info('mavlink: vehicle address %s:%d learnt and locked', addr[0], addr[1])
            return True
        if addr == peer:
            self._peer_heard = now
            return True
        heard = self._peer_heard
        silent = math.inf if heard is None else now - heard
        if self._peer_pinned or silent < self.config.heartbeat_timeout_s:
            return False
        _log.warning('mavlink: vehicle address %s:%d silent for %.1f s (> heartbeat_timeout_s '
                     '%.1f s); re-learnt as %s:%d', peer[0], peer[1], silent,
                     self.config.heartbeat_timeout_s, addr[0], addr[1])
        self._peer = addr
        self._peer_heard = now
        with self._stats_lock:
            self._stats.peer_relearned += 1
        return True

    def _dispatch(self, msg: Any) -> None:
        mtype = msg.get_type()
        now = self._clock()
        if mtype == 'ATTITUDE':
            self._on_attitude_msg(msg, now)
        elif mtype == 'HEARTBEAT':
            self._on_heartbeat(msg, now)
        elif mtype == 'COMMAND_ACK':
            self._on_ack(msg, now)
        elif mtype == 'SYS_STATUS':
            # UINT16_MAX is MAVLink's "unknown"; autopilots without a voltage sensor send 0.
            volt = (None if msg.voltage_battery in (0, _UINT16_MAX)
                    else msg.voltage_battery * 1e-3)
            curr = None if msg.current_battery < 0 else msg.current_battery * 1e-2
            rem = None if msg.battery_remaining < 0 else int(msg.battery_remaining)
            self._battery = BatteryStatus(volt, curr, rem, now)
            with self._stats_lock:
                self._stats.sys_status_received += 1
        elif mtype == 'STATUSTEXT':
            text = msg.text
            if isinstance(text, (bytes, bytearray)):
                text = text.decode('utf-8', 'replace')
            self._statustexts = (self._statustexts + [(now, str(text))])[-8:]
            with self._stats_lock:
                self._stats.statustext_received += 1
            _log.info('vehicle: %s', text)

    def _hb_state(self, hb: Tuple[int, int, int, int]) -> Tuple[bool, int]:
        return (bool(hb[0] & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
                _mode_key(self.config.profile, hb[1]))

    def _on_heartbeat(self, msg: Any, now: float) -> None:
        hb = (int(msg.base_mode), int(msg.custom_mode), int(msg.system_status),
              int(msg.autopilot))
        # Freshness follows every accepted HEARTBEAT; the state it reports may not (yet).
        self._hb_time = now
        with self._stats_lock:
            self._stats.heartbeats_received += 1
        if not self._hb_adopted:
            self._hb = hb
            self._hb_adopted = True
            return
        new = self._hb_state(hb)
        cur = self._hb_state(self._hb)
        if new == cur:
            self._drop_candidate()
            self._hb = hb
            return
        if self._is_expected(new, cur, now):
            self._drop_candidate(count=False)
            self._adopt(hb, 'as commanded')
            return
        cand = self._hb_candidate
        if cand is not None and self._hb_state(cand) == new:
            self._hb_candidate_n += 1
        else:
            self._drop_candidate()
            self._hb_candidate = hb
            self._hb_candidate_n = 1
        if self._hb_candidate_n >= self._confirm_n:
            n = self._hb_candidate_n
            self._drop_candidate(count=False)
            self._adopt(hb, f'confirmed by {n} HEARTBEAT(s)')

    def _drop_candidate(self, count: bool = True) -> None:
        if self._hb_candidate is not None and count:
            with self._stats_lock:
                self._stats.heartbeat_unconfirmed += 1
            _log.warning('mavlink: HEARTBEAT state change (armed/mode) contradicted after %d '
                         'of %d HEARTBEAT(s); ignored', self._hb_candidate_n, self._confirm_n)
        self._hb_candidate = None
        self._hb_candidate_n = 0

    def _adopt(self, hb: Tuple[int, int, int, int], why: str) -> None:
        old = self._hb
        self._hb = hb
        profile = self.config.profile
        armed = bool(hb[0] & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        was = bool(old[0] & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        _log.info('vehicle: %s %s -> %s %s (%s)', 'armed' if was else 'disarmed',
                  mode_name(profile, old[1]), 'armed' if armed else 'disarmed',
                  mode_name(profile, hb[1]), why)

    def _is_expected(self, new: Tuple[bool, int], cur: Tuple[bool, int], now: float) -> bool:
        """Every changed part of ``new`` is what an acknowledged command of ours asked for."""
        with self._expect_lock:
            ea, em = self._expect_armed, self._expect_mode
            if new[0] != cur[0] and not (ea is not None and now <= ea[1] and ea[0] == new[0]):
                return False
            if new[1] != cur[1] and not (em is not None and now <= em[1] and em[0] == new[1]):
                return False
            if new[0] != cur[0]:
                self._expect_armed = None
            if new[1] != cur[1]:
                self._expect_mode = None
            return True

    def _expect_from_ack(self, slot: _Pending, now: float) -> None:
        """Record the state an accepted command leads to (reader thread, under _cmd_cond)."""
        cmd, p = slot.command, slot.params
        profile = self.config.profile
        until = now + self.config.heartbeat_timeout_s
        with self._expect_lock:
            if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM and p:
                self._expect_armed = (p[0] == 1.0, until)
            elif cmd == mavlink2.MAV_CMD_DO_SET_MODE and len(p) >= 3 and profile != 'generic':
                if not all(math.isfinite(v) for v in p[:3]):
                    return
                if profile == 'px4':
                    custom = (int(p[1]) & 0xFF) << 16 | (int(p[2]) & 0xFF) << 24
                else:
                    custom = int(p[1])
                self._expect_mode = (_mode_key(profile, custom), until)
            elif cmd == mavlink2.MAV_CMD_NAV_LAND and profile != 'generic':
                custom = ((PX4_MAIN_MODE_AUTO << 16 | PX4_AUTO_SUB_MODE_LAND << 24)
                          if profile == 'px4' else COPTER_MODE_LAND)
                self._expect_mode = (_mode_key(profile, custom), until)

    def _on_attitude_msg(self, msg: Any, now: float) -> None:
        values = (msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        if not all(math.isfinite(v) for v in values):
            with self._stats_lock:
                self._stats.rx_invalid += 1
            return
        roll, pitch, yaw = ned_rpy_to_enu_rpy(msg.roll, msg.pitch, msg.yaw)
        p, q, r = frd_rates_to_flu(msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        sample = AttitudeSample(roll, pitch, yaw, p, q, r, int(msg.time_boot_ms), now)
        self._attitude = sample
        with self._stats_lock:
            self._stats.attitude_received += 1
        cb = self.on_attitude
        if cb is not None:
            try:
                cb(sample)
            except Exception:  # noqa: BLE001 - a user callback must not kill the reader
                with self._stats_lock:
                    self._stats.callback_errors += 1
                _log.exception('on_attitude callback raised')

    def _on_ack(self, msg: Any, now: float) -> None:
        cfg = self.config
        with self._stats_lock:
            self._stats.acks_received += 1
        tsys = getattr(msg, 'target_system', 0)
        tcomp = getattr(msg, 'target_component', 0)
        if (tsys and tsys != cfg.source_system) or (tcomp and tcomp != cfg.source_component):
            with self._stats_lock:
                self._stats.rx_not_for_us += 1
            return
        with self._cmd_cond:
            slot = self._pending.get(int(msg.command))
            if slot is None or slot.final is not None:
                with self._stats_lock:
                    self._stats.acks_unmatched += 1
                return
            if msg.result == mavlink2.MAV_RESULT_IN_PROGRESS:
                slot.progress_events += 1
            else:
                result = _ACK_NAMES.get(int(msg.result), f'result_{int(msg.result)}')
                name = _command_name(slot.command)
                detail = f'{name}: {result}'
                if msg.result != mavlink2.MAV_RESULT_ACCEPTED:
                    texts = [t for ts, t in self._statustexts if ts >= slot.sent_at]
                    if msg.result_param2:
                        detail += f' (result_param2={msg.result_param2})'
                    if texts:
                        detail += ': ' + '; '.join(texts)
                slot.final = CommandResult(msg.result == mavlink2.MAV_RESULT_ACCEPTED,
                                           result, detail)
                if msg.result == mavlink2.MAV_RESULT_ACCEPTED:
                    self._expect_from_ack(slot, now)
            self._cmd_cond.notify_all()
