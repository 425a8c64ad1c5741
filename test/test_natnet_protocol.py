"""NatNet packet framing: round trips for 3.x and 4.x, exact layouts, errors, axis conventions."""

import math
import struct

import numpy as np
import pytest

from slungload_ros.core.errors import SlungLoadError
from slungload_ros.links import natnet_protocol as nn
from slungload_ros.links import natnet_frames as nf
from slungload_ros.links import natnet_models as nm
from slungload_ros.links.natnet_protocol import (ConnectRequest, MessageId, NatNetProtocolError,
                                                 NatNetVersion, ServerInfo)
from slungload_ros.links.natnet_frames import MarkerSetSample, MocapFrame, RigidBodySample
from slungload_ros.links.natnet_models import (MarkerSetDescription, ModelDefinitions,
                                               RigidBodyDescription, RigidBodyMarkerDescription)

VERSIONS = ['3.0', '3.1', '4.0', '4.1']


def _frame(precision=True):
    # Values exactly representable in float32, so round trips compare with ==.
    return MocapFrame(
        frame_number=123456, timestamp_s=98.765432109876,
        bodies=(RigidBodySample(1, '', (1.5, 2.25, -3.125), (0.0, 0.0, 0.6, 0.8), True, 0.0005),
                RigidBodySample(2, '', (0.5, 1.0, -1.0), (0.5, 0.5, 0.5, 0.5), False, 0.25)),
        marker_sets=(MarkerSetSample('quad', ((0.5, 0.25, 0.125), (1.0, 2.0, 3.0))),
                     MarkerSetSample('all', ())),
        timecode=0x01020304, timecode_sub=7, camera_mid_exposure_ticks=10_000_000_000,
        camera_data_received_ticks=10_000_040_000, transmit_ticks=10_000_050_000,
        precision_timestamp_s=1_700_000_000 if precision else 0,
        precision_timestamp_frac=12345 if precision else 0, params=0x02,
        clock_frequency_hz=10_000_000)


def _f32(x):
    return struct.unpack('<f', struct.pack('<f', x))[0]


def _as_float32(frame):
    bodies = tuple(RigidBodySample(b.id, b.name, tuple(map(_f32, b.position)),
                                   tuple(map(_f32, b.quaternion_xyzw)), b.tracking_valid,
                                   _f32(b.mean_error)) for b in frame.bodies)
    return MocapFrame(**{**vars(frame), 'bodies': bodies})


@pytest.mark.parametrize('version', VERSIONS)
def test_frame_round_trip(version):
    v = NatNetVersion.parse(version)
    frame = _frame(precision=v.has_precision_timestamp)
    packet = nf.pack_frame(frame, version)
    message_id, payload = nn.unpack_packet(packet)
    assert message_id == MessageId.NAT_FRAMEOFDATA
    assert struct.unpack_from('<H', packet, 2)[0] == len(packet) - 4
    back = nf.unpack_frame(payload, version, clock_frequency_hz=10_000_000)
    assert back == _as_float32(frame)
    assert back.bodies[0].tracking_valid and not back.bodies[1].tracking_valid
    assert back.tracked_models_changed and not back.is_recording


def test_precision_timestamp_only_in_4_1():
    frame = _frame(precision=True)
    for version in ('3.1', '4.0'):
        back = nf.unpack_frame(nn.unpack_packet(nf.pack_frame(frame, version))[1], version)
        assert back.precision_timestamp_s == 0 and back.precision_timestamp_frac == 0
    back = nf.unpack_frame(nn.unpack_packet(nf.pack_frame(frame, '4.1'))[1], '4.1')
    assert back.precision_timestamp_s == 1_700_000_000


def test_frame_layout_3_1_byte_by_byte():
    body = RigidBodySample(7, '', (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), True, 0.5)
    frame = MocapFrame(42, 1.5, (body,), camera_mid_exposure_ticks=1, camera_data_received_ticks=2,
                       transmit_ticks=3, params=1)
    payload = nn.unpack_packet(nf.pack_frame(frame, '3.1'))[1]
    expected = (struct.pack('<i', 42) + struct.pack('<i', 0) + struct.pack('<i', 0)
                + struct.pack('<i', 1) + struct.pack('<i3f4ffh', 7, 1, 2, 3, 0, 0, 0, 1, 0.5, 1)
                + struct.pack('<i', 0)  # skeletons
                + struct.pack('<i', 0)  # labelled markers
                + struct.pack('<i', 0) + struct.pack('<i', 0)  # force plates, devices
                + struct.pack('<IIdQQQh', 0, 0, 1.5, 1, 2, 3, 1) + struct.pack('<i', 0))
    assert payload == expected


