"""Our NatNet client against our NatNet server over real loopback UDP (ephemeral ports)."""

import socket
import sys
import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.links import natnet_protocol as nn
from slungload_ros.links import natnet_frames as nf
from slungload_ros.links import natnet_models as nm
from slungload_ros.links.natnet_client import NatNetClient, NatNetConfig, NatNetConnectionError
from slungload_ros.sim.natnet_server import (
    NatNetServer, NatNetServerConfig, NatNetServerThread, ServerRigidBody)

QUAD = ((0.4, -1.2, 1.5), (0.0, 0.0, 0.0, 1.0), True)
LOAD = ((0.45, -1.1, 0.4), (0.0, 0.0, np.sin(0.3), np.cos(0.3)), True)


class Poses:
    """Thread-safe poses for the server thread."""

    def __init__(self, **poses):
        self._lock = threading.Lock()
        self._poses = dict(poses)

    def __call__(self, now):
        with self._lock:
            return dict(self._poses)

    def set(self, name, value):
        with self._lock:
            self._poses[name] = value


class Recorder:
    """on_frame callback that keeps frames and monotonic arrival times."""

    def __init__(self):
        self.lock = threading.Lock()
        self.frames = []
        self.times = []

    def __call__(self, frame):
        with self.lock:
            self.frames.append(frame)
            self.times.append(time.monotonic())

    def snapshot(self):
        with self.lock:
            return list(self.frames), list(self.times)


def _free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def _wait(predicate, timeout=3.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


@contextmanager
def running(poses, server_kw=None, client_kw=None, recorder=None):
    server = NatNetServer(NatNetServerConfig(command_port=0, **(server_kw or {})))
    thread = NatNetServerThread(server, poses).start()
    client = NatNetClient(NatNetConfig(command_port=server.command_address[1],
                                       **(client_kw or {})), on_frame=recorder)
    try:
        client.start()
        yield server, thread, client
    finally:
        client.close()
        thread.stop()
        server.close()
    assert not thread.errors


def _rate(times):
    return (len(times) - 1) / (times[-1] - times[0])


@pytest.mark.parametrize('version', ['3.1', '4.1'])
def test_both_bodies_at_rate_with_positions_within_noise(version):
    std = 0.003
    rec = Recorder()
    with running(Poses(quad=QUAD, load=LOAD),
                 server_kw=dict(natnet_version=version, rate_hz=50.0, position_noise_std_m=std,
                                seed=11), recorder=rec) as (server, _, client):
        assert client.natnet_version.key == tuple(int(p) for p in version.split('.'))
        assert client.server_info.app_name == 'Motive'
        time.sleep(1.6)
        stats = client.stats()
    frames, times = rec.snapshot()
    frames, times = frames[5:], times[5:]
    assert len(frames) >= 60
    # No frame lost, 1/50 s apart on the server's clock; the wall-clock rate only has to be
    # close (a paused VM pauses the server too, and it does not send the missed frames).
    numbers = [f.frame_number for f in frames]
    assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))
    assert np.median(np.diff([f.timestamp_s for f in frames])) == pytest.approx(0.02, rel=0.05)
    assert _rate(times) == pytest.approx(50.0, rel=0.25)
    # Nothing dropped, except frames the server streamed while the client's handshake was
    # still running (a slow host can put one there; the client cannot parse them yet). After
    # the first delivered frame, none is missing.
    assert stats.gaps == 0 and stats.invalid_tracking == 0
    assert stats.dropped == stats.dropped_not_ready <= 2
    for name, (pos, quat, _) in (('quad', QUAD), ('load', LOAD)):
        samples = [f.body(name) for f in frames]
        assert all(s is not None and s.tracking_valid for s in samples)
        assert {s.id for s in samples} == {1 if name == 'quad' else 2}
        p = np.array([s.position for s in samples])
        # ENU out, as set, within the noise the server added.
        assert np.all(np.abs(p - pos) < 5 * std)
        assert np.all(np.abs(p.mean(axis=0) - pos) < 4 * std / np.sqrt(len(p)))
        assert np.all((0.6 * std < p.std(axis=0)) & (p.std(axis=0) < 1.4 * std))
        assert np.allclose([s.quaternion_xyzw for s in samples], quat, atol=1e-6)
    assert frames[-1].clock_frequency_hz == 10_000_000
    assert frames[-1].received_time == pytest.approx(time.time(), abs=5.0)


