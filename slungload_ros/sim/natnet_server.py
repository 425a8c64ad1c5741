"""A NatNet server that acts as OptiTrack Motive on loopback, for the simulated world and tests.

The server is plant-agnostic and single-threaded: the owner calls :meth:`NatNetServer.poll` to
serve the command port without blocking, asks :meth:`NatNetServer.frame_due` whether a frame is
due at the configured rate, and hands the current poses (ENU) to :meth:`NatNetServer.publish`.
The server adds seeded position noise, converts to the streamed up axis (Y-up by default, like
Motive) and sends one NAT_FRAMEOFDATA either to the multicast group or, in unicast, to every
address that sent NAT_CONNECT (as Motive does). Every send goes through an optional hook so the
world can drop, delay, duplicate or corrupt packets.

Sockets, as Motive's: command replies leave from the command socket (the command port), frames
from a separate data socket in unicast and multicast alike. The data socket binds
``data_source_port`` (0 = a port the OS picks, which is what a client cannot know up front and
has to learn; a fixed value such as Motive's Data Port lets a client pin it).

:class:`NatNetServerThread` runs a server in real time in a background thread.
"""

import logging
import socket
import threading
import time
from dataclasses import dataclass, fields
from typing import Callable, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.params import coerce_value
from slungload_ros.links.link_config import params_under
from slungload_ros.links.udp_pending import pending
from slungload_ros.params.config import schema_defaults
from slungload_ros.params.schema import default_of
from slungload_ros.links.natnet_protocol import (MODELDEF_MARKER_SETS,
                                                 MODELDEF_RIGID_BODIES, MessageId,
                                                 NatNetProtocolError, NatNetVersion, ServerInfo,
                                                 enu_to_yup_position, enu_to_yup_quaternion,
                                                 pack_echo_response, pack_response_code,
                                                 pack_response_text, pack_server_info,
                                                 pack_unrecognized_request, unpack_connect,
                                                 unpack_echo_request, unpack_packet,
                                                 unpack_request, unpack_request_modeldef)
from slungload_ros.links.natnet_frames import (MarkerSetSample, MocapFrame, RigidBodySample,
                                               pack_frame)
from slungload_ros.links.natnet_models import (MarkerSetDescription, ModelDefinitions,
                                               RigidBodyDescription, RigidBodyMarkerDescription,
                                               pack_model_definitions)

__all__ = ['ServerRigidBody', 'NatNetServerConfig', 'NatNetServerStats', 'NatNetServer',
           'NatNetServerThread', 'SendHook', 'BodyPoses']

_log = logging.getLogger(__name__)

# (pos_enu (3,), quat_xyzw_enu (4,), tracking_valid)
BodyPoses = Mapping[str, Tuple[Sequence[float], Sequence[float], bool]]
# hook(packet, address, channel) with channel 'command' or 'data'; call server.raw_send to send.
SendHook = Callable[[bytes, Tuple[str, int], str], None]

_MAX_PACKETS_PER_POLL = 1000


@dataclass(frozen=True)
class ServerRigidBody:
    """A rigid body the server describes and streams.

    Attributes:
        name: Asset name.
        id: Streaming id.
        markers: Marker offsets from the pivot in the body frame (FLU), in m.
        parent_id: Parent id (-1 for none).
    """

    name: str
    id: int
    markers: Tuple[Tuple[float, float, float], ...] = ()
    parent_id: int = -1


#: Marker offsets of the bodies the simulator streams by default (body FLU) [m].
_DEFAULT_MARKERS = {
    'quad': ((0.10, 0.0, 0.02), (-0.10, 0.0, 0.02), (0.0, 0.12, 0.02), (0.0, -0.08, 0.03)),
    'load': ((0.02, 0.0, 0.0), (-0.02, 0.0, 0.0), (0.0, 0.025, 0.01)),
}
#: The bodies of the schema defaults ``sim.natnet.body_names`` / ``body_ids``, with markers.
DEFAULT_BODIES = tuple(
    ServerRigidBody(n, i, _DEFAULT_MARKERS.get(n, ()))
    for n, i in zip(default_of('sim.natnet.body_names'), default_of('sim.natnet.body_ids')))


