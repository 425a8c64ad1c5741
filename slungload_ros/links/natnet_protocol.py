"""NatNet (OptiTrack Motive) packet framing: pack and unpack, no sockets, no ROS.

Every NatNet datagram starts with a 4-byte header, ``uint16 message id`` and ``uint16 payload
size``, all little endian. The payload layout of NAT_FRAMEOFDATA and NAT_MODELDEF depends on the
NatNet *bitstream* version the server announced in NAT_SERVERINFO:

- 3.0 and later: rigid bodies carry no marker list in frames (markers live in the description);
  frames carry the three high-resolution timestamps (camera mid-exposure, camera data received,
  transmit) in server clock ticks.
- 4.0 and later: rigid body descriptions carry a name for each marker.
- 4.1 and later: every data set of a frame (marker sets, legacy markers, rigid bodies, skeletons,
  assets, labelled markers, force plates, devices) is prefixed by its count *and* its byte size,
  frames carry an assets section and a precision (PTP) timestamp, and every model description is
  prefixed by its type and its byte size.

Frames are in :mod:`.natnet_frames`, model definitions in :mod:`.natnet_models`; this
module holds the header, the versions, the bounds-checked :class:`ByteReader` and the
encoders they share (with the ``struct`` layouts ``I32``, ``VEC3``, ...), the handshake and
the small command packets. Only the 3.x and 4.x families are accepted. Layouts were checked
against OptiTrack's PacketClient sample and the ``natnetsdk`` Python client; this is an
independent implementation.

Unpack functions raise :class:`NatNetProtocolError` (a :class:`SlungLoadError`) on truncated or
malformed input; the message names the field and its byte offset from the start of the packet.

Axes: Motive streams Y-up by default. :func:`yup_to_enu_position` and
:func:`yup_to_enu_quaternion` map a Y-up stream into the world ENU frame (see msg_docs/natnet.md).
"""

import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import Optional, Sequence, Tuple

from slungload_ros.core.errors import SlungLoadError

__all__ = [
    'MessageId', 'DEFAULT_COMMAND_PORT', 'DEFAULT_DATA_PORT', 'DEFAULT_MULTICAST_GROUP',
    'MAX_PAYLOAD_BYTES', 'MODELDEF_MARKER_SETS', 'MODELDEF_RIGID_BODIES',
    'NatNetProtocolError', 'NatNetVersion', 'ConnectRequest', 'ServerInfo', 'Response',
    'ByteReader', 'cstring', 'fixed_string', 'version_bytes',
    'pack_packet', 'unpack_packet', 'pack_connect', 'unpack_connect', 'pack_server_info',
    'unpack_server_info', 'pack_request_modeldef', 'unpack_request_modeldef',
    'pack_keepalive', 'pack_disconnect', 'pack_request_frame', 'pack_echo_request',
    'unpack_echo_request', 'pack_echo_response', 'unpack_echo_response', 'pack_request',
    'unpack_request', 'pack_response_code', 'pack_response_text', 'unpack_response',
    'pack_message_string', 'unpack_message_string', 'pack_unrecognized_request',
    'yup_to_enu_position', 'yup_to_enu_quaternion', 'enu_to_yup_position',
    'enu_to_yup_quaternion',
]

DEFAULT_COMMAND_PORT = 1510
DEFAULT_DATA_PORT = 1511
DEFAULT_MULTICAST_GROUP = '239.255.42.99'

# 65507 is the largest IPv4 UDP payload; the NatNet header takes 4 of it.
MAX_PAYLOAD_BYTES = 65507 - 4

# Bits of the optional NAT_REQUEST_MODELDEF type mask (bit n = description type n).
MODELDEF_MARKER_SETS = 0x1
MODELDEF_RIGID_BODIES = 0x2

_NAME_FIELD = 256            # fixed-size, NUL-padded name of sSender
_SENDER_BYTES = _NAME_FIELD + 4 + 4
_SERVER_INFO_BYTES = _SENDER_BYTES + 8 + 2 + 1 + 4
_CONNECT_OPTIONS_BYTES = _SENDER_BYTES + 1 + 4
RIGID_BODY_BYTES = 4 + 12 + 16 + 4 + 2
LABELED_MARKER_BYTES = 4 + 12 + 4 + 2 + 4
TRACKING_VALID = 0x01


