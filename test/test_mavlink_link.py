"""MAVLink 2 endpoint <-> simulated vehicle on real loopback UDP sockets (ephemeral ports)."""

import contextlib
import math
import os
import socket
import threading
import sys
import time

import pytest
import yaml

from pymavlink.dialects.v20 import common as mavlink2

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.thrust_map import ThrustMap
from slungload_ros.links.faults import FaultConfig, FaultyTransport
from slungload_ros.links.mavlink_endpoint import MavlinkConfig, MavlinkEndpoint
from slungload_ros.links.mavlink_codec import MavlinkCodec, load_signing_key
from slungload_ros.links.mavlink_messages import AttitudeSetpoint, SetpointError
from slungload_ros.links.mavlink_profiles import (land_mode, mode_name, offboard_mode,
                                                  thrust_to_command)
from slungload_ros.sim.mavlink_vehicle import (AttitudeState, MavlinkVehicle,
                                               MavlinkVehicleConfig)

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TM = ThrustMap(f_range_n=(0.4, 8.0))
HOVER_N = (0.451 + 0.045) * 9.81


def wait_for(cond, timeout=2.0, step=0.005):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return cond()


class VehicleRunner:
    """Drives vehicle.poll/tick at 1 kHz from a thread, paced with time.perf_counter."""

    def __init__(self, vehicle, attitude=AttitudeState(0.0, 0.0, 0.0), hz=1000.0):
        self.vehicle = vehicle
        self.attitude = attitude
        self.period = 1.0 / hz
        self.each_tick = None  # optional callable(now), e.g. a FaultyTransport pump
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='vehicle-runner')

    def _run(self):
        nxt = time.perf_counter()
        while not self._stop.is_set():
            now = time.perf_counter()
            with self.lock:
                self.vehicle.poll(now)
                self.vehicle.tick(now, self.attitude)
                if self.each_tick is not None:
                    self.each_tick(now)
            nxt += self.period
            delay = nxt - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.05:
                nxt = time.perf_counter()

    def read(self, fn):
        with self.lock:
            return fn(self.vehicle)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


@contextlib.contextmanager
def link(profile='px4', ep=None, veh=None, mode='udpin', attitude=None):
    """Endpoint + vehicle + 1 kHz runner, all closed and joined on exit."""
    ep = dict(ep or {})
    veh = dict(veh or {})
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # where an unlearnt vehicle sends
    sink.bind(('127.0.0.1', 0))
    vehicle = endpoint = None
    try:
        if mode == 'udpin':
            endpoint = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0', profile=profile,
                                                     **ep), TM)
            remote = endpoint.local_address[1]  # the vehicle is configured with our port
        else:
            remote = sink.getsockname()[1]
        vehicle = MavlinkVehicle(MavlinkVehicleConfig(
            bind='127.0.0.1:0', remote='127.0.0.1:%d' % remote, profile=profile, **veh), TM)
        if mode == 'udpout':
            endpoint = MavlinkEndpoint(MavlinkConfig(
                url='udpout:127.0.0.1:%d' % vehicle.address[1], profile=profile, **ep), TM)
        endpoint.start()
        with VehicleRunner(vehicle, attitude or AttitudeState(0.0, 0.0, 0.0)) as runner:
            assert wait_for(lambda: endpoint.vehicle_status().connected or mode == 'udpout')
            yield endpoint, vehicle, runner
    finally:
        if endpoint is not None:
            endpoint.close()
        if vehicle is not None:
            vehicle.close()
        sink.close()


class Feeder:
    """Keeps the endpoint's setpoint fresh, as the controller does at 100 Hz."""

    def __init__(self, endpoint, sp):
        self.endpoint = endpoint
        self.sp = sp
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run)

    def _run(self):
        while not self._stop.is_set():
            self.endpoint.set_setpoint(self.sp)
            self._stop.wait(0.01)

    def __enter__(self):
        self.endpoint.set_setpoint(self.sp)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


class RawPeer:
    """A bare pymavlink sender with its own ids and key, for foreign/unsigned traffic."""

    def __init__(self, system, component, key=None):
        self.codec = MavlinkCodec(system, component, key, link_id=7)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', 0))

    def send(self, msg, addr):
        self.sock.sendto(self.codec.encode(msg), addr)

    def heartbeat(self):
        return self.codec.mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR,
                                               mavlink2.MAV_AUTOPILOT_PX4, 0, 0, 3)

    def attitude(self):
        return self.codec.mav.attitude_encode(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)

    def close(self):
        self.sock.close()


def write_key(tmp_path, key, name='key.hex'):
    path = tmp_path / name
    path.write_text(key.hex() + '\n')
    return str(path)


# ---- configuration -----------------------------------------------------------------------

def test_config_defaults_are_the_real_world_ones():
    cfg = MavlinkConfig()
    assert cfg.url == 'udpin:127.0.0.1:14540'
    assert (cfg.source_system, cfg.source_component) == (255, 191)
    assert (cfg.target_system, cfg.target_component) == (1, 1)
    assert (cfg.attitude_rate_hz, cfg.setpoint_rate_hz, cfg.heartbeat_rate_hz) == (500, 100, 1)
    vcfg = MavlinkVehicleConfig()
    assert (vcfg.bind, vcfg.remote) == ('127.0.0.1:14580', '127.0.0.1:14540')


