"""Flight plan from YAML, swing-damped arrival, and the geofence box."""

import math
import os

import numpy as np
import pytest

from slungload_ros.core.commands import Reference
from slungload_ros.core.errors import ParameterError
from slungload_ros.core.estimator import StateEstimate
from slungload_ros.core.factory import build_controller
from slungload_ros.core.flight_plan import ArrivalTest, FlightPlan, Geofence, PlanProgress
from slungload_ros.core.metrics import cable_angle
from slungload_ros.core.model import SlungLoadModel, hover_state
from slungload_ros.core.params import ControllerParams, VehicleParams, load_param_files

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')


@pytest.fixture(scope='module')
def params():
    return load_param_files([os.path.join(CONFIG, f) for f in
                             ('vehicle.yaml', 'controller.yaml', 'mission.yaml')])


def test_default_plan_carries_the_load_out_and_back(params):
    plan = FlightPlan.from_params(params)
    pts = [wp.position.tolist() for wp in plan.waypoints]
    assert pts == [[0.0, 0.0, 1.0], [1.5, 1.0, 1.0], [0.0, 0.0, 1.0]]
    assert [wp.dwell_s for wp in plan.waypoints] == params['plan.dwell_s']
    assert plan.position_tolerance_m == params['plan.position_tolerance_m']
    assert plan.swing_threshold_rad == params['plan.swing_threshold_rad']
    assert plan.land_at_end is False
    plan.check_inside(Geofence.from_params(params))


@pytest.mark.parametrize('patch,match', [
    ({'plan.waypoints_m': [0.0, 0.0, 1.0, 1.0]}, 'triples'),
    ({'plan.waypoints_m': []}, 'triples'),
    ({'plan.waypoints_m': [0.0, 0.0, float('nan')]}, 'finite'),
    ({'plan.dwell_s': [1.0, 2.0]}, 'one per'),
    ({'plan.dwell_s': [1.0, -2.0, 1.0]}, '>= 0'),
    ({'plan.position_tolerance_m': 0.0}, 'position_tolerance_m'),
    ({'plan.swing_threshold_rad': -0.1}, 'swing_threshold_rad'),
    ({'plan.land_at_end': 'yes'}, 'land_at_end'),
])
def test_bad_plans_are_refused_with_the_parameter_named(params, patch, match):
    with pytest.raises(ParameterError, match=match):
        FlightPlan.from_params({**params, **patch})


def test_single_dwell_applies_to_every_waypoint(params):
    plan = FlightPlan.from_params({**params, 'plan.dwell_s': [3.0]})
    assert [wp.dwell_s for wp in plan.waypoints] == [3.0, 3.0, 3.0]


def test_waypoint_outside_the_fence_is_a_configuration_error(params):
    plan = FlightPlan.from_params({**params, 'plan.waypoints_m': [0.0, 0.0, 1.0, 9.0, 0.0, 1.0],
                                   'plan.dwell_s': [1.0]})
    with pytest.raises(ParameterError, match='waypoint 2.*x = 9.000'):
        plan.check_inside(Geofence.from_params(params))


def test_geofence_check_names_axis_and_bound(params):
    fence = Geofence.from_params(params)
    lo, hi = np.array(params['geofence.min_m']), np.array(params['geofence.max_m'])
    assert fence.check((lo + hi) / 2) == (True, '')
    assert fence.check(lo)[0] and fence.check(hi)[0]
    for i, axis in enumerate('xyz'):
        p = (lo + hi) / 2
        p[i] = hi[i] + 0.01
        ok, why = fence.check(p)
        assert not ok and why.startswith(f'{axis} = ') and 'maximum' in why
        p[i] = lo[i] - 0.01
        ok, why = fence.check(p)
        assert not ok and why.startswith(f'{axis} = ') and 'minimum' in why
        assert fence.check(p, margin=0.02)[0]
    assert not fence.check([0.0, float('nan'), 1.0])[0]
    assert 'shape' in fence.check([0.0, 1.0])[1]


def test_inverted_fence_is_refused():
    with pytest.raises(ParameterError, match='must exceed'):
        Geofence([0.0, 0.0, 1.0], [1.0, -1.0, 2.0])


