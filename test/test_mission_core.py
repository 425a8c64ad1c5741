"""Mission state machine without ROS: every transition, guards, kill, automatic landings."""

import itertools
import os

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.flight_laws import LandingParams
from slungload_ros.core.flight_plan import FlightPlan, Geofence
from slungload_ros.core.load_id import (CONVERGED, FAILED, LOAD_HANGING, OUT_OF_LIMITS,
                                        LoadEstimate)
from slungload_ros.core.mission import Mission, MissionConfig
from slungload_ros.core.mission_states import (Event, MissionState, Phase, TRANSITIONS,
                                               VehicleSnapshot)
from slungload_ros.core.params import load_param_files

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
S = MissionState


@pytest.fixture(scope='module')
def params():
    return load_param_files([os.path.join(CONFIG, f) for f in ('vehicle.yaml', 'mission.yaml')])


def make(params, **patch):
    p = {**params, **patch}
    return Mission(MissionConfig.from_params(p), FlightPlan.from_params(p),
                   Geofence.from_params(p), LandingParams.from_params(p), 'map')


class Rig:
    """Feeds the mission fresh links and estimates on a fake clock."""

    def __init__(self, mission, l=1.12):
        self.m = mission
        self.t = 100.0
        self.l = l
        # On the floor, where flight.ground_z_m says the quadrotor stands.
        self.pos = np.array([0.0, 0.0, mission.landing.ground_z_m])
        self.vel = np.zeros(3)
        self.swing = (0.0, 0.0)
        self.live = {'quad', 'load', 'attitude', 'estimate'}

    def feed(self):
        m, t = self.m, self.t
        load = self.pos - [0.0, 0.0, self.l]
        if 'quad' in self.live:
            m.on_mocap(t, 'quad', self.pos)
        if 'load' in self.live:
            m.on_mocap(t, 'load', load)
        if 'attitude' in self.live:
            m.on_attitude(t)
        if 'estimate' in self.live:
            m.on_estimate(t, VehicleSnapshot(t, self.pos.copy(), self.vel.copy(), *self.swing))

    def run(self, seconds, dt=0.02):
        notices = []
        for _ in range(int(round(seconds / dt))):
            self.t += dt
            self.feed()
            notices += self.m.update(self.t)
        return notices

    def identify(self, status=CONVERGED, cable=None, mass=0.045):
        """What estimator/load says: the load identified (the rig's cable by default)."""
        cable = self.l if cable is None else cable
        self.m.on_load(self.t, LoadEstimate(status, cable, mass, 0.451, 0.001, 0.001, 3))

    def request(self, event):
        self.feed()
        return self.m.request(event, self.t)

    def to(self, state, phase=None):
        """Drive the mission to ``state`` (and Hover's phase) through accepted events."""
        m = self.m
        self.feed()
        if state == S.OFF:
            return
        if state == S.IDLE and phase == Phase.LANDING:
            self.to(S.HOVER, Phase.HOVERING)
            assert self.request(Event.LAND).accepted
            return
        assert self.request(Event.INIT).accepted
        if state == S.IDLE:
            return
        assert self.request(Event.TAKEOFF).accepted
        if phase == Phase.TAKING_OFF:
            return
        self.pos = np.array([0.0, 0.0, m.hover_altitude()])
        self.run(m.cfg.free_hold_s + 0.2)
        assert m.phase == Phase.HOVERING
        self.identify()
        if state == S.HOVER:
            return
        ev = Event.AUTOMATIC if state == S.AUTO else Event.MANUAL
        assert self.request(ev).accepted
        assert m.state == state


STATES = [(S.OFF, None), (S.IDLE, None), (S.IDLE, Phase.LANDING), (S.HOVER, Phase.TAKING_OFF),
          (S.HOVER, Phase.HOVERING), (S.AUTO, None), (S.MANUAL, None)]


@pytest.mark.parametrize('start,event', list(itertools.product(STATES, list(Event))))
def test_every_transition_table_entry(params, start, event):
    m = make(params)
    rig = Rig(m)
    rig.to(*start)
    before = (m.state, m.phase, None if m.reference is None else m.reference.copy())
    refused = m.counters.refused_events
    d = rig.request(event)
    target = TRANSITIONS.get((start[0], event))
    guarded = (start == (S.HOVER, Phase.TAKING_OFF) and event in (Event.MANUAL, Event.AUTOMATIC)
               or start == (S.IDLE, Phase.LANDING) and event == Event.TAKEOFF)
    if target is None or guarded:
        assert not d.accepted and d.reason
        assert event.value in d.reason
        after = (m.state, m.phase, None if m.reference is None else m.reference.copy())
        assert after[:2] == before[:2]
        assert (after[2] is None and before[2] is None) or np.array_equal(after[2], before[2])
        assert m.counters.refused_events == refused + 1
        if guarded:
            assert ('hovering' in d.reason) or ('landed' in d.reason)
    else:
        assert d.accepted, d.reason
        assert m.state == target
        expected_phase = {Event.INIT: Phase.IDLE, Event.TAKEOFF: Phase.TAKING_OFF,
                          Event.MANUAL: Phase.MANUAL, Event.AUTOMATIC: 'waypoint 1/3',
                          Event.LAND: Phase.LANDING, Event.KILL: Phase.OFF}[event]
        assert m.phase == expected_phase


