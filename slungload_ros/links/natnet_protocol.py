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

Only the 3.x and 4.x families are accepted. Layouts were checked against OptiTrack's PacketClient
sample and the ``natnetsdk`` Python client; this module is an independent implementation.

Unpack functions raise :class:`NatNetProtocolError` (a :class:`SlungLoadError`) on truncated or
malformed input; the message names the field and its byte offset from the start of the packet.

Axes: Motive streams Y-up by default. :func:`yup_to_enu_position` and
:func:`yup_to_enu_quaternion` map a Y-up stream into the world ENU frame (see msg_docs/natnet.md).
"""

import math
import struct
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Optional, Sequence, Tuple

from slungload_ros.core.errors import SlungLoadError

__all__ = [
    'MessageId', 'DEFAULT_COMMAND_PORT', 'DEFAULT_DATA_PORT', 'DEFAULT_MULTICAST_GROUP',
    'MAX_PAYLOAD_BYTES', 'MODELDEF_MARKER_SETS', 'MODELDEF_RIGID_BODIES',
    'NatNetProtocolError', 'NatNetVersion', 'ConnectRequest', 'ServerInfo',
    'RigidBodyMarkerDescription', 'RigidBodyDescription', 'MarkerSetDescription',
    'ModelDefinitions', 'RigidBodySample', 'MarkerSetSample', 'MocapFrame', 'Response',
    'pack_packet', 'unpack_packet', 'pack_connect', 'unpack_connect', 'pack_server_info',
    'unpack_server_info', 'pack_request_modeldef', 'unpack_request_modeldef',
    'pack_model_definitions', 'unpack_model_definitions', 'pack_frame', 'unpack_frame',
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
_RIGID_BODY_BYTES = 4 + 12 + 16 + 4 + 2
_LABELED_MARKER_BYTES = 4 + 12 + 4 + 2 + 4
_TRACKING_VALID = 0x01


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

    @property
    def has_data_sizes(self) -> bool:
        """4.1+: frame data sets and model descriptions carry their byte size."""
        return self.key >= (4, 1)

    @property
    def has_precision_timestamp(self) -> bool:
        """4.1+: frames carry the precision (PTP) timestamp after the tick timestamps."""
        return self.key >= (4, 1)

    @property
    def has_assets(self) -> bool:
        """4.1+: frames carry an assets section after the skeletons."""
        return self.key >= (4, 1)

    @property
    def has_marker_names(self) -> bool:
        """4.0+: rigid body descriptions name each marker."""
        return self.key >= (4, 0)

    def as_bytes(self) -> bytes:
        """The 4 version bytes as sent on the wire."""
        return bytes((self.major, self.minor, self.build, self.revision))

    def __str__(self) -> str:
        return f'{self.major}.{self.minor}.{self.build}.{self.revision}'


# ---------------------------------------------------------------------------------------------
# Byte reader with bounds checks
# ---------------------------------------------------------------------------------------------

_I16 = struct.Struct('<h')
_U16 = struct.Struct('<H')
_I32 = struct.Struct('<i')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_F32 = struct.Struct('<f')
_F64 = struct.Struct('<d')
_VEC3 = struct.Struct('<3f')
_VEC4 = struct.Struct('<4f')
_HEADER = struct.Struct('<HH')
_RB_DATA = struct.Struct('<i3f4ffh')


class _Reader:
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

    def i16(self, name):
        return self.unpack(_I16, name)[0]

    def i32(self, name):
        return self.unpack(_I32, name)[0]

    def u32(self, name):
        return self.unpack(_U32, name)[0]

    def u64(self, name):
        return self.unpack(_U64, name)[0]

    def f32(self, name):
        return self.unpack(_F32, name)[0]

    def f64(self, name):
        return self.unpack(_F64, name)[0]

    def vec3(self, name):
        return self.unpack(_VEC3, name)

    def vec4(self, name):
        return self.unpack(_VEC4, name)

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


def _cstring(text: str) -> bytes:
    raw = text.encode('utf-8')
    if b'\0' in raw:
        raise NatNetProtocolError(f'name {text!r} contains a NUL byte')
    return raw + b'\0'


def _fixed_string(text: str, n: int) -> bytes:
    raw = text.encode('utf-8')[:n - 1]
    return raw + b'\0' * (n - len(raw))


def _version_bytes(version) -> bytes:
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
    payload = (_fixed_string(request.client_name, _NAME_FIELD)
               + _version_bytes(request.client_version)
               + _version_bytes(request.natnet_version)
               + bytes((1 if request.subscribed_data_only else 0,))
               + _version_bytes(request.requested_version))
    return pack_packet(MessageId.NAT_CONNECT, payload)


def unpack_connect(payload: bytes) -> ConnectRequest:
    """Parse a NAT_CONNECT payload.

    Accepts an empty payload (plain ping), the 264-byte sender block, and the sender block
    followed by the connection options (269 bytes or more).
    """
    if len(payload) == 0:
        return ConnectRequest()
    r = _Reader(payload, what='NAT_CONNECT')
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
    payload = (_fixed_string(info.app_name, _NAME_FIELD)
               + _version_bytes(info.app_version) + _version_bytes(info.natnet_version)
               + _U64.pack(int(info.high_res_clock_frequency))
               + _U16.pack(int(info.data_port))
               + bytes((1 if info.is_multicast else 0,)) + group)
    return pack_packet(MessageId.NAT_SERVERINFO, payload)


def unpack_server_info(payload: bytes) -> ServerInfo:
    """Parse a NAT_SERVERINFO payload (the extended fields are optional)."""
    r = _Reader(payload, what='NAT_SERVERINFO')
    name = r.fixed_string(_NAME_FIELD, 'server name')
    app_version = NatNetVersion(*r.raw(4, 'server version'))
    natnet_version = NatNetVersion(*r.raw(4, 'NatNet version'))
    if r.remaining < _SERVER_INFO_BYTES - _SENDER_BYTES:
        return ServerInfo(name, app_version, natnet_version)
    frequency = r.u64('high resolution clock frequency')
    data_port = r.unpack(_U16, 'data port')[0]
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
    payload = b'' if types_mask is None else _I32.pack(int(types_mask))
    return pack_packet(MessageId.NAT_REQUEST_MODELDEF, payload)


def unpack_request_modeldef(payload: bytes) -> Optional[int]:
    """The type mask of a NAT_REQUEST_MODELDEF, or None if absent (all types)."""
    if len(payload) < 4:
        return None
    return _I32.unpack_from(payload, 0)[0]


def pack_echo_request(token: int) -> bytes:
    """NAT_ECHOREQUEST carrying an opaque 64-bit client token (e.g. a send time in ns)."""
    return pack_packet(MessageId.NAT_ECHOREQUEST, _U64.pack(int(token) & (2 ** 64 - 1)))


def unpack_echo_request(payload: bytes) -> int:
    """The client token of a NAT_ECHOREQUEST."""
    return _Reader(payload, what='NAT_ECHOREQUEST').u64('echo token')


def pack_echo_response(token: int, server_ticks: int) -> bytes:
    """NAT_ECHORESPONSE: the echoed token and the server clock (ticks) at reception."""
    return pack_packet(MessageId.NAT_ECHORESPONSE,
                       _U64.pack(int(token) & (2 ** 64 - 1)) + _U64.pack(int(server_ticks)))


def unpack_echo_response(payload: bytes) -> Tuple[int, int]:
    """``(token, server_ticks)`` of a NAT_ECHORESPONSE."""
    r = _Reader(payload, what='NAT_ECHORESPONSE')
    return r.u64('echo token'), r.u64('server receive ticks')


def pack_request(command: str) -> bytes:
    """NAT_REQUEST carrying a text command (e.g. ``'Bitstream,3.1'``)."""
    return pack_packet(MessageId.NAT_REQUEST, _cstring(command))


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
    return pack_packet(MessageId.NAT_RESPONSE, _I32.pack(int(code)))


def pack_response_text(text: str) -> bytes:
    """NAT_RESPONSE with a text result."""
    raw = _cstring(text)
    if len(raw) == 4:
        # A 4-byte payload means an int code on the wire; pad so it stays a text.
        raw += b'\0'
    return pack_packet(MessageId.NAT_RESPONSE, raw)


def unpack_response(payload: bytes) -> Response:
    """Parse a NAT_RESPONSE: 4 bytes are an int code, anything else a text."""
    if len(payload) == 4:
        return Response(code=_I32.unpack_from(payload, 0)[0])
    return Response(text=_text(payload, 'NAT_RESPONSE'))


def pack_message_string(text: str) -> bytes:
    """NAT_MESSAGESTRING: free text from the server."""
    return pack_packet(MessageId.NAT_MESSAGESTRING, _cstring(text))


def unpack_message_string(payload: bytes) -> str:
    """The text of a NAT_MESSAGESTRING."""
    return _text(payload, 'NAT_MESSAGESTRING')


def pack_unrecognized_request() -> bytes:
    """NAT_UNRECOGNIZED_REQUEST: the server's answer to a request it does not handle."""
    return pack_packet(MessageId.NAT_UNRECOGNIZED_REQUEST)


