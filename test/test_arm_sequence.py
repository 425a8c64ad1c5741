"""ArmSequence and the endpoint's public setpoint API against the simulated vehicle (loopback)."""

import threading
import time

import pytest

from slungload_ros.links.arm_sequence import ArmSequence, epoch_ms
from slungload_ros.links.drone_link import COMMAND_NAMES as LINK_COMMAND_NAMES
from slungload_ros.links.drone_link import (clamp_command, command_angle_bound, link_status,
                                            validate_command)
from slungload_ros.links.mavlink_messages import AttitudeSetpoint
from slungload_ros.io.msg_layout import COMMAND_NAMES

from test_mavlink_link import HOVER_N, link, wait_for

IDLE_N = 0.4


def sequence(ep, stop=None):
    return ArmSequence(ep, lambda: (IDLE_N, 0.25), stop=stop)


def test_px4_streams_for_the_warmup_then_offboard_then_arms():
    with link('px4', ep={'offboard_warmup_s': 0.5}, veh={'offboard_warmup_s': 0.3}) as (
            ep, veh, runner):
        arm = sequence(ep)
        t0 = time.monotonic()
        out = arm.arm(timeout_s=3.0, idle_hold_s=2.0)
        assert out.ok and not out.refused and not out.already, out
        assert out.message == 'armed (px4, OFFBOARD)'
        assert time.monotonic() - t0 >= 0.5  # the warm-up ran first
        assert runner.read(lambda v: (v.state.mode, v.state.armed)) == ('OFFBOARD', True)
        assert ep.vehicle_status().streaming
        assert arm.hold_until > time.monotonic()
        # Nothing commanded yet: the stream is the idle setpoint, stamped with epoch ms.
        sp = ep.latest_setpoint()
        assert (sp.roll, sp.pitch, sp.yaw, sp.thrust_n) == (0.0, 0.0, 0.25, IDLE_N)
        assert abs(epoch_ms(int(sp.stamp * 1e9)) - epoch_ms(time.time_ns())) < 5000
        assert wait_for(lambda: ep.vehicle_status().armed)
        again = arm.arm(timeout_s=3.0, idle_hold_s=2.0)
        assert again.ok and again.already and again.message == 'already armed in OFFBOARD'


def test_px4_denied_offboard_is_asked_again_while_streaming():
    # The vehicle wants a longer stream than the endpoint waits: it denies, then accepts.
    with link('px4', ep={'offboard_warmup_s': 0.1}, veh={'offboard_warmup_s': 0.6}) as (
            ep, veh, runner):
        asked = []
        real = ep.set_mode

        def counting():
            res = real()
            asked.append(res.result)
            return res
        ep.set_mode = counting
        out = sequence(ep).arm(timeout_s=3.0, idle_hold_s=0.0)
        assert out.ok, out
        assert asked[0] == 'denied' and asked[-1] == 'accepted', asked
        assert runner.read(lambda v: v.state.mode) == 'OFFBOARD'


def test_px4_gives_up_after_the_timeout_and_stops_its_own_stream():
    with link('px4', ep={'offboard_warmup_s': 0.1}, veh={'offboard_warmup_s': 30.0}) as (
            ep, veh, runner):
        out = sequence(ep).arm(timeout_s=0.5, idle_hold_s=0.0)
        assert not out.ok and not out.refused
        assert out.message.startswith('mode: denied'), out
        assert not ep.vehicle_status().streaming
        assert not runner.read(lambda v: v.state.armed)


def test_ardupilot_guided_nogps_then_arm_without_warmup():
    with link('ardupilot') as (ep, veh, runner):
        t0 = time.monotonic()
        out = sequence(ep).arm(timeout_s=3.0, idle_hold_s=0.0)
        assert out.ok and out.message == 'armed (ardupilot, GUIDED_NOGPS)', out
        assert time.monotonic() - t0 < 0.9
        assert runner.read(lambda v: (v.state.mode, v.state.armed)) == ('GUIDED_NOGPS', True)


def test_generic_arms_only():
    with link('generic') as (ep, veh, runner):
        out = sequence(ep).arm(timeout_s=3.0, idle_hold_s=0.0)
        assert out.ok and out.message == 'armed (generic, generic)', out
        assert runner.read(lambda v: v.state.armed)
        assert runner.read(lambda v: v.stats().commands_received) == 1  # no mode change


def test_kill_during_the_warmup_aborts_the_arm():
    with link('px4', ep={'offboard_warmup_s': 2.0}) as (ep, veh, runner):
        arm = sequence(ep)
        result = []
        t = threading.Thread(target=lambda: result.append(arm.arm(5.0, 0.0)))
        t.start()
        assert wait_for(lambda: ep.vehicle_status().streaming)
        killed = arm.kill()
        t.join(timeout=3.0)
        assert not t.is_alive()
        assert killed.ok and killed.message == 'motors stopped', killed
        assert not result[0].ok and 'aborted by drone/kill' in result[0].message, result
        assert not ep.vehicle_status().streaming
        assert not runner.read(lambda v: v.state.armed)


def test_disarm_aborts_and_a_second_arm_is_refused_meanwhile():
    with link('px4', ep={'offboard_warmup_s': 1.5}) as (ep, veh, runner):
        arm = sequence(ep)
        result = []
        t = threading.Thread(target=lambda: result.append(arm.arm(5.0, 0.0)))
        t.start()
        assert wait_for(lambda: ep.vehicle_status().streaming)
        second = arm.arm(5.0, 0.0)
        assert not second.ok and second.refused and 'in progress' in second.message
        out = arm.disarm()
        t.join(timeout=3.0)
        assert out.ok and out.message == 'disarmed', out
        assert 'aborted' in result[0].message
        assert not ep.vehicle_status().streaming