class MessageId(IntEnum):
    """NatNet message ids (first uint16 of every packet)."""

    NAT_CONNECT = 0
    NAT_SERVERINFO = 1
    NAT_REQUEST = 2
    NAT_RESPONSE = 3
    NAT_REQUEST_MODELDEF = 4
    NAT_MODELDEF = 5
    NAT_REQUEST_FRAMEOFDATA = 6
    NAT_FRAMEOFDATA = 7
    NAT_MESSAGESTRING = 8
    NAT_DISCONNECT = 9
    NAT_KEEPALIVE = 10
    NAT_DISCONNECTBYTIMEOUT = 11
    NAT_ECHOREQUEST = 12
    NAT_ECHORESPONSE = 13
    NAT_DISCOVERY = 14
    NAT_UNRECOGNIZED_REQUEST = 100


class NatNetProtocolError(SlungLoadError, ValueError):
    """A NatNet packet is truncated or malformed; the message gives the byte offset."""


# ---------------------------------------------------------------------------------------------
# Versions
# ---------------------------------------------------------------------------------------------

def _since(major: int, minor: int, feature: str) -> property:
    """A :class:`NatNetVersion` flag: whether its bitstream (``key``) is major.minor or later.

    Args:
        major: First major version with the feature.
        minor: First minor version (of ``major``) with the feature.
        feature: What the layout has from that version on (the property's docstring).
    """
    return property(lambda self: self.key >= (major, minor),
                    doc=f'{major}.{minor}+: {feature}.')


@dataclass(frozen=True, order=True)
class NatNetVersion:
    """A NatNet bitstream version ``major.minor.build.revision``.

    Only major and minor select the packet layout.
    """

    major: int
    minor: int
    build: int = 0
    revision: int = 0

    @classmethod
    def parse(cls, text) -> 'NatNetVersion':
        """Build a version from ``'4.1'``, ``'4.1.0.0'``, a tuple or a NatNetVersion.

        Raises:
            NatNetProtocolError: If the text is not 2 to 4 dot-separated integers in 0..255.
        """
        if isinstance(text, NatNetVersion):
            return text
        if isinstance(text, (tuple, list)):
            parts = list(text)
        else:
            parts = str(text).strip().split('.')
        try:
            numbers = [int(p) for p in parts]
        except (TypeError, ValueError):
            raise NatNetProtocolError(f'NatNet version {text!r}: expected e.g. "4.1"') from None
        if not 2 <= len(numbers) <= 4 or any(not 0 <= n <= 255 for n in numbers):
            raise NatNetProtocolError(
                f'NatNet version {text!r}: expected 2 to 4 numbers in 0..255')
        numbers += [0] * (4 - len(numbers))
        return cls(*numbers)

    def check_supported(self) -> 'NatNetVersion':
        """Return self, or raise :class:`NatNetProtocolError` outside the 3.x/4.x families."""
        if self.major not in (3, 4):
            raise NatNetProtocolError(
                f'NatNet {self}: only the 3.x and 4.x bitstream layouts are supported')
        return self

    @property
    def key(self) -> Tuple[int, int]:
        """(major, minor): the part that selects layouts."""
        return (self.major, self.minor)

    has_data_sizes = _since(4, 1, 'frame data sets and model descriptions carry their byte '
                            'size')
    has_precision_timestamp = _since(4, 1, 'frames carry the precision (PTP) timestamp after '
                                     'the tick timestamps')
    has_assets = _since(4, 1, 'frames carry an assets section after the skeletons')
    has_marker_names = _since(4, 0, 'rigid body descriptions name each marker')

    def as_bytes(self) -> bytes:
        """The 4 version bytes as sent on the wire."""
        return bytes((self.major, self.minor, self.build, self.revision))

    def __str__(self) -> str:
        return f'{self.major}.{self.minor}.{self.build}.{self.revision}'


# ---------------------------------------------------------------------------------------------
# Byte reader with bounds checks
# ---------------------------------------------------------------------------------------------

I16 = struct.Struct('<h')
U16 = struct.Struct('<H')
I32 = struct.Struct('<i')
U32 = struct.Struct('<I')
U64 = struct.Struct('<Q')
F32 = struct.Struct('<f')
F64 = struct.Struct('<d')
VEC3 = struct.Struct('<3f')
VEC4 = struct.Struct('<4f')
_HEADER = struct.Struct('<HH')
RB_DATA = struct.Struct('<i3f4ffh')