def test_rate_360_hz():
    rec = Recorder()
    with running(Poses(quad=QUAD, load=LOAD), server_kw=dict(rate_hz=360.0),
                 recorder=rec) as (_, _, client):
        time.sleep(0.8)
        stats = client.stats()
    frames, times = rec.snapshot()
    frames, times = frames[10:], times[10:]
    assert len(times) > 200
    # Every frame the server sent arrived (consecutive numbers, no gaps), typically 1/360 s
    # after the previous on the server's clock. The overall rate only has to be close: a host
    # that stops the VM for 0.1 s also stops the server, which does not make up the time.
    numbers = [f.frame_number for f in frames]
    assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))
    steps = np.diff([f.timestamp_s for f in frames])
    assert np.median(steps) == pytest.approx(1.0 / 360.0, rel=0.05)
    assert _rate(times) == pytest.approx(360.0, rel=0.25)
    assert stats.dropped_malformed == 0 and stats.gaps == 0


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='SO_TIMESTAMPNS is Linux')
def test_receive_time_is_the_arrival_not_when_a_delayed_thread_reads_it():
    # The receive thread is held up 300 ms by the callback of the first frame; the frames
    # that arrive meanwhile queue in the socket and are read in a burst. Their stamps must
    # still be their arrival, 10 ms apart, not the moment of the burst. (300 ms leaves 8 or
    # more queued frames even if the host pauses the server for 100 ms meanwhile.)
    got = []

    def slow(frame):
        got.append((frame.received_time, time.time()))
        if len(got) == 1:
            time.sleep(0.3)

    with running(Poses(quad=QUAD, load=LOAD), server_kw=dict(rate_hz=100.0),
                 recorder=slow) as (_, _, client):
        assert _wait(lambda: len(got) > 45, 3.0)
    queued = [(rx, read) for rx, read in got[1:] if read - rx > 0.05]
    assert len(queued) >= 8
    arrivals = np.array([rx for rx, _ in queued])
    reads = np.array([read for _, read in queued])
    steps = np.diff(arrivals)
    # Read in a burst, stamped at their arrivals 10 ms apart. (A server that fell behind
    # during a host pause may send two frames back to back once: not every step is 10 ms.)
    assert np.median(steps) == pytest.approx(0.01, abs=0.003)
    assert np.mean(steps > 0.003) >= 0.9
    assert arrivals[-1] - arrivals[0] > 2.0 * (reads[-1] - reads[0])
    assert all(rx <= read for rx, read in got)


def test_multicast_on_loopback():
    port = _free_udp_port()
    rec = Recorder()
    with running(Poses(quad=QUAD, load=LOAD),
                 server_kw=dict(use_multicast=True, data_port=port, rate_hz=100.0),
                 client_kw=dict(use_multicast=True, data_port=port), recorder=rec) \
            as (server, _, client):
        assert client.server_info.is_multicast and client.server_info.data_port == port
        assert client.data_socket_address[1] == port
        time.sleep(0.5)
    frames, _ = rec.snapshot()
    assert len(frames) > 30 and not server.clients
    assert np.allclose(frames[-1].body('quad').position, QUAD[0], atol=1e-6)


def _capture_frame(server_kw, poses):
    """Publish one frame from a server without clients; return what went on the wire."""
    sent = []
    with NatNetServer(NatNetServerConfig(command_port=0, use_multicast=True,
                                         data_port=_free_udp_port(), **server_kw),
                      send_hook=lambda p, a, ch: sent.append(p)) as server:
        returned = server.publish(1.0, poses)
        version = server.natnet_version
    assert len(sent) == 1
    return nf.unpack_frame(nn.unpack_packet(sent[0])[1], version), returned


