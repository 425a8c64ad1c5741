"""drone_bridge node in-process against the simulated PX4-like MAVLink vehicle on loopback.

The vehicle runs its poll/tick loop at 1 kHz in a thread. The bridge (udpin on an ephemeral
port) spins in background threads as in its main(): the bridge on the EventsExecutor, its
services' node on a multi-threaded executor, whose arm blocks a worker thread during the
warm-up. The probe node is spun with spin_once in
the test thread until a deadline. Everything runs on a private context and domain.
"""

import contextlib
import math
import threading
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from slungload_ros.core.thrust_map import ThrustMap
from slungload_ros.io.stamps import stamp_ms32
from slungload_ros.core.rotation import rpy_to_quaternion
from slungload_ros.nodes.drone_bridge import COMMAND_NAMES, DroneBridge
from slungload_ros.nodes.qos import LATCHED, STREAM
from slungload_ros.sim.mavlink_vehicle import AttitudeState, MavlinkVehicle, MavlinkVehicleConfig

DOMAIN_ID = 72
ATTITUDE = AttitudeState(0.05, -0.03, 0.2, 0.1, -0.2, 0.3)
THRUST_MAP = ThrustMap(f_range_n=(0.4, 8.0))


@pytest.fixture(scope='module')
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


class VehicleLoop:
    """The simulated vehicle ticking at 1 kHz in a thread (all access under one lock)."""

    def __init__(self, remote_port: int, profile: str = 'px4', warmup_s: float = 1.0):
        cfg = MavlinkVehicleConfig(bind='127.0.0.1:0', remote=f'127.0.0.1:{remote_port}',
                                   profile=profile, offboard_warmup_s=warmup_s)
        self.vehicle = MavlinkVehicle(cfg, THRUST_MAP)
        self.lock = threading.Lock()
        self.setpoints = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='vehicle-loop', daemon=True)
        self._thread.start()

    def _run(self):
        next_t = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            with self.lock:
                self.vehicle.poll(now)
                sp = self.vehicle.state.setpoint
                if sp is not None and (not self.setpoints or self.setpoints[-1] is not sp):
                    self.setpoints.append(sp)
                self.vehicle.tick(now, ATTITUDE)
            next_t += 0.001
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()

    def state(self):
        with self.lock:
            return self.vehicle.state

    def close(self):
        self._stop.set()
        self._thread.join()
        self.vehicle.close()


class Probe:
    def __init__(self, context):
        self.node = rclpy.create_node('probe', context=context)
        self.imu = []
        self.status = []
        self.node.create_subscription(Imu, 'drone/attitude',
                                      lambda m: self.imu.append((m, time.monotonic())), STREAM)
        self.node.create_subscription(DiagnosticStatus, 'drone/status', self.status.append,
                                      LATCHED)
        self.cmd = self.node.create_publisher(JointState, 'control/attitude_thrust', STREAM)
        self.clients = {n: self.node.create_client(Trigger, f'drone/{n}')
                        for n in ('arm', 'disarm', 'kill', 'land')}

    def status_values(self):
        return {kv.key: kv.value for kv in self.status[-1].values} if self.status else {}

    def command(self, thrust, phi, theta, psi=0.0, names=COMMAND_NAMES, stamp=None):
        msg = JointState()
        msg.header.stamp = stamp or self.node.get_clock().now().to_msg()
        msg.name = list(names)
        msg.position = [float(thrust), float(phi), float(theta), float(psi)]
        self.cmd.publish(msg)
        return msg


def _spin(ex, seconds, until=None):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.01)
        if until is not None and until():
            return True
    return until is None


def _call(ex, probe, name, timeout=8.0):
    client = probe.clients[name]
    assert _spin(ex, 3.0, client.service_is_ready), f'drone/{name} not available'
    future = client.call_async(Trigger.Request())
    assert _spin(ex, timeout, future.done), f'drone/{name} did not answer'
    return future.result()