@dataclass(frozen=True)
@schema_defaults('sim.natnet.')
class NatNetServerConfig:
    """Configuration of :class:`NatNetServer`.

    Attributes:
        local_address: Interface the server binds and sends from.
        command_port: Command port (0 = ephemeral, for tests).
        data_port: Data port announced, and multicast destination port.
        data_source_port: Local port of the data socket frames are sent from (0 = ephemeral).
        multicast_group: Multicast group for frames.
        use_multicast: True: frames to the group; False: unicast to connected clients.
        multicast_ttl: IP TTL of multicast frames.
        natnet_version: Bitstream version announced and used ('3.0', '3.1', '4.0', '4.1').
        app_name: Application name in NAT_SERVERINFO.
        app_version: Application version in NAT_SERVERINFO.
        rate_hz: Frame rate, in Hz (0 < rate_hz <= 1000).
        up_axis: 'y' (Motive default) or 'z': the axes frames are streamed in.
        position_noise_std_m: Standard deviation of white position noise, in m (per axis).
        seed: Seed of the noise generator.
        clock_frequency_hz: Server tick clock frequency announced and used, in Hz.
        camera_latency_s: Mid-exposure to data received, reported in the frame ticks, in s.
        software_latency_s: Data received to transmit, reported in the frame ticks, in s.
        client_timeout_s: Drop unicast clients silent this long (Motive drops silent clients
            after a few seconds); 0 keeps them until NAT_DISCONNECT.
        stream_marker_sets: Also stream one marker set per body (marker positions in world).
        bodies: Rigid bodies described and streamed.
    """

    local_address: str
    command_port: int
    data_port: int
    data_source_port: int
    multicast_group: str
    use_multicast: bool
    multicast_ttl: int
    natnet_version: str
    app_name: str
    app_version: str
    rate_hz: float
    up_axis: str
    position_noise_std_m: float
    seed: int
    clock_frequency_hz: int
    camera_latency_s: float
    software_latency_s: float
    client_timeout_s: float
    stream_marker_sets: bool
    bodies: Tuple[ServerRigidBody, ...] = DEFAULT_BODIES

    def __post_init__(self):
        try:
            NatNetVersion.parse(self.natnet_version).check_supported()
            NatNetVersion.parse(self.app_version)
        except NatNetProtocolError as exc:
            raise ParameterError(f'natnet_version/app_version: {exc}') from None
        if not 0.0 < float(self.rate_hz) <= 1000.0:
            raise ParameterError(f'rate_hz: expected 0 < rate_hz <= 1000, got {self.rate_hz}')
        if self.up_axis not in ('y', 'z'):
            raise ParameterError(f"up_axis: expected 'y' or 'z', got {self.up_axis!r}")
        for name in ('position_noise_std_m', 'camera_latency_s', 'software_latency_s',
                     'client_timeout_s'):
            if not float(getattr(self, name)) >= 0.0:
                raise ParameterError(f'{name}: expected >= 0, got {getattr(self, name)}')
        for name in ('command_port', 'data_port', 'data_source_port'):
            if not 0 <= int(getattr(self, name)) <= 65535:
                raise ParameterError(f'{name}: expected 0..65535, got {getattr(self, name)}')
        if int(self.clock_frequency_hz) <= 0:
            raise ParameterError(
                f'clock_frequency_hz: expected > 0, got {self.clock_frequency_hz}')
        names = [b.name for b in self.bodies]
        ids = [b.id for b in self.bodies]
        if len(set(names)) != len(names) or len(set(ids)) != len(ids) or not names:
            raise ParameterError(f'bodies: names {names} and ids {ids} must be unique, not empty')

    @classmethod
    def from_params(cls, flat: Mapping, prefix: str = 'natnet.',
                    strict: bool = True) -> 'NatNetServerConfig':
        """Build from a flat parameter dict such as ``{'natnet.rate_hz': 100.0}``.

        Bodies come from ``<prefix>body_names`` and ``<prefix>body_ids`` (equal lengths); a
        body keeps the default markers of the body with the same name, if any.

        Raises:
            ParameterError: On unknown keys under ``prefix`` (if strict) or invalid values.
        """
        simple = {f.name for f in fields(cls) if f.name != 'bodies'}
        kwargs, names, ids = {}, None, None
        for key, name, value in params_under(flat, prefix, simple | {'body_names', 'body_ids'},
                                             'NatNet server parameter', strict):
            if name == 'body_names':
                names = [str(v) for v in value]
            elif name == 'body_ids':
                ids = [int(v) for v in value]
            else:
                kwargs[name] = coerce_value(key, value, type(getattr(cls, name)))
        if (names is None) != (ids is None) or (names is not None and len(names) != len(ids)):
            raise ParameterError(f'{prefix}body_names and {prefix}body_ids must be given together'
                                 ' with equal lengths')
        if names is not None:
            kwargs['bodies'] = tuple(ServerRigidBody(n, i, _DEFAULT_MARKERS.get(n, ()))
                                     for n, i in zip(names, ids))
        return cls(**kwargs)


