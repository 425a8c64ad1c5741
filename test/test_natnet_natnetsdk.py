"""OptiTrack's own Python client (PyPI ``natnetsdk``, used untouched) against our NatNet server.

What natnetsdk does, read from its NatNetClient.py:

- Version: NAT_CONNECT asks for bitstream 4.1.0.0, but its requested version starts at 0.0, so
  it adopts the NatNet version our NAT_SERVERINFO announces and parses frames with it.
- Ports: ``command_port`` is a plain attribute, so the server can run on an ephemeral port; no
  real default ports are needed. In unicast its command socket binds ``(local_ip, 0)`` and its
  data socket binds ``('', 0)``; frames arrive on the command socket, because the server streams
  to the address NAT_CONNECT came from (as Motive does), and the data socket never receives.
- Shutdown: its data thread blocks in ``recvfrom`` without a timeout, so ``shutdown()`` only
  returns once a datagram wakes that socket; the test sets ``stop_threads`` and sends one.
"""

import contextlib
import io
import socket
import threading
import time

import numpy as np
import pytest

from natnetsdk.NatNetClient import NatNetClient as SdkClient
from slungload_ros.links import natnet_protocol as nn
from slungload_ros.links import natnet_frames as nf
from slungload_ros.links import natnet_models as nm
from slungload_ros.sim.natnet_server import NatNetServer, NatNetServerConfig, NatNetServerThread

QUAD = ((0.4, -1.2, 1.5), (0.0, 0.0, 0.0, 1.0), True)
LOAD = ((0.45, -1.1, 0.4), (0.0, 0.0, float(np.sin(0.3)), float(np.cos(0.3))), True)


@contextlib.contextmanager
def _sdk_client(command_port, stdout):
    """A natnetsdk client in unicast on loopback, shut down cleanly (threads joined)."""
    client = SdkClient()
    client.set_server_address('127.0.0.1')
    client.set_client_address('127.0.0.1')
    client.set_use_multicast(False)
    client.command_port = command_port
    client.set_print_level(0)
    started = False
    # natnetsdk prints from its threads; keep that out of the test output, but readable.
    with contextlib.redirect_stdout(stdout):
        try:
            started = client.run()
            yield client
        finally:
            if started:
                client.stop_threads = True
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as waker:
                    for sock in (client.data_socket, client.command_socket):
                        waker.sendto(nn.pack_keepalive(), sock.getsockname())
                # Let its threads leave their loops before shutdown() closes their sockets:
                # a command thread between its stop check and its keep-alive would otherwise
                # send on a closed socket (EBADF in natnetsdk's thread, seen once in CI).
                for thread in (client.command_thread, client.data_thread):
                    thread.join(timeout=2.0)
                client.shutdown()


@pytest.mark.parametrize('version', ['3.1', '4.1'])
def test_natnetsdk_receives_both_bodies_at_rate_in_y_up(version):
    rate = 50.0
    server = NatNetServer(NatNetServerConfig(command_port=0, natnet_version=version,
                                             rate_hz=rate))
    bodies, frames, lock = [], [], threading.Lock()
    out = io.StringIO()

    def on_body(body_id, pos, rot):
        with lock:
            bodies.append((body_id, pos, rot))

    def on_frame(data):
        with lock:
            frames.append((time.monotonic(), data['frame_number'], data['rigid_body_count']))

    with NatNetServerThread(server, lambda now: {'quad': QUAD, 'load': LOAD}) as thread:
        with _sdk_client(server.command_address[1], out) as sdk:
            sdk.rigid_body_listener = on_body
            sdk.new_frame_listener = on_frame
            time.sleep(1.5)
            assert sdk.connected() and sdk.get_application_name() == 'Motive'
            assert (sdk.get_major(), sdk.get_minor()) == tuple(int(p) for p in version.split('.'))
            # Ask for model definitions mid-stream: natnetsdk parses them in its command thread;
            # frames still arriving afterwards show its parser did not fail on them.
            with lock:
                before = len(frames)
            sdk.send_request(sdk.command_socket, sdk.NAT_REQUEST_MODELDEF, '',
                             server.command_address)
            time.sleep(0.3)
            with lock:
                after = len(frames)
        thread.stop()
    server.close()
    assert not thread.errors
    assert not sdk.command_thread.is_alive() and not sdk.data_thread.is_alive()
    assert after > before + 8
    assert 'Data Descriptions' in out.getvalue()
    with lock:
        frames, bodies = frames[5:before], list(bodies)
    times = [t for t, _, _ in frames]
    # No frame lost (the numbers below); the wall-clock rate only has to be close, since a host
    # that pauses the VM also pauses the server, which does not send the missed frames.
    assert (len(times) - 1) / (times[-1] - times[0]) == pytest.approx(rate, rel=0.25)
    numbers = [n for _, n, _ in frames]
    assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))
    assert all(count == 2 for _, _, count in frames)
    by_id = {1: [], 2: []}
    for body_id, pos, rot in bodies:
        by_id[body_id].append((pos, rot))
    assert len(by_id[1]) == len(by_id[2]) >= 60
    for body_id, (pos_enu, quat_enu, _) in ((1, QUAD), (2, LOAD)):
        # The server holds ENU poses and streams them in Motive's Y-up axes.
        assert np.allclose([p for p, _ in by_id[body_id]], nn.enu_to_yup_position(pos_enu),
                           atol=1e-6)
        assert np.allclose([r for _, r in by_id[body_id]], nn.enu_to_yup_quaternion(quat_enu),
                           atol=1e-7)