class Running:
    """The bridge spinning in background threads on the executors its main() uses: the
    EventsExecutor for the bridge, a multi-threaded one for its blocking services."""

    def __init__(self, context, bridge):
        from slungload_ros.nodes.executors import BoundedEventsExecutor, SideSpinner
        self.bridge = bridge
        self.executor = BoundedEventsExecutor(context=context)
        self.executor.add_node(bridge)
        self.side = SideSpinner(bridge.side_nodes)
        self.thread = threading.Thread(target=self.executor.spin, name='bridge-spin')
        self.thread.start()

    def close(self):
        self.side.stop(2.0)
        self.executor.shutdown()
        self.thread.join()
        self.bridge.destroy_node()


def _probe_executor(context, probe):
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(probe.node)
    return ex


@pytest.fixture
def rig(context):
    bridge = DroneBridge(context=context, parameter_overrides=[
        Parameter('mavlink.url', value='udpin:127.0.0.1:0'),
        Parameter('diagnostics.period_s', value=0.5)])
    port = bridge.endpoint.local_address[1]
    vehicle = VehicleLoop(port)
    running = Running(context, bridge)
    probe = Probe(context)
    ex = _probe_executor(context, probe)
    yield bridge, vehicle, probe, ex
    ex.shutdown()
    probe.node.destroy_node()
    running.close()
    vehicle.close()


def test_telemetry_at_500_hz_and_status(rig):
    bridge, vehicle, probe, ex = rig
    assert _spin(ex, 8.0, lambda: len(probe.imu) > 50), 'no drone/attitude'
    n0, t0 = len(probe.imu), time.monotonic()
    _spin(ex, 1.5)
    rate = (len(probe.imu) - n0) / (time.monotonic() - t0)
    assert 400.0 < rate < 600.0, rate
    msg = probe.imu[-1][0]
    assert msg.header.frame_id == 'base_link'
    q = rpy_to_quaternion(ATTITUDE.roll, ATTITUDE.pitch, ATTITUDE.yaw)
    got = (msg.orientation.w, msg.orientation.x, msg.orientation.y, msg.orientation.z)
    assert all(abs(a - b) < 1e-5 for a, b in zip(got, q)), (got, q)
    assert abs(msg.angular_velocity.x - ATTITUDE.roll_rate) < 1e-5
    assert abs(msg.angular_velocity.y - ATTITUDE.pitch_rate) < 1e-5
    assert abs(msg.angular_velocity.z - ATTITUDE.yaw_rate) < 1e-5
    assert msg.orientation_covariance[0] != -1.0
    assert msg.linear_acceleration_covariance[0] == -1.0
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    assert abs(stamp - time.time()) < 1.0
    values = probe.status_values()
    assert probe.status[-1].name == 'drone'
    assert values['link'] == 'up' and values['armed'] == 'false'
    assert values['mode'] == 'MANUAL' and values['profile'] == 'px4'
    assert values['offboard'] == 'false'
    for key in ('battery_v', 'battery_pct', 'heartbeat_age_s'):
        assert key in values
    assert values['signed'] == 'false' and values['landing'] == 'false'