def test_frame_layout_4_1_has_counts_and_byte_sizes():
    body = RigidBodySample(7, '', (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), True, 0.5)
    frame = MocapFrame(42, 1.5, (body, body))
    payload = nn.unpack_packet(nf.pack_frame(frame, '4.1'))[1]
    rb = struct.pack('<i3f4ffh', 7, 1, 2, 3, 0, 0, 0, 1, 0.5, 1)
    expected = (struct.pack('<i', 42)
                + struct.pack('<ii', 0, 0)            # marker sets: count, bytes
                + struct.pack('<ii', 0, 0)            # legacy markers
                + struct.pack('<ii', 2, 2 * 38) + rb + rb
                + struct.pack('<ii', 0, 0)            # skeletons
                + struct.pack('<ii', 0, 0)            # assets (4.1+)
                + struct.pack('<ii', 0, 0)            # labelled markers
                + struct.pack('<ii', 0, 0) + struct.pack('<ii', 0, 0)
                + struct.pack('<IIdQQQIIh', 0, 0, 1.5, 0, 0, 0, 0, 0, 0) + struct.pack('<i', 0))
    assert payload == expected


def test_layouts_are_not_interchangeable():
    frame = _frame()
    with pytest.raises(NatNetProtocolError):
        nf.unpack_frame(nn.unpack_packet(nf.pack_frame(frame, '3.1'))[1], '4.1')
    with pytest.raises(NatNetProtocolError):
        nf.unpack_frame(nn.unpack_packet(nf.pack_frame(frame, '4.1'))[1], '3.1')


def test_frame_without_end_tag_and_with_other_data_sets_3_1():
    """A 3.x frame with skeletons, labelled markers, force plates and devices parses over them."""
    rb = struct.pack('<i3f4ffh', 3, 1, 2, 3, 0, 0, 0, 1, 0.001, 1)
    payload = (struct.pack('<i', 9)
               + struct.pack('<i', 1) + b'set\0' + struct.pack('<i', 1)
               + struct.pack('<3f', 1, 2, 3)
               + struct.pack('<i', 2) + struct.pack('<6f', 0, 0, 0, 1, 1, 1)
               + struct.pack('<i', 1) + rb
               + struct.pack('<i', 1) + struct.pack('<ii', 5, 2) + rb + rb
               + struct.pack('<i', 2) + struct.pack('<i3ffhf', 1, 0, 0, 0, 0.01, 0, 0.0) * 2
               + struct.pack('<i', 1) + struct.pack('<ii', 1, 2)
               + struct.pack('<i2f', 2, 1, 2) + struct.pack('<i', 0)
               + struct.pack('<i', 1) + struct.pack('<ii', 4, 1) + struct.pack('<if', 1, 5.0)
               + struct.pack('<IIdQQQh', 0, 0, 2.0, 5, 6, 7, 0))
    frame = nf.unpack_frame(payload, '3.1')
    assert frame.frame_number == 9 and [b.id for b in frame.bodies] == [3]
    assert frame.marker_sets == (MarkerSetSample('set', ((1.0, 2.0, 3.0),)),)
    assert frame.transmit_ticks == 7


def test_4_1_skips_unknown_sections_by_size_and_checks_declared_sizes():
    rb = struct.pack('<i3f4ffh', 3, 1, 2, 3, 0, 0, 0, 1, 0.001, 1)
    head = struct.pack('<i', 9) + struct.pack('<ii', 0, 0) + struct.pack('<ii', 0, 0)
    tail = (struct.pack('<ii', 1, 13) + b'x' * 13          # skeleton bytes skipped by size
            + struct.pack('<ii', 2, 5) + b'y' * 5          # assets
            + struct.pack('<ii', 0, 0) + struct.pack('<ii', 0, 0) + struct.pack('<ii', 0, 0)
            + struct.pack('<IIdQQQIIh', 0, 0, 2.0, 5, 6, 7, 8, 9, 0))
    frame = nf.unpack_frame(head + struct.pack('<ii', 1, 38) + rb + tail, '4.1')
    assert frame.bodies[0].id == 3 and frame.precision_timestamp_frac == 9
    with pytest.raises(NatNetProtocolError, match='declared 39 bytes but holds 38'):
        nf.unpack_frame(head + struct.pack('<ii', 1, 39) + rb + b'\0' + tail, '4.1')


