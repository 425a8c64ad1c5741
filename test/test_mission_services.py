"""The mission node's ROS-free parts (tier 1): service events, output latch, input checks,
drone/status reading and the diagnostics window."""

import math
import os
import threading

import numpy as np
import pytest

from slungload_ros.core.flight_laws import LandingParams
from slungload_ros.core.flight_plan import FlightPlan, Geofence
from slungload_ros.core.mission import Mission, MissionConfig
from slungload_ros.core.mission_services import MissionServices, OutputLatch, drone_answer
from slungload_ros.core.estimator import LOST, MEASURED
from slungload_ros.core.mission_states import Event, VehicleSnapshot
from slungload_ros.core.model import STATE_NAMES
from slungload_ros.core.params import load_param_files
from slungload_ros.io.mission_inputs import (attitude_problem, pose_problem, read_drone_status,
                                             snapshot_from_state)
from slungload_ros.io.mission_monitor import MissionMonitor

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')


@pytest.fixture(scope='module')
def params():
    return load_param_files([os.path.join(CONFIG, f) for f in ('vehicle.yaml', 'mission.yaml')])


class Clock:
    t = 100.0


@pytest.fixture
def rig(params):
    """A mission on the floor with fresh links, services calling a scripted drone."""
    m = Mission(MissionConfig.from_params(params), FlightPlan.from_params(params),
                Geofence.from_params(params), LandingParams.from_params(params), 'map')
    clock = Clock()
    pos = np.array([0.0, 0.0, m.landing.ground_z_m])

    def feed():
        m.on_mocap(clock.t, 'quad', pos)
        m.on_mocap(clock.t, 'load', pos - [0.0, 0.0, 1.12])
        m.on_attitude(clock.t)
        m.on_estimate(clock.t, VehicleSnapshot(clock.t, pos.copy(), np.zeros(3), 0.0, 0.0))
    feed()
    calls, answers, published = [], {}, []

    def call(name):
        calls.append(name)
        return answers.get(name, (True, f'{name}: ok'))
    services = MissionServices(m, threading.RLock(), call, lambda: clock.t,
                               lambda: published.append(m.state.value))
    services.clock = clock  # the tests move it
    return services, calls, answers, published


def test_init_arms_the_drone_then_changes_off_to_idle(rig):
    services, calls, _, published = rig
    ok, text = services.handle(Event.INIT)
    assert ok and calls == ['drone/arm'] and services.core.state.value == 'Idle'
    assert text.endswith('; drone/arm: ok') and published == ['Idle']


def test_init_refused_by_the_drone_changes_nothing(rig):
    services, calls, answers, published = rig
    answers['drone/arm'] = (False, 'drone/arm refused: preflight checks')
    ok, text = services.handle(Event.INIT)
    assert not ok and text == 'init refused: drone/arm refused: preflight checks'
    assert services.core.state.value == 'Off' and not published
    assert services.core.counters.refused_events == 1


def test_an_init_while_one_waits_for_the_drone_is_refused(rig):
    services, calls, answers, _ = rig
    inner = []

    def slow(name):
        # A second init arrives while the first waits for drone/arm.
        if not inner:
            inner.append(services.handle(Event.INIT))
        return True, f'{name}: ok'
    services._call = slow
    assert services.handle(Event.INIT)[0]
    assert inner == [(False, 'init refused: an init is already in progress')]


def test_an_armed_vehicle_whose_mission_cannot_follow_is_disarmed(rig):
    services, calls, answers, _ = rig

    def arm_slowly(name):
        calls.append(name)
        if name == 'drone/arm':
            services.clock.t += 5.0  # the links went stale while the drone armed
        return True, f'{name}: ok'
    services._call = arm_slowly
    ok, text = services.handle(Event.INIT)
    assert not ok and calls == ['drone/arm', 'drone/disarm']
    assert text.endswith('; drone/disarm: ok')


def test_kill_goes_off_first_and_the_drone_decides_success(rig):
    services, calls, answers, published = rig
    services.handle(Event.INIT)
    answers['drone/kill'] = (False, 'drone/kill did not answer within 5.0 s')
    ok, text = services.handle(Event.KILL)
    assert not ok and services.core.state.value == 'Off' and published[-1] == 'Off'
    assert text.endswith('(controller stopped), but drone/kill did not answer within 5.0 s; '
                         'the motors may still run')
    answers.pop('drone/kill')
    assert services.handle(Event.KILL)[0]


def test_other_events_go_to_the_state_machine_alone(rig):
    services, calls, _, published = rig
    ok, text = services.handle(Event.TAKEOFF)
    assert not ok and text and not calls and published == ['Off']


def test_drone_answer_names_the_service_once():
    assert drone_answer('drone/arm', True, 'drone/arm: armed') == (True, 'drone/arm: armed')
    assert drone_answer('drone/arm', True, '') == (True, 'drone/arm: ok')
    assert drone_answer('drone/kill', False, 'not armed') == (False,
                                                              'drone/kill refused: not armed')
    assert drone_answer('drone/kill', False, '')[1] == 'drone/kill refused: no reason given'