@pytest.mark.parametrize('params, name', [
    ({'mavlink.url': 'tcp:127.0.0.1:5760'}, 'mavlink.url'),
    ({'mavlink.url': 'udpout:127.0.0.1:0'}, 'mavlink.url'),
    ({'mavlink.profile': 'paparazzi'}, 'mavlink.profile'),
    ({'mavlink.target_system': 0}, 'mavlink.target_system'),
    ({'mavlink.setpoint_rate_hz': -5.0}, 'mavlink.setpoint_rate_hz'),
    ({'mavlink.command_retries': 1.5}, 'mavlink.command_retries'),
    ({'mavlink.command_timeout_s': 'soon'}, 'mavlink.command_timeout_s'),
    ({'mavlink.ardupilot_thrust_mode': 'rate'}, 'mavlink.ardupilot_thrust_mode'),
    ({'mavlink.profile': 'ardupilot', 'mavlink.ardupilot_thrust_mode': 'climb_rate',
      'mavlink.climb_rate_hover_thrust_n': 0.0}, 'mavlink.climb_rate_hover_thrust_n'),
    ({'mavlink.sysid': 3}, 'mavlink.sysid'),
    ({'mavlink.vehicle_address': '127.0.0.1'}, 'mavlink.vehicle_address'),
    ({'mavlink.vehicle_address': '127.0.0.1:0'}, 'mavlink.vehicle_address'),
    ({'mavlink.vehicle_address': 'host:port'}, 'mavlink.vehicle_address'),
    ({'mavlink.vehicle_address': '127.0.0.1:14580', 'mavlink.url': 'udpout:127.0.0.1:14580'},
     'mavlink.vehicle_address'),
    ({'mavlink.heartbeat_confirm': 0}, 'mavlink.heartbeat_confirm'),
    ({'mavlink.heartbeat_confirm': 11}, 'mavlink.heartbeat_confirm'),
])
def test_from_params_names_the_bad_parameter(params, name):
    with pytest.raises(ParameterError, match=name):
        MavlinkConfig.from_params(params)


def test_from_params_uses_the_callers_prefix_in_errors():
    with pytest.raises(ParameterError, match='link.profile'):
        MavlinkConfig.from_params({'link.profile': 'x'}, prefix='link.')


def flatten(d, prefix=''):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, prefix + k + '.'))
        else:
            out[prefix + k] = v
    return out


def test_links_yaml_drone_bridge_section_builds_a_config():
    with open(os.path.join(REPO, 'config', 'links.yaml')) as fh:
        doc = yaml.safe_load(fh)
    params = flatten(doc['drone_bridge']['ros__parameters'])
    cfg = MavlinkConfig.from_params(params)
    assert cfg == MavlinkConfig(climb_rate_hover_thrust_n=cfg.climb_rate_hover_thrust_n)
    assert cfg.climb_rate_hover_thrust_n == pytest.approx(HOVER_N, abs=1e-3)


def test_signing_key_file_formats(tmp_path):
    key = bytes(range(32))
    raw = tmp_path / 'raw.key'
    raw.write_bytes(key)
    assert load_signing_key(str(raw)) == key
    assert load_signing_key(write_key(tmp_path, key)) == key
    bad = tmp_path / 'bad.key'
    bad.write_text('not a key')
    with pytest.raises(ParameterError, match='mavlink.signing_key_file'):
        load_signing_key(str(bad))
    with pytest.raises(ParameterError, match='mavlink.signing_key_file'):
        load_signing_key(str(tmp_path / 'missing.key'))


def test_offboard_modes():
    assert offboard_mode('px4', 6 << 16) and offboard_mode('px4', (6 << 16) | (1 << 24))
    assert not offboard_mode('px4', 3 << 16)  # POSCTL: the safety pilot's switch
    assert not offboard_mode('px4', (4 << 16) | (6 << 24))  # AUTO.LAND: a failsafe
    assert offboard_mode('ardupilot', 20) and not offboard_mode('ardupilot', 4)
    assert offboard_mode('generic', 0)


def test_mode_names():
    assert mode_name('px4', 6 << 16) == 'OFFBOARD'
    assert mode_name('px4', (4 << 16) | (3 << 24)) == 'AUTO.LOITER'
    assert mode_name('ardupilot', 20) == 'GUIDED_NOGPS'
    assert mode_name('generic', 7) == 'CUSTOM_7'


def test_non_finite_setpoint_is_rejected():
    ep = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0'), TM)
    try:
        with pytest.raises(SetpointError):
            ep.set_setpoint(AttitudeSetpoint(0.0, math.nan, 0.0, 4.0))
    finally:
        ep.close()


# ---- commands and modes ------------------------------------------------------------------

def test_px4_offboard_refused_before_warmup_then_accepted():
    sp = AttitudeSetpoint(0.0, 0.0, 0.0, HOVER_N)
    with link('px4') as (ep, veh, runner):
        assert ep.arm().ok
        assert wait_for(lambda: ep.vehicle_status().armed)
        assert ep.vehicle_status().mode == 'MANUAL' and not ep.vehicle_status().offboard
        res = ep.set_mode()
        assert (res.ok, res.result) == (False, 'refused_locally')
        with Feeder(ep, sp):
            ep.set_streaming(True)
            time.sleep(0.3)
            res = ep.set_mode()
            assert (res.ok, res.result) == (False, 'refused_locally')
            assert 'needs 1 s' in res.detail
            assert runner.read(lambda v: v.stats().commands_received) == 1  # only the arm
            time.sleep(0.9)
            res = ep.set_mode()
            assert res.ok and res.result == 'accepted', res
            assert runner.read(lambda v: v.state.mode) == 'OFFBOARD'
            assert wait_for(lambda: ep.vehicle_status().mode == 'OFFBOARD')
            assert ep.vehicle_status().offboard


def test_px4_vehicle_itself_denies_offboard_without_a_long_enough_stream():
    sp = AttitudeSetpoint(0.0, 0.0, 0.0, HOVER_N)
    with link('px4', ep={'offboard_warmup_s': 0.0}) as (ep, veh, runner):
        with Feeder(ep, sp):
            ep.set_streaming(True)
            assert wait_for(lambda: runner.read(lambda v: v.stats().setpoints_received) > 3)
            res = ep.set_mode()
        assert (res.ok, res.result) == (False, 'denied')
        assert 'offboard rejected' in res.detail  # the vehicle's STATUSTEXT travels along
        assert runner.read(lambda v: v.state.mode) == 'MANUAL'