def test_link_down_is_refused_without_trying():
    with link('px4') as (ep, veh, runner):
        veh.close()  # the vehicle falls silent
        assert wait_for(lambda: not ep.vehicle_status().connected, timeout=5.0)
        out = sequence(ep).arm(1.0, 0.0)
        assert not out.ok and out.refused and out.message.startswith('link down'), out
        assert not ep.vehicle_status().streaming


def test_shutdown_fails_a_warmup():
    stop = threading.Event()
    with link('px4', ep={'offboard_warmup_s': 5.0}) as (ep, veh, runner):
        arm = sequence(ep, stop)
        threading.Timer(0.2, stop.set).start()
        out = arm.arm(timeout_s=5.0, idle_hold_s=0.0)
        assert not out.ok and 'did not run' in out.message, out


def test_idle_hold_sends_idle_until_commands_come():
    with link('generic') as (ep, veh, runner):
        arm = sequence(ep)
        assert arm.arm(timeout_s=3.0, idle_hold_s=5.0).ok
        assert arm.hold_idle()  # no command yet: idle goes out now
        assert ep.latest_setpoint().thrust_n == IDLE_N
        ep.set_setpoint(AttitudeSetpoint(0.0, 0.0, 0.0, HOVER_N))
        arm.note_command()
        assert arm.command_fresh() and not arm.hold_idle()
        assert ep.latest_setpoint().thrust_n == HOVER_N
        arm.stop_stream()
        assert arm.hold_until == 0.0 and not ep.vehicle_status().streaming
        assert not arm.hold_idle()


def test_time_boot_ms_given_with_the_setpoint_reaches_the_vehicle():
    with link('generic') as (ep, veh, runner):
        ep.set_setpoint(AttitudeSetpoint(0.0, 0.0, 0.0, HOVER_N), time_boot_ms=2 ** 32 + 1234)
        ep.set_streaming(True)
        assert ep.send_setpoint_now()

        def stamp(v):
            return None if v.state.setpoint is None else v.state.setpoint.time_boot_ms
        assert wait_for(lambda: runner.read(stamp) == 1234)
        assert ep.immediate_sends == 1
        # Right after an immediate send the streamer skips; later it keeps the stream alive.
        assert wait_for(lambda: ep.keepalive_sends > 3)
        ep.set_setpoint(AttitudeSetpoint(0.0, 0.0, 0.0, HOVER_N))  # None: the endpoint's own
        assert wait_for(lambda: runner.read(stamp) != 1234)
        ep.set_streaming(False)
        assert not ep.send_setpoint_now()


def test_command_checks_and_status_are_plain_logic():
    assert LINK_COMMAND_NAMES == COMMAND_NAMES

    class Msg:
        def __init__(self, name, position):
            self.name, self.position = name, position
    assert validate_command(Msg(COMMAND_NAMES, [1.0, 0.1, 0.2, 0.3])) == ((1.0, 0.1, 0.2, 0.3),
                                                                          '')
    assert validate_command(Msg(COMMAND_NAMES[:3], [1.0] * 3)) == (None, 'names')
    assert validate_command(Msg(COMMAND_NAMES, [1.0] * 3)) == (None, 'length')
    assert validate_command(Msg(COMMAND_NAMES, [float('nan')] * 4)) == (None, 'non_finite')
    c = clamp_command((20.0, 0.5, -0.5, 0.1), 0.4, 8.0, 0.1)
    assert (c.thrust_n, c.phi, c.theta, c.psi, c.clamped) == (8.0, 0.1, -0.1, 0.1, True)
    assert not clamp_command((4.0, 0.0, 0.0, 0.0), 0.4, 8.0, 0.1).clamped
    with link('px4') as (ep, veh, runner):
        level, message, values = link_status(ep.vehicle_status(), float('inf'), 0.5, 20, 'px4')
        assert (level, message) == (1, 'no ATTITUDE')
        assert values['link'] == 'up' and values['attitude_age_s'] == 'inf'


def test_the_bridge_clamps_to_the_flying_controllers_tilt_bound():
    from slungload_ros.tools.graph import config_files, node_parameters
    p = node_parameters('drone_bridge', config_files())
    # From config/controller.yaml's /** block, the one the controller reads too.
    assert p['controller.type'] == 'mpc_du'
    assert command_angle_bound(p) == p['bounds.angle_max_rad'] == pytest.approx(0.0872664626)
    ltv = node_parameters('drone_bridge', config_files(), {'controller.type': 'ltv_mpc'})
    ctrl = node_parameters('controller', config_files(), {'controller.type': 'ltv_mpc'})
    # ltv_mpc plans and flies to 20 deg: a 15 deg command passes, a 25 deg one is clamped.
    bound = command_angle_bound(ltv)
    assert bound == ctrl['controller.aggressive.angle_max_rad'] == pytest.approx(0.3490658504)
    assert not clamp_command((4.9, 0.26, -0.26, 0.0), 0.4, 8.0, bound).clamped
    assert clamp_command((4.9, 0.44, 0.0, 0.0), 0.4, 8.0, bound).phi == bound
