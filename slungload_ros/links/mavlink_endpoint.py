"""MAVLink 2 link of the ground station to the drone (onboard-controller role), ROS-free.

The endpoint streams SET_ATTITUDE_TARGET (attitude quaternion + normalised collective thrust)
and a HEARTBEAT, receives HEARTBEAT, ATTITUDE, SYS_STATUS, COMMAND_ACK and STATUSTEXT from the
vehicle, and runs MAVLink commands (arm, disarm, kill, mode, message interval) synchronously
with COMMAND_ACK confirmation. Frames, ports, profiles and signing are described in
``msg_docs/mavlink.md``.

The endpoint is assembled from one module per concept: links/mavlink_profiles.py (modes and
thrust semantics per autopilot), mavlink_messages.py (what is carried), mavlink_codec.py
(frames and signing), mavlink_stream.py (the setpoint and heartbeat stream),
mavlink_commands.py (commands with COMMAND_ACK) and mavlink_heartbeat.py (which vehicle
state is believed). This module holds the configuration, the socket, the threads and the
receive path.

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

from dataclasses import dataclass, replace
import logging
import math
import select
import socket
import threading
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

from pymavlink.dialects.v20 import common as mavlink2

from ..core.errors import ParameterError, SlungLoadError
from ..core.thrust_map import ThrustMap
from ..params.config import schema_defaults
from .attitude_frames import frd_rates_to_flu, ned_rpy_to_enu_rpy
from .mavlink_profiles import land_mode, mode_name, offboard_mode
from .link_config import MavlinkLinkConfig, config_from_params, parse_host_port
from .mavlink_messages import (AttitudeSample, AttitudeSetpoint, BatteryStatus, CommandResult,
                               MavlinkStats, VehicleStatus)
from .mavlink_commands import MavlinkCommands, PendingCommand
from .mavlink_heartbeat import HeartbeatTracking
from .mavlink_stream import SetpointStream

__all__ = [
    'MavlinkConfig',
    'MavlinkEndpoint',
    'config_from_params',
    'parse_host_port',
    'parse_udp_url',
]

_log = logging.getLogger(__name__)


_UINT16_MAX = 65535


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


@dataclass(frozen=True)
@schema_defaults('mavlink.')
class MavlinkConfig(MavlinkLinkConfig):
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

    url: str
    source_system: int
    source_component: int
    target_system: int
    target_component: int
    profile: str
    attitude_rate_hz: float
    setpoint_rate_hz: float
    heartbeat_rate_hz: float
    command_timeout_s: float
    command_retries: int
    signing_key_file: str
    signing_link_id: int
    ardupilot_thrust_mode: str
    climb_rate_hover_thrust_n: float
    climb_rate_span_n: float
    offboard_warmup_s: float
    setpoint_timeout_s: float
    heartbeat_timeout_s: float
    vehicle_address: str
    heartbeat_confirm: int

    def __post_init__(self):
        pre = self._PREFIX
        parse_udp_url(self.url, pre + 'url')
        self.check_link((('source_system', 1), ('source_component', 0), ('target_system', 1),
                         ('target_component', 0)),
                        ('attitude_rate_hz', 'setpoint_rate_hz', 'heartbeat_rate_hz',
                         'command_timeout_s', 'heartbeat_timeout_s'),
                        ('offboard_warmup_s', 'setpoint_timeout_s'))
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


# --------------------------------------------------------------------------------------------
# Endpoint
# --------------------------------------------------------------------------------------------


class MavlinkEndpoint(SetpointStream, HeartbeatTracking, MavlinkCommands):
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
        self._codec = config.make_codec(config.source_system, config.source_component)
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
        self._confirm_n = 1 if self._codec.signing else config.heartbeat_confirm
        # What our own acknowledged commands changed: (value, deadline on the clock [s]).
        self._expect_lock = threading.Lock()
        self._expect_armed: Optional[Tuple[bool, float]] = None
        self._expect_mode: Optional[Tuple[int, float]] = None
        self._battery: Optional[BatteryStatus] = None
        self._attitude: Optional[AttitudeSample] = None
        self._statustexts: List[Tuple[float, str]] = []
        # Pending commands by MAV_CMD id.
        self._cmd_cond = threading.Condition()
        self._pending: Dict[int, PendingCommand] = {}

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