def test_ardupilot_guided_nogps_and_climb_rate_thrust():
    kw = {'ardupilot_thrust_mode': 'climb_rate', 'climb_rate_hover_thrust_n': HOVER_N,
          'climb_rate_span_n': 2.0}
    with link('ardupilot', ep=kw, veh=kw) as (ep, veh, runner):
        res = ep.set_mode()
        assert res.ok and res.result == 'accepted'
        assert runner.read(lambda v: v.state.mode) == 'GUIDED_NOGPS'
        assert wait_for(lambda: ep.vehicle_status().custom_mode == 20)
        assert ep.arm().ok
        assert ep.thrust_command(HOVER_N) == pytest.approx(0.5)
        with Feeder(ep, AttitudeSetpoint(0.0, 0.0, 0.0, HOVER_N + 1.0)):
            ep.set_streaming(True)
            assert wait_for(lambda: runner.read(lambda v: v.state.setpoint) is not None)
        sp = runner.read(lambda v: v.state.setpoint)
        assert sp.thrust_normalised == pytest.approx(0.75, abs=1e-6)
        assert sp.thrust_n == pytest.approx(HOVER_N + 1.0, abs=1e-3)


def test_ardupilot_thrust_mode_uses_the_map():
    assert thrust_to_command(3.0, TM) == pytest.approx(TM.to_normalised(3.0))
    with link('ardupilot') as (ep, veh, runner):
        assert ep.thrust_command(3.0) == pytest.approx(TM.to_normalised(3.0))


def test_generic_needs_no_mode_and_still_streams():
    with link('generic') as (ep, veh, runner):
        res = ep.set_mode()
        assert (res.ok, res.result) == (True, 'not_required')
        assert runner.read(lambda v: v.stats().commands_received) == 0
        with Feeder(ep, AttitudeSetpoint(0.02, 0.01, 0.0, 3.0)):
            ep.set_streaming(True)
            assert wait_for(lambda: runner.read(lambda v: v.stats().setpoints_received) > 5)
        assert runner.read(lambda v: v.state.offboard)
        assert ep.arm().ok


def test_kill_is_acknowledged_and_sets_killed():
    with link('px4') as (ep, veh, runner):
        assert ep.arm().ok
        runner.read(lambda v: setattr(v, 'landed', False))
        res = ep.disarm()
        assert (res.ok, res.result) == (False, 'denied') and 'not landed' in res.detail
        res = ep.kill()
        assert res.ok and res.result == 'accepted'
        state = runner.read(lambda v: v.state)
        assert state.killed and not state.armed
        assert wait_for(lambda: not ep.vehicle_status().armed)
        assert ep.arm().ok
        assert not runner.read(lambda v: v.state.killed)


def test_arming_denied_with_reason_and_unsupported_command():
    with link('px4') as (ep, veh, runner):
        runner.read(lambda v: setattr(v, 'arming_blocked_reason', 'battery low'))
        res = ep.arm()
        assert (res.ok, res.result) == (False, 'denied') and 'battery low' in res.detail
        res = ep.send_command(mavlink2.MAV_CMD_NAV_TAKEOFF)
        assert (res.ok, res.result) == (False, 'unsupported')
        res = ep.request_message_interval('GPS_RAW_INT', 5.0)
        assert (res.ok, res.result) == (False, 'denied')


def test_command_to_a_silent_peer_times_out_after_retries():
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(('127.0.0.1', 0))
    silent.settimeout(0.5)
    ep = MavlinkEndpoint(MavlinkConfig(url='udpout:127.0.0.1:%d' % silent.getsockname()[1],
                                       command_timeout_s=0.1, command_retries=2), TM)
    try:
        ep.start()
        t0 = time.monotonic()
        res = ep.kill()
        elapsed = time.monotonic() - t0
        assert (res.ok, res.result) == (False, 'timeout')
        assert 0.29 < elapsed < 0.6
        codec = MavlinkCodec(1, 1)
        confirmations = []
        while True:
            try:
                data = silent.recv(65535)
            except socket.timeout:
                break
            for msg in codec.decode_datagram(data).messages:
                if msg.get_type() == 'COMMAND_LONG':
                    assert (msg.command, msg.param1, msg.param2) == (400, 0.0, 21196.0)
                    confirmations.append(msg.confirmation)
        assert confirmations == [0, 1, 2]
        assert ep.stats().tx_commands == 3
    finally:
        ep.close()
        silent.close()


def test_udpin_refuses_commands_until_the_vehicle_is_heard():
    ep = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0'), TM)
    try:
        ep.start()
        res = ep.arm()
        assert (res.ok, res.result) == (False, 'refused_locally')
        assert 'no vehicle address' in res.detail
    finally:
        ep.close()


def test_udpout_mode_vehicle_learns_the_endpoint_address():
    with link('px4', mode='udpout') as (ep, veh, runner):
        assert ep.request_attitude_stream().ok
        assert wait_for(lambda: ep.stats().attitude_received > 10)
        assert runner.read(lambda v: v.state.peer) == ('127.0.0.1', ep.local_address[1])
        assert runner.read(lambda v: v.stats().heartbeats_received) >= 1  # our 1 Hz heartbeat


# ---- rates and round trips ---------------------------------------------------------------