def _field_reader(fmt: struct.Struct, scalar: bool = True):
    """A :class:`ByteReader` method that reads one ``fmt`` field named ``name``.

    Args:
        fmt: The field's little-endian layout.
        scalar: Return its one value (else the tuple, e.g. a VEC3's x, y, z).
    """
    def read(self, name: str):
        values = self.unpack(fmt, name)
        return values[0] if scalar else values
    read.__doc__ = f'One {fmt.format!r} field ({"its value" if scalar else "a tuple"}).'
    return read


class ByteReader:
    """Sequential little-endian reader; every overrun raises with the packet offset."""

    def __init__(self, data: bytes, base: int = 4, what: str = 'packet'):
        self._data = memoryview(data)
        self._base = base
        self._what = what
        self.pos = 0

    @property
    def remaining(self) -> int:
        return len(self._data) - self.pos

    def offset(self, pos: Optional[int] = None) -> int:
        """Offset from the start of the packet (header included)."""
        return self._base + (self.pos if pos is None else pos)

    def fail(self, message: str, pos: Optional[int] = None):
        raise NatNetProtocolError(
            f'{self._what}: {message} at byte {self.offset(pos)} '
            f'(payload {len(self._data)} bytes)')

    def need(self, n: int, field_name: str):
        if n < 0 or self.remaining < n:
            self.fail(f'truncated {field_name}: needs {n} bytes, {self.remaining} left')

    def unpack(self, fmt: struct.Struct, field_name: str):
        self.need(fmt.size, field_name)
        values = fmt.unpack_from(self._data, self.pos)
        self.pos += fmt.size
        return values

    i16 = _field_reader(I16)
    i32 = _field_reader(I32)
    u32 = _field_reader(U32)
    u64 = _field_reader(U64)
    f32 = _field_reader(F32)
    f64 = _field_reader(F64)
    vec3 = _field_reader(VEC3, scalar=False)
    vec4 = _field_reader(VEC4, scalar=False)

    def raw(self, n: int, name: str) -> bytes:
        self.need(n, name)
        out = bytes(self._data[self.pos:self.pos + n])
        self.pos += n
        return out

    def skip(self, n: int, name: str):
        self.need(n, name)
        self.pos += n

    def count(self, name: str, item_bytes: int) -> int:
        """An int32 count, checked against the bytes that are left (``item_bytes`` each)."""
        start = self.pos
        n = self.i32(name)
        if n < 0:
            self.fail(f'negative {name} {n}', start)
        if n * item_bytes > self.remaining:
            self.fail(f'{name} {n} needs at least {n * item_bytes} bytes, '
                      f'{self.remaining} left', start)
        return n

    def size(self, name: str) -> int:
        """An int32 byte size of the following section, checked against what is left."""
        start = self.pos
        n = self.i32(name)
        if n < 0 or n > self.remaining:
            self.fail(f'{name} {n} outside 0..{self.remaining}', start)
        return n

    def cstring(self, name: str) -> str:
        """A NUL-terminated UTF-8 string."""
        end = bytes(self._data[self.pos:]).find(b'\0')
        if end < 0:
            self.fail(f'unterminated {name}')
        raw = bytes(self._data[self.pos:self.pos + end])
        try:
            text = raw.decode('utf-8')
        except UnicodeDecodeError:
            self.fail(f'{name} is not UTF-8')
        self.pos += end + 1
        return text

    def fixed_string(self, n: int, name: str) -> str:
        """A NUL-padded UTF-8 string in a field of ``n`` bytes."""
        start = self.pos
        raw = self.raw(n, name).split(b'\0', 1)[0]
        try:
            return raw.decode('utf-8')
        except UnicodeDecodeError:
            self.fail(f'{name} is not UTF-8', start)

    def end_section(self, name: str, start: int, declared: int):
        """Check that a 4.1 data set consumed exactly its declared byte size."""
        used = self.pos - start
        if used != declared:
            self.fail(f'{name} declared {declared} bytes but holds {used}', start)


def cstring(text: str) -> bytes:
    raw = text.encode('utf-8')
    if b'\0' in raw:
        raise NatNetProtocolError(f'name {text!r} contains a NUL byte')
    return raw + b'\0'


def fixed_string(text: str, n: int) -> bytes:
    raw = text.encode('utf-8')[:n - 1]
    return raw + b'\0' * (n - len(raw))


