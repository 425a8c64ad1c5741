"""Simulated vehicle end of the MAVLink 2 link, behaving like PX4 SITL's offboard link.

Plant-agnostic and thread-free: the simulator's loop calls :meth:`MavlinkVehicle.poll` to
take in every pending datagram and :meth:`MavlinkVehicle.tick` with the plant's attitude to
send HEARTBEAT (1 Hz), ATTITUDE and SYS_STATUS (at the intervals the ground station asked for)
and STATUSTEXT. Every command is answered by COMMAND_ACK. The plant reads :attr:`state` (the
latest setpoint, converted back to the thesis frames and to Newtons) and applies the
autopilot's offboard-loss failsafe from :meth:`setpoint_age`.

ATTITUDE and SYS_STATUS are off until requested with MAV_CMD_SET_MESSAGE_INTERVAL. A real
PX4 streams ATTITUDE on its onboard link at its own default rate; starting silent makes a
ground station that forgets to ask fail visibly in simulation instead of only on hardware.
"""

from collections import deque
from dataclasses import dataclass, replace
import logging
import math
import socket
from typing import Any, Callable, Deque, Dict, Optional, Tuple

from pymavlink.dialects.v20 import common as mavlink2

from ..core.errors import ParameterError
from ..core.thrust_map import ThrustMap
from ..params.config import schema_defaults
from ..links.attitude_frames import (AttitudeError, enu_rpy_to_ned_rpy, flu_rates_to_frd,
                                     ned_quaternion_to_enu_rpy)
from ..links.deadlines import next_deadline
from ..links.rx_timestamps import enable_rx_timestamps, recv_stamped
from ..links.udp_pending import pending
from ..links.link_config import MavlinkLinkConfig, parse_host_port
from ..links.mavlink_messages import RxCounters
from ..links.mavlink_profiles import (COPTER_MODES, COPTER_MODE_LAND, FORCE_DISARM_MAGIC,
                                      PX4_AUTO_SUB_MODE_LAND, PX4_MAIN_MODES, PX4_MAIN_MODE_AUTO,
                                      PX4_MAIN_MODE_OFFBOARD, command_to_thrust, land_mode,
                                      mode_name, offboard_mode)

__all__ = ['MavlinkVehicleConfig', 'AttitudeState', 'VehicleSetpoint', 'VehicleLinkState',
           'VehicleStats', 'MavlinkVehicle']

_log = logging.getLogger(__name__)

SendHook = Callable[[bytes, Tuple[str, int]], Any]

