"""NatNet client for OptiTrack Motive (or :mod:`slungload_ros.sim.natnet_server`), no ROS.

:meth:`NatNetClient.start` performs the command-port handshake: NAT_CONNECT, answered by
NAT_SERVERINFO whose NatNet version selects the frame layout; optionally a ``Bitstream,M.m``
request when a specific version is configured; then NAT_REQUEST_MODELDEF to map body names to
streaming ids. A receive thread then parses every datagram:

- unicast (default): Motive sends frames to the address and port the NAT_CONNECT came from, so
  the command socket also receives the data; a NAT_KEEPALIVE is sent every second so Motive
  keeps the subscription;
- multicast: a second socket binds the data port and joins the group on ``local_address``.

Each frame is delivered to ``on_frame(MocapFrame)`` with the selected bodies converted to ENU
(see :func:`~slungload_ros.links.natnet_protocol.yup_to_enu_position`), names filled in and
untracked bodies flagged ``tracking_valid=False``.

Two checks stand between the socket and ``on_frame`` (msg_docs/natnet.md, Source check and
frame-number consistency):

- source: NAT_FRAMEOFDATA is taken only from (server address, the server's data source port),
  command replies only from (server address, command port). The data source port is
  ``server_data_port`` if configured, else learnt from the first frame after the handshake and
  locked; another port of the server may take over only after the locked one has been silent
  for ``source_timeout_s`` and only through the confirmation below.
- sequence: a frame number in ``last + 1 .. last + max_frame_jump`` is delivered; any other
  number starts (or extends) a candidate sequence that is held back until ``resync_frames``
  consecutive, mutually consistent frames confirm it (a Motive restart), while a frame that
  continues the accepted sequence discards the candidate. Numbers within the stale window
  behind ``last`` are late duplicates.

Malformed, truncated, oversized, foreign, wrong-port, stale, unconfirmed and unknown datagrams
are dropped and counted in :meth:`NatNetClient.stats`; nothing is raised out of the thread.
"""

import logging
import math
import selectors
import socket
import threading
import time
from dataclasses import dataclass, fields, replace
from typing import Callable, Dict, Mapping, Optional, Tuple, Union

from slungload_ros.core.errors import ParameterError, SlungLoadError
from slungload_ros.core.params import coerce_value
from slungload_ros.links.link_config import params_under
from slungload_ros.params.config import schema_defaults
from slungload_ros.links.rx_timestamps import enable_rx_timestamps, recv_stamped
from slungload_ros.links.natnet_protocol import (ConnectRequest, MODELDEF_MARKER_SETS,
                                                 MODELDEF_RIGID_BODIES,
                                                 MessageId, NatNetProtocolError, NatNetVersion,
                                                 ServerInfo, pack_connect, pack_disconnect,
                                                 pack_keepalive, pack_request,
                                                 pack_request_modeldef, unpack_message_string,
                                                 unpack_packet, unpack_response,
                                                 unpack_server_info, yup_to_enu_position,
                                                 yup_to_enu_quaternion)
from slungload_ros.links.natnet_frames import (MarkerSetSample, MocapFrame, RigidBodySample,
                                               unpack_frame)
from slungload_ros.links.natnet_models import ModelDefinitions, unpack_model_definitions
from .natnet_stats import NatNetStats

__all__ = ['NatNetConfig', 'NatNetClient', 'NatNetConnectionError']

_log = logging.getLogger(__name__)

_CLIENT_NAME = 'slungload_ros'
_CLIENT_NATNET = NatNetVersion(4, 1)
# Frames older than the last one by fewer than this many numbers are late duplicates (dropped
# as stale); any other number outside the accepted continuation needs confirmation.
_STALE_WINDOW = 1000
_RECV_BATCH = 256
# Replies the client handles; they must come from the command port.
_CONTROL_MESSAGES = frozenset((
    MessageId.NAT_SERVERINFO, MessageId.NAT_MODELDEF, MessageId.NAT_RESPONSE,
    MessageId.NAT_MESSAGESTRING, MessageId.NAT_ECHORESPONSE, MessageId.NAT_UNRECOGNIZED_REQUEST))