def version_bytes(version) -> bytes:
    return NatNetVersion.parse(version).as_bytes()


# ---------------------------------------------------------------------------------------------
# Header
# ---------------------------------------------------------------------------------------------

def pack_packet(message_id: int, payload: bytes = b'') -> bytes:
    """Prefix ``payload`` with the NatNet header.

    Raises:
        NatNetProtocolError: If the payload does not fit one UDP datagram.
    """
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise NatNetProtocolError(
            f'payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES} (one UDP datagram)')
    return _HEADER.pack(int(message_id), len(payload)) + bytes(payload)


def unpack_packet(data: bytes, strict: bool = True) -> Tuple[int, bytes]:
    """Split a datagram into ``(message_id, payload)``.

    Args:
        data: The whole datagram.
        strict: If True, bytes after the declared payload are an error (oversized packet).
            Servers use False, because NatNet's own sample clients append a NUL byte to
            payload-less requests.

    Raises:
        NatNetProtocolError: On a datagram shorter than its header or its declared size.
    """
    if len(data) < _HEADER.size:
        raise NatNetProtocolError(f'packet: truncated header: {len(data)} of 4 bytes at byte 0')
    message_id, n_bytes = _HEADER.unpack_from(data, 0)
    actual = len(data) - _HEADER.size
    if actual < n_bytes:
        raise NatNetProtocolError(
            f'packet id {message_id}: truncated payload: header declares {n_bytes} bytes, '
            f'{actual} present at byte 2')
    if strict and actual > n_bytes:
        raise NatNetProtocolError(
            f'packet id {message_id}: oversized: header declares {n_bytes} bytes, '
            f'{actual} present at byte 2')
    return message_id, bytes(data[_HEADER.size:_HEADER.size + n_bytes])


# ---------------------------------------------------------------------------------------------
# NAT_CONNECT / NAT_SERVERINFO
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ConnectRequest:
    """NAT_CONNECT payload: who connects and which bitstream version it would like.

    Attributes:
        client_name: Application name (at most 255 bytes on the wire).
        client_version: Application version, 4 numbers.
        natnet_version: NatNet version the client was built against.
        subscribed_data_only: Unicast subscription flag of NatNet 4.
        requested_version: Bitstream version the client asks for; 0.0.0.0 means "the server's".
    """

    client_name: str = ''
    client_version: NatNetVersion = NatNetVersion(0, 0)
    natnet_version: NatNetVersion = NatNetVersion(0, 0)
    subscribed_data_only: bool = False
    requested_version: NatNetVersion = NatNetVersion(0, 0)


def pack_connect(request: ConnectRequest = ConnectRequest()) -> bytes:
    """NAT_CONNECT packet with sender block and connection options (269-byte payload)."""
    payload = (fixed_string(request.client_name, _NAME_FIELD)
               + version_bytes(request.client_version)
               + version_bytes(request.natnet_version)
               + bytes((1 if request.subscribed_data_only else 0,))
               + version_bytes(request.requested_version))
    return pack_packet(MessageId.NAT_CONNECT, payload)


def unpack_connect(payload: bytes) -> ConnectRequest:
    """Parse a NAT_CONNECT payload.

    Accepts an empty payload (plain ping), the 264-byte sender block, and the sender block
    followed by the connection options (269 bytes or more).
    """
    if len(payload) == 0:
        return ConnectRequest()
    r = ByteReader(payload, what='NAT_CONNECT')
    name = r.fixed_string(_NAME_FIELD, 'client name')
    client_version = NatNetVersion(*r.raw(4, 'client version'))
    natnet_version = NatNetVersion(*r.raw(4, 'client NatNet version'))
    subscribed = False
    requested = NatNetVersion(0, 0)
    if r.remaining >= 5:
        subscribed = r.raw(1, 'subscribed data only')[0] != 0
        requested = NatNetVersion(*r.raw(4, 'requested bitstream version'))
    return ConnectRequest(name, client_version, natnet_version, subscribed, requested)


@dataclass(frozen=True)
class ServerInfo:
    """NAT_SERVERINFO payload.

    Attributes:
        app_name: Server application name (Motive sends ``'Motive'``).
        app_version: Server application version.
        natnet_version: Bitstream version of the frames the server sends; drives all parsing.
        high_res_clock_frequency: Server clock in ticks per second (0 if not sent).
        data_port: Server data port.
        is_multicast: True if the server streams frames to a multicast group.
        multicast_group: The group address (dotted quad).
    """

    app_name: str
    app_version: NatNetVersion
    natnet_version: NatNetVersion
    high_res_clock_frequency: int = 0
    data_port: int = DEFAULT_DATA_PORT
    is_multicast: bool = False
    multicast_group: str = DEFAULT_MULTICAST_GROUP