# ---------------------------------------------------------------------------------------------
# Model definitions
# ---------------------------------------------------------------------------------------------

_DESC_MARKER_SET = 0
_DESC_RIGID_BODY = 1
_DESC_SKELETON = 2
_DESC_FORCE_PLATE = 3
_DESC_DEVICE = 4
_DESC_CAMERA = 5
_DESC_ASSET = 6


@dataclass(frozen=True)
class RigidBodyMarkerDescription:
    """One marker of a rigid body description.

    Attributes:
        position: Marker offset from the rigid body pivot, in m, in the streamed axes.
        active_label: Required active label (0 for passive markers).
        name: Marker name (NatNet 4.0+; empty before).
    """

    position: Tuple[float, float, float]
    active_label: int = 0
    name: str = ''


@dataclass(frozen=True)
class RigidBodyDescription:
    """A rigid body of NAT_MODELDEF.

    Attributes:
        name: Asset name in Motive.
        id: Streaming id (the id frames carry).
        parent_id: Parent id (-1 for none).
        offset: Pivot offset from the parent, in m.
        markers: Marker descriptions (NatNet 3.0+).
    """

    name: str
    id: int
    parent_id: int = -1
    offset: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    markers: Tuple[RigidBodyMarkerDescription, ...] = ()


@dataclass(frozen=True)
class MarkerSetDescription:
    """A marker set of NAT_MODELDEF: its name and its marker names."""

    name: str
    marker_names: Tuple[str, ...] = ()