@dataclass
class NatNetServerStats:
    """Counters of :class:`NatNetServer`.

    Attributes:
        frames_sent: Frames published.
        packets_sent: Datagrams handed to the socket (after the send hook).
        send_errors: Sends the OS refused.
        requests: Command datagrams received (including the malformed and unknown ones).
        malformed_requests: Command datagrams that could not be parsed (dropped, no answer).
        unknown_requests: Command datagrams the server does not serve (answered with
            NAT_UNRECOGNIZED_REQUEST).
        clients: Unicast clients currently registered.
    """

    frames_sent: int = 0
    packets_sent: int = 0
    send_errors: int = 0
    requests: int = 0
    malformed_requests: int = 0
    unknown_requests: int = 0
    clients: int = 0


def _quat_to_matrix(q) -> np.ndarray:
    x, y, z, w = q
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n > 0 else 0.0
    return np.array([
        [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)]])


class NatNetServer:
    """Motive stand-in on a UDP command port; see the module docstring.

    Args:
        config: Server configuration.
        send_hook: Optional ``hook(packet, address, channel)``; when set, every outgoing packet
            goes to the hook instead of the socket, and the hook calls :meth:`raw_send` for the
            packets it lets through (possibly later, changed or twice).

    Raises:
        OSError: If the command port cannot be bound.
    """

    def __init__(self, config: NatNetServerConfig = NatNetServerConfig(),
                 send_hook: Optional[SendHook] = None):
        self._config = config
        self.send_hook = send_hook
        self._version = NatNetVersion.parse(config.natnet_version)
        self._rng = np.random.default_rng(config.seed)
        self._period = 1.0 / float(config.rate_hz)
        self._next_due: Optional[float] = None
        self._frame_number = 0
        self._last_frame_packet: Optional[bytes] = None
        self._clients: Dict[Tuple[str, int], float] = {}
        self._stats = NatNetServerStats()
        self._closed = False
        self._command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._command.bind((config.local_address, int(config.command_port)))
            self._command.setblocking(False)
            if config.use_multicast and int(config.data_source_port):
                # Clients on this host bind the group's port too (SO_REUSEADDR); so may we.
                self._data.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._data.bind((config.local_address, int(config.data_source_port)))
            if config.use_multicast:
                self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF,
                                      socket.inet_aton(config.local_address))
                self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL,
                                      int(config.multicast_ttl))
                self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        except OSError:
            self._command.close()
            self._data.close()
            raise
        self._by_name = {b.name: b for b in config.bodies}
        _log.info('NatNet server on %s:%d, NatNet %s, %s, %.1f Hz', *self.command_address,
                  self._version, 'multicast' if config.use_multicast else 'unicast',
                  config.rate_hz)

    # -- properties ---------------------------------------------------------------------------

    @property
    def config(self) -> NatNetServerConfig:
        """The configuration."""
        return self._config

    @property
    def command_address(self) -> Tuple[str, int]:
        """The bound command address (host, port); the port is real even if 0 was asked."""
        return self._command.getsockname()[:2]

    @property
    def data_source_address(self) -> Tuple[str, int]:
        """(host, port) frames are sent from (the bound data socket)."""
        return self._data.getsockname()[:2]

    @property
    def natnet_version(self) -> NatNetVersion:
        """The bitstream version in use (a client may change it with 'Bitstream,M.m')."""
        return self._version

    @property
    def clients(self) -> Tuple[Tuple[str, int], ...]:
        """Registered unicast clients."""
        return tuple(self._clients)

    @property
    def next_due(self) -> Optional[float]:
        """Time the next frame is due (None before the first frame)."""
        return self._next_due

    @property
    def frame_number(self) -> int:
        """Number of the last frame published (0 before the first)."""
        return self._frame_number

    def stats(self) -> NatNetServerStats:
        """A copy of the counters."""
        self._stats.clients = len(self._clients)
        return NatNetServerStats(**vars(self._stats))

    def server_info(self) -> ServerInfo:
        """The NAT_SERVERINFO the server answers NAT_CONNECT with."""
        c = self._config
        return ServerInfo(c.app_name, NatNetVersion.parse(c.app_version), self._version,
                          int(c.clock_frequency_hz), int(c.data_port), bool(c.use_multicast),
                          c.multicast_group)

    def model_definitions(self, types_mask: Optional[int] = None) -> ModelDefinitions:
        """The descriptions of the configured bodies, in the streamed axes."""
        bodies, marker_sets = [], []
        for body in self._config.bodies:
            markers = tuple(
                RigidBodyMarkerDescription(self._to_stream_position(m), 0, f'{body.name}_{i + 1}')
                for i, m in enumerate(body.markers))
            bodies.append(RigidBodyDescription(body.name, body.id, body.parent_id,
                                               (0.0, 0.0, 0.0), markers))
            if self._config.stream_marker_sets:
                marker_sets.append(MarkerSetDescription(body.name, tuple(m.name for m in markers)))
        if types_mask is not None:
            if not types_mask & MODELDEF_MARKER_SETS:
                marker_sets = []
            if not types_mask & MODELDEF_RIGID_BODIES:
                bodies = []
        return ModelDefinitions(tuple(marker_sets), tuple(bodies))

    # -- sending ------------------------------------------------------------------------------

    def raw_send(self, packet: bytes, address: Tuple[str, int], channel: str = 'data') -> bool:
        """Send a packet now, bypassing the hook; returns False if the OS refused it."""
        if self._closed:
            return False
        sock = self._command if channel == 'command' else self._data
        try:
            sock.sendto(packet, address)
        except OSError as exc:
            self._stats.send_errors += 1
            _log.warning('NatNet server send to %s failed: %s', address, exc)
            return False
        self._stats.packets_sent += 1
        return True

    def _send(self, packet: bytes, address: Tuple[str, int], channel: str):
        if self.send_hook is not None:
            self.send_hook(packet, address, channel)
        else:
            self.raw_send(packet, address, channel)

    # -- command port -------------------------------------------------------------------------

    def poll(self, now: float) -> int:
        """Serve every pending command packet without blocking.

        Args:
            now: Current time of the owner's clock, in s (used for echo ticks and timeouts).

        Returns:
            Number of packets handled.
        """
        handled = 0
        # A closed socket raises OSError at once, which ends the loop.
        for data, address in pending(lambda: self._command.recvfrom(65536),
                                     _MAX_PACKETS_PER_POLL, 'NatNet server receive error'):
            handled += 1
            self._handle(data, address[:2], now)
            if self._closed:
                break
        timeout = float(self._config.client_timeout_s)
        if timeout > 0.0:
            for address, seen in list(self._clients.items()):
                if now - seen > timeout:
                    _log.info('NatNet client %s timed out', address)
                    del self._clients[address]
        return handled

    def _handle(self, data: bytes, address: Tuple[str, int], now: float):
        self._stats.requests += 1
        try:
            message_id, payload = unpack_packet(data, strict=False)
            if message_id == MessageId.NAT_CONNECT:
                unpack_connect(payload)
                if not self._config.use_multicast:
                    if address not in self._clients:
                        _log.info('NatNet client %s connected', address)
                    self._clients[address] = now
                self._send(pack_server_info(self.server_info()), address, 'command')
            elif message_id == MessageId.NAT_KEEPALIVE:
                if address in self._clients:
                    self._clients[address] = now
            elif message_id == MessageId.NAT_DISCONNECT:
                self._clients.pop(address, None)
            elif message_id == MessageId.NAT_REQUEST_MODELDEF:
                mask = unpack_request_modeldef(payload)
                self._send(pack_model_definitions(self.model_definitions(mask), self._version),
                           address, 'command')
            elif message_id == MessageId.NAT_REQUEST_FRAMEOFDATA:
                if self._last_frame_packet is not None:
                    self._send(self._last_frame_packet, address, 'command')
            elif message_id == MessageId.NAT_ECHOREQUEST:
                self._send(pack_echo_response(unpack_echo_request(payload), self._ticks(now)),
                           address, 'command')
            elif message_id == MessageId.NAT_REQUEST:
                self._handle_text(unpack_request(payload), address)
            else:
                self._stats.unknown_requests += 1
                self._send(pack_unrecognized_request(), address, 'command')
        except NatNetProtocolError as exc:
            self._stats.malformed_requests += 1
            _log.debug('NatNet server dropped a malformed request from %s: %s', address, exc)

    def _handle_text(self, command: str, address: Tuple[str, int]):
        parts = [p.strip() for p in command.split(',')]
        if parts[0].lower() == 'bitstream':
            if len(parts) == 1:
                reply = pack_response_text(f'Bitstream,{self._version.major}.'
                                           f'{self._version.minor}')
            else:
                try:
                    self._version = NatNetVersion.parse(parts[1]).check_supported()
                    _log.info('NatNet server bitstream set to %s', self._version)
                    reply = pack_response_code(0)
                except NatNetProtocolError:
                    reply = pack_response_code(1)
            self._send(reply, address, 'command')
        else:
            self._stats.unknown_requests += 1
            self._send(pack_unrecognized_request(), address, 'command')

    # -- frames -------------------------------------------------------------------------------

    def frame_due(self, now: float) -> bool:
        """True if a frame should be published at ``now`` to keep the configured rate."""
        return self._next_due is None or now >= self._next_due

    def publish(self, now: float, bodies: BodyPoses) -> MocapFrame:
        """Build, noise and send one frame.

        Args:
            now: Transmit time on the owner's clock, in s. The frame timestamp and the tick
                fields are derived from it (mid-exposure = now - camera - software latency).
            bodies: ``name -> (pos_enu, quat_xyzw_enu, tracking_valid)``. Configured bodies
                that are missing are sent untracked (zero pose, tracking bit clear), as Motive
                does for assets it cannot see.

        Returns:
            The frame as sent (streamed axes, noise included).

        Raises:
            ParameterError: On an unknown body name or a badly shaped pose.
        """
        for name in bodies:
            if name not in self._by_name:
                raise ParameterError(f'publish: unknown body {name!r}; '
                                     f'configured: {sorted(self._by_name)}')
        std = float(self._config.position_noise_std_m)
        samples, marker_sets = [], []
        for body in self._config.bodies:
            if body.name in bodies:
                pos, quat, valid = bodies[body.name]
                pos = np.asarray(pos, dtype=float)
                quat = np.asarray(quat, dtype=float)
                if pos.shape != (3,) or quat.shape != (4,):
                    raise ParameterError(f'publish: body {body.name!r}: expected position (3,) '
                                         f'and quaternion (4,), got {pos.shape} and {quat.shape}')
            else:
                pos, quat, valid = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), False
            if std > 0.0:
                pos = pos + self._rng.normal(0.0, std, 3)
            samples.append(RigidBodySample(
                body.id, body.name, self._to_stream_position(pos),
                self._to_stream_quaternion(quat), bool(valid), std))
            if self._config.stream_marker_sets:
                rot = _quat_to_matrix(quat)
                world = [pos + rot @ np.asarray(m, dtype=float) for m in body.markers]
                marker_sets.append(MarkerSetSample(
                    body.name, tuple(self._to_stream_position(w) for w in world)))
        self._frame_number += 1
        c = self._config
        transmit = now
        received = now - float(c.software_latency_s)
        exposure = received - float(c.camera_latency_s)
        frame = MocapFrame(
            frame_number=self._frame_number, timestamp_s=float(exposure), bodies=tuple(samples),
            marker_sets=tuple(marker_sets), camera_mid_exposure_ticks=self._ticks(exposure),
            camera_data_received_ticks=self._ticks(received),
            transmit_ticks=self._ticks(transmit), clock_frequency_hz=int(c.clock_frequency_hz))
        packet = pack_frame(frame, self._version)
        self._last_frame_packet = packet
        if c.use_multicast:
            self._send(packet, (c.multicast_group, int(c.data_port)), 'data')
        else:
            for address in list(self._clients):
                self._send(packet, address, 'data')
        self._stats.frames_sent += 1
        if self._next_due is None or now - self._next_due > self._period:
            # Late by more than a period: restart the schedule rather than send a burst.
            self._next_due = now + self._period
        else:
            self._next_due += self._period
        return frame

    def _ticks(self, t: float) -> int:
        return max(0, int(round(t * int(self._config.clock_frequency_hz))))

    def _to_stream_position(self, p) -> Tuple[float, float, float]:
        if self._config.up_axis == 'y':
            return enu_to_yup_position(p)
        return (float(p[0]), float(p[1]), float(p[2]))

    def _to_stream_quaternion(self, q) -> Tuple[float, float, float, float]:
        if self._config.up_axis == 'y':
            return enu_to_yup_quaternion(q)
        return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))

    # -- lifetime -----------------------------------------------------------------------------

    def close(self):
        """Close both sockets (frees the ports); idempotent."""
        if self._closed:
            return
        self._closed = True
        self._command.close()
        self._data.close()

    def __enter__(self) -> 'NatNetServer':
        return self

    def __exit__(self, *exc):
        self.close()