def test_server_streams_y_up_like_motive_and_z_up_on_request():
    poses = {'quad': QUAD, 'load': LOAD}
    wire, returned = _capture_frame({}, poses)
    assert [(b.id, b.tracking_valid) for b in wire.bodies] == [(1, True), (2, True)]
    assert [b.name for b in returned.bodies] == ['quad', 'load']
    assert np.allclose([b.position for b in wire.bodies], [b.position for b in returned.bodies])
    assert wire.frame_number == returned.frame_number == 1
    assert np.allclose(wire.body(1).position, (0.4, 1.5, 1.2), atol=1e-6)  # (x, z, -y)
    assert np.allclose(wire.body(2).quaternion_xyzw, nn.enu_to_yup_quaternion(LOAD[1]), atol=1e-7)
    assert np.allclose(nn.yup_to_enu_position(wire.body(2).position), LOAD[0], atol=1e-6)
    wire, _ = _capture_frame({'up_axis': 'z'}, poses)
    assert np.allclose(wire.body(1).position, QUAD[0], atol=1e-6)
    assert np.allclose(wire.body(2).quaternion_xyzw, LOAD[1], atol=1e-7)


def test_z_up_stream_passes_through_the_client():
    rec = Recorder()
    with running(Poses(quad=QUAD, load=LOAD), server_kw=dict(up_axis='z', rate_hz=100.0),
                 client_kw=dict(up_axis='z'), recorder=rec):
        assert _wait(lambda: len(rec.snapshot()[0]) > 3)
    frame = rec.snapshot()[0][-1]
    assert np.allclose(frame.body('load').position, LOAD[0], atol=1e-6)
    assert np.allclose(frame.body('load').quaternion_xyzw, LOAD[1], atol=1e-7)


def test_invalid_and_missing_bodies_are_flagged_not_passed_as_valid():
    rec = Recorder()
    poses = Poses(quad=QUAD, load=(LOAD[0], LOAD[1], False))
    with running(poses, server_kw=dict(rate_hz=100.0), recorder=rec) as (_, _, client):
        assert _wait(lambda: len(rec.snapshot()[0]) >= 10)
        stats = client.stats()
    frames, _ = rec.snapshot()
    assert all(f.body('quad').tracking_valid for f in frames)
    assert not any(f.body('load').tracking_valid for f in frames)
    assert stats.invalid_tracking == stats.frames >= 10
    # A configured body the world does not provide goes out untracked (zero pose).
    wire, _ = _capture_frame({}, {'quad': QUAD})
    assert not wire.body(2).tracking_valid and wire.body(2).position == (0.0, 0.0, 0.0)


def test_non_finite_pose_is_flagged_invalid():
    rec = Recorder()
    poses = Poses(quad=((np.nan, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), True),
                  load=(LOAD[0], (0.0, 0.0, 0.0, 0.0), True))
    with running(poses, server_kw=dict(rate_hz=100.0), recorder=rec):
        assert _wait(lambda: len(rec.snapshot()[0]) >= 3)
    frame = rec.snapshot()[0][-1]
    assert not frame.body('quad').tracking_valid and not frame.body('load').tracking_valid


@pytest.mark.parametrize('selection, expected', [(('load',), {2}), ((1,), {1}),
                                                 (('quad', 2), {1, 2})])
def test_body_selection_by_name_or_id(selection, expected):
    rec = Recorder()
    with running(Poses(quad=QUAD, load=LOAD), server_kw=dict(rate_hz=100.0),
                 client_kw=dict(bodies=selection), recorder=rec):
        assert _wait(lambda: len(rec.snapshot()[0]) >= 3)
    frames, _ = rec.snapshot()
    assert all({b.id for b in f.bodies} == expected for f in frames)
    names = {b.name for b in frames[-1].bodies}
    assert names == {n for n, i in (('quad', 1), ('load', 2)) if i in expected}


def test_unknown_body_name_fails_the_handshake_and_closes():
    with NatNetServer(NatNetServerConfig(command_port=0)) as server, \
            NatNetServerThread(server, Poses(quad=QUAD, load=LOAD)):
        client = NatNetClient(NatNetConfig(command_port=server.command_address[1],
                                           bodies=('quad', 'payload')))
        with pytest.raises(NatNetConnectionError, match=r"\['payload'\] are not in the model"):
            client.start()
    assert not [t for t in threading.enumerate() if t.name == 'natnet-client']


def test_no_server_fails_after_the_configured_attempts():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(('127.0.0.1', 0))
        client = NatNetClient(NatNetConfig(command_port=silent.getsockname()[1],
                                           connect_timeout_s=0.1, connect_attempts=2))
        start = time.monotonic()
        with pytest.raises(NatNetConnectionError, match='no NAT_SERVERINFO.*2 attempts'):
            client.start()
        assert 0.15 < time.monotonic() - start < 1.0
        silent.settimeout(0.5)
        # Both attempts reached the port as NAT_CONNECT packets.
        ids = [nn.unpack_packet(silent.recvfrom(2048)[0])[0] for _ in range(2)]
        assert ids == [nn.MessageId.NAT_CONNECT] * 2
    assert not [t for t in threading.enumerate() if t.name == 'natnet-client']