def test_table_covers_the_thesis_machine():
    assert all((s, Event.KILL) in TRANSITIONS for s in MissionState)
    assert TRANSITIONS[(S.OFF, Event.INIT)] == S.IDLE
    assert TRANSITIONS[(S.IDLE, Event.TAKEOFF)] == S.HOVER
    assert {s for (s, e) in TRANSITIONS if e == Event.LAND} == {S.HOVER, S.AUTO, S.MANUAL}
    assert len(TRANSITIONS) == 9 + 5


@pytest.mark.parametrize('start', STATES + [(S.AUTO, 'waypoint 2/3')])
def test_kill_from_every_state_and_phase(params, start):
    m = make(params, **{'plan.dwell_s': [0.2]})
    rig = Rig(m)
    rig.to(start[0], start[1] if start[0] != S.AUTO else None)
    if start[1] == 'waypoint 2/3':
        rig.run(0.5)
        assert m.phase == 'waypoint 2/3'
    # Kill needs nothing: not even live links.
    rig.live.clear()
    rig.t += 10.0
    d = m.request(Event.KILL, rig.t)
    assert d.accepted and m.state == S.OFF and m.phase == Phase.OFF


def test_init_and_takeoff_need_fresh_links(params):
    m = make(params)
    rig = Rig(m)
    rig.live = {'quad', 'attitude'}
    d = rig.request(Event.INIT)
    assert not d.accepted and 'motion capture of the load' in d.reason and 'never' in d.reason
    rig.live = {'quad', 'load', 'attitude'}
    assert rig.request(Event.INIT).accepted
    d = rig.request(Event.TAKEOFF)
    assert not d.accepted and 'state estimate' in d.reason and m.state == S.IDLE
    rig.live.add('estimate')
    rig.feed()
    rig.t += 0.6
    d = m.request(Event.TAKEOFF, rig.t)
    assert not d.accepted and 'none for 0.60 s' in d.reason
    assert rig.request(Event.TAKEOFF).accepted


def test_init_refused_when_the_drone_reports_its_link_down(params):
    m = make(params)
    rig = Rig(m)
    m.on_drone_status(rig.t, armed=False, link_up=False)
    d = rig.request(Event.INIT)
    assert not d.accepted and 'link down' in d.reason


def test_takeoff_sets_the_hover_reference_over_the_takeoff_point(params):
    m = make(params)
    rig = Rig(m)
    rig.pos = np.array([0.4, -0.3, m.landing.ground_z_m + 0.02])
    rig.to(S.HOVER, Phase.TAKING_OFF)
    np.testing.assert_allclose(m.reference, [0.4, -0.3, m.hover_altitude()])
    np.testing.assert_allclose(m.takeoff_point, [0.4, -0.3])


def test_takeoff_completes_only_when_the_load_hangs_free(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.HOVER, Phase.TAKING_OFF)
    # At altitude, but the load still lies on the floor: slack cable (short distance).
    rig.pos = np.array([0.0, 0.0, 1.0])
    rig.l = 0.8
    rig.run(3.0)
    assert m.phase == Phase.TAKING_OFF
    # Cable taut but the load swings.
    rig.l = 1.12
    rig.swing = (0.15, 0.0)
    rig.run(3.0)
    assert m.phase == Phase.TAKING_OFF
    # Below the altitude tolerance.
    rig.swing = (0.02, 0.0)
    rig.pos = np.array([0.0, 0.0, 0.85])
    rig.run(3.0)
    assert m.phase == Phase.TAKING_OFF
    rig.pos = np.array([0.0, 0.0, 0.95])
    t0 = rig.t
    notices = rig.run(2.0)
    assert m.phase == Phase.HOVERING and m.state == S.HOVER
    assert any('take-off complete' in n.message for n in notices)
    assert rig.t - t0 >= m.cfg.free_hold_s