def test_arm_px4_commands_reach_the_vehicle_and_kill(rig):
    bridge, vehicle, probe, ex = rig
    assert _spin(ex, 8.0, lambda: probe.status_values().get('link') == 'up')
    t0 = time.monotonic()
    res = _call(ex, probe, 'arm')
    assert res.success, res.message
    assert time.monotonic() - t0 >= 1.0  # PX4 needs the setpoint stream before OFFBOARD
    st = vehicle.state()
    assert st.armed and st.mode == 'OFFBOARD'
    # Idle thrust (bounds.thrust_min_n) was streamed for the warm-up.
    assert abs(st.setpoint.thrust_n - 0.4) < 1e-3
    assert _spin(ex, 3.0, lambda: probe.status_values().get('armed') == 'true')
    assert _spin(ex, 3.0, lambda: probe.status_values().get('offboard') == 'true')

    stamp = probe.node.get_clock().now().to_msg()
    probe.command(5.0, 0.03, -0.02, 0.0, stamp=stamp)

    def arrived():
        with vehicle.lock:
            return any(abs(s.thrust_n - 5.0) < 1e-3 for s in vehicle.setpoints)
    assert _spin(ex, 2.0, arrived)
    with vehicle.lock:
        sp = [s for s in vehicle.setpoints if abs(s.thrust_n - 5.0) < 1e-3][0]
    assert abs(sp.roll - 0.03) < 1e-5 and abs(sp.pitch + 0.02) < 1e-5 and abs(sp.yaw) < 1e-5
    assert sp.time_boot_ms == stamp_ms32(stamp)
    assert bridge.endpoint.immediate_sends >= 1

    # Out-of-bounds thrust and angles are clamped (and counted), not passed on.
    probe.command(20.0, 0.5, -0.5)

    def clamped():
        with vehicle.lock:
            return any(abs(s.thrust_n - 8.0) < 1e-3 for s in vehicle.setpoints)
    assert _spin(ex, 2.0, clamped)
    with vehicle.lock:
        sp = [s for s in vehicle.setpoints if abs(s.thrust_n - 8.0) < 1e-3][0]
    assert abs(sp.roll - math.radians(5.0)) < 1e-5 and abs(sp.pitch + math.radians(5.0)) < 1e-5
    assert bridge.command_counters().clamped == 1

    # Without new commands the bridge keeps the stream alive at ~100 Hz (counted at the
    # bridge: the vehicle thread of this process may be starved by a loaded machine).
    n0, t0 = bridge.endpoint.stats().tx_setpoints, time.monotonic()
    _spin(ex, 0.5)
    rate = (bridge.endpoint.stats().tx_setpoints - n0) / (time.monotonic() - t0)
    assert 70.0 <= rate <= 110.0, rate
    # Commands at 100 Hz replace the keep-alive instead of doubling the stream.
    n0, k0 = bridge.endpoint.stats().tx_setpoints, bridge.command_counters().accepted
    t0 = t_next = time.monotonic()
    for _ in range(50):
        probe.command(4.0, 0.0, 0.0)
        t_next += 0.01
        _spin(ex, max(t_next - time.monotonic(), 0.0))
    _spin(ex, 0.05)
    rate = (bridge.endpoint.stats().tx_setpoints - n0) / (time.monotonic() - t0)
    accepted = bridge.command_counters().accepted - k0
    assert accepted >= 40, accepted
    assert 70.0 <= rate <= 125.0, (rate, bridge.endpoint.immediate_sends,
                                   bridge.endpoint.keepalive_sends)

    res = _call(ex, probe, 'kill')
    assert res.success, res.message
    st = vehicle.state()
    assert st.killed and not st.armed
    assert not bridge.endpoint.vehicle_status().streaming


def test_malformed_commands_are_rejected_and_counted(rig):
    bridge, vehicle, probe, ex = rig
    assert _spin(ex, 8.0, lambda: probe.status_values().get('link') == 'up')
    assert _call(ex, probe, 'arm').success
    probe.command(4.0, 0.0, 0.0)
    assert _spin(ex, 2.0, lambda: bridge.command_counters().accepted >= 1)
    probe.command(3.0, 0.0, 0.0, names=('thrust', 'phi', 'theta', 'yaw'))
    probe.command(3.0, math.nan, 0.0)
    bad = JointState()
    bad.name = list(COMMAND_NAMES)
    bad.position = [3.0, 0.0]
    probe.cmd.publish(bad)
    assert _spin(ex, 2.0, lambda: bridge.command_counters().rejected_total == 3)
    c = bridge.command_counters()
    assert c.rejected == {'names': 1, 'non_finite': 1, 'length': 1}
    assert c.accepted == 1
    _spin(ex, 0.2)
    with vehicle.lock:
        assert not any(abs(s.thrust_n - 3.0) < 1e-3 for s in vehicle.setpoints)
    assert _call(ex, probe, 'kill').success