def _defs(with_names):
    markers = (RigidBodyMarkerDescription((0.125, 0.0, 0.5), 0, 'quad_1' if with_names else ''),
               RigidBodyMarkerDescription((-0.25, 0.0, 0.5), 3, 'quad_2' if with_names else ''))
    return ModelDefinitions(
        marker_sets=(MarkerSetDescription('quad', ('quad_1', 'quad_2')),
                     MarkerSetDescription('all', ())),
        rigid_bodies=(RigidBodyDescription('quad', 1, -1, (0.0, 0.0, 0.0), markers),
                      RigidBodyDescription('load', 2, 1, (0.5, -1.0, 2.0), ())))


@pytest.mark.parametrize('version', VERSIONS)
def test_model_definitions_round_trip(version):
    v = NatNetVersion.parse(version)
    packet = nm.pack_model_definitions(_defs(with_names=True), version)
    message_id, payload = nn.unpack_packet(packet)
    assert message_id == MessageId.NAT_MODELDEF
    back = nm.unpack_model_definitions(payload, version)
    assert back == _defs(with_names=v.has_marker_names)
    assert back.rigid_body_by_name('load').id == 2 and back.rigid_body_by_id(1).name == 'quad'
    assert back.rigid_body_by_name('nope') is None


def test_model_definitions_4_1_layout_has_type_and_size():
    defs = ModelDefinitions(rigid_bodies=(RigidBodyDescription('b', 5),))
    payload = nn.unpack_packet(nm.pack_model_definitions(defs, '4.1'))[1]
    body = b'b\0' + struct.pack('<ii3fi', 5, -1, 0, 0, 0, 0)
    assert payload == struct.pack('<iii', 1, 1, len(body)) + body
    payload = nn.unpack_packet(nm.pack_model_definitions(defs, '3.1'))[1]
    assert payload == struct.pack('<ii', 1, 1) + body


def test_model_definitions_skip_other_types():
    rb = b'bone\0' + struct.pack('<ii3fi', 4, -1, 0, 0, 0, 0)
    camera = b'cam\0' + struct.pack('<7f', 1, 2, 3, 0, 0, 0, 1)
    device = (struct.pack('<i', 3) + b'dev\0' + b'sn\0' + struct.pack('<iii', 1, 2, 2)
              + b'c1\0c2\0')
    force_plate = (struct.pack('<i', 8) + b'fp\0' + bytes(4 * (2 + 3 + 144 + 12))
                   + struct.pack('<iii', 0, 0, 1) + b'ch\0')
    skeleton = b'skel\0' + struct.pack('<ii', 9, 1) + rb
    body = b'quad\0' + struct.pack('<ii3fi', 1, -1, 0, 0, 0, 0)
    payload = (struct.pack('<i', 5) + struct.pack('<i', 2) + skeleton + struct.pack('<i', 5)
               + camera + struct.pack('<i', 4) + device + struct.pack('<i', 3) + force_plate
               + struct.pack('<i', 1) + body)
    defs = nm.unpack_model_definitions(payload, '3.1')
    assert defs.skipped == 4 and [b.name for b in defs.rigid_bodies] == ['quad']
    with pytest.raises(NatNetProtocolError, match='unknown description type 6'):
        nm.unpack_model_definitions(struct.pack('<ii', 1, 6) + b'\0' * 8, '3.1')
    # 4.1: any type, known or not, can be skipped by its size.
    payload = (struct.pack('<i', 2) + struct.pack('<ii', 6, 3) + b'abc'
               + struct.pack('<ii', 1, len(body)) + body)
    defs = nm.unpack_model_definitions(payload, '4.1')
    assert defs.skipped == 1 and defs.rigid_bodies[0].name == 'quad'


def test_server_info_round_trip_and_short_form():
    info = ServerInfo('Motive', NatNetVersion(3, 1, 2, 3), NatNetVersion(4, 1), 10_000_000,
                      1511, True, '239.255.42.99')
    packet = nn.pack_server_info(info)
    message_id, payload = nn.unpack_packet(packet)
    assert message_id == MessageId.NAT_SERVERINFO and len(payload) == 279
    assert nn.unpack_server_info(payload) == info
    short = nn.unpack_server_info(payload[:264])
    assert short.natnet_version == NatNetVersion(4, 1) and short.high_res_clock_frequency == 0
    with pytest.raises(NatNetProtocolError, match='truncated NatNet version'):
        nn.unpack_server_info(payload[:262])