class NatNetConnectionError(SlungLoadError, ConnectionError):
    """The NatNet handshake failed (no answer, refused version, missing bodies)."""


@dataclass(frozen=True)
@schema_defaults('natnet.')
class NatNetConfig:
    """Configuration of :class:`NatNetClient`.

    Attributes:
        server_address: Motive host (IPv4).
        local_address: Local interface address: command socket bind address and the
            interface that joins the multicast group.
        command_port: Server command port.
        data_port: Multicast data port (unused in unicast).
        multicast_group: Multicast group of the data stream.
        use_multicast: True: join the group; False (default): unicast on the command socket.
        natnet_version: '' to use the server's bitstream version, else e.g. '3.1' to ask the
            server to switch (``Bitstream,3.1``; Motive 3+ in unicast only).
        up_axis: 'y' if the stream is Y-up (Motive default; converted to ENU), 'z' if Motive
            is set to Z-up and its axes already are ENU (passed through).
        bodies: Body names (str) or streaming ids (int) to deliver; empty = all.
        connect_timeout_s: Wait for each handshake answer, per attempt, in s.
        connect_attempts: Attempts per handshake step.
        keepalive_period_s: Unicast keep-alive period, in s.
        modeldef_refresh_s: Shortest interval between model re-requests (sent on unknown ids or
            the 'tracked models changed' flag), in s.
        receive_poll_s: Receive wait granularity, in s; bounds the time close() takes.
        receive_buffer_bytes: Requested socket receive buffer, in bytes.
        server_data_port: UDP source port the server's frames come from; 0 = learn it from the
            first frame after the handshake and lock it. Motive does not document the source
            port of its data socket, so 0 is the default; pin it once it is known.
        max_frame_jump: Largest forward step of the frame number that still continues the
            accepted sequence (frames lost in between), in frames.
        resync_frames: Consecutive consistent frames that confirm a new sequence (a server
            restart, or a new source port) before delivery resumes on it, in frames.
        source_timeout_s: With a learnt data port: how long the locked source must be silent
            before frames from another port of the server may start a confirmation, in s.
    """

    server_address: str
    local_address: str
    command_port: int
    data_port: int
    multicast_group: str
    use_multicast: bool
    natnet_version: str
    up_axis: str
    bodies: Tuple[Union[str, int], ...] = ()
    connect_timeout_s: float
    connect_attempts: int
    keepalive_period_s: float
    modeldef_refresh_s: float
    receive_poll_s: float
    receive_buffer_bytes: int
    server_data_port: int
    max_frame_jump: int
    resync_frames: int
    source_timeout_s: float

    def __post_init__(self):
        if self.up_axis not in ('y', 'z'):
            raise ParameterError(f"up_axis: expected 'y' or 'z', got {self.up_axis!r}")
        if self.natnet_version:
            try:
                NatNetVersion.parse(self.natnet_version).check_supported()
            except NatNetProtocolError as exc:
                raise ParameterError(f'natnet_version: {exc}') from None
        for name in ('command_port', 'data_port'):
            if not 0 < int(getattr(self, name)) <= 65535:
                raise ParameterError(f'{name}: expected 1..65535, got {getattr(self, name)}')
        if not 0 <= int(self.server_data_port) <= 65535:
            raise ParameterError(f'server_data_port: expected 0..65535, got '
                                 f'{self.server_data_port}')
        if not 1 <= int(self.max_frame_jump) < _STALE_WINDOW:
            raise ParameterError(f'max_frame_jump: expected 1..{_STALE_WINDOW - 1}, got '
                                 f'{self.max_frame_jump}')
        if not 1 <= int(self.resync_frames) <= 1000:
            raise ParameterError(f'resync_frames: expected 1..1000, got {self.resync_frames}')
        for name in ('connect_timeout_s', 'keepalive_period_s', 'receive_poll_s',
                     'source_timeout_s'):
            if not float(getattr(self, name)) > 0.0:
                raise ParameterError(f'{name}: expected > 0, got {getattr(self, name)}')
        if not float(self.modeldef_refresh_s) >= 0.0:
            raise ParameterError(f'modeldef_refresh_s: expected >= 0, got '
                                 f'{self.modeldef_refresh_s}')
        if int(self.connect_attempts) < 1:
            raise ParameterError(f'connect_attempts: expected >= 1, got {self.connect_attempts}')
        for body in self.bodies:
            if not isinstance(body, (str, int)) or isinstance(body, bool) or body == '':
                raise ParameterError(f'bodies: expected names or ids, got {body!r}')
        for name in ('server_address', 'local_address', 'multicast_group'):
            try:
                socket.inet_aton(getattr(self, name))
            except (OSError, TypeError):
                raise ParameterError(
                    f'{name}: expected an IPv4 address, got {getattr(self, name)!r}') from None

    @classmethod
    def from_params(cls, flat: Mapping, prefix: str = 'natnet.',
                    strict: bool = True) -> 'NatNetConfig':
        """Build from a flat parameter dict such as ``{'natnet.server_address': '10.0.0.2'}``.

        Raises:
            ParameterError: On unknown keys under ``prefix`` (if strict) or invalid values.
        """
        known = {f.name for f in fields(cls)}
        kwargs = {}
        for key, name, value in params_under(flat, prefix, known, 'NatNet client parameter',
                                             strict):
            if name == 'bodies':
                if isinstance(value, (str, int)):
                    value = [value]
                kwargs[name] = tuple(v if isinstance(v, int) else str(v) for v in value)
            else:
                kwargs[name] = coerce_value(key, value, type(getattr(cls, name)))
        return cls(**kwargs)