@pytest.mark.parametrize('status, text', [
    (None, 'no estimator/load received'),
    (LOAD_HANGING, 'has not converged (cable 0.800 m, mass 150.0 g after 3 windows)'),
    (OUT_OF_LIMITS, 'outside the load_id limits'),
    (FAILED, 'land and take off again'),
])
def test_automatic_is_refused_until_the_load_is_identified(params, status, text):
    m = make(params)
    rig = Rig(m)
    rig.to(S.HOVER, Phase.HOVERING)
    m.load = None
    if status is not None:
        rig.identify(status, 0.8, 0.15)
    d = rig.request(Event.AUTOMATIC)
    assert not d.accepted and m.state == S.HOVER
    assert d.reason.startswith('automatic refused: ') and text in d.reason
    rig.identify(CONVERGED, 1.12, 0.045)
    assert rig.request(Event.AUTOMATIC).accepted and m.state == S.AUTO


def test_takeoff_measures_the_cable_against_the_identified_length(params):
    # Configured 1.12 m, the real cable is 0.8 m: the prior alone never sees it taut.
    m = make(params)
    rig = Rig(m, l=0.8)
    rig.to(S.HOVER, Phase.TAKING_OFF)
    rig.pos = np.array([0.0, 0.0, m.hover_altitude()])
    rig.run(3.0)
    assert m.phase == Phase.TAKING_OFF and m.cable_source() == 'configured'
    rig.identify(LOAD_HANGING, 0.8, 0.15)  # not converged: still the prior
    rig.run(2.0)
    assert m.phase == Phase.TAKING_OFF and m.cable_length() == pytest.approx(1.12)
    rig.identify(CONVERGED, 0.8, 0.15)
    rig.run(m.cfg.free_hold_s + 0.2)
    assert m.phase == Phase.HOVERING and m.cable_length() == pytest.approx(0.8)


def test_takeoff_timeout_names_the_cable_it_measured_against(params):
    m = make(params)
    rig = Rig(m, l=0.8)
    rig.to(S.HOVER, Phase.TAKING_OFF)
    rig.pos = np.array([0.0, 0.0, m.hover_altitude()])
    notices = rig.run(m.cfg.takeoff_timeout_s + 1.0)
    text = ' '.join(n.message for n in notices)
    assert 'cable distance 0.80 m, taut from 0.90 x 1.12 m configured' in text


def test_takeoff_timeout_lands(params):
    m = make(params, **{'mission.takeoff_timeout_s': 2.0})
    rig = Rig(m)
    rig.to(S.HOVER, Phase.TAKING_OFF)
    rig.pos = np.array([0.0, 0.0, 0.5])  # cannot climb any further
    notices = rig.run(2.5)
    assert m.state == S.IDLE and m.phase == Phase.LANDING
    assert any(n.level == 'warn' and 'take-off not complete' in n.message for n in notices)


@pytest.mark.parametrize('state', [S.HOVER, S.AUTO, S.MANUAL])
def test_telemetry_loss_lands_and_says_why(params, state):
    m = make(params)
    rig = Rig(m)
    rig.to(state, Phase.HOVERING)
    rig.live.discard('attitude')
    assert rig.run(m.cfg.attitude_timeout_s - 0.05) == [] and m.state == state
    notices = rig.run(0.1)
    assert m.state == S.IDLE and m.phase == Phase.LANDING
    assert len(notices) == 1 and notices[0].level == 'warn' and notices[0].action == ''
    assert 'link loss' in notices[0].message and 'attitude telemetry' in notices[0].message
    assert m.counters.automatic_landings == 1
    assert 'attitude telemetry' in m.counters.last_landing_reason
    # The landing reference is under the vehicle, at ground height.
    np.testing.assert_allclose(m.reference, [0.0, 0.0, m.landing.ground_z_m])


@pytest.mark.parametrize('lost,text', [('load', 'motion capture of the load'),
                                       ('quad', 'motion capture of the quadrotor'),
                                       ('estimate', 'state estimate')])
@pytest.mark.parametrize('state,phase', [(S.HOVER, Phase.HOVERING), (S.AUTO, None),
                                         (S.MANUAL, None), (S.IDLE, Phase.LANDING)])
def test_measurement_chain_loss_hands_over_to_the_autopilot(params, lost, text, state, phase):
    m = make(params)
    rig = Rig(m)
    rig.to(state, phase)
    if state == S.IDLE:
        rig.pos = np.array([0.0, 0.0, 0.5])
    rig.live.discard(lost)
    timeout = {'load': m.cfg.mocap_timeout_s, 'quad': m.cfg.mocap_timeout_s,
               'estimate': m.cfg.estimate_timeout_s}[lost]
    assert rig.run(timeout - 0.05) == [] and m.state == state
    notices = rig.run(0.1)
    # No landing law can close its loop on nothing: the autopilot lands, the mission is Off.
    assert m.state == S.OFF and m.phase == Phase.OFF
    assert len(notices) == 1 and notices[0].level == 'error'
    assert notices[0].action == 'autopilot_land'
    assert 'measurement chain lost' in notices[0].message and text in notices[0].message
    assert m.counters.autopilot_handovers == 1 and m.counters.automatic_landings == 0
    assert text in m.counters.last_off_reason and 'autopilot lands' in m.counters.last_off_reason
    # Off stays Off: nothing more to do or say.
    assert rig.run(0.5) == []


