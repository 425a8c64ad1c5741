"""Simulated world on real loopback sockets (ephemeral ports), its scenario options and CLI."""

import contextlib
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.params import VehicleParams, load_param_files
from slungload_ros.links.faults import FaultConfig, FaultyTransport
from slungload_ros.links.mavlink_endpoint import MavlinkConfig, MavlinkEndpoint
from slungload_ros.links.mavlink_codec import MavlinkCodec
from slungload_ros.links.mavlink_messages import AttitudeSetpoint
from slungload_ros.links.mavlink_profiles import SETPOINT_TYPE_MASK
from slungload_ros.links.natnet_client import NatNetClient, NatNetConfig
from slungload_ros.sim.battery import lipo_rest_cell_v
from slungload_ros.params.schema import defaults_of, load_schema
from slungload_ros.sim.scenario import GustConfig, GustModel, SimScenario
from slungload_ros.core.rotation import rpy_to_quaternion
from slungload_ros.sim.world import SimWorld, load_sim_params

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EPHEMERAL = {'sim.mavlink.bind': '127.0.0.1:0', 'sim.natnet.command_port': 0}


def wait_for(cond, timeout=3.0, step=0.01):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return cond()


@contextlib.contextmanager
def world_and_endpoint(profile='px4', **overrides):
    """A running world and a started endpoint that the vehicle sends to; all closed on exit."""
    params = load_sim_params(overrides={**EPHEMERAL, 'sim.mavlink.profile': profile,
                                        **overrides})
    vp = VehicleParams.from_params(params)
    endpoint = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0', profile=profile),
                               vp.thrust_map)
    world = None
    try:
        params['sim.mavlink.remote'] = f'127.0.0.1:{endpoint.local_address[1]}'
        world = SimWorld(params)
        endpoint.start()
        world.start()
        assert wait_for(lambda: endpoint.vehicle_status().connected, 5.0)
        # The first heartbeat goes out at the first step, ground truth a few steps later.
        assert wait_for(lambda: world.ground_truth() is not None, 5.0)
        yield world, endpoint
    finally:
        if world is not None:
            world.stop()
        endpoint.close()
    assert world is None or world.loop_error is None


@contextlib.contextmanager
def world_only(**overrides):
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # where the vehicle heartbeats go
    sink.bind(('127.0.0.1', 0))
    params = load_sim_params(overrides={
        **EPHEMERAL, 'sim.mavlink.remote': f'127.0.0.1:{sink.getsockname()[1]}', **overrides})
    world = SimWorld(params)
    try:
        world.start()
        yield world
    finally:
        world.stop()
        sink.close()
    assert world.loop_error is None


class Feeder:
    """Refreshes the endpoint's setpoint at 100 Hz, as the controller would."""

    def __init__(self, endpoint, thrust_n):
        self.endpoint = endpoint
        self.thrust_n = thrust_n
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='feeder')

    def _run(self):
        while not self._stop.is_set():
            self.endpoint.set_setpoint(AttitudeSetpoint(0.0, 0.0, 0.0, self.thrust_n))
            self._stop.wait(0.01)

    def __enter__(self):
        self.endpoint.set_setpoint(AttitudeSetpoint(0.0, 0.0, 0.0, self.thrust_n))
        self._thread.start()
        self.endpoint.set_streaming(True)
        return self

    def stop(self):
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()

    def __exit__(self, *exc):
        self.stop()


def offboard_and_arm(endpoint):
    # The vehicle counts the 1 s warm-up on its own (simulated) clock, which a host stall
    # holds back: leave a margin over it.
    assert wait_for(lambda: endpoint.stream_running_s() > 1.5, timeout=5.0)
    res = endpoint.set_mode()
    assert res.ok, res.detail
    res = endpoint.arm()
    assert res.ok, res.detail


# ---- MAVLink: arm, offboard, lift-off -----------------------------------------------------