def test_output_latch_sends_only_what_changed():
    latch = OutputLatch()
    assert latch.changes('Off', 'Idle', None) == ('Off', 'Idle', None)
    assert latch.changes('Off', 'Idle', None) == (None, None, None)
    assert latch.changes('Idle', 'Idle', [0.0, 0.0, 1.0]) == ('Idle', None, (0.0, 0.0, 1.0))
    assert latch.changes('Idle', 'Idle', (0.0, 0.0, 1.0)) == (None, None, None)
    assert latch.changes('hover', 'taking_off', None) == ('hover', 'taking_off', None)
    # A reference set again after None is new.
    assert latch.changes('hover', 'taking_off', (0.0, 0.0, 1.0))[2] == (0.0, 0.0, 1.0)


def test_pose_and_attitude_checks_say_why():
    assert pose_problem('map', 'map', (0.0, 1.0, 2.0)) is None
    assert pose_problem('odom', 'map', (0.0, 1.0, 2.0)) == "frame 'odom', position (0.0, 1.0, 2.0)"
    assert pose_problem('map', 'map', (math.nan, 0.0, 0.0)).startswith("frame 'map'")
    assert attitude_problem('base_link', 'base_link', (0.0, 0.0, 0.0, 1.0)) is None
    assert attitude_problem('base_link', 'base_link', (0.0, 0.0, 0.0, 0.0)) is not None
    assert attitude_problem('imu', 'base_link', (0.0, 0.0, 0.0, 1.0)) is not None


def test_estimator_state_becomes_a_snapshot_and_says_its_health():
    names = list(STATE_NAMES) + ['health']
    values = [float(i) for i in range(len(STATE_NAMES))] + [0.0]
    snap, why = snapshot_from_state(names, values, 12.5)
    assert why == '' and snap.stamp == 12.5 and snap.health == MEASURED
    np.testing.assert_allclose(snap.position, [0.0, 1.0, 2.0])
    np.testing.assert_allclose(snap.velocity, [5.0, 6.0, 7.0])
    # No health field: taken as lost.
    assert snapshot_from_state(names[:-1], values[:-1], 1.0)[0].health == LOST
    assert snapshot_from_state(names, values[:-1], 1.0) == (
        None, f'names {names[:4]}... with {len(values) - 1} values')
    bad = list(values)
    bad[3] = math.inf
    assert snapshot_from_state(names, bad, 1.0) == (None, 'state is not finite')


def test_drone_status_flags_readings_and_what_was_malformed():
    st = read_drone_status({'armed': 'True', 'link': 'up', 'offboard': 'false', 'mode': 'OFFBOARD',
                            'battery_pct': '87.5', 'battery_v': '15.9',
                            'attitude_age_s': '0.02'}, attitude_age=True)
    assert (st.armed, st.link, st.offboard, st.signed) == (True, True, False, None)
    assert (st.mode, st.battery_pct, st.battery_v, st.attitude_age_s) == (
        'OFFBOARD', 87.5, 15.9, 0.02)
    assert st.rejected == ()
    st = read_drone_status({'link': 'up', 'battery_pct': '120', 'battery_v': 'x',
                            'attitude_age_s': 'soon'}, attitude_age=True)
    assert st.battery_pct is None and st.battery_v is None and st.attitude_age_s is None
    assert st.rejected == ("battery_pct '120'", "battery_v 'x'", "attitude_age_s 'soon'")
    # Unknown is no reading, not an error; an infinite age is none either; with the link
    # down or the stream as telemetry source the age is not read.
    st = read_drone_status({'link': 'up', 'battery_pct': 'unknown'}, attitude_age=True)
    assert st.battery_pct is None and st.attitude_age_s is None and st.rejected == ()
    assert read_drone_status({'link': 'down', 'attitude_age_s': '0.1'},
                             True).attitude_age_s is None
    assert read_drone_status({'link': 'up', 'attitude_age_s': '0.1'},
                             False).attitude_age_s is None


def test_mission_window_reports_rates_ages_and_rejections(rig):
    services, *_ = rig
    mon = MissionMonitor(99.0, {'quad': 50.0, 'load': 50.0, 'attitude': 10.0,
                                'estimate': 100.0})
    for _ in range(5):
        mon.tick('quad')
    mon.reject('status')
    mon.reject('status')
    w = mon.window(100.0, services.core, threading.RLock())
    assert (w.state, w.flying, w.incidents, w.links_ok) == ('Off', False, False, True)
    assert w.rates['quad'] == pytest.approx(5.0) and w.expected['attitude'] == 10.0
    assert w.state_values['state'] == 'Off' and w.state_values['reference'] == ''
    assert 'refused_events' in w.state_values
    assert w.link_values['rejected_status'] == 2
    assert w.link_values['quad_age_s'] == pytest.approx(0.0)
    assert w.link_values['cable_distance_m'] == pytest.approx(1.12)
    # Long after the last sample the links are stale.
    w = mon.window(200.0, services.core, threading.RLock())
    assert not w.links_ok and w.why
