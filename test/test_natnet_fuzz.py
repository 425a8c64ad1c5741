"""Fuzzing the NatNet client, server and parsers with seeded random, truncated and oversized input.

The socket test sends, into the client's real unicast socket and through the server's own
sockets (the only source the client parses), valid frames with at least 5,000 bad datagrams
between them, plus frames from another host, from another local port and renumbered far ahead,
and checks that nothing escapes the receive thread, that every bad datagram lands in its drop
counter (exact counts) and that every valid frame is delivered intact.
"""

import random
import socket
import threading
import time

import numpy as np
import pytest

from slungload_ros.links import natnet_protocol as nn
from slungload_ros.links import natnet_frames as nf
from slungload_ros.links import natnet_models as nm
from slungload_ros.links.fuzz_corpus import NatNetBadPackets, mutate as _mutate
from slungload_ros.links.fuzz_corpus import valid_natnet_frame as _valid_frame
from slungload_ros.links.natnet_client import NatNetClient, NatNetConfig
from slungload_ros.sim.natnet_server import NatNetServer, NatNetServerConfig

SEED = 20240611
N_VALID = 260
BAD_PER_VALID = 20


def _wait(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.0005)
    return predicate()


def _handshaken_client(version, frames):
    """A client that completed the handshake with a server that then goes quiet.

    The client pins the server's data source port, so the test knows which datagrams the
    source check passes: everything sent through ``server.raw_send``.
    """
    server = NatNetServer(NatNetServerConfig(command_port=0, natnet_version=version))
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            server.poll(time.monotonic())
            stop.wait(0.001)
    thread = threading.Thread(target=serve)
    thread.start()
    client = NatNetClient(NatNetConfig(command_port=server.command_address[1],
                                       server_data_port=server.data_source_address[1],
                                       keepalive_period_s=3600.0, modeldef_refresh_s=3600.0),
                          on_frame=frames.append)
    try:
        client.start()
    finally:
        stop.set()
        thread.join()
    return server, client


@pytest.mark.parametrize('version', ['3.1', '4.1'])
def test_client_survives_and_counts_every_bad_datagram(version):
    rng = random.Random(SEED + int(version[0]))
    values = np.random.default_rng(SEED)
    delivered = []
    server, client = _handshaken_client(version, delivered)
    bad = NatNetBadPackets(rng, version)
    expected = {'dropped_malformed': 0, 'dropped_unknown_message': 0, 'dropped_unsolicited': 0,
                'dropped_stale': 0, 'dropped_foreign': 0, 'dropped_wrong_port': 0,
                'dropped_unconfirmed': 0}
    sent_frames = []
    target = client.command_socket_address
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as injector, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as foreigner:
            injector.bind(('127.0.0.1', 0))
            foreigner.bind(('127.0.0.2', 0))  # all of 127/8 is loopback: a second host
            base = client.stats().packets
            sent = 0
            first = 1000
            for k in range(N_VALID):
                frame = _valid_frame(values, first + k)
                packet = nf.pack_frame(frame, version)
                assert server.raw_send(packet, target, 'data')
                sent_frames.append(frame)
                sent += 1
                for _ in range(BAD_PER_VALID):
                    datagram, counter, channel = bad.draw(packet)
                    assert server.raw_send(datagram, target, channel)
                    expected[counter] += 1
                    sent += 1
                if k % 10 == 3:
                    server.raw_send(nf.pack_frame(sent_frames[-2], version), target, 'data')
                    expected['dropped_stale'] += 1
                    foreigner.sendto(nf.pack_frame(_valid_frame(values, first + N_VALID + k),
                                                   version), target)
                    expected['dropped_foreign'] += 1
                    # The right host, another port: a local process injecting frames.
                    injector.sendto(nf.pack_frame(_valid_frame(values, first + k + 1), version),
                                    target)
                    expected['dropped_wrong_port'] += 1
                    # Renumbered far ahead, from the right socket: held back, not delivered.
                    server.raw_send(nf.pack_frame(_valid_frame(values, first + k + 900),
                                                  version), target, 'data')
                    expected['dropped_unconfirmed'] += 1
                    sent += 4
                # Pace the burst so the receive buffer never overflows: counts must be exact.
                if k % 4 == 3 or k == N_VALID - 1:
                    assert _wait(lambda: client.stats().packets - base == sent)
            stats = client.stats()
            assert sum(expected.values()) >= 5000
            assert stats.packets - base == sent == N_VALID + sum(expected.values())
            for counter, count in expected.items():
                assert getattr(stats, counter) == count, counter
            assert stats.dropped == sum(expected.values())
            assert stats.frames == N_VALID and stats.gaps == 0
            assert stats.callback_errors == 0 and stats.dropped_not_ready == 0
            assert stats.last_frame_number == first + N_VALID - 1
            # The receive thread is still alive and parsing.
            server.raw_send(nf.pack_frame(_valid_frame(values, first + N_VALID), version), target)
            assert _wait(lambda: client.stats().frames == N_VALID + 1)
    finally:
        client.close()
        server.close()
    assert len(delivered) == N_VALID + 1
    for got, want in zip(delivered, sent_frames):
        assert got.frame_number == want.frame_number
        assert got.timestamp_s == want.timestamp_s and got.transmit_ticks == want.transmit_ticks
        assert [b.id for b in got.bodies] == [1, 2]
        for g, w in zip(got.bodies, want.bodies):
            assert g.position == nn.yup_to_enu_position(w.position)
            assert g.tracking_valid == w.tracking_valid
    valid = sum(b.tracking_valid for f in sent_frames for b in f.bodies)
    assert stats.invalid_tracking == 2 * N_VALID - valid