def test_endpoint_arms_offboard_and_hover_thrust_lifts_off():
    with world_and_endpoint() as (world, endpoint):
        assert endpoint.request_attitude_stream().ok
        hover = world.nominal.f_eq
        rest_z = world.scenario.plant.quad_rest_z
        with Feeder(endpoint, 1.05 * hover):
            assert wait_for(lambda: endpoint.stream_running_s() > 0.5)
            gt = world.ground_truth()
            assert gt.quad_on_ground and not gt.armed and gt.thrust_n == 0.0
            # PX4 rules: arming in MANUAL leaves the motors idle; OFFBOARD needs the stream.
            offboard_and_arm(endpoint)
            assert wait_for(lambda: world.ground_truth().quad_pos[2] > rest_z + 0.3, 6.0)
            gt = world.ground_truth()
            assert gt.armed and gt.mode == 'OFFBOARD' and not gt.quad_on_ground
            assert gt.thrust_n == pytest.approx(1.05 * hover, rel=1e-3)
            assert wait_for(lambda: endpoint.vehicle_status().armed, 3.0)
        # Telemetry: ATTITUDE at the requested 500 Hz, level in the climb.
        att = endpoint.latest_attitude()
        assert abs(att.roll) < 1e-6 and abs(att.pitch) < 1e-6
        rx = endpoint.stats().attitude_received
        t_run = world.sim_time
    assert rx == pytest.approx(500.0 * t_run, rel=0.1)


def test_failsafe_lands_and_disarms_when_setpoints_stop():
    with world_and_endpoint(**{'sim.start_airborne': True,
                               'sim.start_position_m': [0.0, 0.0, 0.9],
                               'sim.failsafe.land_speed_mps': 0.8,
                               'sim.failsafe.disarm_delay_s': 0.3}) as (world, endpoint):
        gt = world.ground_truth()
        assert gt.held and gt.cable_taut and gt.quad_pos[2] == pytest.approx(0.9)
        with Feeder(endpoint, world.nominal.f_eq) as feeder:
            offboard_and_arm(endpoint)
            assert wait_for(lambda: not world.ground_truth().held, 3.0)
            assert wait_for(lambda: endpoint.vehicle_status().offboard, 1.0)
            time.sleep(0.3)
            feeder.stop()
            endpoint.set_streaming(False)
            t_stop = world.sim_time
            assert wait_for(lambda: world.ground_truth().failsafe, 3.0)
            t_fs = world.sim_time
            assert t_fs - t_stop >= world.scenario.failsafe.setpoint_timeout_s - 0.05
            # Recorded from here: the endpoint sees the mode seconds later (below).
            descent = []
            world.on_ground_truth = descent.append
            # An unexpected mode change needs 3 HEARTBEATs (1 Hz) to be adopted.
            assert wait_for(lambda: endpoint.vehicle_status().mode == 'AUTO.LAND', 5.0)
            assert not endpoint.vehicle_status().offboard  # what the mission goes Off on
            assert wait_for(lambda: world.ground_truth().quad_pos[2] < -0.2, 6.0)
            world.on_ground_truth = None
            speeds = [g.quad_vel[2] for g in descent if -0.2 < g.quad_pos[2] < 0.3]
            assert len(speeds) > 20
            assert np.mean(speeds) == pytest.approx(-0.8, abs=0.15)
            assert wait_for(lambda: not world.ground_truth().armed, 8.0)
        gt = world.ground_truth()
        assert gt.quad_on_ground and gt.load_on_ground and gt.thrust_n == 0.0
        assert wait_for(lambda: not endpoint.vehicle_status().armed, 6.0)
        st = world.stats()
        assert st.failsafe_activations == 1 and st.failsafe_disarms == 1
        assert st.commanded_landings == 0