def test_arm_refusal_changes_nothing(rig):
    bridge, vehicle, probe, ex = rig
    assert _spin(ex, 8.0, lambda: probe.status_values().get('link') == 'up')
    with vehicle.lock:
        vehicle.vehicle.arming_blocked_reason = 'preflight check'
    res = _call(ex, probe, 'arm')
    assert not res.success and 'preflight check' in res.message, res.message
    assert not vehicle.state().armed
    assert not bridge.endpoint.vehicle_status().streaming
    res = _call(ex, probe, 'disarm')
    assert res.success, res.message


@contextlib.contextmanager
def _warming_up(context, warmup_s):
    """(bridge, vehicle, probe, probe executor) with a vehicle whose OFFBOARD needs
    ``warmup_s`` of setpoint stream, the link up."""
    bridge = DroneBridge(context=context, parameter_overrides=[
        Parameter('mavlink.url', value='udpin:127.0.0.1:0')])
    vehicle = VehicleLoop(bridge.endpoint.local_address[1], warmup_s=warmup_s)
    running = Running(context, bridge)
    probe = Probe(context)
    ex = _probe_executor(context, probe)
    try:
        assert _spin(ex, 8.0, lambda: probe.status_values().get('link') == 'up')
        yield bridge, vehicle, probe, ex
    finally:
        ex.shutdown()
        probe.node.destroy_node()
        running.close()
        vehicle.close()


def test_arm_waits_for_a_vehicle_whose_warm_up_takes_longer(context):
    # The vehicle's clock (a loaded simulator) makes OFFBOARD need 1.6 s of stream, not 1 s:
    # the bridge keeps streaming and asks again instead of failing the arm.
    with _warming_up(context, 1.6) as (bridge, vehicle, probe, ex):
        t0 = time.monotonic()
        res = _call(ex, probe, 'arm')
        assert res.success, res.message
        assert time.monotonic() - t0 >= 1.6
        st = vehicle.state()
        assert st.armed and st.mode == 'OFFBOARD'
        assert _call(ex, probe, 'kill').success


def test_arm_refused_without_link(context):
    bridge = DroneBridge(context=context, parameter_overrides=[
        Parameter('mavlink.url', value='udpin:127.0.0.1:0')])
    running = Running(context, bridge)
    probe = Probe(context)
    ex = _probe_executor(context, probe)
    try:
        res = _call(ex, probe, 'arm')
        assert not res.success and 'link down' in res.message
        assert _spin(ex, 2.0, lambda: bool(probe.status))
        assert probe.status[-1].level == bytes([2])
        assert probe.status_values()['link'] == 'down'
    finally:
        ex.shutdown()
        probe.node.destroy_node()
        running.close()
    assert not [t for t in threading.enumerate() if t.name.startswith(('mavlink-', 'drone-'))]


def test_parameters_integer_for_double_and_bad_choice(context):
    from slungload_ros.core.errors import ParameterError
    bridge = DroneBridge(context=context, parameter_overrides=[
        Parameter('mavlink.url', value='udpin:127.0.0.1:0'),
        Parameter('mavlink.attitude_rate_hz', value=250)])
    try:
        assert bridge.endpoint.config.attitude_rate_hz == 250.0
        desc = bridge.describe_parameter('mavlink.url')
        assert desc.read_only
        assert bridge.describe_parameter('bounds.thrust_max_n').floating_point_range
    finally:
        bridge.destroy_node()
    with pytest.raises(ParameterError, match='mavlink.profile'):
        DroneBridge(context=context, parameter_overrides=[
            Parameter('mavlink.url', value='udpin:127.0.0.1:0'),
            Parameter('mavlink.profile', value='betaflight')])