def test_setpoint_stream_100hz_and_attitude_500hz():
    with link('px4') as (ep, veh, runner):
        assert ep.request_attitude_stream().ok
        with Feeder(ep, AttitudeSetpoint(0.0, 0.0, 0.0, HOVER_N)):
            ep.set_streaming(True)
            time.sleep(0.3)  # let both streams settle
            sp0 = runner.read(lambda v: v.stats().setpoints_received)
            at0 = ep.stats().attitude_received
            ta0 = runner.read(lambda v: v.stats().tx_attitude)
            t0 = time.perf_counter()
            time.sleep(1.0)
            sp1 = runner.read(lambda v: v.stats().setpoints_received)
            at1 = ep.stats().attitude_received
            ta1 = runner.read(lambda v: v.stats().tx_attitude)
            dt = time.perf_counter() - t0
            vehicle_rate = runner.read(lambda v: v.state.setpoint_rate_hz)
            ep.set_streaming(False)
        sp_rate = (sp1 - sp0) / dt
        at_rate = (at1 - at0) / dt
        # Loopback loses nothing: once the stream stops, the vehicle has every setpoint the
        # endpoint sent (the two counters are read one after the other, so a window of them
        # could differ by what a pause holds in flight: CI saw 5).
        assert wait_for(lambda: runner.read(lambda v: v.stats().setpoints_received)
                        == ep.stats().tx_setpoints)
        assert abs((at1 - at0) - (ta1 - ta0)) <= 10
        # The rates: a host that pauses the VM pauses both senders, who do not make up for it,
        # so the wall-clock rates only have to be close.
        assert sp_rate == pytest.approx(100.0, rel=0.25)
        assert at_rate == pytest.approx(500.0, rel=0.25)
        # The vehicle's own rate estimate covers a shorter window: the same 25 % (CI: 81 Hz).
        assert vehicle_rate == pytest.approx(100.0, rel=0.25)
        assert ep.stats().rx_bad == 0


def test_quaternion_and_thrust_round_trip():
    cases = [(0.0, 0.0, 0.0, 0.5), (0.05, -0.08, 0.0, HOVER_N), (-0.3, 0.2, 1.0, 7.5),
             (0.6, 0.7, -2.5, 2.0), (-0.0872, 0.0872, 3.0, 6.1)]
    with link('px4', ep={'setpoint_timeout_s': 0.0}) as (ep, veh, runner):
        ep.set_streaming(True)
        for roll, pitch, yaw, thrust in cases:
            ep.set_setpoint(AttitudeSetpoint(roll, pitch, yaw, thrust, stamp=12.5))
            assert ep.latest_setpoint().stamp == 12.5

            def arrived(v):
                sp = v.state.setpoint
                return sp is not None and abs(sp.thrust_n - thrust) < 1e-3 and \
                    abs(sp.roll - roll) < 1e-6

            assert wait_for(lambda: runner.read(arrived), timeout=1.0), (roll, pitch, yaw)
            sp = runner.read(lambda v: v.state.setpoint)
            assert sp.roll == pytest.approx(roll, abs=1e-6)
            assert sp.pitch == pytest.approx(pitch, abs=1e-6)
            assert abs(math.remainder(sp.yaw - yaw, 2 * math.pi)) < 1e-6
            assert sp.thrust_n == pytest.approx(thrust, abs=1e-3)
            assert sp.type_mask == 7


def test_attitude_telemetry_arrives_in_thesis_frames_via_callback():
    att = AttitudeState(0.04, -0.07, 0.3, 0.5, -0.25, 0.125)
    got = []
    with link('px4', attitude=att) as (ep, veh, runner):
        ep.on_attitude = got.append
        assert ep.request_message_interval('ATTITUDE', 50.0).ok
        assert wait_for(lambda: len(got) >= 5)
        s = got[-1]
        for name in ('roll', 'pitch', 'yaw', 'roll_rate', 'pitch_rate', 'yaw_rate'):
            assert getattr(s, name) == pytest.approx(getattr(att, name), abs=1e-6), name
        assert s.time_boot_ms > got[0].time_boot_ms
        assert ep.latest_attitude() is not None
        ep.on_attitude = lambda sample: 1 / 0
        assert wait_for(lambda: ep.stats().callback_errors > 0)
        assert ep.threads_alive()
        assert ep.request_message_interval('ATTITUDE', 0.0).ok
        assert runner.read(lambda v: v.state.intervals_s) == {}


def test_battery_from_sys_status():
    with link('px4') as (ep, veh, runner):
        def set_battery(v):
            v.battery_voltage_v = 11.1
            v.battery_remaining_pct = 64
        runner.read(set_battery)
        assert ep.request_message_interval('SYS_STATUS', 20.0).ok
        assert wait_for(lambda: ep.vehicle_status().battery is not None)
        bat = ep.vehicle_status().battery
        assert bat.voltage_v == pytest.approx(11.1) and bat.remaining_pct == 64
        assert bat.current_a is None

        # No voltage sensor: 0 mV is "unknown", not an empty pack.
        def no_sensor(v):
            v.battery_voltage_v = 0.0
        runner.read(no_sensor)
        assert wait_for(lambda: ep.vehicle_status().battery.voltage_v is None)
        assert ep.vehicle_status().battery.remaining_pct == 64


def test_stale_setpoint_is_no_longer_streamed():
    with link('px4', ep={'setpoint_timeout_s': 0.2}) as (ep, veh, runner):
        ep.set_setpoint(AttitudeSetpoint(0.0, 0.0, 0.0, HOVER_N))
        ep.set_streaming(True)
        assert wait_for(lambda: runner.read(lambda v: v.stats().setpoints_received) > 5)
        time.sleep(0.5)
        assert runner.read(lambda v: v.setpoint_age(time.perf_counter())) > 0.25
        assert ep.stats().tx_setpoints_stale > 10
        assert ep.stream_running_s() == 0.0


# ---- filtering, signing ------------------------------------------------------------------