@pytest.mark.parametrize('profile', ['px4', 'ardupilot'])
def test_commanded_land_descends_to_the_floor_and_disarms(profile):
    overrides = {'sim.start_airborne': True, 'sim.start_position_m': [0.0, 0.0, 0.9],
                 'sim.failsafe.disarm_delay_s': 0.3}
    with world_and_endpoint(profile, **overrides) as (world, endpoint):
        with Feeder(endpoint, world.nominal.f_eq) as feeder:
            offboard_and_arm(endpoint)
            assert wait_for(lambda: not world.ground_truth().held, 3.0)
            time.sleep(0.2)
            descent = []
            world.on_ground_truth = descent.append
            # As the drone bridge does: stop the stream, then ask the autopilot to land.
            feeder.stop()
            endpoint.set_streaming(False)
            res = endpoint.land()
            assert res.ok, res.detail
            assert wait_for(lambda: world.ground_truth().mode in ('AUTO.LAND', 'LAND'), 1.0)
            gt = world.ground_truth()
            assert not gt.failsafe and gt.armed
            assert wait_for(lambda: endpoint.vehicle_status().landing, 2.0)
            assert wait_for(lambda: world.ground_truth().quad_on_ground, 8.0)
            assert wait_for(lambda: not world.ground_truth().armed, 3.0)
            world.on_ground_truth = None
        gt = world.ground_truth()
        assert gt.quad_on_ground and gt.thrust_n == 0.0 and not gt.failsafe
        air = [g for g in descent if not g.quad_on_ground]
        assert len(air) > 50
        # The land controller flew it down at land_speed_mps, not a drop.
        speeds = [g.quad_vel[2] for g in air if g.quad_pos[2] < 0.3]
        assert np.mean(speeds) == pytest.approx(-world.scenario.failsafe.land_speed_mps,
                                                abs=0.15)
        touchdown = max(-g.quad_vel[2] for g in descent)
        assert touchdown <= 1.0, touchdown
        st = world.stats()
        assert st.commanded_landings == 1 and st.commanded_land_disarms == 1
        assert st.failsafe_activations == 0


def test_battery_drains_only_while_the_motors_run():
    with world_and_endpoint(**{'sim.battery.start_pct': 50.0,
                               'sim.battery.drain_pct_per_s': 10.0}) as (world, endpoint):
        assert endpoint.request_message_interval('SYS_STATUS', 20.0).ok
        assert wait_for(lambda: endpoint.vehicle_status().battery is not None, 3.0)
        with Feeder(endpoint, 0.5 * world.nominal.f_eq):
            endpoint.set_streaming(True)
            time.sleep(0.5)
            # Disarmed: the pack holds its charge.
            assert endpoint.vehicle_status().battery.remaining_pct == 50
            offboard_and_arm(endpoint)
            t_arm = world.sim_time
            assert wait_for(lambda: endpoint.vehicle_status().battery.remaining_pct <= 45, 3.0)
            used = 50 - endpoint.vehicle_status().battery.remaining_pct
            # 10 %/s of simulated time, with the SYS_STATUS period (50 ms) and rounding.
            assert used <= 10.0 * (world.sim_time - t_arm) + 1.5
            # The voltage is 3 cells at the resting voltage of the charge, within the 50 ms
            # of drain between two SYS_STATUS (0.5 %) and the mV rounding.
            battery = endpoint.vehicle_status().battery
            assert battery.voltage_v == pytest.approx(
                3 * lipo_rest_cell_v(battery.remaining_pct), abs=0.02)
    with world_and_endpoint() as (world, endpoint):
        assert endpoint.request_message_interval('SYS_STATUS', 20.0).ok
        assert wait_for(lambda: endpoint.vehicle_status().battery is not None, 3.0)
        assert endpoint.vehicle_status().battery.remaining_pct is None  # -1: unknown
        assert endpoint.vehicle_status().battery.voltage_v is None


def test_a_voltage_only_monitor_reports_no_charge():
    with world_and_endpoint(**{'sim.battery.start_pct': 20.0, 'sim.battery.cells': 4,
                               'sim.battery.report_pct': False}) as (world, endpoint):
        assert endpoint.request_message_interval('SYS_STATUS', 20.0).ok
        assert wait_for(lambda: endpoint.vehicle_status().battery is not None, 3.0)
        battery = endpoint.vehicle_status().battery
        assert battery.remaining_pct is None
        assert battery.voltage_v == pytest.approx(4 * 3.74, abs=1e-3)


