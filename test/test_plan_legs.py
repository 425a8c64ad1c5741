"""Tier 1: the LTV MPC's legs in the supervisor (core/plan_legs.py), with a scripted client."""

from types import SimpleNamespace

import numpy as np
import pytest

from slungload_ros.core.errors import SlungLoadError
from slungload_ros.core.estimator import MEASURED, StateEstimate
from slungload_ros.core.flight_supervisor import FlightLawSupervisor
from slungload_ros.core.flight_laws import LAW_TRACK
from slungload_ros.core.model import hover_state
from slungload_ros.core.plan_legs import HOLD, PLANNED, SHAPED
from slungload_ros.core.trajectory_planner import plan

START = np.array([0.0, 0.0, 1.0])
GOAL = np.array([0.6, 0.0, 1.0])


class Client:
    """Replies when the test says so; records the requests."""

    def __init__(self):
        self.requests, self.replies, self.refuse, self.prepared = [], [], None, []

    def prepare(self, vehicle, params):
        self.prepared.append(vehicle)

    def request(self, start, goal, vehicle, params, A, B):
        if self.refuse:
            return SimpleNamespace(seq=-1, ok=False, tables=None, reason=self.refuse)
        self.requests.append((np.array(start), np.array(goal), vehicle, params))
        return len(self.requests)

    def poll(self):
        return self.replies.pop(0) if self.replies else None


def _reply(seq, tables=None, reason=''):
    return SimpleNamespace(seq=seq, ok=tables is not None, tables=tables, reason=reason,
                           take_ms=0.3, take_cpu_ms=0.3, wait_ms=900.0)


@pytest.fixture(scope='module')
def p():
    from test_flight_supervisor import controller_params
    return controller_params(**{'controller.type': 'ltv_mpc'})


@pytest.fixture(scope='module')
def tables(p):
    sup = FlightLawSupervisor(p)
    tr = sup.tracker
    leg = plan(START, GOAL, tr.vehicle, tr.params.planner)
    assert leg.optimal, leg.status
    return tr.prepare(leg)


def _est(stamp, xi=None, u_hat=None):
    xi = hover_state(START) if xi is None else xi
    return StateEstimate(stamp, np.asarray(xi, float), np.asarray(u_hat, float),
                         np.zeros(3), np.zeros(14), mocap_age_s=0.0, health=MEASURED)


def _step(sup, est):
    sup.mission_heartbeat(est.stamp)
    return sup.on_estimate(est, est.stamp)


def _auto(p):
    logs = []
    sup = FlightLawSupervisor(p, lambda lv, t: logs.append((lv, t)))
    client = Client()
    sup.attach_planner(client)
    sup.set_mission_state('Auto')
    sup.set_mission_phase('waypoint 1/1')
    sup.mission_heartbeat(0.0)
    return sup, client, logs


def test_a_leg_holds_until_its_plan_comes_then_flies_it(p, tables):
    sup, client, logs = _auto(p)
    u_eq = sup.vehicle.u_eq
    sup.set_reference(GOAL)
    out = _step(sup, _est(1.0, u_hat=u_eq))
    # Requested from where the vehicle is; the set point holds there.
    assert len(client.requests) == 1
    np.testing.assert_allclose(client.requests[0][0], START)
    np.testing.assert_allclose(client.requests[0][1], GOAL)
    assert sup.legs.mode == HOLD and out.law == LAW_TRACK
    np.testing.assert_allclose(out.set_point, START)
    # Holding at hover: no tilt to speak of.
    assert abs(out.command.theta_ref) < 1e-3
    client.replies.append(_reply(1, tables))
    out = _step(sup, _est(1.01, u_hat=u_eq))
    assert sup.legs.mode == PLANNED and sup.tracker.tables is tables
    assert sup.tracker.t_start == 1.01
    np.testing.assert_allclose(out.command.u, tables.plan.u[0], atol=2e-3)
    # Along the plan (the estimate on it): the planned inputs and the planned position.
    k = 40
    xi = tables.plan.x[k]
    sup.tracker.reset(tables.plan.u[k - 1])
    out = _step(sup, _est(1.01 + k * sup.ts, xi, tables.plan.u[k - 1]))
    np.testing.assert_allclose(out.command.u, tables.plan.u[k], atol=5e-3)
    np.testing.assert_allclose(out.set_point, tables.plan.x[k, 0:3])
    assert out.command.theta_ref > 0.03  # not hover: the plan pitches toward +x
    # Past its end: at the goal.
    out = _step(sup, _est(1.01 + tables.plan.duration_s + 1.0, hover_state(GOAL), u_eq))
    np.testing.assert_allclose(out.set_point, GOAL)
    assert sup.legs.planned == 1 and sup.legs.take_ms == [0.3]
    assert any('flying the plan' in t for _, t in logs)