def test_requested_bitstream_version_switches_the_server():
    rec = Recorder()
    with running(Poses(quad=QUAD, load=LOAD), server_kw=dict(natnet_version='4.1', rate_hz=100),
                 client_kw=dict(natnet_version='3.1'), recorder=rec) as (server, _, client):
        assert client.natnet_version.key == (3, 1)
        assert _wait(lambda: len(rec.snapshot()[0]) >= 5)
        assert server.natnet_version.key == (3, 1)
        stats = client.stats()
    assert stats.dropped_malformed == 0
    assert np.allclose(rec.snapshot()[0][-1].body('quad').position, QUAD[0], atol=1e-6)


def test_close_joins_threads_and_frees_ports():
    with running(Poses(quad=QUAD, load=LOAD), server_kw=dict(rate_hz=100)) as (server, _, client):
        client_address = client.command_socket_address
        server_address = server.command_address
        assert _wait(lambda: client.stats().frames > 2)
    names = {t.name for t in threading.enumerate()}
    assert 'natnet-client' not in names and 'natnet-server' not in names
    for address in (client_address, server_address):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as again:
            again.bind(address)
    client.close()
    server.close()


def test_keepalive_keeps_the_subscription_and_silent_clients_time_out():
    rec = Recorder()
    with running(Poses(quad=QUAD, load=LOAD),
                 server_kw=dict(rate_hz=50, client_timeout_s=0.3),
                 client_kw=dict(keepalive_period_s=0.1), recorder=rec) as (server, thread, client):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
            silent.bind(('127.0.0.1', 0))
            silent.sendto(nn.pack_connect(), server.command_address)
            time.sleep(0.9)
            thread.stop()
            assert server.clients == (client.command_socket_address,)
        frames, times = rec.snapshot()
    assert times[-1] - times[0] > 0.7 and len(frames) > 35


class _Hook:
    """Send hook: drops or duplicates chosen frame numbers, passes commands through."""

    def __init__(self, server, drop=(), duplicate=()):
        self.server, self.drop, self.duplicate = server, set(drop), set(duplicate)

    def __call__(self, packet, address, channel):
        if channel == 'data':
            number = int.from_bytes(packet[4:8], 'little', signed=True)
            if number in self.drop:
                return
            if number in self.duplicate:
                self.server.raw_send(packet, address, channel)
        self.server.raw_send(packet, address, channel)


def test_send_hook_faults_show_up_as_gaps_and_stale_frames():
    rec = Recorder()
    with running(Poses(quad=QUAD, load=LOAD), server_kw=dict(rate_hz=50),
                 recorder=rec) as (server, thread, client):
        assert _wait(lambda: client.stats().frames > 0)
        thread.stop()
        base = server.frame_number
        assert _wait(lambda: client.stats().last_frame_number == base)
        drop = {base + 3, base + 4, base + 9}
        duplicate = {base + 5, base + 10}
        server.send_hook = _Hook(server, drop, duplicate)
        before = client.stats()
        for k in range(1, 13):
            server.publish(100.0 + k, {'quad': QUAD, 'load': LOAD})
        assert _wait(lambda: client.stats().packets - before.packets == 12 - 3 + 2)
        after = client.stats()
    assert after.frames - before.frames == 12 - 3
    assert after.gaps - before.gaps == 3
    assert after.dropped_stale - before.dropped_stale == 2
    assert after.last_frame_number == base + 12


def _udp(timeout=0.5):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    sock.settimeout(timeout)
    return sock


def _ask(server, sock, packet, now=5.0):
    sock.sendto(packet, server.command_address)
    assert _wait(lambda: server.poll(now) > 0, 1.0)
    return nn.unpack_packet(sock.recvfrom(65536)[0])