def pack_server_info(info: ServerInfo) -> bytes:
    """NAT_SERVERINFO packet (279-byte payload)."""
    try:
        group = bytes(int(p) for p in info.multicast_group.split('.'))
    except ValueError:
        group = b''
    if len(group) != 4:
        raise NatNetProtocolError(f'multicast group {info.multicast_group!r} is not IPv4')
    payload = (fixed_string(info.app_name, _NAME_FIELD)
               + version_bytes(info.app_version) + version_bytes(info.natnet_version)
               + U64.pack(int(info.high_res_clock_frequency))
               + U16.pack(int(info.data_port))
               + bytes((1 if info.is_multicast else 0,)) + group)
    return pack_packet(MessageId.NAT_SERVERINFO, payload)


def unpack_server_info(payload: bytes) -> ServerInfo:
    """Parse a NAT_SERVERINFO payload (the extended fields are optional)."""
    r = ByteReader(payload, what='NAT_SERVERINFO')
    name = r.fixed_string(_NAME_FIELD, 'server name')
    app_version = NatNetVersion(*r.raw(4, 'server version'))
    natnet_version = NatNetVersion(*r.raw(4, 'NatNet version'))
    if r.remaining < _SERVER_INFO_BYTES - _SENDER_BYTES:
        return ServerInfo(name, app_version, natnet_version)
    frequency = r.u64('high resolution clock frequency')
    data_port = r.unpack(U16, 'data port')[0]
    is_multicast = r.raw(1, 'multicast flag')[0] != 0
    group = '.'.join(str(b) for b in r.raw(4, 'multicast group'))
    return ServerInfo(name, app_version, natnet_version, frequency, data_port, is_multicast,
                      group)


# ---------------------------------------------------------------------------------------------
# Small command packets
# ---------------------------------------------------------------------------------------------

def pack_keepalive() -> bytes:
    """NAT_KEEPALIVE: keeps a unicast subscription alive; no answer expected."""
    return pack_packet(MessageId.NAT_KEEPALIVE)


def pack_disconnect() -> bytes:
    """NAT_DISCONNECT: ends a unicast subscription."""
    return pack_packet(MessageId.NAT_DISCONNECT)


def pack_request_frame() -> bytes:
    """NAT_REQUEST_FRAMEOFDATA: asks for the latest frame on the command channel."""
    return pack_packet(MessageId.NAT_REQUEST_FRAMEOFDATA)


def pack_request_modeldef(types_mask: Optional[int] = None) -> bytes:
    """NAT_REQUEST_MODELDEF, optionally with a 4-byte mask of description types.

    Args:
        types_mask: None for the classic empty request, else a bit mask (bit n = type n,
            e.g. ``MODELDEF_MARKER_SETS | MODELDEF_RIGID_BODIES``). Some Motive 3.x releases
            were reported to answer only the masked form, so clients send both.
    """
    payload = b'' if types_mask is None else I32.pack(int(types_mask))
    return pack_packet(MessageId.NAT_REQUEST_MODELDEF, payload)


def unpack_request_modeldef(payload: bytes) -> Optional[int]:
    """The type mask of a NAT_REQUEST_MODELDEF, or None if absent (all types)."""
    if len(payload) < 4:
        return None
    return I32.unpack_from(payload, 0)[0]


def pack_echo_request(token: int) -> bytes:
    """NAT_ECHOREQUEST carrying an opaque 64-bit client token (e.g. a send time in ns)."""
    return pack_packet(MessageId.NAT_ECHOREQUEST, U64.pack(int(token) & (2 ** 64 - 1)))


def unpack_echo_request(payload: bytes) -> int:
    """The client token of a NAT_ECHOREQUEST."""
    return ByteReader(payload, what='NAT_ECHOREQUEST').u64('echo token')


def pack_echo_response(token: int, server_ticks: int) -> bytes:
    """NAT_ECHORESPONSE: the echoed token and the server clock (ticks) at reception."""
    return pack_packet(MessageId.NAT_ECHORESPONSE,
                       U64.pack(int(token) & (2 ** 64 - 1)) + U64.pack(int(server_ticks)))