@pytest.mark.parametrize('version', ['3.0', '3.1', '4.0', '4.1'])
def test_parsers_raise_only_protocol_errors(version):
    rng = random.Random(SEED)
    values = np.random.default_rng(SEED)
    frame = _valid_frame(values, 5)
    frame = nf.MocapFrame(**{**vars(frame), 'marker_sets': (
        nf.MarkerSetSample('quad', ((1.0, 2.0, 3.0), (4.0, 5.0, 6.0))),)})
    defs = nm.ModelDefinitions(
        (nm.MarkerSetDescription('quad', ('a', 'b')),),
        (nm.RigidBodyDescription('quad', 1, -1, (0.0, 0.0, 0.0), (
            nm.RigidBodyMarkerDescription((0.1, 0.0, 0.0), 0, 'a'),)),))
    info = nn.ServerInfo('Motive', nn.NatNetVersion(3, 1), nn.NatNetVersion(4, 1), 1000)
    cases = [
        (nn.unpack_packet(nf.pack_frame(frame, version))[1],
         lambda p: nf.unpack_frame(p, version)),
        (nn.unpack_packet(nm.pack_model_definitions(defs, version))[1],
         lambda p: nm.unpack_model_definitions(p, version)),
        (nn.unpack_packet(nn.pack_server_info(info))[1], nn.unpack_server_info),
        (nn.unpack_packet(nn.pack_connect(nn.ConnectRequest('x')))[1], nn.unpack_connect),
        (nn.unpack_packet(nn.pack_echo_response(1, 2))[1], nn.unpack_echo_response),
        (nn.unpack_packet(nn.pack_response_text('Bitstream,4.1'))[1], nn.unpack_response),
    ]
    outcomes = {'ok': 0, 'error': 0}
    for payload, parse in cases:
        for _ in range(2500):
            mutated = _mutate(rng, payload)
            try:
                parse(mutated)
                outcomes['ok'] += 1
            except nn.NatNetProtocolError as exc:
                assert 'at byte' in str(exc), str(exc)
                outcomes['error'] += 1
        for n in range(len(payload)):
            try:
                parse(payload[:n])
            except nn.NatNetProtocolError:
                pass
    assert outcomes['error'] > 3000 and outcomes['ok'] > 100


def test_server_survives_random_command_packets():
    rng = random.Random(SEED)
    with NatNetServer(NatNetServerConfig(command_port=0)) as server, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as fuzz:
        fuzz.bind(('127.0.0.1', 0))
        templates = [nn.pack_connect(), nn.pack_request_modeldef(3), nn.pack_echo_request(1),
                     nn.pack_request('Bitstream'), nn.pack_keepalive()]
        for k in range(3000):
            if k % 2:
                datagram = rng.randbytes(rng.randrange(0, 300))
            else:
                datagram = _mutate(rng, rng.choice(templates))
            fuzz.sendto(datagram, server.command_address)
            if k % 50 == 49:
                def counted():
                    server.poll(1.0)
                    return server.stats().requests == k + 1
                assert _wait(counted)
        stats = server.stats()
        assert stats.requests == 3000 and server.stats().malformed_requests > 1000
        assert server.natnet_version.key == (4, 1)
        fuzz.settimeout(0.2)
        try:
            while True:
                fuzz.recvfrom(65536)
        except socket.timeout:
            pass
        fuzz.sendto(nn.pack_connect(), server.command_address)
        assert _wait(lambda: server.poll(2.0) > 0)
        fuzz.settimeout(1.0)
        message_id, payload = nn.unpack_packet(fuzz.recvfrom(65536)[0])
        assert message_id == nn.MessageId.NAT_SERVERINFO