def test_a_lost_estimate_is_the_chain_lost_at_once(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.AUTO)
    rig.feed()
    m.on_estimate(rig.t, VehicleSnapshot(rig.t, rig.pos.copy(), rig.vel.copy(), health='lost'))
    rig.live.discard('estimate')
    notices = m.update(rig.t + 0.02)
    assert m.state == S.OFF and notices[0].action == 'autopilot_land'
    assert 'lost' in notices[0].message


def test_land_during_an_automatic_landing_is_refused_with_its_reason(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.AUTO, Phase.HOVERING)
    rig.live.discard('attitude')
    rig.run(m.cfg.attitude_timeout_s + 0.1)
    assert (m.state, m.phase) == (S.IDLE, Phase.LANDING)
    rig.live.add('attitude')
    d = rig.request(Event.LAND)
    assert not d.accepted
    assert d.reason.startswith('land refused: already landing (link loss: ')
    assert 'attitude telemetry' in d.reason
    # A landing that was asked for has no reason to add.
    m2 = make(params)
    rig2 = Rig(m2)
    rig2.to(S.IDLE, Phase.LANDING)
    assert rig2.request(Event.LAND).reason == 'land refused: already landing'


@pytest.mark.parametrize('dz,where', [(0.3, 'touchdown would be expected 0.30 m below the floor'),
                                      (-0.2, 'the landing would end 0.20 m above the floor')])
def test_init_refused_when_the_quadrotor_stands_off_ground_z(params, dz, where):
    m = make(params)
    rig = Rig(m)
    rig.pos = np.array([0.0, 0.0, m.landing.ground_z_m + dz])
    d = rig.request(Event.INIT)
    assert not d.accepted and m.state == S.OFF
    assert where in d.reason
    assert 'limit landing.ground_check_m 0.05 m' in d.reason
    # Within the limit, or with the check off (0), init goes ahead.
    rig.pos = np.array([0.0, 0.0, m.landing.ground_z_m + 0.04])
    assert rig.request(Event.INIT).accepted
    m2 = make(params, **{'landing.ground_check_m': 0.0})
    rig2 = Rig(m2)
    rig2.pos = np.array([0.0, 0.0, m2.landing.ground_z_m + dz])
    assert rig2.request(Event.INIT).accepted


def test_link_loss_on_the_ground_does_not_land(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.IDLE)
    rig.live.clear()
    assert rig.run(2.0) == [] and (m.state, m.phase) == (S.IDLE, Phase.IDLE)


def test_landing_ends_at_touchdown(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.IDLE, Phase.LANDING)
    rate = m.landing.rate_mps
    rig.vel = np.array([0.0, 0.0, -rate])
    notices = []
    t, touched = 0.0, None
    while m.phase == Phase.LANDING and t < 30.0:
        # The vehicle descends until it stands on the floor.
        rig.pos = rig.pos + rig.vel * 0.02
        if rig.pos[2] <= m.landing.ground_z_m:
            rig.pos[2], rig.vel = m.landing.ground_z_m, np.zeros(3)
        if touched is None and rig.pos[2] <= m.landing.ground_z_m + m.landing.touchdown_height_m:
            touched = t
        notices += rig.run(0.02)
        t += 0.02
    assert m.phase == Phase.LANDED and m.state == S.IDLE
    # 'landed' (kill is safe) once the controller's spool-down from touchdown is over.
    assert touched is not None
    assert t - touched == pytest.approx(m.landing.spool_down_s, abs=0.05)
    assert any('landed' in n.message and 'spooled down' in n.message for n in notices)
    # Landed: take-off is allowed again.
    assert rig.request(Event.TAKEOFF).accepted


def test_only_a_measured_estimate_declares_touchdown(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.IDLE, Phase.LANDING)
    # The estimator predicts (no motion capture behind it) a vehicle on the floor.
    rig.pos = np.array([0.0, 0.0, m.landing.ground_z_m])
    rig.live.discard('estimate')
    for _ in range(40):
        rig.t += 0.02
        rig.feed()
        m.on_estimate(rig.t, VehicleSnapshot(rig.t, rig.pos.copy(), rig.vel.copy(),
                                             health='predicting'))
        m.update(rig.t)
    assert m.phase == Phase.LANDING
    # Measured again: the touchdown counts.
    rig.live.add('estimate')
    rig.run(m.landing.spool_down_s + 0.1)
    assert m.phase == Phase.LANDED