def test_server_command_port_requests():
    config = NatNetServerConfig(command_port=0, stream_marker_sets=True, clock_frequency_hz=1000)
    with NatNetServer(config) as server, _udp() as sock:
        mid, payload = _ask(server, sock, nn.pack_connect())
        assert mid == nn.MessageId.NAT_SERVERINFO
        assert nn.unpack_server_info(payload) == server.server_info()
        assert server.clients == (sock.getsockname(),)
        mid, payload = _ask(server, sock, nn.pack_echo_request(777), now=2.5)
        assert (mid, nn.unpack_echo_response(payload)) == (nn.MessageId.NAT_ECHORESPONSE,
                                                           (777, 2500))
        mid, payload = _ask(server, sock, nn.pack_request_modeldef())
        defs = nm.unpack_model_definitions(payload, '4.1')
        assert [(b.name, b.id) for b in defs.rigid_bodies] == [('quad', 1), ('load', 2)]
        assert [m.name for m in defs.rigid_bodies[0].markers] == ['quad_1', 'quad_2', 'quad_3',
                                                                  'quad_4']
        # Marker offsets are described in the streamed (Y-up) axes.
        assert np.allclose(defs.rigid_bodies[0].markers[2].position, (0.0, 0.02, -0.12))
        assert [m.name for m in defs.marker_sets] == ['quad', 'load']
        defs = nm.unpack_model_definitions(
            _ask(server, sock, nn.pack_request_modeldef(nn.MODELDEF_RIGID_BODIES))[1], '4.1')
        assert defs.marker_sets == () and len(defs.rigid_bodies) == 2
        assert _ask(server, sock, nn.pack_request('Bitstream'))[1].startswith(b'Bitstream,4.1')
        assert nn.unpack_response(_ask(server, sock, nn.pack_request('Bitstream,2.9'))[1]).code \
            == 1
        assert _ask(server, sock, nn.pack_request('TimelinePlay'))[0] == 100
        assert _ask(server, sock, nn.pack_packet(55))[0] == 100
        server.publish(3.0, {'quad': QUAD, 'load': LOAD})
        mid, payload = nn.unpack_packet(sock.recvfrom(65536)[0])  # streamed to the client
        assert mid == nn.MessageId.NAT_FRAMEOFDATA
        mid, again = _ask(server, sock, nn.pack_request_frame())
        assert mid == nn.MessageId.NAT_FRAMEOFDATA and again == payload
        frame = nf.unpack_frame(payload, '4.1')
        assert frame.transmit_ticks == 3000 and len(frame.marker_sets) == 2
        sock.sendto(b'\x00', server.command_address)
        sock.sendto(nn.pack_packet(0, b'short'), server.command_address)
        sock.sendto(nn.pack_disconnect(), server.command_address)

        def settled():
            server.poll(6.0)
            return server.stats().malformed_requests == 2 and not server.clients
        assert _wait(settled)
        stats = server.stats()
    assert stats.unknown_requests == 2 and stats.frames_sent == 1


def test_marker_sets_follow_the_body_pose_in_enu():
    rec = Recorder()
    yaw90 = (0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5))
    with running(Poses(quad=((1.0, 2.0, 3.0), yaw90, True), load=LOAD),
                 server_kw=dict(rate_hz=100, stream_marker_sets=True), recorder=rec):
        assert _wait(lambda: len(rec.snapshot()[0]) >= 2)
    frame = rec.snapshot()[0][-1]
    quad_set = [m for m in frame.marker_sets if m.name == 'quad'][0]
    # Body marker (0.10, 0, 0.02) yawed by +90 deg points north (+y).
    assert np.allclose(quad_set.positions[0], (1.0, 2.1, 3.02), atol=1e-6)


def test_unknown_ids_and_model_change_flag_trigger_a_model_request():
    with running(Poses(quad=QUAD, load=LOAD), server_kw=dict(rate_hz=50),
                 client_kw=dict(modeldef_refresh_s=0.0, keepalive_period_s=60.0)) \
            as (server, thread, client):
        thread.stop()
        base = server.stats().requests
        last = server.frame_number + 10
        frames = client.stats().frames
        unknown = nf.MocapFrame(last + 1, 0.0, (nf.RigidBodySample(
            9, '', (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), True),))
        changed = nf.MocapFrame(last + 2, 0.0, params=0x02)
        # From the server's data socket: the client parses frames from no other port.
        for frame in (unknown, changed):
            server.raw_send(nf.pack_frame(frame, '4.1'), client.command_socket_address, 'data')
            count = server.stats().requests

            def asked():
                server.poll(time.monotonic())
                return server.stats().requests > count
            assert _wait(asked, 2.0)
        assert server.stats().requests >= base + 2
        assert client.stats().frames == frames + 2 and client.stats().last_frame_number == last + 2