def test_connect_round_trip_and_plain_ping():
    request = ConnectRequest('me', NatNetVersion(1, 2, 3, 4), NatNetVersion(4, 1), True,
                             NatNetVersion(3, 1))
    message_id, payload = nn.unpack_packet(nn.pack_connect(request))
    assert message_id == MessageId.NAT_CONNECT and len(payload) == 269
    assert nn.unpack_connect(payload) == request
    assert nn.unpack_connect(b'') == ConnectRequest()
    sender_only = nn.unpack_connect(payload[:264])
    assert sender_only.client_name == 'me' and sender_only.requested_version.key == (0, 0)
    with pytest.raises(NatNetProtocolError):
        nn.unpack_connect(b'Ping\0')


def test_small_messages():
    assert nn.unpack_packet(nn.pack_keepalive()) == (MessageId.NAT_KEEPALIVE, b'')
    assert nn.unpack_packet(nn.pack_disconnect()) == (MessageId.NAT_DISCONNECT, b'')
    assert nn.unpack_packet(nn.pack_request_frame())[0] == MessageId.NAT_REQUEST_FRAMEOFDATA
    mid, payload = nn.unpack_packet(nn.pack_request_modeldef())
    assert mid == MessageId.NAT_REQUEST_MODELDEF and nn.unpack_request_modeldef(payload) is None
    payload = nn.unpack_packet(nn.pack_request_modeldef(3))[1]
    assert nn.unpack_request_modeldef(payload) == 3
    payload = nn.unpack_packet(nn.pack_echo_request(2 ** 63 + 5))[1]
    assert nn.unpack_echo_request(payload) == 2 ** 63 + 5
    payload = nn.unpack_packet(nn.pack_echo_response(11, 22))[1]
    assert nn.unpack_echo_response(payload) == (11, 22)
    payload = nn.unpack_packet(nn.pack_request('Bitstream,3.1'))[1]
    assert nn.unpack_request(payload) == 'Bitstream,3.1'
    assert nn.unpack_response(nn.unpack_packet(nn.pack_response_code(-2))[1]).code == -2
    assert nn.unpack_response(nn.unpack_packet(nn.pack_response_text('OK!'))[1]).text == 'OK!'
    assert nn.unpack_response(nn.unpack_packet(nn.pack_response_text('Bitstream,4.1'))[1]) \
        .text == 'Bitstream,4.1'
    payload = nn.unpack_packet(nn.pack_message_string('hello'))[1]
    assert nn.unpack_message_string(payload) == 'hello'
    assert nn.unpack_packet(nn.pack_unrecognized_request())[0] == 100


def test_header_errors():
    packet = nf.pack_frame(_frame(), '4.1')
    with pytest.raises(NatNetProtocolError, match='truncated header.*at byte 0'):
        nn.unpack_packet(packet[:3])
    with pytest.raises(NatNetProtocolError, match='truncated payload'):
        nn.unpack_packet(packet[:-1])
    with pytest.raises(NatNetProtocolError, match='oversized'):
        nn.unpack_packet(packet + b'\0')
    assert nn.unpack_packet(packet + b'\0', strict=False)[1] == packet[4:]
    with pytest.raises(NatNetProtocolError, match='exceeds'):
        nn.pack_packet(7, bytes(nn.MAX_PAYLOAD_BYTES + 1))
    assert issubclass(NatNetProtocolError, SlungLoadError)


@pytest.mark.parametrize('version', ['3.1', '4.1'])
def test_every_truncation_of_a_frame_raises_with_an_offset(version):
    payload = nn.unpack_packet(nf.pack_frame(_frame(), version))[1]
    # The last 4 bytes are the optional end-of-data tag; any cut before them must fail.
    for n in range(len(payload) - 4):
        with pytest.raises(NatNetProtocolError, match=r'at byte \d+'):
            nf.unpack_frame(payload[:n], version)
    nf.unpack_frame(payload[:-4], version)


@pytest.mark.parametrize('version', ['3.1', '4.1'])
def test_every_truncation_of_model_definitions_raises(version):
    payload = nn.unpack_packet(nm.pack_model_definitions(_defs(True), version))[1]
    for n in range(len(payload)):
        with pytest.raises(NatNetProtocolError, match=r'at byte \d+'):
            nm.unpack_model_definitions(payload[:n], version)