def test_arrival_needs_position_and_swing_for_the_whole_dwell():
    target = np.array([1.0, 1.0, 1.0])
    arr = ArrivalTest(0.1, 0.05)
    t = 0.0
    # In position but the load swings: never arrived.
    for _ in range(500):
        assert not arr.update(t, target, target, 0.08, 0.0, 2.0)
        t += 0.01
    # Settled for 1.5 s, then a swing breaks it, then settled for the full 2 s.
    for _ in range(150):
        assert not arr.update(t, target, target, 0.0, 0.02, 2.0)
        t += 0.01
    assert not arr.update(t, target, target, 0.0, 0.06, 2.0)
    t_settle = t + 0.01
    done = None
    for _ in range(300):
        t += 0.01
        if arr.update(t, target, target + [0.05, 0.0, 0.0], 0.03, 0.0, 2.0):
            done = t
            break
    assert done == pytest.approx(t_settle + 2.0, abs=0.011)
    # Out of tolerance with no swing is not arrived either.
    arr.reset()
    assert not any(arr.update(k * 0.01, target, target + [0.11, 0.0, 0.0], 0.0, 0.0, 0.0)
                   for k in range(100))


def test_arrival_waits_for_a_decaying_swing():
    """The vehicle is in place from t = 0 and the swing decays as 0.2 exp(-t/2): arrival is
    the first time after which the swing stays below the threshold for the dwell."""
    thr, dwell = 0.05, 3.0
    arr = ArrivalTest(0.1, thr)
    target = np.zeros(3)
    ts = np.arange(0.0, 20.0, 0.01)
    swing = 0.2 * np.exp(-ts / 2.0) * np.cos(3.1 * ts)
    done = next(t for t, s in zip(ts, swing) if arr.update(t, target, target, s, 0.0, dwell))
    last_above = ts[np.abs(swing) > thr].max()
    assert done == pytest.approx(last_above + 0.01 + dwell, abs=0.011)


def test_progress_phases_through_the_plan(params):
    plan = FlightPlan.from_params({**params, 'plan.dwell_s': [0.5]})
    prog = PlanProgress(plan)
    assert prog.phase == 'waypoint 1/3' and not prog.done
    t = 0.0
    seen = [prog.phase]
    for wp in plan.waypoints:
        while prog.update(t, wp.position, 0.0, 0.0) is False:
            t += 0.01
        seen.append(prog.phase)
    assert seen == ['waypoint 1/3', 'waypoint 2/3', 'waypoint 3/3', 'holding']
    assert prog.done and not prog.update(t + 1.0, plan.waypoints[-1].position, 0.0, 0.0)
    prog.restart()
    assert prog.phase == 'waypoint 1/3'


def test_closed_loop_carry_arrives_only_with_the_swing_damped(params):
    """LQI on the nonlinear model flies (0, 0, 1) -> (1.5, 1.0, 1): the arrival at the second
    waypoint is declared only once the cable has stayed settled for the dwell."""
    vehicle = VehicleParams.from_params(params)
    ctrl = build_controller(vehicle, ControllerParams.from_params(params, kind='lqi',
                                                                  feedback='error'))
    model = SlungLoadModel(vehicle)
    plan = FlightPlan.from_params(params)
    prog = PlanProgress(plan)
    prog.index = 1
    # The thesis's initial swing (Sec. 3-8), so the load is still swinging on arrival.
    x = hover_state([0.0, 0.0, 1.0], math.pi / 10, -math.pi / 10)
    ctrl.reset()
    log = []
    done_at = None
    for k in range(3000):
        t = k * 0.01
        e = StateEstimate(t, x, None, np.zeros(3), np.zeros(14))
        cmd = ctrl.compute(e, Reference(prog.target.copy()))
        log.append((t, x.copy()))
        if prog.update(t, x[0:3], x[3], x[4]):
            done_at = t
            break
        for _ in range(5):
            x = model.step(x, cmd.u, 0.002)
    assert done_at is not None, 'the carry never settled'
    dwell = plan.waypoints[1].dwell_s
    window = [s for t, s in log if t >= done_at - dwell + 1e-9]
    assert all(cable_angle(s[3], s[4]) <= plan.swing_threshold_rad for s in window)
    assert all(np.linalg.norm(s[0:3] - plan.waypoints[1].position) <= plan.position_tolerance_m
               for s in window)
    # The vehicle was in place before it counted as arrived, with the load still swinging.
    target = plan.waypoints[1].position
    t_in = next(t for t, s in log if np.linalg.norm(s[0:3] - target) <= plan.position_tolerance_m)
    assert done_at - t_in > dwell
    assert any(cable_angle(s[3], s[4]) > plan.swing_threshold_rad and
               np.linalg.norm(s[0:3] - target) <= plan.position_tolerance_m for t, s in log)
    assert prog.phase == 'waypoint 3/3'


def test_cable_angle():
    assert cable_angle(0.0, 0.0) == 0.0
    assert cable_angle(0.1, 0.0) == pytest.approx(0.1)
    assert cable_angle(0.0, -0.2) == pytest.approx(0.2)
    assert cable_angle(0.1, 0.1) == pytest.approx(math.acos(math.cos(0.1) ** 2))