def test_foreign_system_is_dropped_and_counted():
    with link('px4') as (ep, veh, runner):
        peer_before = ep.vehicle_status().peer
        foreign = RawPeer(42, 1)
        try:
            before = ep.stats()
            for _ in range(20):
                foreign.send(foreign.attitude(), ep.local_address)
                foreign.send(foreign.heartbeat(), ep.local_address)
            assert wait_for(lambda: ep.stats().rx_foreign - before.rx_foreign == 40)
            # Not one foreign ATTITUDE was taken, and the reply address was not hijacked.
            assert ep.latest_attitude() is None
            assert ep.vehicle_status().peer == peer_before
            # The vehicle drops commands from a ground station it does not know, too.
            vbefore = runner.read(lambda v: v.stats())
            cmd = foreign.codec.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            foreign.send(cmd, veh.address)
            assert wait_for(lambda: runner.read(lambda v: v.stats().rx_foreign)
                            == vbefore.rx_foreign + 1)
            assert not runner.read(lambda v: v.state.armed)
        finally:
            foreign.close()


def test_signing_on_both_ends_and_unsigned_or_wrong_key_rejected(tmp_path):
    key = os.urandom(32)
    kf = write_key(tmp_path, key)
    with link('px4', ep={'signing_key_file': kf}, veh={'signing_key_file': kf}) as (ep, veh,
                                                                                    runner):
        assert ep.request_attitude_stream().ok
        assert ep.arm().ok
        assert wait_for(lambda: ep.stats().attitude_received > 50)
        assert ep.stats().rx_unsigned_rejected == 0 and ep.stats().rx_bad_signature == 0
        unsigned = RawPeer(1, 1)  # right ids, no key
        wrong = RawPeer(1, 1, os.urandom(32))
        try:
            att0 = ep.stats().attitude_received
            for _ in range(10):
                unsigned.send(unsigned.heartbeat(), ep.local_address)
                wrong.send(wrong.heartbeat(), ep.local_address)
            assert wait_for(lambda: ep.stats().rx_unsigned_rejected == 10
                            and ep.stats().rx_bad_signature == 10)
            # Signed traffic keeps flowing (the rejections may all have come in before the
            # next attitude sample: wait for it, as CI once had to).
            assert wait_for(lambda: ep.stats().attitude_received > att0)
            # Unsigned kill towards the vehicle: rejected, counted, vehicle still armed.
            for peer in (unsigned, wrong):
                peer.codec.mav.srcSystem, peer.codec.mav.srcComponent = 255, 191
                kill = peer.codec.mav.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)
                peer.send(kill, veh.address)
            assert wait_for(lambda: runner.read(
                lambda v: (v.stats().rx_unsigned_rejected, v.stats().rx_bad_signature))
                == (1, 1))
            assert runner.read(lambda v: v.state.armed)
        finally:
            unsigned.close()
            wrong.close()


def test_signed_endpoint_rejects_an_unsigned_vehicle(tmp_path):
    kf = write_key(tmp_path, os.urandom(32))
    with link('px4', mode='udpout', ep={'signing_key_file': kf, 'command_timeout_s': 0.2,
                                        'command_retries': 0}) as (ep, veh, runner):
        res = ep.arm()
        # A vehicle without a key does not check signatures, so it armed; its unsigned ACK
        # is rejected, so the command is reported as timed out, never assumed to have worked.
        assert (res.ok, res.result) == (False, 'timeout')
        assert runner.read(lambda v: v.state.armed)
        assert wait_for(lambda: ep.stats().rx_unsigned_rejected >= 1)
        assert not ep.vehicle_status().connected


def test_vehicle_send_hook_with_faulty_transport():
    with link('px4', ep={'command_timeout_s': 0.1, 'command_retries': 5}) as (ep, veh, runner):
        ft = FaultyTransport(veh.sendto_raw, FaultConfig(loss_pct=50.0, delay_ms=5.0, seed=5),
                             clock=time.perf_counter)

        def install(v):
            v.set_send_hook(ft.send)
            runner.each_tick = ft.pump
        runner.read(install)
        res = ep.request_message_interval('ATTITUDE', 200.0)  # a lost ACK is covered by retries
        assert res.ok, res
        a0 = ep.stats().attitude_received
        time.sleep(0.5)
        got = ep.stats().attitude_received - a0
        fs = runner.read(lambda v: ft.stats())
        assert 30 < got < 70 and fs.dropped_loss > 30
        assert fs.offered == fs.dropped_loss + fs.delivered + fs.queued


def test_close_joins_every_thread():
    with link('px4') as (ep, veh, runner):
        assert ep.threads_alive()
    assert not ep.threads_alive()
    names = [t.name for t in threading.enumerate()]
    assert not any(n.startswith('mavlink-') or n == 'vehicle-runner' for n in names)


def test_forged_future_timestamp_does_not_lock_out_the_genuine_stream():
    # Plain pymavlink stores a frame's signing timestamp before checking the signature, so one
    # forged frame dated far in the future made every later genuine frame look replayed.
    key = os.urandom(32)
    sender = MavlinkCodec(1, 1, key, link_id=4)
    receiver = MavlinkCodec(255, 191, key)
    hb = sender.mav.heartbeat_encode(2, 12, 0, 0, 3)
    forged = bytearray(sender.encode(hb))
    forged[-12:-6] = b'\xff' * 6  # timestamp field of the signature block
    res = receiver.decode_datagram(bytes(forged))
    assert res.bad_signature == 1 and not res.messages
    for _ in range(3):
        res = receiver.decode_datagram(sender.encode(hb))
        assert len(res.messages) == 1 and res.bad_signature == 0
    replay = sender.encode(hb)
    assert len(receiver.decode_datagram(replay).messages) == 1
    assert receiver.decode_datagram(replay).bad_signature == 1  # a true replay still fails


