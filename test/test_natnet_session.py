"""NatNetSession of links/natnet_session.py against the project's NatNet server on loopback.

Tier 1 (no ROS): the session retries while no server answers, delivers the configured
bodies' poses with the mocap stamp, and drops and reconnects a client whose frames stopped.
"""

import threading
import time

import pytest

from slungload_ros.links.mocap_tracking import MocapTracker
from slungload_ros.links.natnet_client import NatNetConfig
from slungload_ros.links.natnet_session import NatNetSession
from slungload_ros.sim.natnet_server import NatNetServer, NatNetServerConfig, NatNetServerThread

RATE_HZ = 100.0
PARAMS = {'mocap.reconnect_period_s': 0.1, 'mocap.reconnect_after_s': 0.5}


def _poses(now):
    return {'quad': ((0.1, 0.2, 1.5), (0.0, 0.0, 0.0, 1.0), True),
            'load': ((0.1, 0.2, 0.5), (0.0, 0.0, 0.0, 1.0), True)}


class Sink:
    """Collects what the session hands over and what it logs."""

    def __init__(self):
        self.lock = threading.Lock()
        self.frames = []
        self.logs = []

    def on_poses(self, stamp_s, poses):
        with self.lock:
            self.frames.append((stamp_s, time.time(), poses))
        return True

    def log(self, level, text):
        with self.lock:
            self.logs.append((level, text))

    def count(self):
        with self.lock:
            return len(self.frames)


def _wait(condition, timeout_s, poll_s=0.02):
    """True as soon as ``condition()`` holds, False when it did not within ``timeout_s``."""
    for _ in range(int(timeout_s / poll_s)):
        if condition():
            return True
        time.sleep(poll_s)
    return bool(condition())


def _session(port, sink, tracker):
    config = NatNetConfig(command_port=port, bodies=('quad', 'load'), connect_timeout_s=0.2,
                          connect_attempts=1)
    return NatNetSession(config, tracker, lambda: PARAMS, sink.on_poses, sink.log)


@pytest.fixture
def free_port():
    probe = NatNetServer(NatNetServerConfig(command_port=0))
    port = probe.command_address[1]
    probe.close()
    return port


def test_retries_until_the_server_appears_then_delivers_stamped_poses(free_port):
    sink, tracker = Sink(), MocapTracker({'quad': 'quad', 'load': 'load'})
    session = _session(free_port, sink, tracker).start()
    server = thread = None
    try:
        assert _wait(lambda: tracker.counters().connect_failures >= 2, 5.0)
        assert session.state() == (False, None) and session.last_error
        warnings = [t for lvl, t in sink.logs if lvl == 'warning']
        assert warnings[0].startswith('NatNet connection failed (1 so far)')
        assert len(warnings) == 1 or warnings[1].startswith('NatNet connection failed (10 ')
        server = NatNetServer(NatNetServerConfig(command_port=free_port, rate_hz=RATE_HZ,
                                                 camera_latency_s=0.003,
                                                 software_latency_s=0.004))
        thread = NatNetServerThread(server, _poses).start()
        assert _wait(lambda: sink.count() > 20, 5.0)
        connected, client = session.state()
        assert connected and client is session.client and session.stats().frames > 0
        assert session.last_error == ''
        assert ('info', 'NatNet connected to') in [(lvl, t[:19]) for lvl, t in sink.logs]
        stamp_s, received, poses = sink.frames[-1]
        assert sorted(p.body for p in poses) == ['load', 'quad']
        assert received - stamp_s > 0.007 - 1e-4       # the reported latency is subtracted
        assert tracker.counters().connects == 1
    finally:
        session.close()
        if thread is not None:
            thread.stop()
        if server is not None:
            server.close()
    assert session.state() == (False, None)
    assert not [t for t in threading.enumerate() if t.name == 'mocap-connect']


def test_frames_that_stop_make_it_reconnect():
    server = NatNetServer(NatNetServerConfig(command_port=0, rate_hz=RATE_HZ))
    thread = NatNetServerThread(server, _poses).start()
    sink, tracker = Sink(), MocapTracker({'quad': 'quad', 'load': 'load'})
    session = _session(server.command_address[1], sink, tracker).start()
    try:
        assert _wait(lambda: sink.count() > 10, 5.0)
        thread.stop()                 # the server still answers commands, frames stop
        assert _wait(lambda: tracker.counters().reconnects >= 1, 3.0)
        assert ('warning', 'no NatNet frame for 0.5 s: reconnecting') in sink.logs
        thread = NatNetServerThread(server, _poses).start()
        assert _wait(lambda: tracker.counters().connects >= 2, 5.0)
        n = sink.count()
        assert _wait(lambda: sink.count() > n + 10, 5.0)
    finally:
        session.close()
        thread.stop()
        server.close()