def test_automatic_flies_the_plan_with_swing_damped_arrivals(params):
    m = make(params, **{'plan.dwell_s': [0.5]})
    rig = Rig(m)
    rig.to(S.AUTO)
    phases = [m.phase]
    refs = [m.reference.tolist()]
    for wp in m.plan.waypoints:
        rig.pos = wp.position.copy()
        rig.swing = (0.08, 0.0)  # still swinging: no arrival
        rig.run(1.5)
        assert m.phase == phases[-1]
        rig.swing = (0.01, 0.0)
        rig.run(0.7)
        phases.append(m.phase)
        refs.append(m.reference.tolist())
    assert phases == ['waypoint 1/3', 'waypoint 2/3', 'waypoint 3/3', 'holding']
    assert refs[0] == [0.0, 0.0, 1.0] and refs[1] == [1.5, 1.0, 1.0] and refs[3] == [0, 0, 1]
    assert m.state == S.AUTO


def test_plan_land_at_end(params):
    m = make(params, **{'plan.dwell_s': [0.2], 'plan.land_at_end': True})
    rig = Rig(m)
    rig.to(S.AUTO)
    notices = []
    for wp in m.plan.waypoints:
        rig.pos = wp.position.copy()
        notices += rig.run(0.4)
    assert m.state == S.IDLE and m.phase == Phase.LANDING
    assert any('flight plan complete' in n.message for n in notices)


def test_manual_goals_inside_the_fence_only(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.AUTO)
    d = m.set_goal(rig.t, [0.5, 0.5, 1.0])
    assert not d.accepted and 'Manual only' in d.reason
    assert rig.request(Event.MANUAL).accepted
    ref = m.reference.copy()
    d = m.set_goal(rig.t, [0.5, 9.0, 1.0])
    assert not d.accepted and 'geofence' in d.reason and 'y = 9.000' in d.reason
    np.testing.assert_array_equal(m.reference, ref)
    d = m.set_goal(rig.t, [0.5, 0.5, 1.0], frame_id='odom')
    assert not d.accepted and 'odom' in d.reason
    d = m.set_goal(rig.t, [0.5, 0.5, 1.2])
    assert d.accepted
    np.testing.assert_allclose(m.reference, [0.5, 0.5, 1.2])
    assert m.counters.refused_goals == 3 and m.counters.accepted_goals == 1


def test_geofence_breach_lands(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.MANUAL)
    hi = np.array(params['geofence.max_m'])
    rig.pos = np.array([hi[0] + m.cfg.breach_margin_m - 0.05, 0.0, 1.0])
    assert rig.run(0.5) == []
    rig.pos = np.array([hi[0] + m.cfg.breach_margin_m + 0.05, 0.0, 1.0])
    notices = rig.run(0.1)
    assert m.state == S.IDLE and 'geofence breach' in notices[0].message


def test_drone_disarm_means_off(params):
    m = make(params)
    rig = Rig(m)
    assert m.on_drone_status(rig.t, armed=False, link_up=True) == []
    rig.to(S.HOVER, Phase.HOVERING)
    assert m.on_drone_status(rig.t, armed=True, link_up=True) == []
    notices = m.on_drone_status(rig.t, armed=False, link_up=True, signed=True)
    assert m.state == S.OFF and 'disarmed' in notices[0].message
    assert m.counters.last_off_reason == 'drone reports disarmed in Hover'
    # On the ground (Idle) a disarm needs no signature: nothing flies.
    m2 = make(params)
    rig2 = Rig(m2)
    rig2.to(S.IDLE)
    m2.on_drone_status(rig2.t, armed=True, link_up=True)
    m2.on_drone_status(rig2.t, armed=False, link_up=True)
    assert m2.state == S.OFF


@pytest.mark.parametrize('state', [S.HOVER, S.AUTO])
def test_an_unsigned_disarm_in_the_air_is_believed_only_on_the_floor(params, state):
    m = make(params)
    rig = Rig(m)
    rig.to(state, Phase.HOVERING)
    m.on_drone_status(rig.t, armed=True, link_up=True, signed=False)
    notices = m.on_drone_status(rig.t, armed=False, link_up=True, signed=False)
    assert m.state == state and notices[0].level == 'error'
    assert 'not believed' in notices[0].message and '1.45 m above the floor' in notices[0].message
    assert m.counters.unconfirmed_disarms == 1
    # The vehicle flies on: no Off, however long the report stays.
    assert rig.run(2.0) == [] and m.state == state
    # A real disarm drops it onto the floor: then it is believed.
    rig.pos = np.array([0.0, 0.0, m.landing.ground_z_m + 0.03])
    notices = rig.run(0.1)
    assert m.state == S.OFF and 'on the floor' in notices[0].message
    # Re-armed before it lands: the report is forgotten.
    m3 = make(params)
    rig3 = Rig(m3)
    rig3.to(state, Phase.HOVERING)
    m3.on_drone_status(rig3.t, armed=True, link_up=True)
    m3.on_drone_status(rig3.t, armed=False, link_up=True)
    m3.on_drone_status(rig3.t, armed=True, link_up=True)
    rig3.pos = np.array([0.0, 0.0, m3.landing.ground_z_m])
    later = rig3.run(0.1)
    assert m3.state != S.OFF and not any('disarmed' in n.message for n in later)