def test_vehicle_receive_hook_applies_faults_on_the_way_in():
    with link('px4', ep={'command_timeout_s': 0.1, 'command_retries': 1}) as (ep, veh, runner):
        ft_in = FaultyTransport(lambda d, a: veh.handle_datagram(d, a),
                                FaultConfig(delay_ms=30.0), clock=time.perf_counter)

        def install(v):
            v.receive_hook = ft_in.send
            runner.each_tick = ft_in.pump
        runner.read(install)
        res = ep.arm()  # 30 ms in, immediate ACK back: fits in the first 100 ms attempt
        assert res.ok, res
        runner.read(lambda v: setattr(ft_in, 'config', FaultConfig(loss_pct=100.0)))
        res = ep.disarm()
        assert (res.ok, res.result) == (False, 'timeout')
        assert runner.read(lambda v: v.state.armed)
        assert runner.read(lambda v: ft_in.stats().dropped_loss) >= 2


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='SO_TIMESTAMPNS is Linux')
def test_vehicle_stamps_datagrams_with_their_arrival_not_the_poll():
    # Latency tracing must not count the time a setpoint waits for the 1 kHz loop's poll.
    vehicle = MavlinkVehicle(MavlinkVehicleConfig(bind='127.0.0.1:0', remote='127.0.0.1:9'),
                             TM)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    seen = []
    try:
        vehicle.receive_hook = lambda data, addr: seen.append((data, vehicle.arrival_wall))
        # The kernel stamps a loopback datagram inside sendto, so the arrival lies between
        # the clock reads around the two calls, however long a host pause holds either.
        sent = time.time()
        sock.sendto(b'\xfd first', vehicle.address)
        sock.sendto(b'\xfd second', vehicle.address)
        sent_end = time.time()
        time.sleep(0.05)
        polled = time.time()
        assert vehicle.poll(1.0) == 2
    finally:
        sock.close()
        vehicle.close()
    assert [d for d, _ in seen] == [b'\xfd first', b'\xfd second']
    for _, arrival in seen:
        assert sent - 0.001 <= arrival <= sent_end + 0.001
        assert polled - arrival >= 0.045
    assert seen[0][1] <= seen[1][1]
    assert vehicle.arrival_wall is None  # only set while a datagram is handed on


# ---- links a stranger cannot steer ---------------------------------------------------------

ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED | mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
OFFBOARD = 6 << 16
PX4_LAND = (4 << 16) | (6 << 24)


class FakeClock:
    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


def vehicle_heartbeat(codec, armed, custom_mode):
    base = ARMED if armed else mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    return codec.encode(codec.mav.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR,
                                                   mavlink2.MAV_AUTOPILOT_PX4, base,
                                                   custom_mode, 4))


def test_land_modes():
    assert land_mode('px4', PX4_LAND) and not land_mode('px4', 4 << 16)
    assert not land_mode('px4', OFFBOARD) and not land_mode('px4', (4 << 16) | (5 << 24))
    assert land_mode('ardupilot', 9) and not land_mode('ardupilot', 20)
    assert not land_mode('generic', 0) and not land_mode('generic', 9)


def test_forged_disarmed_heartbeats_from_another_port_are_dropped_signing_off():
    with link('px4') as (ep, veh, runner):
        assert ep.arm().ok
        assert wait_for(lambda: ep.vehicle_status().armed)
        peer = ep.vehicle_status().peer
        assert peer == veh.address
        forger = RawPeer(1, 1)  # the vehicle's ids, another local port
        try:
            for _ in range(5):
                forger.send(forger.heartbeat(), ep.local_address)  # base_mode 0: disarmed
                forger.send(forger.attitude(), ep.local_address)
            assert wait_for(lambda: ep.stats().rx_wrong_endpoint == 10)
            time.sleep(1.2)  # a genuine HEARTBEAT or two in between
            st = ep.vehicle_status()
            assert st.armed and st.peer == peer and not st.signed
            assert ep.latest_attitude() is None  # the forged ATTITUDE was not taken either
            assert ep.stats().heartbeats_received >= 1
        finally:
            forger.close()
        # Setpoints still go to the vehicle, not to the forger.
        with Feeder(ep, AttitudeSetpoint(0.0, 0.0, 0.0, HOVER_N)):
            ep.set_streaming(True)
            assert wait_for(lambda: runner.read(lambda v: v.stats().setpoints_received) > 5)


def test_forged_heartbeats_from_another_port_are_rejected_signing_on(tmp_path):
    kf = write_key(tmp_path, os.urandom(32))
    with link('px4', ep={'signing_key_file': kf}, veh={'signing_key_file': kf}) as (ep, veh,
                                                                                    runner):
        assert ep.arm().ok
        assert wait_for(lambda: ep.vehicle_status().armed)
        assert ep.vehicle_status().signed
        forger = RawPeer(1, 1)
        try:
            for _ in range(3):
                forger.send(forger.heartbeat(), ep.local_address)
            assert wait_for(lambda: ep.stats().rx_unsigned_rejected == 3)
            time.sleep(1.2)
            assert ep.vehicle_status().armed
            assert ep.stats().rx_wrong_endpoint == 0  # rejected before the address check
        finally:
            forger.close()