@dataclass(frozen=True)
class ModelDefinitions:
    """The parts of NAT_MODELDEF this package uses.

    Attributes:
        marker_sets: Marker set descriptions.
        rigid_bodies: Rigid body descriptions.
        skipped: Number of other descriptions (skeletons, force plates, devices, cameras,
            assets) that were parsed over and left out.
    """

    marker_sets: Tuple[MarkerSetDescription, ...] = ()
    rigid_bodies: Tuple[RigidBodyDescription, ...] = ()
    skipped: int = 0

    def rigid_body_by_name(self, name: str) -> Optional[RigidBodyDescription]:
        """The rigid body called ``name``, or None."""
        for body in self.rigid_bodies:
            if body.name == name:
                return body
        return None

    def rigid_body_by_id(self, body_id: int) -> Optional[RigidBodyDescription]:
        """The rigid body with streaming id ``body_id``, or None."""
        for body in self.rigid_bodies:
            if body.id == body_id:
                return body
        return None


def _pack_marker_set_description(desc: MarkerSetDescription) -> bytes:
    out = _cstring(desc.name) + _I32.pack(len(desc.marker_names))
    for name in desc.marker_names:
        out += _cstring(name)
    return out


def _pack_rigid_body_description(desc: RigidBodyDescription, version: NatNetVersion) -> bytes:
    out = (_cstring(desc.name) + _I32.pack(int(desc.id)) + _I32.pack(int(desc.parent_id))
           + _VEC3.pack(*desc.offset))
    out += _I32.pack(len(desc.markers))
    for marker in desc.markers:
        out += _VEC3.pack(*marker.position)
    for marker in desc.markers:
        out += _I32.pack(int(marker.active_label))
    if version.has_marker_names:
        for marker in desc.markers:
            out += _cstring(marker.name)
    return out