@pytest.mark.parametrize('state', [S.IDLE, S.HOVER, S.AUTO, S.MANUAL])
def test_leaving_offboard_control_means_off_with_the_reason(params, state):
    m = make(params)
    rig = Rig(m)
    # Before init the vehicle is armed-off in its own mode: nothing to follow.
    assert m.on_drone_status(rig.t, False, True, offboard=False, mode='MANUAL') == []
    rig.to(state)
    assert m.on_drone_status(rig.t, True, True, offboard=True, mode='OFFBOARD') == []
    # Unknown (an older bridge) and unchanged reports change nothing.
    assert m.on_drone_status(rig.t, True, True, offboard=None) == []
    assert m.on_drone_status(rig.t, True, True, offboard=True, mode='OFFBOARD') == []
    assert m.state == state
    notices = m.on_drone_status(rig.t, True, True, offboard=False, mode='AUTO.LAND')
    assert m.state == S.OFF and m.phase == Phase.OFF
    assert len(notices) == 1 and notices[0].level == 'warn'
    assert 'left offboard control (now AUTO.LAND)' in notices[0].message
    assert f'{state.value} -> Off' in notices[0].message
    assert m.counters.offboard_losses == 1
    assert m.counters.last_off_reason.endswith(f'(in {state.value})')
    # Off stays Off, and a later report does not count again.
    assert m.on_drone_status(rig.t, True, True, offboard=False, mode='AUTO.LAND') == []
    assert m.counters.offboard_losses == 1


def test_offboard_lost_with_the_disarm_reads_as_the_disarm(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.HOVER, Phase.HOVERING)
    m.on_drone_status(rig.t, True, True, offboard=True, mode='OFFBOARD')
    notices = m.on_drone_status(rig.t, False, True, offboard=False, mode='MANUAL', signed=True)
    assert m.state == S.OFF and 'disarmed' in notices[0].message
    assert m.counters.offboard_losses == 0


def test_a_kill_leaves_no_off_reason(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.HOVER, Phase.HOVERING)
    assert rig.request(Event.KILL).accepted
    assert m.state == S.OFF and m.counters.last_off_reason == ''


def _status(m, rig, pct):
    return m.on_drone_status(rig.t, True, True, True, 'OFFBOARD', pct)


def test_a_low_pack_refuses_init_and_takeoff_and_an_unknown_one_does_not(params):
    m = make(params, **{'mission.battery.min_start_pct': 30.0})
    rig = Rig(m)
    _status(m, rig, 25.0)
    d = rig.request(Event.INIT)
    assert not d.accepted and m.state == S.OFF
    assert d.reason == 'init refused: battery at 25 %, below mission.battery.min_start_pct 30 %'
    _status(m, rig, None)  # no SYS_STATUS: nothing to check
    assert rig.request(Event.INIT).accepted
    _status(m, rig, 29.0)
    d = rig.request(Event.TAKEOFF)
    assert not d.accepted and m.state == S.IDLE and 'takeoff refused: battery at 29 %' in d.reason
    _status(m, rig, 30.0)
    assert rig.request(Event.TAKEOFF).accepted


def test_a_pack_that_stays_low_lands_and_a_sag_does_not(params):
    m = make(params, **{'mission.battery.land_pct': 20.0, 'mission.battery.low_for_s': 3.0,
                        'mission.battery.min_start_pct': 0.0})
    rig = Rig(m)
    rig.to(S.AUTO)
    # A 2 s sag under load, then back: no landing, and the low time starts again.
    _status(m, rig, 18.0)
    rig.run(2.0)
    assert m.state == S.AUTO
    _status(m, rig, 22.0)
    rig.run(1.0)
    _status(m, rig, 19.0)
    rig.run(2.9)
    assert m.state == S.AUTO
    notices = rig.run(0.2)
    assert m.state == S.IDLE and m.phase == Phase.LANDING
    assert 'battery low: 19 % for 3.0 s (mission.battery.land_pct 20 %)' in \
        m.counters.last_landing_reason
    assert any('battery low' in n.message for n in notices)