def test_a_single_inconsistent_heartbeat_from_the_peer_is_not_adopted():
    clock = FakeClock()
    ep = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0'), TM, clock=clock)
    vehicle = MavlinkCodec(1, 1)
    addr = ('127.0.0.1', 40001)
    try:
        assert ep.heartbeat_confirmations == 3
        ep._handle_datagram(vehicle_heartbeat(vehicle, True, OFFBOARD), addr)
        st = ep.vehicle_status()
        assert st.armed and st.mode == 'OFFBOARD'  # the first HEARTBEAT counts at once
        clock.t += 1.0
        ep._handle_datagram(vehicle_heartbeat(vehicle, False, OFFBOARD), addr)
        st = ep.vehicle_status()
        assert st.armed and st.heartbeat_age_s == 0.0  # fresh link, state not adopted
        clock.t += 1.0
        ep._handle_datagram(vehicle_heartbeat(vehicle, True, OFFBOARD), addr)
        assert ep.stats().heartbeat_unconfirmed == 1
        for i in range(3):
            clock.t += 1.0
            ep._handle_datagram(vehicle_heartbeat(vehicle, False, PX4_LAND), addr)
            st = ep.vehicle_status()
            assert (st.armed, st.landing) == ((True, False) if i < 2 else (False, True)), i
        assert st.mode == 'AUTO.LAND' and not st.offboard
        assert ep.stats().heartbeat_unconfirmed == 1
        assert ep.stats().heartbeats_received == 6
    finally:
        ep.close()


def test_signed_link_adopts_a_heartbeat_change_at_once(tmp_path):
    key = os.urandom(32)
    clock = FakeClock()
    ep = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0',
                                       signing_key_file=write_key(tmp_path, key)), TM,
                         clock=clock)
    vehicle = MavlinkCodec(1, 1, key, link_id=2)
    addr = ('127.0.0.1', 40002)
    try:
        assert ep.heartbeat_confirmations == 1
        ep._handle_datagram(vehicle_heartbeat(vehicle, True, OFFBOARD), addr)
        clock.t += 1.0
        ep._handle_datagram(vehicle_heartbeat(vehicle, False, OFFBOARD), addr)
        assert not ep.vehicle_status().armed and ep.vehicle_status().signed
    finally:
        ep.close()


def test_a_replayed_signed_frame_is_rejected_and_counted(tmp_path):
    kf = write_key(tmp_path, os.urandom(32))
    sent = []
    with link('px4', ep={'signing_key_file': kf}, veh={'signing_key_file': kf}) as (ep, veh,
                                                                                    runner):
        def record(data, addr):
            sent.append(data)
            veh.sendto_raw(data, addr)
        runner.read(lambda v: v.set_send_hook(record))
        assert wait_for(lambda: any(d[7] == 0 for d in sent), 3.0)  # a HEARTBEAT (id 0)
        disarmed_hb = [d for d in sent if d[7] == 0][0]
        assert ep.arm().ok
        assert wait_for(lambda: ep.vehicle_status().armed)
        bad0 = ep.stats().rx_bad_signature
        # Replayed from the vehicle's own address: only the signature timestamp tells.
        for _ in range(3):
            runner.read(lambda v: v.sendto_raw(disarmed_hb, ep.local_address))
        assert wait_for(lambda: ep.stats().rx_bad_signature == bad0 + 3)
        time.sleep(1.2)
        assert ep.vehicle_status().armed


def test_peer_is_relearnt_only_after_the_locked_one_was_silent():
    clock = FakeClock()
    ep = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0', heartbeat_timeout_s=3.0), TM,
                         clock=clock)
    vehicle = MavlinkCodec(1, 1)
    a, b = ('127.0.0.1', 40010), ('127.0.0.1', 40011)
    try:
        ep._handle_datagram(vehicle_heartbeat(vehicle, False, 1 << 16), a)
        assert ep.vehicle_status().peer == a
        clock.t += 2.9
        ep._handle_datagram(vehicle_heartbeat(vehicle, False, 1 << 16), b)
        assert ep.vehicle_status().peer == a and ep.stats().rx_wrong_endpoint == 1
        ep._handle_datagram(vehicle_heartbeat(vehicle, False, 1 << 16), a)  # a speaks again
        clock.t += 2.9
        ep._handle_datagram(vehicle_heartbeat(vehicle, False, 1 << 16), b)
        assert ep.vehicle_status().peer == a and ep.stats().rx_wrong_endpoint == 2
        clock.t += 0.2  # a silent for 3.1 s
        ep._handle_datagram(vehicle_heartbeat(vehicle, False, 1 << 16), b)
        assert ep.vehicle_status().peer == b
        st = ep.stats()
        assert st.peer_relearned == 1 and st.rx_wrong_endpoint == 2 and st.rx_accepted == 3
    finally:
        ep.close()


def test_pinned_vehicle_address_is_never_relearnt():
    clock = FakeClock()
    ep = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0',
                                       vehicle_address='127.0.0.1:40020'), TM, clock=clock)
    vehicle = MavlinkCodec(1, 1)
    try:
        assert ep.vehicle_status().peer == ('127.0.0.1', 40020)  # known before any message
        clock.t += 100.0
        ep._handle_datagram(vehicle_heartbeat(vehicle, True, 1 << 16), ('127.0.0.1', 40021))
        assert ep.stats().rx_wrong_endpoint == 1 and not ep.vehicle_status().connected
        ep._handle_datagram(vehicle_heartbeat(vehicle, True, 1 << 16), ('127.0.0.1', 40020))
        assert ep.vehicle_status().connected
    finally:
        ep.close()


@pytest.mark.parametrize('profile, mode', [('px4', 'AUTO.LAND'), ('ardupilot', 'LAND')])
def test_land_enters_the_autopilots_land_mode(profile, mode):
    with link(profile) as (ep, veh, runner):
        assert ep.arm().ok
        res = ep.land()
        assert res.ok and res.result == 'accepted', res
        assert 'DO_SET_MODE' in res.detail
        assert runner.read(lambda v: v.state.mode) == mode
        assert runner.read(lambda v: v.state.landing)
        # Our own acknowledged command: the next HEARTBEAT confirms it, no 3 s wait.
        t0 = time.monotonic()
        assert wait_for(lambda: ep.vehicle_status().landing, 2.0)
        assert time.monotonic() - t0 < 1.5
        assert ep.vehicle_status().mode == mode and not ep.vehicle_status().offboard