def test_the_cell_curve_rises_with_the_charge_and_is_clipped():
    charges = np.linspace(-10.0, 110.0, 121)
    volts = [lipo_rest_cell_v(c) for c in charges]
    assert np.all(np.diff(volts) >= 0.0)
    assert volts[0] == lipo_rest_cell_v(0.0) and volts[-1] == lipo_rest_cell_v(100.0) == 4.2
    assert lipo_rest_cell_v(25.0) == pytest.approx(0.5 * (3.74 + 3.77))


# ---- NatNet: frames at the ground truth -----------------------------------------------------

@pytest.mark.parametrize('up_axis', ['y', 'z'])
def test_natnet_client_receives_quad_and_load_at_50_hz_at_ground_truth(up_axis):
    noise = 0.001
    with world_only(**{'sim.start_xy_m': [0.5, -0.3], 'sim.natnet.up_axis': up_axis,
                       'sim.natnet.position_noise_std_m': noise}) as world:
        frames = []
        client = NatNetClient(NatNetConfig(command_port=world.natnet_command_address[1],
                                           up_axis=up_axis, bodies=('quad', 'load')),
                              on_frame=frames.append)
        try:
            client.start()
            time.sleep(1.0)
        finally:
            client.close()
        gt = world.ground_truth()
    n = len(frames)
    # 50 Hz: typically 20 ms apart on the world's clock; a host stall that holds the VM back
    # loses frames (the world does not send them late) but never sends two at once.
    assert 35 <= n <= 55
    steps = np.diff([f.timestamp_s for f in frames])
    assert np.median(steps) == pytest.approx(0.02, abs=2e-3) and np.all(steps > 0.015)
    assert np.mean(np.abs(steps - 0.02) < 2e-3) >= 0.9
    for frame in frames:
        bodies = {b.name: b for b in frame.bodies}
        assert set(bodies) == {'quad', 'load'}
        assert all(b.tracking_valid for b in bodies.values())
        np.testing.assert_allclose(bodies['quad'].position, gt.quad_pos, atol=6 * noise)
        np.testing.assert_allclose(bodies['load'].position, gt.load_pos, atol=6 * noise)
        np.testing.assert_allclose(bodies['load'].quaternion_xyzw, (0, 0, 0, 1), atol=1e-6)
        np.testing.assert_allclose(bodies['quad'].quaternion_xyzw, (0, 0, 0, 1), atol=1e-6)
    # ENU: the quadrotor stands above the load, both at the requested x, y.
    assert gt.quad_pos == pytest.approx((0.5, -0.3, -0.45))
    assert gt.load_pos == pytest.approx((0.5, -0.3, -0.5))


def test_natnet_loss_20_percent_drops_a_fifth_of_the_frames():
    with world_only(**{'sim.natnet.rate_hz': 200.0, 'sim.faults.natnet.loss_pct': 20.0,
                       'sim.faults.natnet.seed': 7}) as world:
        frames = []
        client = NatNetClient(NatNetConfig(command_port=world.natnet_command_address[1]),
                              on_frame=frames.append)
        try:
            client.start()
            time.sleep(1.5)
            faults = world.stats().faults['natnet']
            time.sleep(0.05)  # let the frames delivered so far arrive
            client_stats = client.stats()
            later = world.stats().faults['natnet']
        finally:
            client.close()
    # Every frame published while the client was connected was offered to the fault model;
    # a fifth is lost (4 sigma of the binomial), exactly as the seeded model decides.
    n = faults.offered
    assert n > 250 and faults.queued == 0
    assert faults.dropped_loss == pytest.approx(0.2 * n, abs=4.0 * math.sqrt(n * 0.16))
    replay = FaultyTransport(lambda data, addr: None, FaultConfig(loss_pct=20.0, seed=7))
    for _ in range(n):
        replay.send(b'x')
    assert replay.stats().dropped_loss == faults.dropped_loss
    assert faults.delivered == faults.offered - faults.dropped_loss
    # Loopback loses nothing else: the client received every frame let through before its
    # count was read, and none that had not been let through by then.
    assert faults.delivered <= client_stats.frames <= later.delivered
    assert client_stats.gaps >= faults.dropped_loss - 2
    assert client_stats.dropped_malformed == 0 and client_stats.dropped_stale == 0