class RecordingLogger:
    """Passes every call to the node's logger and records (severity, message).

    One method per severity: rclpy binds a severity to each call site.
    """

    def __init__(self, real, records):
        self._real = real
        self._records = records

    def info(self, msg, **kw):
        self._records.append(('info', msg))
        return self._real.info(msg, **kw)

    def warning(self, msg, **kw):
        self._records.append(('warning', msg))
        return self._real.warning(msg, **kw)

    def error(self, msg, **kw):
        self._records.append(('error', msg))
        return self._real.error(msg, **kw)

    def __getattr__(self, name):
        return getattr(self._real, name)


@pytest.fixture
def log_records(monkeypatch):
    records = []
    real = DroneBridge.get_logger
    monkeypatch.setattr(DroneBridge, 'get_logger',
                        lambda self: RecordingLogger(real(self), records))
    return records


def test_signing_off_is_warned_at_start_up(context, log_records):
    bridge = DroneBridge(context=context, parameter_overrides=[
        Parameter('mavlink.url', value='udpin:127.0.0.1:0')])
    try:
        port = bridge.endpoint.local_address[1]
        warnings = [m for lvl, m in log_records if lvl == 'warning' and 'signing is off' in m]
        assert len(warnings) == 1, log_records
        assert f'udp 127.0.0.1:{port}' in warnings[0] and 'slungload mavlink-key' in warnings[0]
        assert not [m for lvl, m in log_records if lvl == 'error']  # loopback: not loud
    finally:
        bridge.destroy_node()
    log_records.clear()
    bridge = DroneBridge(context=context, parameter_overrides=[
        Parameter('mavlink.url', value='udpin:0.0.0.0:0')])
    try:
        errors = [m for lvl, m in log_records if lvl == 'error' and 'signing is off' in m]
        assert len(errors) == 1 and 'not on loopback' in errors[0], log_records
    finally:
        bridge.destroy_node()


def test_land_answers_after_heartbeat_confirmation_and_is_idempotent(rig):
    bridge, vehicle, probe, ex = rig
    assert _spin(ex, 8.0, lambda: probe.status_values().get('link') == 'up')
    assert _call(ex, probe, 'arm').success
    assert _spin(ex, 3.0, lambda: probe.status_values().get('offboard') == 'true')
    res = _call(ex, probe, 'land')
    assert res.success, res.message
    assert 'autopilot landing (AUTO.LAND), confirmed by HEARTBEAT after' in res.message
    st = vehicle.state()
    assert st.mode == 'AUTO.LAND' and st.armed
    assert not bridge.endpoint.vehicle_status().streaming
    assert bridge.endpoint.vehicle_status().landing
    assert _spin(ex, 2.0, lambda: probe.status_values().get('landing') == 'true')
    assert probe.status_values()['streaming'] == 'false'
    n_cmds = vehicle.vehicle.stats().commands_received
    res = _call(ex, probe, 'land')
    assert res.success and 'already landing' in res.message, res.message
    assert vehicle.vehicle.stats().commands_received == n_cmds  # nothing sent again
    assert _call(ex, probe, 'kill').success


def test_land_refused_answers_failure_with_the_reason(rig):
    bridge, vehicle, probe, ex = rig
    from pymavlink.dialects.v20 import common as mavlink2
    parser = mavlink2.MAVLink(None)
    v = vehicle.vehicle

    def lose_set_mode(data, addr):
        msg = parser.parse_char(data)
        if not (msg is not None and msg.get_type() == 'COMMAND_LONG'
                and msg.command == mavlink2.MAV_CMD_DO_SET_MODE):
            v.handle_datagram(data, addr)
    assert _spin(ex, 8.0, lambda: probe.status_values().get('link') == 'up')
    with vehicle.lock:
        v.receive_hook = lose_set_mode
    # DO_SET_MODE is lost (timeout after its retries), NAV_LAND is denied: disarmed.
    res = _call(ex, probe, 'land', timeout=15.0)
    assert not res.success, res.message
    assert res.message.startswith('drone/land failed: denied')
    assert 'timeout' in res.message and 'not armed' in res.message, res.message
    assert vehicle.state().mode == 'MANUAL'
    assert not bridge.endpoint.vehicle_status().streaming