def test_land_falls_back_to_nav_land_when_the_mode_command_is_lost():
    with link('px4', ep={'command_timeout_s': 0.1, 'command_retries': 1}) as (ep, veh, runner):
        parser = mavlink2.MAVLink(None)
        dropped = []

        def drop_set_mode(data, addr):
            msg = parser.parse_char(data)
            if (msg is not None and msg.get_type() == 'COMMAND_LONG'
                    and msg.command == mavlink2.MAV_CMD_DO_SET_MODE):
                dropped.append(msg)
                return
            veh.handle_datagram(data, addr)
        runner.read(lambda v: setattr(v, 'receive_hook', drop_set_mode))
        assert ep.arm().ok
        res = ep.land()
        assert res.ok and res.result == 'accepted', res
        assert 'MAV_CMD_NAV_LAND: accepted' in res.detail and 'timeout' in res.detail
        assert len(dropped) == 2
        assert runner.read(lambda v: v.state.mode) == 'AUTO.LAND'
        assert wait_for(lambda: ep.vehicle_status().landing, 2.0)


def test_nav_land_denied_while_disarmed_and_generic_has_no_land_mode():
    with link('px4') as (ep, veh, runner):
        res = ep.send_command(mavlink2.MAV_CMD_NAV_LAND)
        assert (res.ok, res.result) == (False, 'denied') and 'not armed' in res.detail
        assert runner.read(lambda v: v.state.mode) == 'MANUAL'
    with link('generic') as (ep, veh, runner):
        assert ep.arm().ok
        n0 = runner.read(lambda v: v.stats().commands_received)
        res = ep.land()
        assert (res.ok, res.result) == (False, 'unsupported')
        assert runner.read(lambda v: v.stats().commands_received) == n0  # nothing was sent
        res = ep.send_command(mavlink2.MAV_CMD_NAV_LAND)
        assert (res.ok, res.result) == (False, 'unsupported')


# ---- the drone bridge's ROS-free land sequence and watchdog ------------------------------

def _status(**kw):
    from slungload_ros.links.mavlink_messages import VehicleStatus
    base = dict(connected=True, heartbeat_age_s=0.1, armed=True, base_mode=ARMED,
                custom_mode=OFFBOARD, system_status=4, autopilot=12, mode='OFFBOARD',
                offboard=True, battery=None, attitude=None, streaming=True,
                stream_running_s=5.0, peer=('127.0.0.1', 1))
    base.update(kw)
    return VehicleStatus(**base)


def test_command_loss_reason():
    from slungload_ros.links.mavlink_safety import command_loss_reason
    st = _status()
    assert command_loss_reason(10.0, 9.8, 5.0, 0.3, st) is None  # commands are fresh
    reason = command_loss_reason(10.0, 9.69, 5.0, 0.3, st)
    assert reason == ('no control/attitude_thrust for 0.31 s while armed in OFFBOARD: the '
                      'controller is gone or stopped commanding; asking the autopilot to land')
    assert command_loss_reason(10.0, 1.0, 10.5, 0.3, st) is None  # idle hold not over
    assert 'since arming' in command_loss_reason(10.0, -math.inf, 9.0, 0.3, st)
    for kw in ({'armed': False}, {'offboard': False}, {'streaming': False},
               {'landing': True}):
        assert command_loss_reason(10.0, 1.0, 5.0, 0.3, _status(**kw)) is None, kw


def test_land_and_confirm_against_the_vehicle():
    from slungload_ros.links.mavlink_safety import land_and_confirm
    with link('px4') as (ep, veh, runner):
        assert ep.arm().ok
        ep.set_setpoint(AttitudeSetpoint(0.0, 0.0, 0.0, HOVER_N))
        ep.set_streaming(True)
        out = land_and_confirm(ep, 3.0)
        assert out.ok and not out.already, out
        assert out.message.startswith('autopilot landing (AUTO.LAND), confirmed by HEARTBEAT')
        assert not ep.vehicle_status().streaming
        assert out.elapsed_s < 1.5  # the next 1 Hz HEARTBEAT, no 3-HEARTBEAT wait
        again = land_and_confirm(ep, 3.0)
        assert again.ok and again.already and 'already landing' in again.message


def test_land_and_confirm_fails_when_no_heartbeat_confirms():
    from slungload_ros.links.mavlink_safety import land_and_confirm
    with link('px4') as (ep, veh, runner):
        assert ep.arm().ok
        # The vehicle acknowledges but its HEARTBEATs never reach us any more.

        def no_heartbeat(data, addr):
            if data[7:10] != b'\x00\x00\x00':  # MAVLink 2 message id 0: HEARTBEAT
                veh.sendto_raw(data, addr)
        runner.read(lambda v: v.set_send_hook(no_heartbeat))
        out = land_and_confirm(ep, 0.5)
        assert not out.ok and 'no HEARTBEAT reported it within 0.5 s' in out.message, out
        assert not ep.vehicle_status().streaming


def test_unsigned_link_warning(tmp_path):
    from slungload_ros.links.mavlink_safety import unsigned_link_warning
    ep = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0'), TM)
    try:
        loud, text = unsigned_link_warning(ep)
        assert not loud and text.startswith('MAVLink signing is off: any process that can '
                                            f'reach udp 127.0.0.1:{ep.local_address[1]} ')
    finally:
        ep.close()
    ep = MavlinkEndpoint(MavlinkConfig(url='udpout:192.0.2.10:14550'), TM)
    try:
        loud, text = unsigned_link_warning(ep)
        assert loud and '192.0.2.10:14550' in text
    finally:
        ep.close()
    kf = write_key(tmp_path, os.urandom(32))
    ep = MavlinkEndpoint(MavlinkConfig(url='udpin:0.0.0.0:0', signing_key_file=kf), TM)
    try:
        assert unsigned_link_warning(ep) is None
    finally:
        ep.close()