_STREAMABLE = (mavlink2.MAVLINK_MSG_ID_ATTITUDE, mavlink2.MAVLINK_MSG_ID_SYS_STATUS)
_UNSUPPORTED_MASK = (mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
                     | mavlink2.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
_PX4_INITIAL_MAIN_MODE = 1  # MANUAL
_COPTER_INITIAL_MODE = 0  # STABILIZE


@dataclass(frozen=True)
@schema_defaults('sim.mavlink.')
class MavlinkVehicleConfig(MavlinkLinkConfig):
    """Configuration of :class:`MavlinkVehicle` (ROS parameters ``sim.mavlink.<field>``).

    Attributes:
        bind: Local 'HOST:PORT' (PX4 SITL's offboard link: 14580; 0 picks a free port).
        remote: Where to send until a ground station has talked to us (PX4: 14540).
        system_id, component_id: Own ids (autopilot: 1/1).
        peer_system, peer_component: Ground station ids accepted; 0 accepts any.
        profile: 'px4', 'ardupilot' or 'generic' (mode numbers, HEARTBEAT.autopilot, thrust).
        signing_key_file: 32-byte key file (raw or 64 hex digits); '' = signing off.
        signing_link_id: Link id of own signatures.
        heartbeat_rate_hz: HEARTBEAT rate [Hz].
        offboard_min_rate_hz: PX4 OFFBOARD needs setpoints faster than this [Hz] ...
        offboard_warmup_s: ... for at least this long [s].
        max_stream_rate_hz: Requested message rates are clamped to this [Hz].
        ardupilot_thrust_mode, climb_rate_hover_thrust_n, climb_rate_span_n: Same meaning as
            in :class:`~slungload_ros.links.mavlink_endpoint.MavlinkConfig`, used to turn the
            received thrust field back into Newtons.
    """

    _PREFIX = 'sim.mavlink.'

    bind: str
    remote: str
    system_id: int
    component_id: int
    peer_system: int
    peer_component: int
    profile: str
    signing_key_file: str
    signing_link_id: int
    heartbeat_rate_hz: float
    offboard_min_rate_hz: float
    offboard_warmup_s: float
    max_stream_rate_hz: float
    ardupilot_thrust_mode: str
    climb_rate_hover_thrust_n: float
    climb_rate_span_n: float

    def __post_init__(self):
        pre = self._PREFIX
        parse_host_port(self.bind, pre + 'bind', min_port=0)
        parse_host_port(self.remote, pre + 'remote', min_port=0)
        self.check_link((('system_id', 1), ('component_id', 1), ('peer_system', 0),
                         ('peer_component', 0)),
                        ('heartbeat_rate_hz', 'offboard_min_rate_hz', 'max_stream_rate_hz'),
                        ('offboard_warmup_s',))


@dataclass(frozen=True)
class AttitudeState:
    """The plant's attitude in the thesis frames, as the autopilot would report it.

    Attributes:
        roll, pitch, yaw: phi, theta, psi [rad], ENU/FLU (Eq. 2-1).
        roll_rate, pitch_rate, yaw_rate: Body rates about FLU x, y, z [rad/s].
    """

    roll: float
    pitch: float
    yaw: float
    roll_rate: float = 0.0
    pitch_rate: float = 0.0
    yaw_rate: float = 0.0


@dataclass(frozen=True)
class VehicleSetpoint:
    """A received SET_ATTITUDE_TARGET, in the thesis frames.

    Attributes:
        roll, pitch, yaw: phi, theta, psi [rad], ENU/FLU.
        thrust_normalised: The thrust field as received (0..1).
        thrust_n: Thrust [N] from the profile's thrust semantics and the ThrustMap.
        type_mask: As received (body rates are ignored by this vehicle in any case).
        recv_time: ``now_s`` of the poll that received it [s].
        time_boot_ms: The sender's time stamp [ms].
    """

    roll: float
    pitch: float
    yaw: float
    thrust_normalised: float
    thrust_n: float
    type_mask: int
    recv_time: float
    time_boot_ms: int


@dataclass(frozen=True)
class VehicleLinkState:
    """What the autopilot side holds, for the plant.

    Attributes:
        armed: Motors armed.
        killed: Force-disarmed by a kill and not re-armed since.
        mode: Readable mode (e.g. 'OFFBOARD', 'GUIDED_NOGPS').
        custom_mode: HEARTBEAT.custom_mode (PX4: main mode << 16; ArduPilot: mode number).
        offboard: The vehicle follows SET_ATTITUDE_TARGET now (px4 OFFBOARD, ardupilot
            GUIDED_NOGPS, generic: always).
        landing: The vehicle is in its land mode (px4 AUTO.LAND, ardupilot LAND; generic:
            never), whoever put it there.
        setpoint: Latest setpoint, or None.
        setpoint_rate_hz: Setpoints received over the last second [Hz].
        peer: Address the vehicle sends to.
        intervals_s: Stream intervals by message id [s].
    """

    armed: bool
    killed: bool
    mode: str
    custom_mode: int
    offboard: bool
    setpoint: Optional[VehicleSetpoint]
    setpoint_rate_hz: float
    peer: Tuple[str, int]
    intervals_s: Dict[int, float]
    landing: bool = False


@dataclass
class VehicleStats(RxCounters):
    """Counters of the simulated vehicle (rx_* as in :class:`RxCounters`).

    Attributes:
        setpoints_received, commands_received, heartbeats_received: Accepted by type.
        tx_messages, tx_heartbeats, tx_attitude, tx_sys_status, tx_acks, tx_statustext: Sent.
        tx_errors: Socket send failures.
    """

    setpoints_received: int = 0
    commands_received: int = 0
    heartbeats_received: int = 0
    tx_messages: int = 0
    tx_heartbeats: int = 0
    tx_attitude: int = 0
    tx_sys_status: int = 0
    tx_acks: int = 0
    tx_statustext: int = 0
    tx_errors: int = 0


class MavlinkVehicle:
    """The vehicle side of the MAVLink link for the simulator (no threads).

    Args:
        config: Link configuration.
        thrust_map: Normalised thrust -> Newtons (``ThrustMap.from_normalised``).
        send_hook: Replaces the socket send, e.g. ``FaultyTransport(vehicle.sendto_raw).send``;
            called as ``send_hook(data, addr)``.
        receive_hook: If set, :meth:`poll` passes each received datagram to
            ``receive_hook(data, addr)`` instead of handling it, so that faults can be applied
            on the way in; the hook's target then calls :meth:`handle_datagram`.

    Attributes:
        landed: Set by the world; a normal disarm is denied while False (PX4 refuses to disarm
            in the air; the kill still works).
        arming_blocked_reason: Set by the world to make arming fail with that reason ('' = ok).
        battery_voltage_v, battery_remaining_pct: Reported in SYS_STATUS (nan / -1 = unknown).
        arrival_wall: While :meth:`poll` hands a datagram on, the wall-clock time it reached
            the socket [s] (the kernel's receive timestamp, ``SO_TIMESTAMPNS``, where the
            platform has it; else the time the poll read it); None otherwise.

    Raises:
        ParameterError: If the socket cannot be bound or the signing key is unusable.
    """

    def __init__(self, config: MavlinkVehicleConfig, thrust_map: ThrustMap,
                 send_hook: Optional[SendHook] = None,
                 receive_hook: Optional[SendHook] = None):
        self.config = config
        self.thrust_map = thrust_map
        self._send_hook = send_hook
        self.receive_hook = receive_hook
        self._codec = config.make_codec(config.system_id, config.component_id)
        self._mav = self._codec.mav
        host, port = parse_host_port(config.bind, 'sim.mavlink.bind', min_port=0)
        rhost, rport = parse_host_port(config.remote, 'sim.mavlink.remote', min_port=0)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
            self._peer = (socket.gethostbyname(rhost), rport)
        except OSError as exc:
            self._sock.close()
            raise ParameterError(f'sim.mavlink.bind: cannot bind {config.bind!r}: {exc}') from None
        self._sock.setblocking(False)
        # The kernel stamps each datagram on arrival: latency tracing then measures when a
        # setpoint reached the vehicle, not when the 1 kHz loop next polled (0-1 ms later).
        self._stamped = enable_rx_timestamps(self._sock)
        self.arrival_wall: Optional[float] = None
        self._closed = False
        self._stats = VehicleStats()
        self.landed = True
        self.arming_blocked_reason = ''
        self.battery_voltage_v = math.nan
        self.battery_remaining_pct = -1
        self._armed = False
        self._killed = False
        if config.profile == 'px4':
            self._custom_mode = _PX4_INITIAL_MAIN_MODE << 16
        elif config.profile == 'ardupilot':
            self._custom_mode = _COPTER_INITIAL_MODE
        else:
            self._custom_mode = 0
        self._setpoint: Optional[VehicleSetpoint] = None
        self._sp_times: Deque[float] = deque()
        self._stream_start: Optional[float] = None
        self._intervals: Dict[int, float] = {}
        self._next_due: Dict[int, float] = {}
        self._boot: Optional[float] = None
        self._now = 0.0
        self._next_hb: Optional[float] = None

    # ---- lifecycle and wiring ----------------------------------------------------------

    @property
    def address(self) -> Tuple[str, int]:
        """(host, port) the vehicle's socket is bound to."""
        return self._sock.getsockname()

    def set_send_hook(self, hook: Optional[SendHook]) -> None:
        """Route every outgoing datagram through ``hook(data, addr)`` (None: the socket)."""
        self._send_hook = hook

    def sendto_raw(self, data: bytes, addr: Tuple[str, int]) -> None:
        """Send on the socket, bypassing the hook (the target a FaultyTransport wraps)."""
        self._sock.sendto(data, addr)

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if not self._closed:
            self._closed = True
            self._sock.close()

    def __enter__(self) -> 'MavlinkVehicle':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- what the plant reads ----------------------------------------------------------

    @property
    def state(self) -> VehicleLinkState:
        """Snapshot of the autopilot-side state."""
        return VehicleLinkState(
            armed=self._armed, killed=self._killed,
            mode=mode_name(self.config.profile, self._custom_mode),
            custom_mode=self._custom_mode, offboard=self._offboard_active(),
            setpoint=self._setpoint, setpoint_rate_hz=self._setpoint_rate(self._now),
            peer=self._peer, intervals_s=dict(self._intervals),
            landing=land_mode(self.config.profile, self._custom_mode))

    def setpoint_age(self, now_s: float) -> float:
        """Time since the latest setpoint arrived [s]; inf if none ever did."""
        if self._setpoint is None:
            return math.inf
        return max(now_s - self._setpoint.recv_time, 0.0)

    def stats(self) -> VehicleStats:
        """A copy of the counters."""
        return replace(self._stats)

    # ---- autopilot-initiated changes (the world's failsafe) ----------------------------

    def enter_land_mode(self) -> bool:
        """Switch to the profile's land mode on the autopilot's own initiative.

        Returns:
            False for the generic profile, which has no land mode (nothing changes).
        """
        custom = self._land_custom_mode()
        if custom is None:
            return False
        self._custom_mode = custom
        return True

    def autopilot_disarm(self) -> None:
        """Disarm on the autopilot's own initiative (e.g. after a landing); not a kill."""
        self._armed = False

    def _land_custom_mode(self) -> Optional[int]:
        profile = self.config.profile
        if profile == 'px4':
            return (PX4_MAIN_MODE_AUTO << 16) | (PX4_AUTO_SUB_MODE_LAND << 24)
        if profile == 'ardupilot':
            return COPTER_MODE_LAND
        return None

    # ---- the simulator's calls ---------------------------------------------------------

    def poll(self, now_s: float) -> int:
        """Take in every datagram waiting on the socket (non-blocking).

        Args:
            now_s: Simulator time [s]; stamps received setpoints.

        Returns:
            Datagrams read.
        """
        self._advance(now_s)
        n = 0
        for data, addr, arrival in pending(
                lambda: recv_stamped(self._sock, 65535, self._stamped), 100000,
                'vehicle recvfrom'):
            n += 1
            self.arrival_wall = arrival
            try:
                if self.receive_hook is not None:
                    self.receive_hook(data, addr)
                else:
                    self.handle_datagram(data, addr, now_s)
            finally:
                self.arrival_wall = None
        return n

    def handle_datagram(self, data: bytes, addr: Tuple[str, int],
                        now_s: Optional[float] = None) -> None:
        """Process one datagram (from :meth:`poll` or a receive hook); never raises on bad data.

        Args:
            data: The datagram.
            addr: Its source address.
            now_s: Receive time [s]; default: the time of the latest poll/tick.
        """
        if now_s is not None:
            self._advance(now_s)
        st = self._stats
        st.rx_datagrams += 1
        st.rx_bytes += len(data)
        try:
            res = self._codec.decode_datagram(data)
            res.add_to(st)
            cfg = self.config
            for msg in res.messages:
                if ((cfg.peer_system and msg.get_srcSystem() != cfg.peer_system)
                        or (cfg.peer_component and msg.get_srcComponent() != cfg.peer_component)):
                    st.rx_foreign += 1
                    continue
                st.rx_accepted += 1
                self._peer = addr
                self._dispatch(msg)
        except Exception:  # noqa: BLE001 - the simulator loop must survive any datagram
            st.rx_handler_errors += 1
            _log.exception('vehicle datagram handling failed')

    def tick(self, now_s: float, attitude: AttitudeState) -> None:
        """Send what is due at ``now_s``: HEARTBEAT, ATTITUDE, SYS_STATUS.

        Args:
            now_s: Simulator time [s].
            attitude: The plant's attitude (thesis frames).
        """
        self._advance(now_s)
        hb_period = 1.0 / self.config.heartbeat_rate_hz
        if self._next_hb is None or now_s >= self._next_hb:
            self._send_heartbeat()
            self._next_hb = next_deadline(self._next_hb, hb_period, now_s)
        for msg_id, interval in self._intervals.items():
            due = self._next_due.get(msg_id)
            if due is not None and now_s < due:
                continue
            if msg_id == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
                self._send_attitude(attitude)
            else:
                self._send_sys_status()
            self._next_due[msg_id] = next_deadline(due, interval, now_s)

    # ---- sending -----------------------------------------------------------------------

    def _advance(self, now_s: float) -> None:
        if self._boot is None:
            self._boot = now_s
        self._now = now_s

    def _time_boot_ms(self) -> int:
        return int(max(self._now - (self._boot or 0.0), 0.0) * 1000.0) & 0xFFFFFFFF

    def _send(self, msg: Any) -> bool:
        data = self._codec.encode(msg)
        try:
            if self._send_hook is not None:
                self._send_hook(data, self._peer)
            else:
                self._sock.sendto(data, self._peer)
        except OSError as exc:
            self._stats.tx_errors += 1
            _log.debug('vehicle send to %s failed: %s', self._peer, exc)
            return False
        self._stats.tx_messages += 1
        return True

    def _send_heartbeat(self) -> None:
        profile = self.config.profile
        autopilot = {'px4': mavlink2.MAV_AUTOPILOT_PX4,
                     'ardupilot': mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA}.get(
                         profile, mavlink2.MAV_AUTOPILOT_GENERIC)
        base_mode = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self._armed:
            base_mode |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        status = mavlink2.MAV_STATE_ACTIVE if self._armed else mavlink2.MAV_STATE_STANDBY
        msg = self._mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, autopilot, base_mode,
                                         self._custom_mode, status)
        if self._send(msg):
            self._stats.tx_heartbeats += 1

    def _send_attitude(self, a: AttitudeState) -> None:
        roll, pitch, yaw = enu_rpy_to_ned_rpy(a.roll, a.pitch, a.yaw)
        p, q, r = flu_rates_to_frd(a.roll_rate, a.pitch_rate, a.yaw_rate)
        msg = self._mav.attitude_encode(self._time_boot_ms(), roll, pitch, yaw, p, q, r)
        if self._send(msg):
            self._stats.tx_attitude += 1

    def _send_sys_status(self) -> None:
        volt = self.battery_voltage_v
        mv = 65535 if not math.isfinite(volt) else int(min(max(volt, 0.0) * 1000.0, 65534))
        msg = self._mav.sys_status_encode(0, 0, 0, 0, mv, -1, int(self.battery_remaining_pct),
                                          0, 0, 0, 0, 0, 0)
        if self._send(msg):
            self._stats.tx_sys_status += 1

    def _send_ack(self, command: int, result: int, requester: Any, reason: str = '') -> None:
        if reason:
            # PX4 and ArduPilot explain rejections in a STATUSTEXT; send it first so that the
            # ground station has it when the ACK completes the command.
            text = reason.encode('utf-8')[:50]
            if self._send(self._mav.statustext_encode(mavlink2.MAV_SEVERITY_WARNING, text)):
                self._stats.tx_statustext += 1
        msg = self._mav.command_ack_encode(command, result, 0, 0, requester.get_srcSystem(),
                                           requester.get_srcComponent())
        if self._send(msg):
            self._stats.tx_acks += 1

    # ---- receiving ---------------------------------------------------------------------

    def _for_us(self, msg: Any) -> bool:
        cfg = self.config
        ok = (msg.target_system in (0, cfg.system_id)
              and msg.target_component in (0, cfg.component_id))
        if not ok:
            self._stats.rx_not_for_us += 1
        return ok

    def _dispatch(self, msg: Any) -> None:
        mtype = msg.get_type()
        if mtype == 'SET_ATTITUDE_TARGET':
            if self._for_us(msg):
                self._on_setpoint(msg)
        elif mtype in ('COMMAND_LONG', 'COMMAND_INT'):
            if self._for_us(msg):
                self._stats.commands_received += 1
                self._on_command(msg)
        elif mtype == 'HEARTBEAT':
            self._stats.heartbeats_received += 1

    def _on_setpoint(self, msg: Any) -> None:
        now = self._now
        thrust = float(msg.thrust)
        if (int(msg.type_mask) & _UNSUPPORTED_MASK or not math.isfinite(thrust)
                or not 0.0 <= thrust <= 1.0):
            self._stats.rx_invalid += 1
            return
        try:
            roll, pitch, yaw = ned_quaternion_to_enu_rpy(tuple(msg.q))
        except AttitudeError:
            self._stats.rx_invalid += 1
            return
        cfg = self.config
        thrust_n = command_to_thrust(thrust, self.thrust_map, cfg.uses_climb_rate,
                                     cfg.climb_rate_hover_thrust_n, cfg.climb_rate_span_n)
        self._setpoint = VehicleSetpoint(roll, pitch, yaw, thrust, thrust_n, int(msg.type_mask),
                                         now, int(msg.time_boot_ms))
        self._stats.setpoints_received += 1
        gap = 1.0 / cfg.offboard_min_rate_hz
        if not self._sp_times or now - self._sp_times[-1] > gap:
            self._stream_start = now
        self._sp_times.append(now)
        while self._sp_times and self._sp_times[0] < now - 1.0:
            self._sp_times.popleft()

    def _setpoint_rate(self, now: float) -> float:
        # Setpoints within the last second; older ones are dropped at each reception.
        return float(sum(1 for t in self._sp_times if t >= now - 1.0))

    def _stream_ready(self) -> Tuple[bool, str]:
        cfg = self.config
        now = self._now
        if self._stream_start is None or self.setpoint_age(now) > 1.0 / cfg.offboard_min_rate_hz:
            return False, 'offboard rejected: no setpoint stream'
        running = now - self._stream_start
        if running < cfg.offboard_warmup_s:
            return False, f'offboard rejected: stream only {running:.2f} s old'
        if self._setpoint_rate(now) <= cfg.offboard_min_rate_hz:
            return False, 'offboard rejected: setpoint rate too low'
        return True, ''

    def _offboard_active(self) -> bool:
        return offboard_mode(self.config.profile, self._custom_mode)

    def _on_command(self, msg: Any) -> None:
        command = int(msg.command)
        params = (msg.param1, msg.param2, msg.param3, msg.param4)
        if command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            result, reason = self._cmd_interval(params)
        elif command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            result, reason = self._cmd_arm(params)
        elif command == mavlink2.MAV_CMD_DO_SET_MODE:
            result, reason = self._cmd_mode(params)
        elif command == mavlink2.MAV_CMD_NAV_LAND:
            result, reason = self._cmd_land()
        else:
            result, reason = mavlink2.MAV_RESULT_UNSUPPORTED, ''
        self._send_ack(command, result, msg, reason)

    def _cmd_interval(self, params) -> Tuple[int, str]:
        msg_id, interval_us = params[0], params[1]
        if not (math.isfinite(msg_id) and math.isfinite(interval_us)):
            return mavlink2.MAV_RESULT_DENIED, 'interval: bad parameters'
        msg_id = int(msg_id)
        if msg_id not in _STREAMABLE:
            return mavlink2.MAV_RESULT_DENIED, f'interval: cannot stream message {msg_id}'
        if interval_us < 0.0 or interval_us == 0.0:
            # -1 stops the stream; 0 restores the default, which is off in this simulator.
            self._intervals.pop(msg_id, None)
            self._next_due.pop(msg_id, None)
            return mavlink2.MAV_RESULT_ACCEPTED, ''
        self._intervals[msg_id] = max(interval_us * 1e-6, 1.0 / self.config.max_stream_rate_hz)
        self._next_due.pop(msg_id, None)
        return mavlink2.MAV_RESULT_ACCEPTED, ''

    def _cmd_arm(self, params) -> Tuple[int, str]:
        arm, magic = params[0], params[1]
        if arm == 1.0:
            if self.arming_blocked_reason:
                return mavlink2.MAV_RESULT_DENIED, f'arming denied: {self.arming_blocked_reason}'
            if self.config.profile == 'px4' and self._offboard_active():
                ready, why = self._stream_ready()
                if not ready:
                    return mavlink2.MAV_RESULT_DENIED, 'arming denied: ' + why
            self._armed = True
            self._killed = False
            return mavlink2.MAV_RESULT_ACCEPTED, ''
        if arm == 0.0:
            if magic == float(FORCE_DISARM_MAGIC):
                self._armed = False
                self._killed = True
                return mavlink2.MAV_RESULT_ACCEPTED, ''
            if self._armed and not self.landed:
                return mavlink2.MAV_RESULT_DENIED, 'disarm denied: not landed'
            self._armed = False
            return mavlink2.MAV_RESULT_ACCEPTED, ''
        return mavlink2.MAV_RESULT_DENIED, f'arm/disarm: bad param1 {arm}'

    def _cmd_land(self) -> Tuple[int, str]:
        if self._land_custom_mode() is None:
            return mavlink2.MAV_RESULT_UNSUPPORTED, ''
        if not self._armed:
            return mavlink2.MAV_RESULT_DENIED, 'land denied: not armed'
        self.enter_land_mode()
        return mavlink2.MAV_RESULT_ACCEPTED, ''

    def _cmd_mode(self, params) -> Tuple[int, str]:
        profile = self.config.profile
        if profile == 'generic':
            return mavlink2.MAV_RESULT_UNSUPPORTED, ''
        base, custom = params[0], params[1]
        if (not math.isfinite(base) or not math.isfinite(custom)
                or not int(base) & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return mavlink2.MAV_RESULT_DENIED, 'set mode: custom mode flag not set'
        custom_i = int(custom)
        if profile == 'px4':
            sub = int(params[2]) if math.isfinite(params[2]) else 0
            if custom_i not in PX4_MAIN_MODES:
                return mavlink2.MAV_RESULT_DENIED, f'set mode: unknown main mode {custom_i}'
            if custom_i == PX4_MAIN_MODE_OFFBOARD:
                ready, why = self._stream_ready()
                if not ready:
                    return mavlink2.MAV_RESULT_DENIED, why
            self._custom_mode = (custom_i << 16) | ((sub & 0xFF) << 24)
            return mavlink2.MAV_RESULT_ACCEPTED, ''
        if custom_i not in COPTER_MODES:
            return mavlink2.MAV_RESULT_DENIED, f'set mode: unknown copter mode {custom_i}'
        self._custom_mode = custom_i
        return mavlink2.MAV_RESULT_ACCEPTED, ''
