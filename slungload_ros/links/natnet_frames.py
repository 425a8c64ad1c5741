"""NatNet NAT_FRAMEOFDATA: one motion-capture frame (rigid bodies, marker sets, timestamps).

Pack and unpack, no sockets, no ROS. Layouts by bitstream version as described in
:mod:`slungload_ros.links.natnet_protocol`: 3.0 adds the high-resolution timestamps, 4.1
prefixes every data set by its byte size and adds the precision (PTP) timestamp.
"""

from dataclasses import dataclass, field
import math
from typing import Optional, Tuple

from .natnet_protocol import (ByteReader, F64, I16, I32, LABELED_MARKER_BYTES, MessageId,
                              NatNetVersion, RB_DATA, RIGID_BODY_BYTES, TRACKING_VALID, U32, U64,
                              VEC3, cstring, pack_packet)

__all__ = ['RigidBodySample', 'MarkerSetSample', 'MocapFrame', 'pack_frame', 'unpack_frame']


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


#: The frame's clock fields after the data sets, in wire order: (:class:`MocapFrame`
#: attribute, layout, name in a truncation message).
_CLOCK_FIELDS = (
    ('timecode', U32, 'timecode'),
    ('timecode_sub', U32, 'timecode subframe'),
    ('timestamp_s', F64, 'timestamp'),
    ('camera_mid_exposure_ticks', U64, 'camera mid-exposure timestamp'),
    ('camera_data_received_ticks', U64, 'camera data received timestamp'),
    ('transmit_ticks', U64, 'transmit timestamp'),
)
#: 4.1+: the precision (PTP) timestamp that follows them (whole seconds, fraction).
_PRECISION_FIELDS = (
    ('precision_timestamp_s', U32, 'precision timestamp seconds'),
    ('precision_timestamp_frac', U32, 'precision timestamp fraction'),
)


def _clock_fields(version: NatNetVersion) -> tuple:
    """The clock fields of a ``version`` frame, as :func:`pack_frame` and the reader see them."""
    return _CLOCK_FIELDS + (_PRECISION_FIELDS if version.has_precision_timestamp else ())


def _section(version: NatNetVersion, count: int, body: bytes) -> bytes:
    out = I32.pack(count)
    if version.has_data_sizes:
        out += I32.pack(len(body))
    return out + body


def pack_frame(frame: MocapFrame, version) -> bytes:
    """NAT_FRAMEOFDATA packet in the layout of ``version``.

    Marker sets and rigid bodies come from ``frame``; legacy markers, skeletons, assets,
    labelled markers, force plates and devices are sent as empty data sets.
    """
    version = NatNetVersion.parse(version).check_supported()
    out = bytearray(I32.pack(int(frame.frame_number)))
    marker_sets = b''.join(
        cstring(m.name) + I32.pack(len(m.positions))
        + b''.join(VEC3.pack(*p) for p in m.positions) for m in frame.marker_sets)
    out += _section(version, len(frame.marker_sets), marker_sets)
    out += _section(version, 0, b'')  # legacy unlabelled markers
    bodies = b''.join(
        RB_DATA.pack(int(b.id), *b.position, *b.quaternion_xyzw, float(b.mean_error),
                     TRACKING_VALID if b.tracking_valid else 0) for b in frame.bodies)
    out += _section(version, len(frame.bodies), bodies)
    out += _section(version, 0, b'')  # skeletons
    if version.has_assets:
        out += _section(version, 0, b'')
    out += _section(version, 0, b'')  # labelled markers
    out += _section(version, 0, b'')  # force plates
    out += _section(version, 0, b'')  # devices
    for name, fmt, _ in _clock_fields(version):
        value = getattr(frame, name)
        out += fmt.pack(float(value) if fmt is F64 else int(value))
    out += I16.pack(int(frame.params))
    out += I32.pack(0)  # end-of-data tag
    return pack_packet(MessageId.NAT_FRAMEOFDATA, bytes(out))


def _skip_channels(r: ByteReader, what: str):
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
    r = ByteReader(payload, what='NAT_FRAMEOFDATA')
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

    n = r.count('rigid body count', RIGID_BODY_BYTES)
    size = r.size('rigid body bytes') if sized else 0
    start = r.pos
    bodies = []
    for _ in range(n):
        body_id, px, py, pz, qx, qy, qz, qw, error, params = r.unpack(RB_DATA, 'rigid body')
        bodies.append(RigidBodySample(body_id, '', (px, py, pz), (qx, qy, qz, qw),
                                      bool(params & TRACKING_VALID), error))
    if sized:
        r.end_section('rigid bodies', start, size)

    n = r.count('skeleton count', 8)
    if sized:
        r.skip(r.size('skeleton bytes'), 'skeletons')
    else:
        for _ in range(n):
            r.i32('skeleton id')
            r.skip(RIGID_BODY_BYTES * r.count('skeleton bone count', RIGID_BODY_BYTES),
                   'skeleton bones')

    if version.has_assets:
        r.count('asset count', 0)
        r.skip(r.size('asset bytes'), 'assets')

    n = r.count('labeled marker count', LABELED_MARKER_BYTES)
    if sized:
        r.skip(r.size('labeled marker bytes'), 'labeled markers')
    else:
        r.skip(LABELED_MARKER_BYTES * n, 'labeled markers')

    for what in ('force plate', 'device'):
        n = r.count(f'{what} count', 8)
        if sized:
            r.skip(r.size(f'{what} bytes'), f'{what}s')
        else:
            for _ in range(n):
                _skip_channels(r, what)

    clock = {name: r.unpack(fmt, what)[0] for name, fmt, what in _clock_fields(version)}
    params = r.i16('frame params')
    if r.remaining not in (0, 4):
        r.fail(f'{r.remaining} trailing bytes after the frame params (end tag is 4)')
    if not math.isfinite(clock['timestamp_s']):
        r.fail(f'non-finite timestamp {clock["timestamp_s"]}')
    return MocapFrame(frame_number, bodies=tuple(bodies), marker_sets=tuple(marker_sets),
                      params=params, clock_frequency_hz=int(clock_frequency_hz),
                      received_time=received_time, **clock)