def test_a_failed_plan_shapes_the_leg_from_the_hold_and_says_why(p):
    sup, client, logs = _auto(p)
    u_eq = sup.vehicle.u_eq
    sup.set_reference(GOAL)
    _step(sup, _est(1.0, u_hat=u_eq))
    client.replies.append(_reply(1, reason='plan worker died (exit code -9)'))
    out = _step(sup, _est(1.5, u_hat=u_eq))
    assert sup.legs.mode == SHAPED and sup.legs.failed == 1
    assert sup.legs.last_failure == 'plan worker died (exit code -9)'
    assert sup.legs.new_path is False
    assert any(lv == 'warning' and 'exit code -9' in t for lv, t in logs)
    # The minimum-jerk path starts at rest from the hold at the failure.
    np.testing.assert_allclose(out.set_point, START, atol=1e-12)
    T = sup.shaper.params.duration(0.6)
    out = _step(sup, _est(1.5 + T / 2, u_hat=u_eq))
    np.testing.assert_allclose(out.set_point, START + 0.5 * (GOAL - START), atol=1e-9)
    out = _step(sup, _est(1.5 + T + 0.1, u_hat=u_eq))
    np.testing.assert_allclose(out.set_point, GOAL)


def test_the_planners_own_fallback_is_shaped_not_tracked(p, tables):
    import dataclasses
    sup, client, logs = _auto(p)
    u_eq = sup.vehicle.u_eq
    sup.set_reference(GOAL)
    _step(sup, _est(1.0, u_hat=u_eq))
    slow = dataclasses.replace(tables, plan=dataclasses.replace(
        tables.plan, optimal=False, status='fallback:Maximum_WallTime_Exceeded'))
    client.replies.append(_reply(1, slow))
    _step(sup, _est(1.01, u_hat=u_eq))
    assert sup.legs.mode == SHAPED and sup.tracker.tables is None
    assert sup.legs.last_failure == 'planner fell back (fallback:Maximum_WallTime_Exceeded)'


def test_a_refused_request_is_shaped_at_once(p):
    sup, client, logs = _auto(p)
    client.refuse = 'plan worker starting'
    sup.set_reference(GOAL)
    _step(sup, _est(1.0, u_hat=sup.vehicle.u_eq))
    assert sup.legs.mode == SHAPED and sup.legs.last_failure == 'plan worker starting'


def test_a_new_target_supersedes_the_pending_request_and_its_late_reply(p, tables):
    sup, client, _ = _auto(p)
    u_eq = sup.vehicle.u_eq
    sup.set_reference(GOAL)
    _step(sup, _est(1.0, u_hat=u_eq))
    other = np.array([0.0, 0.6, 1.0])
    sup.set_reference(other)
    _step(sup, _est(1.01, u_hat=u_eq))
    assert len(client.requests) == 2
    client.replies.append(_reply(1, tables))
    out = _step(sup, _est(1.02, u_hat=u_eq))
    # The reply to the first request is not taken: still holding for the second.
    assert sup.legs.mode == HOLD and sup.tracker.tables is None
    np.testing.assert_allclose(out.set_point, START)


def test_a_short_move_is_shaped_without_a_plan(p):
    sup, client, _ = _auto(p)
    sup.set_reference(START + np.array([0.01, 0.0, 0.0]))
    _step(sup, _est(1.0, u_hat=sup.vehicle.u_eq))
    assert client.requests == [] and sup.legs.mode == SHAPED


def test_only_ltv_mpc_takes_a_planner(p):
    sup = FlightLawSupervisor(dict(p, **{'controller.type': 'mpc_du'}))
    with pytest.raises(SlungLoadError, match='ltv_mpc only'):
        sup.attach_planner(Client())