def test_configs_from_params_and_validation():
    flat = {'natnet.server_address': '10.0.0.5', 'natnet.use_multicast': 'true',
            'natnet.bodies': ['quad', 'load'], 'natnet.command_port': 1600,
            'natnet.natnet_version': '3.1', 'other.x': 1}
    config = NatNetConfig.from_params(flat)
    assert config.server_address == '10.0.0.5' and config.use_multicast
    assert config.bodies == ('quad', 'load') and config.command_port == 1600
    assert NatNetConfig.from_params({'mocap.bodies': [1, 2]}, prefix='mocap.').bodies == (1, 2)
    assert NatNetConfig() == NatNetConfig(server_address='127.0.0.1', use_multicast=False,
                                          command_port=1510, data_port=1511, up_axis='y')
    for bad in ({'natnet.up_axis': 'x'}, {'natnet.typo': 1}, {'natnet.command_port': 0},
                {'natnet.natnet_version': '2.9'}, {'natnet.server_address': 'motive.local'},
                {'natnet.use_multicast': 'maybe'}, {'natnet.connect_attempts': 0}):
        with pytest.raises(ParameterError):
            NatNetConfig.from_params(bad)
    assert NatNetConfig.from_params({'natnet.typo': 1}, strict=False) == NatNetConfig()
    server = NatNetServerConfig.from_params({'natnet.rate_hz': 360, 'natnet.natnet_version': '3.1',
                                             'natnet.body_names': ['quad', 'ball'],
                                             'natnet.body_ids': [1, 7]})
    assert server.rate_hz == 360.0 and server.natnet_version == '3.1'
    assert [(b.name, b.id) for b in server.bodies] == [('quad', 1), ('ball', 7)]
    assert server.bodies[0].markers and server.bodies[1].markers == ()
    for bad in ({'natnet.rate_hz': 0}, {'natnet.rate_hz': 5000}, {'natnet.up_axis': 'q'},
                {'natnet.body_names': ['a']}, {'natnet.natnet_version': '5.0'},
                {'natnet.position_noise_std_m': -1}, {'natnet.seed': 'x'}):
        with pytest.raises(ParameterError):
            NatNetServerConfig.from_params(bad)
    with pytest.raises(ParameterError, match='unique'):
        NatNetServerConfig(bodies=(ServerRigidBody('a', 1), ServerRigidBody('b', 1)))
    with NatNetServer(NatNetServerConfig(command_port=0)) as server:
        with pytest.raises(ParameterError, match="unknown body 'ball'"):
            server.publish(0.0, {'ball': QUAD})
        with pytest.raises(ParameterError, match=r'\(3,\).*\(2,\)'):
            server.publish(0.0, {'quad': ((0.0, 0.0), (0, 0, 0, 1), True)})


def test_documented_fault_injection_wiring_with_faulty_transport():
    from slungload_ros.links.faults import FaultConfig, FaultyTransport
    rec = Recorder()
    with running(Poses(quad=QUAD, load=LOAD), server_kw=dict(rate_hz=50),
                 recorder=rec) as (server, thread, client):
        assert _wait(lambda: client.stats().frames > 0)
        thread.stop()
        base = server.frame_number
        assert _wait(lambda: client.stats().last_frame_number == base)
        ft = FaultyTransport(lambda d, a: server.raw_send(d, *a),
                             FaultConfig(loss_pct=30.0, seed=4))
        server.send_hook = lambda p, addr, ch: ft.send(p, (addr, ch))
        before = client.stats()
        for k in range(1, 101):
            server.publish(200.0 + k, {'quad': QUAD, 'load': LOAD})
            ft.pump()
        ft.flush()
        lost = ft.stats().dropped_loss
        assert 10 < lost < 50
        assert _wait(lambda: client.stats().frames - before.frames == 100 - lost)
        after = client.stats()
    # Lost frames inside the sequence are gaps; lost ones after the last delivered are not seen.
    trailing = base + 100 - after.last_frame_number
    assert after.gaps - before.gaps == lost - trailing