def test_quaternion_matches_the_thesis_rotation():
    from slungload_ros.core.kinematics import thrust_direction
    for roll, pitch, yaw in ((0.1, -0.2, 0.3), (-0.3, 0.05, 0.0)):
        w, x, y, z = rpy_to_quaternion(roll, pitch, yaw)
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(r[:, 2], thrust_direction(roll, pitch, yaw), atol=1e-12)


# ---- latency tracing ---------------------------------------------------------------------

def test_latency_samples_match_setpoints_to_their_source_frames():
    """A stand-in drone bridge stamps setpoints with the source frame's mocap stamp."""
    with world_only(**{'sim.natnet.rate_hz': 100.0,
                       'sim.natnet.camera_latency_s': 0.008}) as world:
        codec = MavlinkCodec(255, 191)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        vehicle = world.mavlink_address
        sent = {}

        def on_frame(frame):
            # The mocap bridge's stamp: receive time minus the latency Motive reports.
            stamp = frame.received_time - frame.server_latency_s
            tbm = int(stamp * 1000.0) & 0xFFFFFFFF
            for _ in range(2):  # the bridge repeats the newest setpoint
                msg = codec.mav.set_attitude_target_encode(tbm, 1, 1, SETPOINT_TYPE_MASK,
                                                           [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.1)
                sock.sendto(codec.encode(msg), vehicle)
            sent[frame.frame_number] = tbm

        client = NatNetClient(NatNetConfig(command_port=world.natnet_command_address[1]),
                              on_frame=on_frame)
        streamed = []
        try:
            client.start()
            for _ in range(5):  # what the sim node streams, every 0.2 s here
                time.sleep(0.2)
                streamed += world.new_latency_samples()
        finally:
            client.close()
            sock.close()
        time.sleep(0.05)
        streamed += world.new_latency_samples()
        samples = world.latency_samples()
        setpoints = world.setpoint_trace()
    # The incremental matching gives exactly the samples of the whole-trace one.
    assert [(s.frame_number, s.latency_s) for s in streamed] == \
        [(s.frame_number, s.latency_s) for s in samples]
    with world_only() as idle:
        assert idle.new_latency_samples() == []
    assert len(sent) > 50 and len(setpoints) >= 2 * len(sent) - 2
    numbers = [s.frame_number for s in samples]
    assert len(set(numbers)) == len(numbers)
    # The stand-in bridge stamps with the kernel's arrival time, so a frame is matched even
    # when its thread was late, and a match is always the right frame.
    assert len(numbers) >= 0.6 * len(sent)
    # Frames are 10 ms apart, so a stamp within 1 ms of the frame's is that frame. (Twice in
    # CI on a stalled VM a pair was 1 ms off, cause not found; the latency figures use the
    # simulator's own send and arrival times, not this stamp.)
    for s in samples:
        assert abs(s.time_boot_ms - sent[s.frame_number]) <= 1
    # Latency is positive; a host stall may delay a few frames, the bulk is fast.
    lat = np.array([s.latency_s for s in samples])
    assert np.all(lat > 0.0) and np.mean(lat < 0.02) >= 0.9
    for s in samples:
        assert s.latency_s == pytest.approx(s.setpoint_recv_time - s.frame_send_time)
    # The first of the two setpoints per frame is the one taken.
    recvs = [r for r, _ in setpoints]
    for s in samples:
        i = recvs.index(s.setpoint_recv_time)
        assert i == 0 or setpoints[i - 1][1] != setpoints[i][1]


# ---- ground truth, scenario ------------------------------------------------------------------

def test_ground_truth_callback_at_its_rate():
    got = []
    with world_only(**{'sim.ground_truth_rate_hz': 100.0}) as world:
        world.on_ground_truth = got.append
        time.sleep(0.5)
        world.on_ground_truth = None
    ts = np.array([g.t for g in got])
    assert 40 <= len(got) <= 60
    np.testing.assert_allclose(np.diff(ts), 0.01, atol=1e-9)
    g = got[-1]
    assert g.mode == 'MANUAL' and not g.armed and not g.cable_taut and g.quad_on_ground


def test_run_for_and_realtime_report():
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(('127.0.0.1', 0))
    world = SimWorld(load_sim_params(overrides={
        **EPHEMERAL, 'sim.mavlink.remote': f'127.0.0.1:{sink.getsockname()[1]}'}))
    try:
        t0 = time.perf_counter()
        world.run_for(0.5)
        elapsed = time.perf_counter() - t0
        rep = world.realtime_report()
    finally:
        world.close()
        sink.close()
    assert rep.steps == 500 and world.sim_time == pytest.approx(0.5)
    assert 0.49 < elapsed < 5.0  # paced in real time: never faster than the wall clock
    assert rep.integration.count == 500 and rep.integration.p50_ms < 1.0
    assert rep.integration.max_ms >= rep.integration.p99_ms >= rep.integration.p50_ms


def test_sim_yaml_matches_the_parameter_schema():
    flat = load_param_files([os.path.join(REPO, 'config', 'sim.yaml')], node='sim')
    assert flat == defaults_of('sim.')
    assert SimScenario.from_params(flat) == SimScenario.from_params({}) == SimScenario()
    for key in defaults_of('sim.'):
        assert load_schema().defs[key].description, key


def test_live_keys_are_checked_and_the_others_refused():
    assert SimScenario.check_live('sim.force_quad_n', [1, 0, 0]) == [1.0, 0.0, 0.0]
    with pytest.raises(ParameterError, match='sim.force_quad_n'):
        SimScenario.check_live('sim.force_quad_n', [99.0, 0.0, 0.0])
    with pytest.raises(ParameterError, match='restart'):
        SimScenario.check_live('sim.mass_mismatch', 0.1)
    with pytest.raises(ParameterError, match='nearest known: sim.force_quad_n'):
        SimScenario.check_live('sim.force_qaud_n', [0.0, 0.0, 0.0])


@pytest.mark.parametrize('key, value', [
    ('sim.rate_hz', 50.0), ('sim.rate_hz', 'fast'), ('sim.typo', 1.0),
    ('sim.natnet.rate_hz', 400.0), ('sim.natnet.up_axis', 'x'),
    ('sim.faults.natnet.loss_pct', 120.0), ('sim.faults.mavlink_rx.lost_pct', 1.0),
    ('sim.mavlink.profile', 'betaflight'), ('sim.mavlink.bind', 'nowhere'),
    ('sim.failsafe.action', 'panic'), ('sim.start_xy_m', [1.0]),
    ('sim.start_airborne', 'yes'), ('sim.gust.tau_s', 0.0), ('sim.natnet.body_names', ['a']),
])
def test_scenario_validation_names_the_key(key, value):
    with pytest.raises(ParameterError, match=re.escape(key)):
        SimScenario.from_params({key: value})


def test_scenario_options_reach_the_plant():
    params = load_sim_params(overrides={
        **EPHEMERAL, 'sim.mass_mismatch': 0.2, 'sim.attitude_bias_rad': [0.01, -0.02],
        'sim.pivot_offset_m': [0.0, 0.0, -0.04], 'sim.force_load_n': [0.0, 0.0, -0.1],
        'sim.start_airborne': True, 'sim.initial_theta_l_rad': math.pi / 10,
        'sim.initial_phi_l_rad': -math.pi / 10})
    world = SimWorld(params)
    try:
        assert world.vehicle_params.m_q == pytest.approx(1.2 * world.nominal.m_q)
        d = world.plant.disturbance
        np.testing.assert_array_equal(d.attitude_bias, [0.01, -0.02])
        np.testing.assert_array_equal(d.pivot_offset, [0.0, 0.0, -0.04])
        np.testing.assert_array_equal(d.force_load, [0.0, 0.0, -0.1])
        x = world.plant.taut_state
        assert (x[3], x[4]) == pytest.approx((math.pi / 10, -math.pi / 10))
        assert world.plant.attitude() == pytest.approx((0.01, -0.02))
    finally:
        world.close()


def test_gust_is_seeded_with_the_documented_statistics():
    cfg = GustConfig(std_quad_n=(0.2, 0.1, 0.0), std_load_n=(0.0, 0.0, 0.05), tau_s=0.05,
                     seed=4)
    dt = 0.01
    a = GustModel(cfg, dt).samples(40000)
    b = GustModel(cfg, dt).samples(40000)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a.std(axis=0), [0.2, 0.1, 0.0, 0.0, 0.0, 0.05], rtol=0.06)
    lag1 = np.corrcoef(a[:-1, 0], a[1:, 0])[0, 1]
    assert lag1 == pytest.approx(math.exp(-dt / cfg.tau_s), abs=0.02)


