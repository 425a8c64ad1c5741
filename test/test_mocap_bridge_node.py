"""mocap_bridge node in-process against the project's NatNet server on loopback UDP.

A probe node and the bridge share one executor on a private rclpy context and domain, and are
spun with spin_once until a deadline. The server runs in its own thread on an ephemeral port.
"""

import math
import socket
import threading
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from slungload_ros.links import natnet_frames as nf
from slungload_ros.nodes.mocap_bridge import MocapBridge, convert_pose
from slungload_ros.nodes.qos import EVENTS, STREAM
from slungload_ros.sim.natnet_server import NatNetServer, NatNetServerConfig, NatNetServerThread

DOMAIN_ID = 71
RATE_HZ = 100.0
CAMERA_LATENCY_S = 0.003
SOFTWARE_LATENCY_S = 0.004
QUAD_P = (0.4, -1.2, 1.5)
LOAD_P = (0.45, -1.1, 0.4)
LOAD_Q = (0.0, 0.0, math.sin(0.3), math.cos(0.3))


@pytest.fixture(scope='module')
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


class Poses:
    """Thread-safe body poses for the server thread."""

    def __init__(self):
        self.lock = threading.Lock()
        self.load_valid = True

    def __call__(self, now):
        with self.lock:
            valid = self.load_valid
        return {'quad': (QUAD_P, (0.0, 0.0, 0.0, 1.0), True), 'load': (LOAD_P, LOAD_Q, valid)}


class Probe:
    """Subscribes to the bridge outputs and records (message, wall receive time)."""

    def __init__(self, context, ns=''):
        self.node = rclpy.create_node('probe', context=context, namespace=ns or None)
        self.poses = {'quad': [], 'load': []}
        self.diags = []
        for body in ('quad', 'load'):
            self.node.create_subscription(
                PoseStamped, f'mocap/{body}/pose',
                lambda m, b=body: self.poses[b].append((m, time.time())), STREAM)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      lambda m: self.diags.append(m), EVENTS)

    def mocap_statuses(self):
        return [s for a in self.diags for s in a.status if s.name.endswith(': mocap')]


def _spin(executor, seconds, until=None):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        if until is not None and until():
            return True
    return until is None


def _values(status):
    return {kv.key: kv.value for kv in status.values}


def _bridge(context, port, **extra):
    overrides = [Parameter('natnet.command_port', value=port),
                 Parameter('rates.mocap_hz', value=RATE_HZ),
                 Parameter('diagnostics.period_s', value=0.5)]
    overrides += [Parameter(k, value=v) for k, v in extra.items()]
    return MocapBridge(context=context, parameter_overrides=overrides)


def _server(send_hook=None):
    cfg = NatNetServerConfig(command_port=0, rate_hz=RATE_HZ, camera_latency_s=CAMERA_LATENCY_S,
                             software_latency_s=SOFTWARE_LATENCY_S)
    return NatNetServer(cfg, send_hook=send_hook)