def pack_model_definitions(defs: ModelDefinitions, version) -> bytes:
    """NAT_MODELDEF packet with the marker sets and rigid bodies of ``defs``."""
    version = NatNetVersion.parse(version).check_supported()
    entries = [(_DESC_MARKER_SET, _pack_marker_set_description(m)) for m in defs.marker_sets]
    entries += [(_DESC_RIGID_BODY, _pack_rigid_body_description(b, version))
                for b in defs.rigid_bodies]
    payload = _I32.pack(len(entries))
    for kind, body in entries:
        payload += _I32.pack(kind)
        if version.has_data_sizes:
            payload += _I32.pack(len(body))
        payload += body
    return pack_packet(MessageId.NAT_MODELDEF, payload)


def _read_marker_set_description(r: _Reader) -> MarkerSetDescription:
    name = r.cstring('marker set name')
    n = r.count('marker set marker count', 1)
    return MarkerSetDescription(name, tuple(r.cstring('marker name') for _ in range(n)))


def _read_rigid_body_description(r: _Reader, version: NatNetVersion) -> RigidBodyDescription:
    name = r.cstring('rigid body name')
    body_id = r.i32('rigid body id')
    parent = r.i32('rigid body parent id')
    offset = r.vec3('rigid body offset')
    n = r.count('rigid body marker count', 16)
    positions = [r.vec3('marker offset') for _ in range(n)]
    labels = [r.i32('marker active label') for _ in range(n)]
    names = [r.cstring('marker name') for _ in range(n)] if version.has_marker_names \
        else [''] * n
    markers = tuple(RigidBodyMarkerDescription(p, a, m)
                    for p, a, m in zip(positions, labels, names))
    return RigidBodyDescription(name, body_id, parent, offset, markers)


def _skip_description(r: _Reader, kind: int, version: NatNetVersion):
    """Parse over a description this package does not use (NatNet 3.x/4.0: no sizes)."""
    if kind == _DESC_SKELETON:
        r.cstring('skeleton name')
        r.i32('skeleton id')
        for _ in range(r.count('skeleton bone count', 28)):
            _read_rigid_body_description(r, version)
    elif kind == _DESC_FORCE_PLATE:
        r.i32('force plate id')
        r.cstring('force plate serial')
        r.skip(4 * (2 + 3 + 144 + 12), 'force plate geometry')
        r.skip(8, 'force plate types')
        for _ in range(r.count('force plate channel count', 1)):
            r.cstring('force plate channel name')
    elif kind == _DESC_DEVICE:
        r.i32('device id')
        r.cstring('device name')
        r.cstring('device serial')
        r.skip(8, 'device types')
        for _ in range(r.count('device channel count', 1)):
            r.cstring('device channel name')
    elif kind == _DESC_CAMERA:
        r.cstring('camera name')
        r.skip(28, 'camera pose')
    else:
        r.fail(f'unknown description type {kind}', r.pos - 4)