def test_battery_checks_off_with_zero(params):
    m = make(params, **{'mission.battery.land_pct': 0.0, 'mission.battery.min_start_pct': 0.0})
    rig = Rig(m)
    _status(m, rig, 1.0)
    rig.to(S.AUTO)
    rig.run(5.0)
    assert m.state == S.AUTO
    with pytest.raises(ParameterError, match='mission.battery.land_pct'):
        make(params, **{'mission.battery.land_pct': 120.0})
    with pytest.raises(ParameterError, match='mission.battery.min_start_pct'):
        make(params, **{'mission.battery.min_start_pct': -5.0})


def _volts(m, rig, volts, pct=None):
    return m.on_drone_status(rig.t, True, True, True, 'OFFBOARD', pct, volts)


_CELLS = {'mission.battery.cells': 3, 'mission.battery.min_start_cell_v': 3.7,
          'mission.battery.land_cell_v': 3.5, 'mission.battery.low_for_s': 3.0,
          'mission.battery.min_start_pct': 0.0, 'mission.battery.land_pct': 0.0}


def test_a_low_cell_voltage_refuses_init_without_a_charge_estimate(params):
    m = make(params, **_CELLS)
    rig = Rig(m)
    # 10.95 V on 3 cells: 3.65 V per cell, no charge estimate (an uncalibrated monitor).
    _volts(m, rig, 10.95)
    d = rig.request(Event.INIT)
    assert not d.accepted and m.state == S.OFF
    assert d.reason == ('init refused: battery at 10.95 V (3.65 V per cell of 3), below '
                        'mission.battery.min_start_cell_v 3.70 V')
    _volts(m, rig, None)  # voltage unknown: nothing to check
    assert rig.request(Event.INIT).accepted
    _volts(m, rig, 11.0)
    d = rig.request(Event.TAKEOFF)
    assert not d.accepted and 'takeoff refused: battery at 11.00 V' in d.reason
    _volts(m, rig, 11.13)  # 3.71 V per cell
    assert rig.request(Event.TAKEOFF).accepted


def test_a_pack_with_more_cells_than_configured_is_refused(params):
    # A full 4S pack (16.8 V) on a config for 3S would never read low: refuse, say why.
    m = make(params, **_CELLS)
    rig = Rig(m)
    _volts(m, rig, 16.8)
    d = rig.request(Event.INIT)
    assert not d.accepted and m.state == S.OFF
    assert d.reason == ('init refused: battery at 16.80 V (5.60 V per cell of 3), above a '
                        'full cell (4.45 V): is mission.battery.cells right?')


def test_a_cell_voltage_that_stays_low_lands_and_a_sag_does_not(params):
    m = make(params, **_CELLS)
    rig = Rig(m)
    _volts(m, rig, 12.0)
    rig.to(S.AUTO)
    # A 2.5 s sag to 3.3 V per cell in a hard manoeuvre, then recovery: no landing.
    _volts(m, rig, 9.9)
    rig.run(2.5)
    assert m.state == S.AUTO
    _volts(m, rig, 10.8)
    rig.run(1.0)
    assert m.state == S.AUTO
    # The charge estimate says 60 %, the cells say empty: the cells win.
    _volts(m, rig, 10.35, pct=60.0)
    rig.run(2.9)
    assert m.state == S.AUTO
    rig.run(0.2)
    assert m.state == S.IDLE and m.phase == Phase.LANDING
    assert m.counters.last_landing_reason == (
        'battery low: 10.35 V (3.45 V per cell of 3) for 3.0 s '
        '(mission.battery.land_cell_v 3.50 V)')


def test_charge_and_voltage_low_together_name_both(params):
    m = make(params, **{**_CELLS, 'mission.battery.land_pct': 20.0})
    rig = Rig(m)
    rig.to(S.AUTO)
    _volts(m, rig, 10.2, pct=15.0)
    rig.run(3.1)
    assert m.state == S.IDLE
    reason = m.counters.last_landing_reason
    assert reason.startswith('battery low: 15 % and 10.20 V (3.40 V per cell of 3) for 3.')
    assert reason.endswith('(mission.battery.land_pct 20 %, mission.battery.land_cell_v '
                           '3.50 V)')


@pytest.mark.parametrize('over, match', [
    ({'mission.battery.cells': 15}, 'mission.battery.cells'),
    ({'mission.battery.cells': 2.5}, 'mission.battery.cells'),
    ({'mission.battery.cells': True}, 'mission.battery.cells'),
    ({'mission.battery.land_cell_v': 5.0}, 'land_cell_v: 5.0 V per cell is outside'),
    ({'mission.battery.min_start_cell_v': 2.0}, 'min_start_cell_v: 2.0 V'),
    ({'mission.battery.land_cell_v': 3.8}, 'must be below min_start_cell_v 3.7'),
    ({'mission.battery.cells': 0}, 'needs mission.battery.cells'),
])
def test_bad_cell_limits_are_refused_with_the_key(params, over, match):
    with pytest.raises(ParameterError, match=match):
        make(params, **{**_CELLS, **over})