# ---- the CLI -----------------------------------------------------------------------------

def _start_cli(*args):
    return subprocess.Popen([sys.executable, '-m', 'slungload_ros.tools.cli', 'sim', *args],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_cli_exits_0_on_signal_and_frees_its_ports(sig):
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(('127.0.0.1', 0))
    proc = _start_cli('--set', 'sim.mavlink.bind=127.0.0.1:0',
                      '--set', f'sim.mavlink.remote=127.0.0.1:{sink.getsockname()[1]}',
                      '--set', 'sim.natnet.command_port=0')
    try:
        line, lines = '', []
        deadline = time.monotonic() + 20.0
        while 'sim serving' not in line and time.monotonic() < deadline:
            line = proc.stderr.readline()
            lines.append(line)
            if not line and proc.poll() is not None:
                break
        assert 'sim serving' in line, ''.join(lines)
        mav = int(re.search(r'MAVLink vehicle 127\.0\.0\.1:(\d+)', line).group(1))
        nat = int(re.search(r'command 127\.0\.0\.1:(\d+)', line).group(1))
        # The vehicle is alive: its heartbeat reaches the configured remote.
        sink.settimeout(3.0)
        data, addr = sink.recvfrom(2048)
        assert data[0] == 0xFD and addr[1] == mav
        t0 = time.monotonic()
        proc.send_signal(sig)
        rc = proc.wait(timeout=5.0)
        assert time.monotonic() - t0 < 2.0
        assert rc == 0, proc.stderr.read()
        for port in (mav, nat):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                s.bind(('127.0.0.1', port))
            finally:
                s.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
        sink.close()


def test_cli_realtime_check_json():
    proc = _start_cli('--realtime-check', '--seconds', '1', '--json')
    out, err = proc.communicate(timeout=20)
    report = json.loads(out)
    assert set(report) >= {'integration', 'telemetry', 'steps', 'seconds'}
    for part in ('integration', 'telemetry'):
        assert set(report[part]) >= {'p50_ms', 'p99_ms', 'max_ms', 'overruns'}
    # 1 kHz over the measured window. The loop may be up to sim.realtime.max_catchup_s (0.1 s)
    # behind its schedule at either end of the window and catches up in a burst (further
    # behind, it re-anchors and counts a resync), so the count is 1000 * seconds +- 100 steps.
    assert report['steps'] == pytest.approx(1000 * report['seconds'], abs=105) or \
        report['resyncs'] > 0
    assert report['telemetry']['count'] == pytest.approx(report['steps'] / 2, abs=15)
    failed = (report['integration']['p99_ms'] >= 1.0 or report['telemetry']['p99_ms'] >= 1.0)
    assert proc.returncode == (1 if failed else 0), err
    assert failed == ('realtime check failed' in err)


def test_cli_rejects_bad_options():
    proc = _start_cli('--set', 'sim.rate_hz=5')
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 2 and 'sim.rate_hz' in err
    proc = _start_cli('--seconds', '3')
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 2 and '--realtime-check' in err


# ---- the ROS node (in process, private context) ------------------------------------------

def test_sim_node_publishes_ground_truth_and_guards_its_parameters():
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from slungload_ros.nodes.qos import STREAM
    from slungload_ros.nodes.sim_node import STATUS_NAMES, SimNode

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(('127.0.0.1', 0))
    flat = load_param_files([os.path.join(REPO, 'config', 'vehicle.yaml')])
    flat.update({**EPHEMERAL, 'sim.mavlink.remote': f'127.0.0.1:{sink.getsockname()[1]}',
                 'sim.start_xy_m': [0.25, -0.5]})
    overrides = [Parameter(k, value=v) for k, v in flat.items()]
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=74)
    node = probe = None
    try:
        with pytest.raises(ParameterError, match='vehicle.'):
            SimNode(context=ctx, namespace='bare', parameter_overrides=[
                Parameter(k, value=v) for k, v in EPHEMERAL.items()])
        node = SimNode(context=ctx, namespace='uav1', parameter_overrides=overrides)
        probe = rclpy.create_node('probe', context=ctx, namespace='uav1')
        got = {'quad': [], 'load': [], 'swing': [], 'status': []}
        probe.create_subscription(Odometry, 'sim/ground_truth', got['quad'].append, STREAM)
        probe.create_subscription(Odometry, 'sim/ground_truth/load', got['load'].append,
                                  STREAM)
        probe.create_subscription(JointState, 'sim/ground_truth/swing', got['swing'].append,
                                  STREAM)
        probe.create_subscription(JointState, 'sim/ground_truth/status',
                                  got['status'].append, STREAM)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(probe)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and min(len(v) for v in got.values()) < 20:
            ex.spin_once(timeout_sec=0.02)
        assert min(len(v) for v in got.values()) >= 20
        q, ld = got['quad'][-1], got['load'][-1]
        assert (q.header.frame_id, q.child_frame_id) == ('map', 'quad')
        assert (ld.header.frame_id, ld.child_frame_id) == ('map', 'load')
        assert (q.pose.pose.position.x, q.pose.pose.position.y,
                q.pose.pose.position.z) == pytest.approx((0.25, -0.5, -0.45))
        assert ld.pose.pose.position.z == pytest.approx(-0.5)
        assert ld.pose.pose.orientation.w == 1.0
        assert list(got['swing'][-1].name) == ['theta_l', 'phi_l']
        st = got['status'][-1]
        assert tuple(st.name) == STATUS_NAMES
        flags = dict(zip(st.name, st.position))
        assert flags['quad_on_ground'] == 1.0 and flags['armed'] == 0.0
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in got['quad']]
        assert abs(stamps[-1] - time.time()) < 1.0
        # Ports are read-only, start-up keys refuse changes, disturbances are live.
        res = node.set_parameters([Parameter('sim.mavlink.bind', value='127.0.0.1:1')])
        assert not res[0].successful
        res = node.set_parameters([Parameter('sim.mass_mismatch', value=0.1)])
        assert not res[0].successful and 'restart' in res[0].reason
        res = node.set_parameters([Parameter('sim.force_quad_n', value=[0.1, 0.0, 0.0])])
        assert res[0].successful
        np.testing.assert_array_equal(node.world.plant.disturbance.force_quad, [0.1, 0, 0])
        res = node.set_parameters([Parameter('sim.force_quad_n', value=[99.0, 0.0, 0.0])])
        assert not res[0].successful and 'sim.force_quad_n' in res[0].reason
        d = node.describe_parameters(['sim.natnet.rate_hz'])[0]
        assert d.floating_point_range[0].to_value == 360.0 and d.description
    finally:
        if node is not None:
            node.destroy_node()
        if probe is not None:
            probe.destroy_node()
        rclpy.shutdown(context=ctx)
        sink.close()
    assert not node.world.running