def unpack_model_definitions(payload: bytes, version) -> ModelDefinitions:
    """Parse a NAT_MODELDEF payload with the layout of ``version``.

    Marker sets and rigid bodies are returned; other description types are parsed over
    (3.x/4.0) or skipped by their byte size (4.1+) and counted in ``skipped``.
    """
    version = NatNetVersion.parse(version).check_supported()
    r = _Reader(payload, what='NAT_MODELDEF')
    n = r.count('description count', 4 + (4 if version.has_data_sizes else 0))
    marker_sets, rigid_bodies, skipped = [], [], 0
    for _ in range(n):
        kind = r.i32('description type')
        if version.has_data_sizes:
            size = r.size('description size')
            start = r.pos
            if kind == _DESC_MARKER_SET:
                marker_sets.append(_read_marker_set_description(r))
            elif kind == _DESC_RIGID_BODY:
                rigid_bodies.append(_read_rigid_body_description(r, version))
            else:
                r.skip(size, f'description type {kind}')
                skipped += 1
            r.end_section(f'description type {kind}', start, size)
        elif kind == _DESC_MARKER_SET:
            marker_sets.append(_read_marker_set_description(r))
        elif kind == _DESC_RIGID_BODY:
            rigid_bodies.append(_read_rigid_body_description(r, version))
        else:
            _skip_description(r, kind, version)
            skipped += 1
    if r.remaining:
        r.fail(f'{r.remaining} trailing bytes after {n} descriptions')
    return ModelDefinitions(tuple(marker_sets), tuple(rigid_bodies), skipped)


# ---------------------------------------------------------------------------------------------
# Frames
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RigidBodySample:
    """One rigid body in one frame.

    Attributes:
        id: Streaming id.
        name: Asset name, from the model definitions ('' where unknown).
        position: Pivot position in m (axes: as streamed, or ENU after client conversion).
        quaternion_xyzw: Orientation, body to world, as (x, y, z, w).
        tracking_valid: Params bit 0x01: Motive tracked the body in this frame. When False the
            pose is not a measurement and must not be used as one.
        mean_error: Mean marker error, in m.
    """

    id: int
    name: str
    position: Tuple[float, float, float]
    quaternion_xyzw: Tuple[float, float, float, float]
    tracking_valid: bool
    mean_error: float = 0.0