def test_ltv_mpc_takes_over_from_the_hover_law_bumplessly(p):
    # The LTV MPC has no integral: it restarts from the last applied input, as MPC-du does
    # (it used to meet LQI's integral hand-over and raise AttributeError).
    sup, client, _ = _auto(p)
    sup.set_mission_state('Hover')
    sup.set_mission_phase('hovering')
    sup.set_reference(START)
    u_eq = sup.vehicle.u_eq
    for i in range(5):
        hover = _step(sup, _est(1.0 + 0.01 * i, u_hat=u_eq))
    sup.set_mission_state('Auto')
    sup.set_mission_phase('waypoint 1/1')
    out = _step(sup, _est(1.06, u_hat=u_eq))
    assert sup.mode == 'track' and out.law == LAW_TRACK
    np.testing.assert_allclose(out.command.u, hover.command.u, atol=1e-3)


def test_an_identified_load_has_the_planner_built_for_it_before_the_next_leg(p):
    sup, client, _ = _auto(p)
    sup.set_mission_state('Hover')
    sup.set_mission_phase('hovering')
    sup.set_reference(START)
    tracker = _offer_load(sup, m_l=sup.vehicle.m_l * 1.2)
    _step(sup, _est(1.0, u_hat=sup.vehicle.u_eq))
    assert sup.tracker is tracker and sup.legs.tracker is tracker
    assert client.prepared == [tracker.vehicle]


ROUTE = [START, GOAL, START]


def _hover_with_route(p, **overrides):
    logs = []
    sup = FlightLawSupervisor(dict(p, **overrides), lambda lv, t: logs.append((lv, t)))
    client = Client()
    sup.attach_planner(client)
    sup.set_route(ROUTE)
    sup.set_mission_state('Hover')
    sup.set_mission_phase('hovering')
    sup.set_reference(START)
    return sup, client, logs


def _to(sup, index, t):
    """The mission moves on to waypoint ``index`` (0-based) of ROUTE at ``t``."""
    sup.set_mission_state('Auto')
    sup.set_mission_phase(f'waypoint {index + 1}/{len(ROUTE)}')
    sup.set_reference(ROUTE[index])
    return _step(sup, _est(t, u_hat=sup.vehicle.u_eq))


def _ready_in_hover(p, tables):
    """In Hover, the leg START -> GOAL planned ahead and its plan come (request 1)."""
    sup, client, logs = _hover_with_route(p)
    _step(sup, _est(1.0, u_hat=sup.vehicle.u_eq))
    client.replies.append(_reply(1, tables))
    _step(sup, _est(1.01, u_hat=sup.vehicle.u_eq))
    return sup, client, logs


def _offer_load(sup, **changes):
    """Offer the supervisor an identified vehicle (``changes`` of its VehicleParams) and its
    tracker; returns the tracker."""
    import dataclasses
    from slungload_ros.core.factory import build_controller, build_model
    vehicle = dataclasses.replace(sup.vehicle, **changes)
    tracker = build_controller(vehicle, sup.cp, build_model(vehicle, sup.cp))
    sup.offer_model(vehicle, tracker)
    return tracker


def test_the_next_leg_of_the_route_is_planned_during_the_hover_and_flown_at_once(p, tables):
    """The default plan's shape: the first waypoint is the hover point (shaped, no plan), so the
    leg planned in Hover is the second; the third is planned while the second flies."""
    sup, client, logs = _hover_with_route(p)
    u_eq = sup.vehicle.u_eq
    for i in range(3):
        _step(sup, _est(1.0 + 0.01 * i, u_hat=u_eq))
    # One request, for the leg after the zero-length one; not repeated at every step.
    assert len(client.requests) == 1
    np.testing.assert_allclose(client.requests[0][0], START)
    np.testing.assert_allclose(client.requests[0][1], GOAL)
    client.replies.append(_reply(1, tables))
    _step(sup, _est(1.03, u_hat=u_eq))
    assert any('plan made ahead is ready' in t for _, t in logs)
    _to(sup, 0, 2.0)
    assert sup.legs.mode == SHAPED and len(client.requests) == 1
    out = _to(sup, 1, 9.0)
    # Flown from the step its target came, without a request or a wait.
    assert sup.legs.mode == PLANNED and sup.tracker.tables is tables
    assert sup.tracker.t_start == 9.0 and sup.legs.ahead_flown == 1
    np.testing.assert_allclose(out.command.u, tables.plan.u[0], atol=2e-3)
    # Now the leg back is planned ahead, from the second waypoint.
    _step(sup, _est(9.01, u_hat=u_eq))
    assert len(client.requests) == 2
    np.testing.assert_allclose(client.requests[1][0], GOAL)
    np.testing.assert_allclose(client.requests[1][1], START)