def test_command_loss_watchdog_hands_the_vehicle_to_the_autopilot(context, log_records):
    bridge = DroneBridge(context=context, parameter_overrides=[
        Parameter('mavlink.url', value='udpin:127.0.0.1:0'),
        Parameter('bridge.idle_hold_s', value=0.3),
        Parameter('bridge.command_loss_s', value=0.3),
        Parameter('diagnostics.period_s', value=0.2)])
    vehicle = VehicleLoop(bridge.endpoint.local_address[1])
    running = Running(context, bridge)
    probe = Probe(context)
    ex = _probe_executor(context, probe)
    diag = []
    from diagnostic_msgs.msg import DiagnosticArray
    from slungload_ros.nodes.qos import EVENTS
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', diag.append, EVENTS)
    try:
        assert _spin(ex, 8.0, lambda: probe.status_values().get('link') == 'up')
        assert _call(ex, probe, 'arm').success
        # The controller commands from the arm on, past the HEARTBEAT that shows OFFBOARD
        # to the bridge: no trip.
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            probe.command(4.0, 0.0, 0.0)
            _spin(ex, 0.02)
        assert probe.status_values().get('offboard') == 'true'
        assert vehicle.state().mode == 'OFFBOARD'
        assert bridge.command_loss_landings == 0
        t_stop = time.monotonic()
        assert _spin(ex, 5.0, lambda: vehicle.state().mode == 'AUTO.LAND')
        # The last command reached the bridge a little before t_stop was read.
        assert time.monotonic() - t_stop >= 0.3 - 0.05
        assert _spin(ex, 3.0, lambda: probe.status_values().get('landing') == 'true')
        assert not bridge.endpoint.vehicle_status().streaming
        errors = [m for lvl, m in log_records if lvl == 'error']
        assert any(m.startswith('no control/attitude_thrust for ') and 'while armed in OFFBOARD'
                   in m and 'asking the autopilot to land' in m for m in errors), errors

        def counted():
            for arr in diag:
                for st in arr.status:
                    kv = {k.key: k.value for k in st.values}
                    if kv.get('command_loss_landings') == '1':
                        return True
            return False
        assert _spin(ex, 3.0, counted)
        _spin(ex, 1.0)
        assert bridge.command_loss_landings == 1  # tripped once, not at every tick
        assert _call(ex, probe, 'kill').success
    finally:
        ex.shutdown()
        probe.node.destroy_node()
        running.close()
        vehicle.close()


def test_kill_and_setpoints_are_served_while_arm_waits(context):
    # The arm blocks a worker of the services' executor for the whole warm-up; the bridge's
    # own executor (setpoints) and a kill must not wait for it.
    with _warming_up(context, 30.0) as (bridge, vehicle, probe, ex):
        assert _spin(ex, 3.0, probe.clients['arm'].service_is_ready)
        arm = probe.clients['arm'].call_async(Trigger.Request())
        _spin(ex, 0.5)
        assert not arm.done(), 'arm answered before the warm-up could end'
        received = bridge.command_counters().received
        for _ in range(20):
            probe.command(0.4, 0.0, 0.0)
            _spin(ex, 0.02)
        assert _spin(ex, 2.0, lambda: bridge.command_counters().received >= received + 15)
        t0 = time.monotonic()
        res = _call(ex, probe, 'kill', timeout=3.0)
        assert res.success, res.message
        assert time.monotonic() - t0 < 1.0, 'kill waited for the arm'
        assert not vehicle.state().armed
        assert _spin(ex, 5.0, arm.done)
        assert not arm.result().success