@dataclass
class _Candidate:
    """A frame sequence waiting for confirmation."""

    port: int
    last: int
    count: int


def _finite(values) -> bool:
    return all(math.isfinite(v) for v in values)


class NatNetClient:
    """Receives Motive frames; see the module docstring.

    Args:
        config: Client configuration.
        on_frame: Called in the receive thread with every delivered :class:`MocapFrame`.
    """

    def __init__(self, config: NatNetConfig = NatNetConfig(),
                 on_frame: Optional[Callable[[MocapFrame], None]] = None):
        self._config = config
        self._on_frame = on_frame
        self._lock = threading.Lock()
        self._stats = NatNetStats()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._command: Optional[socket.socket] = None
        self._data: Optional[socket.socket] = None
        self._server_ip = config.server_address
        self._server = (config.server_address, int(config.command_port))
        self._info: Optional[ServerInfo] = None
        self._version: Optional[NatNetVersion] = None
        self._model: Optional[ModelDefinitions] = None
        self._names: Dict[int, str] = {}
        self._selected_ids: Optional[set] = None
        self._ready = False
        self._awaiting_info = False
        self._awaiting_response = False
        self._response = None
        self._info_event = threading.Event()
        self._model_event = threading.Event()
        self._response_event = threading.Event()
        self._latest: Optional[MocapFrame] = None
        self._last_keepalive = 0.0
        self._refresh_wanted = False
        self._last_refresh = 0.0
        self._closed = False
        # Receive-thread state of the source and sequence checks (see the module docstring).
        self._data_port: Optional[int] = (int(config.server_data_port)
                                          if config.server_data_port else None)
        self._data_heard = 0.0
        self._candidate: Optional[_Candidate] = None
        self._stats.data_source_port = self._data_port

    # -- properties ---------------------------------------------------------------------------

    @property
    def config(self) -> NatNetConfig:
        """The configuration."""
        return self._config

    @property
    def server_info(self) -> Optional[ServerInfo]:
        """NAT_SERVERINFO of the server (None before the handshake)."""
        return self._info

    @property
    def natnet_version(self) -> Optional[NatNetVersion]:
        """Bitstream version frames are parsed with (None before the handshake)."""
        return self._version

    @property
    def model_definitions(self) -> Optional[ModelDefinitions]:
        """The latest model definitions (None before the handshake)."""
        with self._lock:
            return self._model

    @property
    def command_socket_address(self) -> Optional[Tuple[str, int]]:
        """Local (host, port) of the command socket: where unicast frames arrive."""
        return self._command.getsockname()[:2] if self._command is not None else None

    @property
    def data_socket_address(self) -> Optional[Tuple[str, int]]:
        """Local (host, port) of the multicast data socket (None in unicast)."""
        return self._data.getsockname()[:2] if self._data is not None else None

    @property
    def receive_thread_alive(self) -> bool:
        """True while the receive thread runs."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def data_source_port(self) -> Optional[int]:
        """The server's data source port frames are taken from (None while not learnt)."""
        return self._data_port

    @property
    def latest_frame(self) -> Optional[MocapFrame]:
        """The last frame delivered, or None."""
        with self._lock:
            return self._latest

    def stats(self) -> NatNetStats:
        """A consistent copy of the counters."""
        with self._lock:
            return replace(self._stats)

    # -- lifetime -----------------------------------------------------------------------------

    def start(self) -> ServerInfo:
        """Open the sockets, start the receive thread and perform the handshake.

        Returns:
            The server's NAT_SERVERINFO.

        Raises:
            NatNetConnectionError: If the server does not answer, its version is unsupported,
                it refuses the requested version, or a configured body name is unknown. The
                client is closed again in that case.
            OSError: If a socket cannot be opened or bound.
        """
        if self._thread is not None or self._closed:
            raise NatNetConnectionError('NatNetClient.start() may be called once')
        try:
            self._open_sockets()
            self._thread = threading.Thread(target=self._run, name='natnet-client', daemon=True)
            self._thread.start()
            self._handshake()
        except BaseException:
            self.close()
            raise
        return self._info

    def _open_sockets(self):
        c = self._config
        self._server_ip = socket.gethostbyname(c.server_address)
        self._server = (self._server_ip, int(c.command_port))
        self._command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._command.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(c.receive_buffer_bytes))
        self._command.bind((c.local_address, 0))
        self._command.setblocking(False)
        self._stamped = {self._command: enable_rx_timestamps(self._command)}
        if c.use_multicast:
            self._data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._data.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._data.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF,
                                  int(c.receive_buffer_bytes))
            self._data.bind(('', int(c.data_port)))
            self._data.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                                  socket.inet_aton(c.multicast_group)
                                  + socket.inet_aton(c.local_address))
            self._data.setblocking(False)
            self._stamped[self._data] = enable_rx_timestamps(self._data)

    def _send(self, packet: bytes):
        try:
            self._command.sendto(packet, self._server)
        except OSError as exc:
            _log.warning('NatNet send to %s:%d failed: %s', *self._server, exc)

    def _handshake(self):
        c = self._config
        timeout = float(c.connect_timeout_s)
        attempts = int(c.connect_attempts)
        connect = pack_connect(ConnectRequest(
            _CLIENT_NAME, NatNetVersion(0, 1), _CLIENT_NATNET, False,
            NatNetVersion.parse(c.natnet_version) if c.natnet_version else NatNetVersion(0, 0)))
        self._awaiting_info = True
        for _ in range(attempts):
            self._send(connect)
            if self._info_event.wait(timeout):
                break
        self._awaiting_info = False
        if self._info is None:
            raise NatNetConnectionError(
                f'no NAT_SERVERINFO from {self._server[0]}:{self._server[1]} after {attempts} '
                f'attempts of {timeout} s; is Motive streaming (Broadcast Frame Data) with '
                f'this command port, and is the transmission type '
                f'{"multicast" if c.use_multicast else "unicast"}?')
        try:
            version = NatNetVersion(*self._info.natnet_version.key).check_supported()
        except NatNetProtocolError as exc:
            raise NatNetConnectionError(f'server {self._info.app_name}: {exc}') from None
        if c.use_multicast != self._info.is_multicast:
            _log.warning('NatNet server says multicast=%s but the client is configured with '
                         'use_multicast=%s; frames may not arrive', self._info.is_multicast,
                         c.use_multicast)
        if c.natnet_version:
            wanted = NatNetVersion.parse(c.natnet_version)
            if wanted.key != version.key:
                self._request_bitstream(wanted, timeout, attempts)
                version = NatNetVersion(*wanted.key)
        self._version = version
        for attempt in range(attempts):
            # Alternate the classic empty request and the masked one: some Motive releases
            # answer only one of them.
            mask = None if attempt % 2 == 0 else MODELDEF_MARKER_SETS | MODELDEF_RIGID_BODIES
            self._send(pack_request_modeldef(mask))
            if self._model_event.wait(timeout):
                break
        with self._lock:
            model = self._model
        if model is None:
            raise NatNetConnectionError(
                f'no NAT_MODELDEF from {self._server[0]}:{self._server[1]} after {attempts} '
                'attempts')
        self._resolve_selection(model, raise_missing=True)
        self._last_keepalive = time.monotonic()
        self._last_refresh = time.monotonic()
        self._ready = True
        _log.info('NatNet connected to %s %s (NatNet %s), %d rigid bodies: %s',
                  self._info.app_name, self._info.app_version, version,
                  len(model.rigid_bodies), [b.name for b in model.rigid_bodies])

    def _request_bitstream(self, wanted: NatNetVersion, timeout: float, attempts: int):
        self._response_event.clear()
        self._awaiting_response = True
        for _ in range(attempts):
            self._send(pack_request(f'Bitstream,{wanted.major}.{wanted.minor}'))
            if self._response_event.wait(timeout):
                break
        self._awaiting_response = False
        response = self._response
        if response is None or response.code != 0:
            raise NatNetConnectionError(
                f'server refused bitstream {wanted.major}.{wanted.minor} (answer {response}); '
                'leave natnet_version empty to use the server version')

    def _resolve_selection(self, model: ModelDefinitions, raise_missing: bool):
        names = {b.id: b.name for b in model.rigid_bodies}
        selected = None
        if self._config.bodies:
            selected, missing = set(), []
            for key in self._config.bodies:
                if isinstance(key, int):
                    selected.add(key)
                    continue
                body = model.rigid_body_by_name(key)
                if body is None:
                    missing.append(key)
                else:
                    selected.add(body.id)
            if missing:
                message = (f'bodies {missing} are not in the model definitions of the server; '
                           f'it has {sorted(names.values())}')
                if raise_missing:
                    raise NatNetConnectionError(message)
                _log.warning(message)
        with self._lock:
            self._names = names
            self._selected_ids = selected

    def close(self):
        """Stop the receive thread, join it and close the sockets; idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._command is not None and self._info is not None and \
                not self._config.use_multicast:
            self._send(pack_disconnect())
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        for sock in (self._command, self._data):
            if sock is not None:
                sock.close()

    def __enter__(self) -> 'NatNetClient':
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()

    # -- receive thread -----------------------------------------------------------------------

    def _run(self):
        selector = selectors.DefaultSelector()
        for sock in (self._command, self._data):
            if sock is not None:
                selector.register(sock, selectors.EVENT_READ)
        poll = float(self._config.receive_poll_s)
        try:
            while not self._stop.is_set():
                for key, _ in selector.select(poll):
                    self._drain(key.fileobj)
                self._housekeeping()
        except Exception:  # noqa: B902 - a dying receive thread must at least say why
            _log.exception('NatNet receive thread failed')
        finally:
            selector.close()

    def _drain(self, sock: socket.socket):
        for _ in range(_RECV_BATCH):
            try:
                # The kernel's arrival time: a frame's stamp must not include how long this
                # thread waited for a core or the GIL.
                data, address, arrival = recv_stamped(sock, 65536, self._stamped[sock])
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                _log.debug('NatNet receive error: %s', exc)
                return
            self._process(data, address[0], address[1], arrival)

    def _housekeeping(self):
        if not self._ready:
            return
        now = time.monotonic()
        c = self._config
        if not c.use_multicast and now - self._last_keepalive >= float(c.keepalive_period_s):
            self._last_keepalive = now
            self._send(pack_keepalive())
        if self._refresh_wanted and now - self._last_refresh >= float(c.modeldef_refresh_s):
            self._refresh_wanted = False
            self._last_refresh = now
            self._send(pack_request_modeldef(None))

    def _count(self, name: str, n: int = 1):
        with self._lock:
            setattr(self._stats, name, getattr(self._stats, name) + n)

    def _process(self, data: bytes, host: str, port: int, received: float):
        """Handle one datagram; every outcome is counted exactly once."""
        self._count('packets')
        if host != self._server_ip:
            self._count('dropped_foreign')
            return
        from_data = port == self._data_port
        from_command = port == self._server[1]
        if from_data:
            self._data_heard = time.monotonic()
        # A port that is neither may still carry frames: before the data port is learnt, or,
        # with a learnt port, once the locked source fell silent (a restarted server).
        new_source = not from_data and (
            self._data_port is None
            or (not self._config.server_data_port
                and time.monotonic() - self._data_heard >= float(self._config.source_timeout_s)))
        if not (from_data or from_command or new_source):
            self._count('dropped_wrong_port')
            return
        try:
            message_id, payload = unpack_packet(data, strict=True)
            if message_id == MessageId.NAT_FRAMEOFDATA:
                if not (from_data or new_source):
                    self._count('dropped_wrong_port')
                    return
                if not self._ready:
                    self._count('dropped_not_ready')
                    return
                frame = unpack_frame(payload, self._version, self._info.high_res_clock_frequency,
                                     received)
                resync = self._sequence(frame.frame_number, port, from_data)
                if resync is not None:
                    self._deliver(frame, resync)
                return
            if message_id not in _CONTROL_MESSAGES:
                self._count('dropped_unknown_message')
                return
            if not from_command:
                self._count('dropped_wrong_port')
                return
            if message_id == MessageId.NAT_SERVERINFO:
                if not self._awaiting_info or self._info is not None:
                    self._count('dropped_unsolicited')
                    return
                self._info = unpack_server_info(payload)
                self._count('control_messages')
                self._info_event.set()
            elif message_id == MessageId.NAT_MODELDEF:
                if self._version is None:
                    self._count('dropped_unsolicited')
                    return
                model = unpack_model_definitions(payload, self._version)
                with self._lock:
                    self._model = model
                    self._stats.control_messages += 1
                if self._ready:
                    self._resolve_selection(model, raise_missing=False)
                self._model_event.set()
            elif message_id == MessageId.NAT_RESPONSE:
                if not self._awaiting_response:
                    self._count('dropped_unsolicited')
                    return
                self._response = unpack_response(payload)
                self._count('control_messages')
                self._response_event.set()
            elif message_id == MessageId.NAT_MESSAGESTRING:
                _log.info('NatNet server message: %s', unpack_message_string(payload))
                self._count('control_messages')
            else:  # NAT_ECHORESPONSE, NAT_UNRECOGNIZED_REQUEST
                self._count('control_messages')
        except NatNetProtocolError as exc:
            self._count('dropped_malformed')
            _log.debug('NatNet dropped a malformed packet: %s', exc)

    def _sequence(self, number: int, port: int, from_data: bool) -> Optional[bool]:
        """Apply the frame-number rule to a parsed frame (receive thread only).

        Args:
            number: The frame's number.
            port: Its UDP source port.
            from_data: True if it came from the locked data source port.

        Returns:
            None if the frame is dropped (counted here), False to deliver it as a continuation
            of the accepted sequence, True to deliver it as the frame that confirmed a resync.
        """
        with self._lock:
            last = self._stats.last_frame_number
        c = self._config
        jump = int(c.max_frame_jump)
        if last is None and (from_data or self._data_port is None):
            # The first frame after the handshake starts the sequence (and locks a learnt port).
            if self._data_port is None:
                self._lock_data_port(port)
            return False
        if from_data and last < number <= last + jump:
            self._candidate = None  # the accepted sequence goes on: a stray candidate was one
            return False
        cand = self._candidate
        if cand is not None and cand.port == port and cand.last < number <= cand.last + jump:
            cand.last = number
            cand.count += 1
        else:
            cand = self._candidate = _Candidate(port, number, 1)
        if cand.count >= int(c.resync_frames):
            self._candidate = None
            if port != self._data_port:
                _log.warning('NatNet data source %s:%d silent; frames now from port %d',
                             self._server_ip, self._data_port, port)
                self._lock_data_port(port)
            _log.warning('NatNet resync: frame numbers jump from %s to %d, confirmed by %d '
                         'consecutive frames (server restart?)', last, number, cand.count)
            with self._lock:
                self._stats.resyncs += 1
            return True
        if from_data and last - _STALE_WINDOW < number <= last:
            self._count('dropped_stale')
        else:
            self._count('dropped_unconfirmed')
        return None

    def _lock_data_port(self, port: int):
        self._data_port = port
        self._data_heard = time.monotonic()
        with self._lock:
            self._stats.data_source_port = port

    def _convert(self, p, q):
        if self._config.up_axis == 'y':
            return yup_to_enu_position(p), yup_to_enu_quaternion(q)
        return tuple(float(v) for v in p), tuple(float(v) for v in q)

    def _deliver(self, frame: MocapFrame, resync: bool):
        with self._lock:
            last = self._stats.last_frame_number
            number = frame.frame_number
            if not resync and last is not None and number > last + 1:
                self._stats.gaps += number - last - 1
            names, selected = self._names, self._selected_ids
        bodies, invalid, unknown = [], 0, False
        for body in frame.bodies:
            if selected is not None and body.id not in selected:
                continue
            if body.id not in names:
                unknown = True
            position, quaternion = self._convert(body.position, body.quaternion_xyzw)
            norm = math.sqrt(sum(v * v for v in quaternion)) if _finite(quaternion) else 0.0
            valid = body.tracking_valid and _finite(position) and abs(norm - 1.0) < 0.1
            invalid += not valid
            bodies.append(RigidBodySample(body.id, names.get(body.id, ''), position, quaternion,
                                          valid, body.mean_error))
        marker_sets = tuple(
            MarkerSetSample(m.name, tuple(self._convert(p, (0.0, 0.0, 0.0, 1.0))[0]
                                          for p in m.positions)) for m in frame.marker_sets)
        frame = replace(frame, bodies=tuple(bodies), marker_sets=marker_sets)
        if unknown or frame.tracked_models_changed:
            self._refresh_wanted = True
        with self._lock:
            self._stats.frames += 1
            self._stats.bodies += len(bodies)
            self._stats.invalid_tracking += invalid
            self._stats.last_frame_number = frame.frame_number
            self._latest = frame
        if self._on_frame is not None:
            try:
                self._on_frame(frame)
            except Exception:  # noqa: B902 - a user callback must not kill the receive thread
                self._count('callback_errors')
                _log.exception('NatNet on_frame callback raised')