def test_a_leg_waits_for_its_plan_made_ahead_rather_than_asking_again(p, tables):
    sup, client, _ = _hover_with_route(p)
    u_eq = sup.vehicle.u_eq
    _step(sup, _est(1.0, u_hat=u_eq))
    _to(sup, 0, 2.0)
    _to(sup, 1, 2.5)
    assert len(client.requests) == 1 and sup.legs.mode == HOLD
    client.replies.append(_reply(1, tables))
    _step(sup, _est(2.6, u_hat=u_eq))
    assert sup.legs.mode == PLANNED and sup.legs.ahead_flown == 1


def test_a_plan_made_ahead_is_not_flown_from_too_far_from_its_start(p, tables):
    sup, client, logs = _ready_in_hover(p, tables)
    u_eq = sup.vehicle.u_eq
    _to(sup, 0, 2.0)
    sup.set_mission_phase('waypoint 2/3')
    sup.set_reference(GOAL)
    away = hover_state(START + np.array([0.0, 0.15, 0.0]))
    _step(sup, _est(3.0, away, u_eq))
    # 0.15 m from the plan's start (over ahead_max_offset_m, 0.1 m): planned from here.
    assert len(client.requests) == 2 and sup.legs.mode == HOLD
    np.testing.assert_allclose(client.requests[1][0], away[0:3])
    assert sup.legs.ahead_flown == 0


def test_a_failed_plan_ahead_is_not_asked_again_and_the_leg_plans_when_it_starts(p):
    sup, client, logs = _hover_with_route(p)
    u_eq = sup.vehicle.u_eq
    _step(sup, _est(1.0, u_hat=u_eq))
    client.replies.append(_reply(1, reason='plan worker timed out after 10 s'))
    for i in range(3):
        _step(sup, _est(1.01 + 0.01 * i, u_hat=u_eq))
    assert len(client.requests) == 1 and sup.legs.ahead_failed == 1
    assert any(lv == 'warning' and 'no plan ahead (plan worker timed out' in t
               for lv, t in logs)
    _to(sup, 0, 2.0)
    _to(sup, 1, 3.0)
    assert len(client.requests) == 2 and sup.legs.mode == HOLD


def test_an_identified_load_drops_the_plans_made_for_the_old_one(p, tables):
    sup, client, _ = _ready_in_hover(p, tables)
    u_eq = sup.vehicle.u_eq
    tracker = _offer_load(sup, m_l=sup.vehicle.m_l * 1.2)
    _step(sup, _est(1.02, u_hat=u_eq))
    # Asked again, for the new vehicle.
    assert sup.tracker is tracker and len(client.requests) == 2
    assert client.requests[1][2] is tracker.vehicle
    _to(sup, 0, 2.0)
    _to(sup, 1, 3.0)
    assert sup.legs.mode == HOLD and sup.legs.ahead_flown == 0


def test_planning_ahead_can_be_switched_off(p):
    sup, client, _ = _hover_with_route(p, **{'controller.plan_worker.plan_ahead': False})
    for i in range(3):
        _step(sup, _est(1.0 + 0.01 * i, u_hat=sup.vehicle.u_eq))
    assert client.requests == []


def test_a_request_the_client_cannot_take_yet_is_asked_again_a_second_later(p):
    sup, client, logs = _hover_with_route(p)
    u_eq = sup.vehicle.u_eq
    client.refuse = 'plan worker starting'
    _step(sup, _est(1.0, u_hat=u_eq))
    client.refuse = None
    _step(sup, _est(1.5, u_hat=u_eq))
    assert client.requests == []
    _step(sup, _est(2.01, u_hat=u_eq))
    assert len(client.requests) == 1 and sup.legs.ahead_failed == 0
    assert sum('plan ahead not taken yet (plan worker starting)' in t for _, t in logs) == 1


def test_an_identified_load_close_to_the_planned_one_keeps_the_plans(p, tables):
    """45.1 g identified for the configured 45 g (the simulator's flight): replanning would
    only delay the first leg."""
    sup, client, logs = _ready_in_hover(p, tables)
    u_eq = sup.vehicle.u_eq
    tracker = _offer_load(sup, m_l=sup.vehicle.m_l * 1.005, l=sup.vehicle.l + 0.004)
    _step(sup, _est(1.02, u_hat=u_eq))
    assert sup.tracker is tracker and len(client.requests) == 1
    assert any('plans made ahead kept' in t for _, t in logs)
    _to(sup, 0, 2.0)
    _to(sup, 1, 3.0)
    assert sup.legs.mode == PLANNED and sup.legs.ahead_flown == 1
