"""The NatNet client's source check and frame-number consistency, over real loopback UDP.

A live server streams; datagrams are injected into the client's socket in the middle of the
stream (a replayed old frame and a renumbered one through the server's own data socket, as an
on-path attacker or a confused switch would deliver them, and frames from another local port),
and real server restarts are followed, with the data port pinned and with it learnt.
"""

import socket
import threading
import time
from contextlib import contextmanager

import pytest

from slungload_ros.links import natnet_frames as nf
from slungload_ros.links.natnet_client import NatNetClient, NatNetConfig
from slungload_ros.sim.natnet_server import NatNetServer, NatNetServerConfig, NatNetServerThread

POSES = {'quad': ((0.4, -1.2, 1.5), (0.0, 0.0, 0.0, 1.0), True),
         'load': ((0.45, -1.1, 0.4), (0.0, 0.0, 0.0, 1.0), True)}


class Recorder:
    """on_frame callback keeping the delivered frames."""

    def __init__(self):
        self.lock = threading.Lock()
        self.frames = []

    def __call__(self, frame):
        with self.lock:
            self.frames.append(frame)

    def numbers(self):
        with self.lock:
            return [f.frame_number for f in self.frames]


def _free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def _wait(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.002)
    return predicate()


@contextmanager
def _server(**kw):
    server = NatNetServer(NatNetServerConfig(command_port=0, **kw))
    thread = NatNetServerThread(server, lambda now: POSES).start()
    try:
        yield server, thread
    finally:
        thread.stop()
        server.close()
        assert not thread.errors


def test_injected_frames_are_never_delivered_and_no_genuine_frame_is_lost():
    rec = Recorder()
    with _server(rate_hz=100.0) as (server, _):
        client = NatNetClient(NatNetConfig(command_port=server.command_address[1]),
                              on_frame=rec)
        try:
            client.start()
            assert _wait(lambda: len(rec.numbers()) >= 20)
            # Learnt from the first frame after the handshake: the server's data socket.
            assert client.data_source_port == server.data_source_address[1]
            target = client.command_socket_address
            last = client.stats().last_frame_number
            template = rec.frames[-1]
            replayed = nf.MocapFrame(**{**vars(template), 'frame_number': last - 1500})
            renumbered = nf.MocapFrame(**{**vars(template), 'frame_number': last + 900})
            server.raw_send(nf.pack_frame(replayed, '4.1'), target, 'data')
            time.sleep(0.05)
            server.raw_send(nf.pack_frame(renumbered, '4.1'), target, 'data')
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as local:
                local.bind(('127.0.0.1', 0))
                for k in range(100):
                    forged = nf.MocapFrame(**{**vars(template), 'frame_number': last + 2 + k})
                    local.sendto(nf.pack_frame(forged, '4.1'), target)
            n_before = len(rec.numbers())
            assert _wait(lambda: len(rec.numbers()) >= n_before + 30)
            stats = client.stats()
        finally:
            client.close()
    numbers = rec.numbers()
    # Every genuine frame after the first delivered one, in order, and nothing else.
    assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))
    assert last - 1500 not in numbers and last + 900 not in numbers
    assert stats.frames == len(numbers) and stats.gaps == 0
    assert stats.dropped_unconfirmed == 2
    assert stats.dropped_wrong_port == 100
    assert stats.dropped_stale == 0 and stats.dropped_foreign == 0 and stats.resyncs == 0
    assert stats.dropped == stats.dropped_not_ready + 102
    assert stats.accounted == stats.packets


@pytest.mark.parametrize('learnt', [False, True], ids=['pinned_port', 'learnt_port'])
def test_a_server_restart_is_followed_after_resync_frames(learnt):
    """Multicast, so that the restarted server reaches the client without a new handshake.

    Pinned: both server instances send from the same data port (as Motive from its fixed
    socket) and the frame numbers restart at 1. Learnt: the second instance sends from a new
    port; while the locked source has not been silent for source_timeout_s its frames are
    dropped as wrong port, then resync_frames of them confirm the new source.
    """
    group_port = _free_udp_port()
    source_port = 0 if learnt else _free_udp_port()
    resync = 5
    rec = Recorder()
    kw = dict(use_multicast=True, data_port=group_port, rate_hz=100.0,
              data_source_port=source_port)
    client_kw = dict(use_multicast=True, data_port=group_port, resync_frames=resync,
                     source_timeout_s=0.3, server_data_port=source_port)
    with _server(**kw) as (first, thread):
        client = NatNetClient(NatNetConfig(command_port=first.command_address[1], **client_kw),
                              on_frame=rec)
        client.start()
        try:
            assert _wait(lambda: len(rec.numbers()) >= 30)
            thread.stop()
            before = client.stats()
            first_port = first.data_source_address[1]
            assert before.data_source_port == first_port
            n_first = len(rec.numbers())
            with _server(**kw) as (second, _):
                second_port = second.data_source_address[1]
                assert (second_port != first_port) == learnt
                assert _wait(lambda: len(rec.numbers()) >= n_first + 20)
                after = client.stats()
        finally:
            client.close()
    numbers = rec.numbers()
    restarted = numbers[n_first:]
    assert numbers[:n_first] == list(range(numbers[0], numbers[0] + n_first))
    assert after.resyncs == 1 and after.data_source_port == second_port
    held = (after.dropped_stale + after.dropped_unconfirmed
            - before.dropped_stale - before.dropped_unconfirmed)
    assert held == resync - 1
    wrong_port = after.dropped_wrong_port - before.dropped_wrong_port
    if learnt:
        # The new source's first frames came while the old one was not yet silent long enough.
        assert wrong_port >= 1
    else:
        assert wrong_port == 0
    # Every frame of the second instance is accounted for: wrong port, held back, delivered.
    assert restarted[0] == wrong_port + resync
    assert restarted == list(range(restarted[0], restarted[0] + len(restarted)))