@pytest.mark.parametrize('version', ['3.0', '3.1', '4.1'])
def test_natnetsdk_parser_reads_our_frames(version):
    """NatNet 4.0 is left out: natnetsdk reads the precision timestamp from 4.0 on, while
    OptiTrack's C++ PacketClient (which we follow) reads it from 4.1 on."""
    major, minor = (int(p) for p in version.split('.'))
    frame = nf.MocapFrame(
        77, 12.5,
        (nf.RigidBodySample(1, '', (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), True, 0.5),
         nf.RigidBodySample(2, '', (-1.0, 0.5, 0.25), (0.5, 0.5, 0.5, 0.5), False, 0.25)),
        (nf.MarkerSetSample('quad', ((0.5, 0.25, 0.125),)),),
        camera_mid_exposure_ticks=100, camera_data_received_ticks=200, transmit_ticks=300,
        precision_timestamp_s=5 if major == 4 else 0, params=0x01)
    payload = nn.unpack_packet(nf.pack_frame(frame, version))[1]
    with contextlib.redirect_stdout(io.StringIO()):
        used, mocap = SdkClient()._NatNetClient__unpack_mocap_data(payload, len(payload), major,
                                                                   minor)
    rbs = mocap.rigid_body_data.rigid_body_list
    assert [(rb.id_num, rb.pos, rb.rot, rb.tracking_valid, rb.error) for rb in rbs] == [
        (1, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), True, 0.5),
        (2, (-1.0, 0.5, 0.25), (0.5, 0.5, 0.5, 0.5), False, 0.25)]
    marker_set = mocap.marker_set_data.marker_data_list[0]
    assert marker_set.model_name == b'quad'
    assert marker_set.marker_pos_list == [(0.5, 0.25, 0.125)]
    suffix = mocap.suffix_data
    assert (suffix.timestamp, suffix.stamp_camera_mid_exposure, suffix.stamp_data_received,
            suffix.stamp_transmit, suffix.param) == (12.5, 100, 200, 300, 0x01)
    if major == 4:
        assert suffix.prec_timestamp_secs == 5
    # natnetsdk stops before the 4-byte end-of-data tag.
    assert used == len(payload) - 4


@pytest.mark.parametrize('version', ['3.0', '3.1', '4.0', '4.1'])
def test_natnetsdk_parser_reads_our_model_definitions(version):
    major, minor = (int(p) for p in version.split('.'))
    markers = (nm.RigidBodyMarkerDescription((0.125, 0.0, 0.5), 0, 'quad_1'),
               nm.RigidBodyMarkerDescription((-0.25, 0.0, 0.5), 0, 'quad_2'))
    defs = nm.ModelDefinitions(
        (nm.MarkerSetDescription('quad', ('quad_1', 'quad_2')),),
        (nm.RigidBodyDescription('quad', 1, -1, (0.0, 0.0, 0.0), markers),
         nm.RigidBodyDescription('load', 2, -1, (0.0, 0.0, 0.0), ())))
    payload = nn.unpack_packet(nm.pack_model_definitions(defs, version))[1]
    with contextlib.redirect_stdout(io.StringIO()):
        used, descs = SdkClient()._NatNetClient__unpack_data_descriptions(
            payload, len(payload), major, minor)
    assert used == len(payload)
    assert [(d.sz_name, d.id_num, d.parent_id) for d in descs.rigid_body_list] == [
        (b'quad', 1, -1), (b'load', 2, -1)]
    names = ['quad_1', 'quad_2'] if major >= 4 else ['', '']
    assert [(m.marker_name, m.pos) for m in descs.rigid_body_list[0].rb_marker_list] == [
        (names[0], (0.125, 0.0, 0.5)), (names[1], (-0.25, 0.0, 0.5))]
    assert descs.marker_set_list[0].marker_names_list == [b'quad_1', b'quad_2']


def test_natnetsdk_requests_parse_with_our_unpackers():
    sdk = SdkClient()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as source:
        sink.bind(('127.0.0.1', 0))
        sink.settimeout(1.0)
        with contextlib.redirect_stdout(io.StringIO()):
            sdk.send_request(source, sdk.NAT_CONNECT, '', sink.getsockname())
            sdk.send_request(source, sdk.NAT_KEEPALIVE, '', sink.getsockname())
            sdk.send_request(source, sdk.NAT_REQUEST_MODELDEF, '', sink.getsockname())
            sdk.send_request(source, sdk.NAT_REQUEST, 'Bitstream', sink.getsockname())
        connect, keepalive, modeldef, request = (sink.recvfrom(4096)[0] for _ in range(4))
    message_id, payload = nn.unpack_packet(connect)
    parsed = nn.unpack_connect(payload)
    assert message_id == nn.MessageId.NAT_CONNECT and parsed.client_name == 'Ping'
    assert parsed.requested_version.key == (4, 1)
    # Payload-less requests carry one stray NUL: only the server's lenient mode accepts them.
    with pytest.raises(nn.NatNetProtocolError, match='oversized'):
        nn.unpack_packet(keepalive)
    assert nn.unpack_packet(keepalive, strict=False) == (nn.MessageId.NAT_KEEPALIVE, b'')
    assert nn.unpack_request_modeldef(nn.unpack_packet(modeldef, strict=False)[1]) is None
    assert nn.unpack_request(nn.unpack_packet(request)[1]) == 'Bitstream'