def test_publishes_both_poses_at_rate_with_mocap_stamps(context):
    poses = Poses()
    server = _server()
    thread = NatNetServerThread(server, poses).start()
    bridge = _bridge(context, server.command_address[1])
    probe = Probe(context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(bridge)
    ex.add_node(probe.node)
    try:
        assert _spin(ex, 5.0, lambda: len(probe.poses['quad']) > 5), 'no pose arrived'
        n0 = {b: len(v) for b, v in probe.poses.items()}
        sent0 = server.stats().frames_sent
        t0 = time.monotonic()
        _spin(ex, 2.0)
        dt = time.monotonic() - t0
        sent = server.stats().frames_sent - sent0
        got = {b: len(v) - n0[b] for b, v in probe.poses.items()}
        _spin(ex, 0.1)  # the frames still on their way
        for body in ('quad', 'load'):
            # Every frame sent in the window became one pose, no more (a few were in flight
            # at its start); the wall-clock rate only has to be close, since a paused VM
            # pauses the server too and it does not send the frames it missed.
            assert got[body] <= sent + 3, (body, got[body], sent)
            assert len(probe.poses[body]) - n0[body] >= sent, (body, sent)
            assert 0.75 * RATE_HZ < sent / dt < 1.1 * RATE_HZ, (body, sent / dt)
            window = probe.poses[body][n0[body]:]
            assert all(msg.header.frame_id == 'map' for msg, _ in window)
            # The stamp is the mocap time: receive time minus the reported 7 ms latency, for
            # every pose. Typically no more than that: a host pause can hold one delivery
            # for 100 ms, so the upper bound is on the median.
            lags = [recv - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
                    for msg, recv in window]
            assert min(lags) > CAMERA_LATENCY_S + SOFTWARE_LATENCY_S - 1e-4, min(lags)
            assert float(np.median(lags)) < 0.05, sorted(lags)[-5:]
        q = probe.poses['quad'][-1][0].pose
        assert np.allclose([q.position.x, q.position.y, q.position.z], QUAD_P, atol=1e-5)
        lm = probe.poses['load'][-1][0].pose
        assert np.allclose([lm.position.x, lm.position.y, lm.position.z], LOAD_P, atol=1e-5)
        assert np.allclose([lm.orientation.x, lm.orientation.y, lm.orientation.z,
                            lm.orientation.w], LOAD_Q, atol=1e-5)
        # Lose the load: it must not be published, and the loss must be counted.
        with poses.lock:
            poses.load_valid = False
        _spin(ex, 0.2)
        n_load = len(probe.poses['load'])
        _spin(ex, 1.2)
        assert len(probe.poses['load']) == n_load
        assert bridge.counters().invalid['load'] >= 0.8 * RATE_HZ
        statuses = probe.mocap_statuses()
        assert statuses, 'no /diagnostics from the bridge'
        last = _values(statuses[-1])
        # The reported rate is the frames received in one window; a paused VM pauses the
        # server too and it does not resend (CI: 76 and 59 Hz in the last window). So no
        # window may over-report, and the best one is within 25 % of the server's rate.
        rates = [float(_values(st)['quad_rate_hz']) for st in statuses]
        assert max(rates) <= 1.25 * RATE_HZ
        assert max(rates) > 0.75 * RATE_HZ
        assert float(last['load_rate_hz']) == 0.0
        assert statuses[-1].level == bytes([2])  # ERROR: the load is not tracked
        assert abs(float(last['latency_ms_mean']) - 7.0) < 0.01
    finally:
        ex.shutdown()
        bridge.destroy_node()
        probe.node.destroy_node()
        thread.stop()
        server.close()
    leaked = [t for t in threading.enumerate() if t.name in ('natnet-client', 'mocap-connect')]
    assert not leaked


def test_reports_dropped_frames(context):
    holder = {}
    count = [0]

    def lossy(packet, address, channel):
        # Drop every fourth frame on the wire; keep every command answer.
        if channel == 'data':
            count[0] += 1
            if count[0] % 4 == 0:
                return
        holder['server'].raw_send(packet, address, channel)

    server = _server(send_hook=lossy)
    holder['server'] = server
    thread = NatNetServerThread(server, Poses()).start()
    bridge = _bridge(context, server.command_address[1])
    probe = Probe(context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(bridge)
    ex.add_node(probe.node)
    try:
        assert _spin(ex, 6.0, lambda: len(probe.mocap_statuses()) >= 3)
        status = probe.mocap_statuses()[-1]
        values = _values(status)
        ratio = float(values['drop_ratio_window'])
        assert 0.15 < ratio < 0.35, values
        assert int(values['gaps_total']) > 0
        assert status.level == bytes([2])  # 25 % > drop_error_ratio 0.2
        assert bridge.natnet_stats().gaps >= int(values['gaps_total'])
    finally:
        ex.shutdown()
        bridge.destroy_node()
        probe.node.destroy_node()
        thread.stop()
        server.close()


def test_rejected_datagrams_warn_without_counting_as_frame_loss(context):
    server = _server()
    thread = NatNetServerThread(server, Poses()).start()
    bridge = _bridge(context, server.command_address[1])
    probe = Probe(context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(bridge)
    ex.add_node(probe.node)
    try:
        # A first report must be out: the window the injection lands in needs a start.
        assert _spin(ex, 5.0, lambda: probe.mocap_statuses())
        target = bridge.natnet_client().command_socket_address
        n_status = len(probe.mocap_statuses())
        frame = nf.MocapFrame(bridge.natnet_stats().last_frame_number + 1, 0.0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as local:
            local.bind(('127.0.0.1', 0))
            for _ in range(40):
                local.sendto(nf.pack_frame(frame, '4.1'), target)

        def warned():
            return any(s.level == bytes([1]) and 'wrong port' in s.message
                       for s in probe.mocap_statuses()[n_status:])
        assert _spin(ex, 4.0, warned)
        status = next(s for s in probe.mocap_statuses()[n_status:] if s.level == bytes([1]))
        values = _values(status)
        assert values['natnet_dropped_wrong_port'] == '40'
        assert values['rejected_window'] == '40' and values['rejected_total'] == '40'
        # Not frame loss: the genuine stream went on untouched.
        # (A loaded machine may lose a genuine frame now and then, and a frame can come
        # before the handshake completes; the 40 strays are neither.)
        assert int(values['frames_lost_window']) < 40 and int(values['dropped_total']) < 40
        assert float(values['drop_ratio_window']) == 0.0
        assert values['natnet_data_source_port'] == str(server.data_source_address[1])
        assert '40 wrong port' in status.message
    finally:
        ex.shutdown()
        bridge.destroy_node()
        probe.node.destroy_node()
        thread.stop()
        server.close()


def test_reconnects_when_the_server_appears_late(context):
    # Reserve a port, start the bridge first (it must keep retrying), then the server.
    probe_server = _server()
    port = probe_server.command_address[1]
    probe_server.close()
    bridge = _bridge(context, port, **{'mocap.reconnect_period_s': 0.2,
                                       'natnet.connect_timeout_s': 0.2,
                                       'natnet.connect_attempts': 1})
    probe = Probe(context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(bridge)
    ex.add_node(probe.node)
    server = thread = None
    try:
        _spin(ex, 1.0)
        assert bridge.counters().connect_failures >= 1
        assert not probe.poses['quad']
        server = NatNetServer(NatNetServerConfig(command_port=port, rate_hz=RATE_HZ))
        thread = NatNetServerThread(server, Poses()).start()
        assert _spin(ex, 5.0, lambda: len(probe.poses['quad']) > 10)
        assert bridge.counters().connects == 1
    finally:
        ex.shutdown()
        bridge.destroy_node()
        probe.node.destroy_node()
        if thread is not None:
            thread.stop()
        if server is not None:
            server.close()


def test_relay_converts_ned_and_republishes(context):
    bridge = MocapBridge(context=context, namespace='relay_ns', parameter_overrides=[
        Parameter('mocap.source', value='relay'),
        Parameter('relay.quad_topic', value='/upstream/quad/pose'),
        Parameter('relay.load_topic', value='/upstream/load/pose'),
        Parameter('relay.frame_conversion', value='ned_to_enu')])
    probe = Probe(context, ns='relay_ns')
    pubs = {b: probe.node.create_publisher(PoseStamped, f'/upstream/{b}/pose', 10)
            for b in ('quad', 'load')}
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(bridge)
    ex.add_node(probe.node)
    # NED position (north 1, east 2, down -3) and yaw 30 deg about NED down.
    yaw = math.radians(30.0)
    q_ned = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    try:
        def send(body, q=q_ned):
            m = PoseStamped()
            m.header.stamp = probe.node.get_clock().now().to_msg()
            m.header.frame_id = 'mocap'
            m.pose.position.x, m.pose.position.y, m.pose.position.z = 1.0, 2.0, -3.0
            (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
             m.pose.orientation.w) = q
            pubs[body].publish(m)
            return m

        sent = None

        def got_quad():
            nonlocal sent
            sent = send('quad')
            return bool(probe.poses['quad'])

        assert _spin(ex, 5.0, got_quad)
        out = probe.poses['quad'][-1][0]
        assert out.header.frame_id == 'map'
        assert np.allclose([out.pose.position.x, out.pose.position.y, out.pose.position.z],
                           [2.0, 1.0, 3.0])
        # NED yaw 30 deg (from north, clockwise) is ENU yaw 60 deg (from east, ccw).
        o = out.pose.orientation
        enu_yaw = 2.0 * math.atan2(o.z, o.w)
        assert abs(enu_yaw - math.radians(60.0)) < 1e-6
        # A degenerate quaternion is dropped and counted, not republished.
        n = len(probe.poses['load'])
        send('load', q=(0.0, 0.0, 0.0, 0.0))
        _spin(ex, 0.3)
        assert len(probe.poses['load']) == n
        assert bridge.counters().invalid['load'] == 1
    finally:
        ex.shutdown()
        bridge.destroy_node()
        probe.node.destroy_node()


def test_convert_pose_yup_matches_the_natnet_client():
    p, q = convert_pose((1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), 'yup_to_enu')
    assert p == (1.0, -3.0, 2.0)
    assert np.allclose(q, (0.0, 0.0, 0.0, 1.0))
