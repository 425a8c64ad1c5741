"""MAVLink 2 frames <-> UDP datagrams, with signing; shared by the endpoint and the vehicle.

Each datagram is parsed on its own (a frame cut off at its end is counted, not carried into
the next datagram), and with a key every frame is signed and every received one must carry
a valid signature whose timestamp is checked only after the signature (so a forged frame
cannot move the replay window). The ground station's endpoint and the simulated vehicle use
the same codec, so both ends check the same way. ROS-free.
"""

from dataclasses import dataclass, field
import hashlib
import hmac
import logging
import threading
import time
from typing import Any, List, Optional

from pymavlink.dialects.v20 import common as mavlink2

from ..core.errors import ParameterError
from .mavlink_messages import RxCounters

_log = logging.getLogger(__name__)

__all__ = ['DatagramResult', 'MavlinkCodec', 'load_signing_key']

_SIGNING_EPOCH = 1420070400  # 2015-01-01T00:00:00Z, the MAVLink signing time origin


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

    @classmethod
    def for_link(cls, source_system: int, source_component: int, key_file: str,
                 link_id: int, key_param: str) -> 'MavlinkCodec':
        """A codec that signs with the key in ``key_file`` ('' = signing off).

        Args:
            source_system, source_component: Own MAVLink ids.
            key_file: Path of the 32-byte key (raw or 64 hex digits), or ''.
            link_id: Link id of own signatures.
            key_param: The parameter that named ``key_file`` (for the error message).

        Raises:
            ParameterError: Naming ``key_param`` if the key file is unusable.
        """
        key = load_signing_key(key_file, key_param) if key_file else None
        return cls(source_system, source_component, key, link_id)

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