def test_malformed_counts_names_and_trailing_bytes():
    good = bytearray(nn.unpack_packet(nf.pack_frame(_frame(), '3.1'))[1])
    bad = bytearray(good)
    bad[4:8] = struct.pack('<i', -1)
    with pytest.raises(NatNetProtocolError, match='negative marker set count -1 at byte 8'):
        nf.unpack_frame(bytes(bad), '3.1')
    bad[4:8] = struct.pack('<i', 10 ** 8)
    with pytest.raises(NatNetProtocolError, match='marker set count 100000000 needs'):
        nf.unpack_frame(bytes(bad), '3.1')
    bad = bytearray(good)
    bad[8:12] = b'q\xffa\xfe'
    with pytest.raises(NatNetProtocolError, match='not UTF-8'):
        nf.unpack_frame(bytes(bad), '3.1')
    with pytest.raises(NatNetProtocolError, match='trailing bytes'):
        nf.unpack_frame(bytes(good) + b'\0', '3.1')
    bad = bytearray(good)
    # Timestamp is 8 bytes after the two timecode words; make it NaN.
    tail = 8 * 3 + 2 + 4
    bad[-tail - 8:-tail] = struct.pack('<d', math.nan)
    with pytest.raises(NatNetProtocolError, match='non-finite timestamp'):
        nf.unpack_frame(bytes(bad), '3.1')
    defs = nn.unpack_packet(nm.pack_model_definitions(_defs(True), '4.1'))[1]
    with pytest.raises(NatNetProtocolError, match='trailing bytes'):
        nm.unpack_model_definitions(defs + b'\0', '4.1')


def test_versions():
    assert NatNetVersion.parse('4.1') == NatNetVersion(4, 1, 0, 0)
    assert NatNetVersion.parse('3.1.2.3').as_bytes() == bytes((3, 1, 2, 3))
    assert NatNetVersion.parse((4, 0)).has_marker_names
    assert not NatNetVersion(4, 0).has_data_sizes and NatNetVersion(4, 1).has_data_sizes
    assert str(NatNetVersion(4, 1)) == '4.1.0.0'
    for bad in ('4', 'x.y', '4.1.0.0.0', '256.0'):
        with pytest.raises(NatNetProtocolError):
            NatNetVersion.parse(bad)
    for unsupported in ('2.10', '5.0'):
        with pytest.raises(NatNetProtocolError, match='only the 3.x and 4.x'):
            nf.pack_frame(_frame(), unsupported)
        with pytest.raises(NatNetProtocolError, match='only the 3.x and 4.x'):
            nf.unpack_frame(b'', unsupported)


def test_latency_properties():
    frame = _frame()
    assert frame.camera_latency_s == pytest.approx(0.004)
    assert frame.software_latency_s == pytest.approx(0.001)
    assert frame.server_latency_s == pytest.approx(0.005)
    unknown = MocapFrame(1, 0.0, camera_mid_exposure_ticks=5, transmit_ticks=9)
    assert unknown.server_latency_s is None
    assert frame.body(1).id == 1 and frame.body(3) is None


# --- axes ---------------------------------------------------------------------------------------

M = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # Y-up -> ENU, Rx(+90 deg)


def _rotation(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_yup_to_enu_position_examples():
    # Motive Y-up: y is height, +z points to the lab's south (-y ENU).
    assert nn.yup_to_enu_position((1.0, 2.0, 3.0)) == (1.0, -3.0, 2.0)
    assert nn.yup_to_enu_position((0.0, 1.0, 0.0)) == (0.0, 0.0, 1.0)  # up is up
    assert nn.enu_to_yup_position((1.0, -3.0, 2.0)) == (1.0, 2.0, 3.0)
    assert np.allclose(M @ [1.0, 2.0, 3.0], nn.yup_to_enu_position((1.0, 2.0, 3.0)))
    assert np.isclose(np.linalg.det(M), 1.0)


def test_yup_to_enu_quaternion_is_the_conjugated_rotation():
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q_enu = nn.yup_to_enu_quaternion(q)
        # R_enu = M R_yup M^T: the same physical rotation, seen in ENU axes.
        assert np.allclose(_rotation(q_enu), M @ _rotation(q) @ M.T, atol=1e-12)
        # A body-fixed vector maps consistently: R_enu (M v) = M (R_yup v).
        v = rng.normal(size=3)
        assert np.allclose(_rotation(q_enu) @ (M @ v), M @ (_rotation(q) @ v), atol=1e-12)
        assert np.allclose(nn.enu_to_yup_quaternion(q_enu), q, atol=1e-15)


def test_yaw_about_up_axis_maps_to_yaw_about_enu_z():
    s = math.sin(math.radians(30.0) / 2)
    c = math.cos(math.radians(30.0) / 2)
    yaw_yup = (0.0, s, 0.0, c)  # +30 deg about Motive's up axis (+Y)
    assert np.allclose(nn.yup_to_enu_quaternion(yaw_yup), (0.0, 0.0, s, c))
    # Identity stays identity: an asset created level and aligned stays aligned in ENU.
    assert nn.yup_to_enu_quaternion((0.0, 0.0, 0.0, 1.0)) == (0.0, -0.0, 0.0, 1.0)