def test_full_flight_visits_off_idle_hover_auto_idle_off(params):
    m = make(params, **{'plan.dwell_s': [0.2]})
    rig = Rig(m)
    visited = [m.state]
    rig.to(S.AUTO)
    for wp in m.plan.waypoints:
        rig.pos = wp.position.copy()
        rig.run(0.4)
    assert m.phase == 'holding'
    assert rig.request(Event.LAND).accepted
    rig.vel = np.array([0.0, 0.0, -0.2])
    while m.phase == Phase.LANDING:
        rig.pos = rig.pos + rig.vel * 0.02
        rig.run(0.02)
    assert rig.request(Event.KILL).accepted
    visited += [S.IDLE, S.HOVER, S.AUTO, S.IDLE, m.state]
    assert visited == [S.OFF, S.IDLE, S.HOVER, S.AUTO, S.IDLE, S.OFF]


def test_config_validation(params):
    with pytest.raises(ParameterError, match='cable_taut_ratio'):
        MissionConfig.from_params({**params, 'mission.cable_taut_ratio': 1.5})
    with pytest.raises(ParameterError, match='mocap_timeout_s'):
        MissionConfig.from_params({**params, 'freshness.mocap_timeout_s': 0.0})
    with pytest.raises(ParameterError, match='outside the geofence'):
        make(params, **{'geofence.max_m': [1.0, 1.0, 2.0]})
    with pytest.raises(ParameterError, match='body'):
        make(params).on_mocap(0.0, 'payload', [0, 0, 0])


def _stalled_in_auto(params, seconds):
    """A mission in Auto whose station then stops for ``seconds``: no input, no update."""
    m = make(params)
    rig = Rig(m)
    rig.to(S.AUTO)
    rig.run(0.5)
    rig.t += seconds
    return m, rig


def test_a_short_station_stall_is_not_taken_for_link_loss(params):
    # 0.35 s: longer than the 0.3 s estimate timeout, shorter than the 0.5 s stall limit.
    m, rig = _stalled_in_auto(params, 0.35)
    notices = m.update(rig.t)
    assert m.state == S.AUTO
    assert [n.level for n in notices] == ['warn']
    assert 'did not run for 0.35 s' in notices[0].message
    assert m.counters.station_stalls == 1 and m.counters.automatic_landings == 0
    rig.run(1.0)
    assert m.state == S.AUTO


def test_after_a_stall_the_link_timeouts_count_from_its_end(params):
    m, rig = _stalled_in_auto(params, 0.35)
    rig.live.discard('estimate')        # the estimator does not come back
    timeout = m.cfg.estimate_timeout_s
    assert [n.level for n in rig.run(timeout - 0.05)] == ['warn'] and m.state == S.AUTO
    notices = rig.run(0.1)
    assert m.state == S.OFF and 'measurement chain lost' in notices[0].message
    assert 'state estimate' in notices[0].message


def test_a_long_station_stall_in_flight_lands_and_says_so(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.HOVER, Phase.HOVERING)
    rig.run(0.2)
    rig.t += 0.6                        # the station stops
    notices = m.update(rig.t)
    assert m.state == S.IDLE and m.phase == Phase.LANDING
    assert len(notices) == 1 and 'ground station stalled' in notices[0].message
    assert 'did not run for 0.60 s' in notices[0].message
    assert 'ground station stalled' in m.counters.last_landing_reason


def test_a_station_stall_on_the_ground_changes_nothing(params):
    m = make(params)
    rig = Rig(m)
    rig.to(S.IDLE)
    rig.run(0.2)
    rig.t += 2.0                        # the station stops
    assert m.update(rig.t) == [] and (m.state, m.phase) == (S.IDLE, Phase.IDLE)
    assert m.counters.station_stalls == 1


def test_settings_that_put_the_load_on_the_floor_are_named(params):
    # The defaults keep the hanging load clear of the floor.
    assert make(params).load_clearance_warnings() == []
    m = make(params, **{'geofence.min_m': [-2.5, -2.5, 0.5],
                        'plan.waypoints_m': [0.0, 0.0, 1.0, 1.0, 0.0, 0.6], 'plan.dwell_s': [1.0],
                        'mission.hover_height_m': 1.0})
    lines = m.load_clearance_warnings()
    low = m.landing.ground_z_m + m.cfg.cable_length_m
    assert len(lines) == 3, lines
    assert lines[0].startswith('mission.hover_height_m') and 'take-off times out' in lines[0]
    assert lines[1].startswith('plan.waypoints_m: waypoint 2 at z 0.60 m')
    assert lines[2].startswith('geofence.min_m: z 0.50 m') and f'{low:.2f} m)' in lines[2]