@dataclass(frozen=True)
class MarkerSetSample:
    """One marker set in one frame: its name and marker positions (m)."""

    name: str
    positions: Tuple[Tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class MocapFrame:
    """One NAT_FRAMEOFDATA.

    Attributes:
        frame_number: Motive frame counter.
        timestamp_s: Motive frame timestamp, in s (double since NatNet 2.7).
        bodies: Rigid bodies.
        marker_sets: Marker sets (may be empty).
        timecode: SMPTE timecode (packed), 0 when none.
        timecode_sub: Timecode subframe.
        camera_mid_exposure_ticks: Server clock at camera mid-exposure, ticks.
        camera_data_received_ticks: Server clock when camera data reached Motive, ticks.
        transmit_ticks: Server clock when the frame was sent, ticks.
        precision_timestamp_s: Precision (PTP) timestamp, whole s (4.1+, 0 when none).
        precision_timestamp_frac: Precision timestamp fraction (4.1+).
        params: Frame flags (0x01 recording, 0x02 tracked models changed).
        clock_frequency_hz: Server clock frequency from NAT_SERVERINFO (0 = unknown).
        received_time: Receiver wall clock (the ``time.time()`` clock) when the datagram
            arrived, in s: the kernel's receive timestamp on Linux (``SO_TIMESTAMPNS``), else
            the time it was read; None for frames not received from a socket.
    """

    frame_number: int
    timestamp_s: float
    bodies: Tuple[RigidBodySample, ...] = ()
    marker_sets: Tuple[MarkerSetSample, ...] = ()
    timecode: int = 0
    timecode_sub: int = 0
    camera_mid_exposure_ticks: int = 0
    camera_data_received_ticks: int = 0
    transmit_ticks: int = 0
    precision_timestamp_s: int = 0
    precision_timestamp_frac: int = 0
    params: int = 0
    clock_frequency_hz: int = 0
    received_time: Optional[float] = field(default=None, compare=False)

    @property
    def is_recording(self) -> bool:
        """Motive is recording this frame."""
        return bool(self.params & 0x01)

    @property
    def tracked_models_changed(self) -> bool:
        """The list of tracked assets changed: model definitions should be requested again."""
        return bool(self.params & 0x02)

    def _ticks_to_s(self, later: int, earlier: int) -> Optional[float]:
        if self.clock_frequency_hz <= 0 or earlier == 0 or later < earlier:
            return None
        return (later - earlier) / self.clock_frequency_hz

    @property
    def camera_latency_s(self) -> Optional[float]:
        """Mid-exposure to data received by Motive, in s (None if unknown)."""
        return self._ticks_to_s(self.camera_data_received_ticks, self.camera_mid_exposure_ticks)

    @property
    def software_latency_s(self) -> Optional[float]:
        """Data received to transmit (Motive processing), in s (None if unknown)."""
        return self._ticks_to_s(self.transmit_ticks, self.camera_data_received_ticks)

    @property
    def server_latency_s(self) -> Optional[float]:
        """Mid-exposure to transmit: the latency the server adds, in s (None if unknown)."""
        return self._ticks_to_s(self.transmit_ticks, self.camera_mid_exposure_ticks)

    def body(self, key) -> Optional[RigidBodySample]:
        """The body with this name (str) or id (int), or None."""
        for sample in self.bodies:
            if (isinstance(key, str) and sample.name == key) or sample.id == key:
                return sample
        return None


def _section(version: NatNetVersion, count: int, body: bytes) -> bytes:
    out = _I32.pack(count)
    if version.has_data_sizes:
        out += _I32.pack(len(body))
    return out + body


def pack_frame(frame: MocapFrame, version) -> bytes:
    """NAT_FRAMEOFDATA packet in the layout of ``version``.

    Marker sets and rigid bodies come from ``frame``; legacy markers, skeletons, assets,
    labelled markers, force plates and devices are sent as empty data sets.
    """
    version = NatNetVersion.parse(version).check_supported()
    out = bytearray(_I32.pack(int(frame.frame_number)))
    marker_sets = b''.join(
        _cstring(m.name) + _I32.pack(len(m.positions))
        + b''.join(_VEC3.pack(*p) for p in m.positions) for m in frame.marker_sets)
    out += _section(version, len(frame.marker_sets), marker_sets)
    out += _section(version, 0, b'')  # legacy unlabelled markers
    bodies = b''.join(
        _RB_DATA.pack(int(b.id), *b.position, *b.quaternion_xyzw, float(b.mean_error),
                      _TRACKING_VALID if b.tracking_valid else 0) for b in frame.bodies)
    out += _section(version, len(frame.bodies), bodies)
    out += _section(version, 0, b'')  # skeletons
    if version.has_assets:
        out += _section(version, 0, b'')
    out += _section(version, 0, b'')  # labelled markers
    out += _section(version, 0, b'')  # force plates
    out += _section(version, 0, b'')  # devices
    out += _U32.pack(int(frame.timecode)) + _U32.pack(int(frame.timecode_sub))
    out += _F64.pack(float(frame.timestamp_s))
    out += _U64.pack(int(frame.camera_mid_exposure_ticks))
    out += _U64.pack(int(frame.camera_data_received_ticks))
    out += _U64.pack(int(frame.transmit_ticks))
    if version.has_precision_timestamp:
        out += _U32.pack(int(frame.precision_timestamp_s))
        out += _U32.pack(int(frame.precision_timestamp_frac))
    out += _I16.pack(int(frame.params))
    out += _I32.pack(0)  # end-of-data tag
    return pack_packet(MessageId.NAT_FRAMEOFDATA, bytes(out))


def _skip_channels(r: _Reader, what: str):
    """Force plate / device data: id, channel count, per channel a frame count and floats."""
    r.i32(f'{what} id')
    for _ in range(r.count(f'{what} channel count', 4)):
        r.skip(4 * r.count(f'{what} channel frame count', 4), f'{what} channel data')


def unpack_frame(payload: bytes, version, clock_frequency_hz: int = 0,
                 received_time: Optional[float] = None) -> MocapFrame:
    """Parse a NAT_FRAMEOFDATA payload with the layout of ``version``.

    Args:
        payload: The payload (after the 4-byte header).
        version: The bitstream version the server announced.
        clock_frequency_hz: Server clock frequency, copied into the frame.
        received_time: Receive time, copied into the frame.

    Raises:
        NatNetProtocolError: On truncation, impossible counts, a 4.1 data set whose size does
            not match its content, or bytes left after the end-of-data tag.
    """
    version = NatNetVersion.parse(version).check_supported()
    sized = version.has_data_sizes
    r = _Reader(payload, what='NAT_FRAMEOFDATA')
    frame_number = r.i32('frame number')

    n = r.count('marker set count', 5)
    size = r.size('marker set bytes') if sized else 0
    start = r.pos
    marker_sets = []
    for _ in range(n):
        name = r.cstring('marker set name')
        m = r.count('marker count', 12)
        marker_sets.append(MarkerSetSample(name, tuple(r.vec3('marker') for _ in range(m))))
    if sized:
        r.end_section('marker sets', start, size)

    n = r.count('legacy marker count', 12)
    size = r.size('legacy marker bytes') if sized else 0
    start = r.pos
    r.skip(12 * n, 'legacy markers')
    if sized:
        r.end_section('legacy markers', start, size)

    n = r.count('rigid body count', _RIGID_BODY_BYTES)
    size = r.size('rigid body bytes') if sized else 0
    start = r.pos
    bodies = []
    for _ in range(n):
        body_id, px, py, pz, qx, qy, qz, qw, error, params = r.unpack(_RB_DATA, 'rigid body')
        bodies.append(RigidBodySample(body_id, '', (px, py, pz), (qx, qy, qz, qw),
                                      bool(params & _TRACKING_VALID), error))
    if sized:
        r.end_section('rigid bodies', start, size)

    n = r.count('skeleton count', 8)
    if sized:
        r.skip(r.size('skeleton bytes'), 'skeletons')
    else:
        for _ in range(n):
            r.i32('skeleton id')
            r.skip(_RIGID_BODY_BYTES * r.count('skeleton bone count', _RIGID_BODY_BYTES),
                   'skeleton bones')

    if version.has_assets:
        r.count('asset count', 0)
        r.skip(r.size('asset bytes'), 'assets')

    n = r.count('labeled marker count', _LABELED_MARKER_BYTES)
    if sized:
        r.skip(r.size('labeled marker bytes'), 'labeled markers')
    else:
        r.skip(_LABELED_MARKER_BYTES * n, 'labeled markers')

    for what in ('force plate', 'device'):
        n = r.count(f'{what} count', 8)
        if sized:
            r.skip(r.size(f'{what} bytes'), f'{what}s')
        else:
            for _ in range(n):
                _skip_channels(r, what)

    timecode = r.u32('timecode')
    timecode_sub = r.u32('timecode subframe')
    timestamp = r.f64('timestamp')
    mid_exposure = r.u64('camera mid-exposure timestamp')
    data_received = r.u64('camera data received timestamp')
    transmit = r.u64('transmit timestamp')
    precision_s = precision_frac = 0
    if version.has_precision_timestamp:
        precision_s = r.u32('precision timestamp seconds')
        precision_frac = r.u32('precision timestamp fraction')
    params = r.i16('frame params')
    if r.remaining not in (0, 4):
        r.fail(f'{r.remaining} trailing bytes after the frame params (end tag is 4)')
    if not math.isfinite(timestamp):
        r.fail(f'non-finite timestamp {timestamp}')
    return MocapFrame(frame_number, timestamp, tuple(bodies), tuple(marker_sets), timecode,
                      timecode_sub, mid_exposure, data_received, transmit, precision_s,
                      precision_frac, params, int(clock_frequency_hz), received_time)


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