def unpack_echo_response(payload: bytes) -> Tuple[int, int]:
    """``(token, server_ticks)`` of a NAT_ECHORESPONSE."""
    r = ByteReader(payload, what='NAT_ECHORESPONSE')
    return r.u64('echo token'), r.u64('server receive ticks')


def pack_request(command: str) -> bytes:
    """NAT_REQUEST carrying a text command (e.g. ``'Bitstream,3.1'``)."""
    return pack_packet(MessageId.NAT_REQUEST, cstring(command))


def _text(payload: bytes, what: str) -> str:
    raw = bytes(payload).split(b'\0', 1)[0]
    try:
        return raw.decode('utf-8')
    except UnicodeDecodeError:
        raise NatNetProtocolError(f'{what}: text is not UTF-8 at byte 4') from None


def unpack_request(payload: bytes) -> str:
    """The text command of a NAT_REQUEST."""
    return _text(payload, 'NAT_REQUEST')


@dataclass(frozen=True)
class Response:
    """A NAT_RESPONSE: Motive answers with a 4-byte int code or a NUL-terminated text."""

    code: Optional[int] = None
    text: Optional[str] = None


def pack_response_code(code: int) -> bytes:
    """NAT_RESPONSE with an int32 result (0 = success)."""
    return pack_packet(MessageId.NAT_RESPONSE, I32.pack(int(code)))


def pack_response_text(text: str) -> bytes:
    """NAT_RESPONSE with a text result."""
    raw = cstring(text)
    if len(raw) == 4:
        # A 4-byte payload means an int code on the wire; pad so it stays a text.
        raw += b'\0'
    return pack_packet(MessageId.NAT_RESPONSE, raw)


def unpack_response(payload: bytes) -> Response:
    """Parse a NAT_RESPONSE: 4 bytes are an int code, anything else a text."""
    if len(payload) == 4:
        return Response(code=I32.unpack_from(payload, 0)[0])
    return Response(text=_text(payload, 'NAT_RESPONSE'))


def pack_message_string(text: str) -> bytes:
    """NAT_MESSAGESTRING: free text from the server."""
    return pack_packet(MessageId.NAT_MESSAGESTRING, cstring(text))


def unpack_message_string(payload: bytes) -> str:
    """The text of a NAT_MESSAGESTRING."""
    return _text(payload, 'NAT_MESSAGESTRING')


def pack_unrecognized_request() -> bytes:
    """NAT_UNRECOGNIZED_REQUEST: the server's answer to a request it does not handle."""
    return pack_packet(MessageId.NAT_UNRECOGNIZED_REQUEST)


# ---------------------------------------------------------------------------------------------
# Motive axis conventions
# ---------------------------------------------------------------------------------------------
# Motive's default stream is right-handed Y-up. The rotation M = Rx(+90 deg),
#   M = [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
# takes Y-up coordinates to ENU: x_enu = x, y_enu = -z, z_enu = y. A body orientation R (body to
# world) becomes M R M^T, which keeps the body axes aligned with the world axes they had when the
# asset was created; for a unit quaternion that is the same rotation applied to its vector part,
# with the scalar part unchanged.

def yup_to_enu_position(p: Sequence[float]) -> Tuple[float, float, float]:
    """Y-up (Motive default) position to ENU: ``(x, -z, y)``."""
    return (float(p[0]), -float(p[2]), float(p[1]))


def yup_to_enu_quaternion(q: Sequence[float]) -> Tuple[float, float, float, float]:
    """Y-up orientation quaternion (x, y, z, w) to ENU: ``(qx, -qz, qy, qw)``."""
    return (float(q[0]), -float(q[2]), float(q[1]), float(q[3]))


def enu_to_yup_position(p: Sequence[float]) -> Tuple[float, float, float]:
    """ENU position to Y-up: ``(x, z, -y)`` (inverse of :func:`yup_to_enu_position`)."""
    return (float(p[0]), float(p[2]), -float(p[1]))


def enu_to_yup_quaternion(q: Sequence[float]) -> Tuple[float, float, float, float]:
    """ENU quaternion (x, y, z, w) to Y-up: ``(qx, qz, -qy, qw)``."""
    return (float(q[0]), float(q[2]), -float(q[1]), float(q[3]))