class NatNetServerThread:
    """Runs a :class:`NatNetServer` in real time in a background thread.

    Args:
        server: The server; the thread owns it while running (the server is not thread-safe).
        bodies_fn: ``bodies_fn(now) -> BodyPoses`` called for every frame; it runs in the
            server thread, so it must be thread-safe with respect to its own data.
        clock: Monotonic clock, in s.
        idle_s: Longest sleep between command polls, in s.
    """

    def __init__(self, server: NatNetServer, bodies_fn: Callable[[float], BodyPoses],
                 clock: Callable[[], float] = time.monotonic, idle_s: float = 0.002):
        self._server = server
        self._bodies_fn = bodies_fn
        self._clock = clock
        self._idle_s = float(idle_s)
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.errors: list = []

    @property
    def server(self) -> NatNetServer:
        """The server being run."""
        return self._server

    def start(self) -> 'NatNetServerThread':
        """Start the thread; a no-op while it runs, a restart after :meth:`stop`."""
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name='natnet-server', daemon=True)
            self._thread.start()
        return self

    def _run(self):
        server = self._server
        while not self._stop.is_set():
            now = self._clock()
            try:
                server.poll(now)
                if server.frame_due(now):
                    server.publish(now, self._bodies_fn(now))
            except Exception as exc:  # noqa: B902 - the thread must report, not die silently
                self.errors.append(exc)
                _log.exception('NatNet server thread stopped on an error')
                return
            due = server.next_due
            wait = self._idle_s if due is None else min(self._idle_s, due - self._clock())
            if wait > 0.0:
                self._stop.wait(wait)

    def stop(self):
        """Stop and join the thread (the server stays open)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def __enter__(self) -> 'NatNetServerThread':
        return self.start()

    def __exit__(self, *exc):
        self.stop()
