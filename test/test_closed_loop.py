"""Closed loop without ROS against the thesis's claims (Sec. 3-8, Table 3-1)."""

import pytest

from slungload_ros.core.params import VehicleParams
from slungload_ros.sim.offline import (disturbance_scenario, run_closed_loop, step_scenario,
                                       summarise)


@pytest.fixture(scope='module')
def step_results(params):
    v = VehicleParams.from_params(params)
    out = {}
    for kind, fb in [('mpc_du', 'error'), ('mpc_i', 'error'), ('lqi', 'error'),
                     ('mpc_i', 'position'), ('lqi', 'position')]:
        sc = step_scenario(params, v)
        out[(kind, fb)] = summarise(run_closed_loop(params, sc, kind, fb), sc)
    return out


def test_mpc_du_meets_the_thesis_step_response(step_results):
    s = step_results[('mpc_du', 'error')]
    assert s['overshoot_pct'] <= 10.0
    assert s['settling_time_s'] <= 8.0
    assert s['swing_after_settling_deg'] < 2.0


def test_mpc_du_settles_faster_than_error_feedback_integral_controllers(step_results):
    du = step_results[('mpc_du', 'error')]['settling_time_s']
    assert du < step_results[('mpc_i', 'error')]['settling_time_s']
    assert du < step_results[('lqi', 'error')]['settling_time_s']


def test_integral_action_removes_mass_mismatch_offset(step_results):
    for key, s in step_results.items():
        assert s['steady_state_error_m'] < 0.005, key


def test_position_feedback_trades_overshoot_for_speed(step_results):
    # Table 3-1: position feedback has (almost) no overshoot but is slower.
    for kind in ('lqi', 'mpc_i'):
        pos = step_results[(kind, 'position')]
        err = step_results[(kind, 'error')]
        assert pos['overshoot_pct'] < 2.0 < err['overshoot_pct']
        assert pos['rise_time_s'] > err['rise_time_s']


def test_mpc_du_rejects_ramp_disturbance_without_windup(params):
    v = VehicleParams.from_params(params)
    res = {}
    for kind in ('mpc_du', 'mpc_i'):
        sc = disturbance_scenario(params, v)
        res[kind] = summarise(run_closed_loop(params, sc, kind, 'error'), sc)
    assert res['mpc_du']['windup_overshoot_m'] <= 0.5 * res['mpc_i']['windup_overshoot_m']
    assert res['mpc_du']['max_deviation_m'] < res['mpc_i']['max_deviation_m']
    assert res['mpc_i']['windup_overshoot_m'] > 0.05


def test_exact_zoh_and_euler_both_run(params):
    # The thesis's Euler discretisation still works at 100 Hz; ZOH is the default.
    v = VehicleParams.from_params(params)
    q = dict(params)
    q['controller.discretisation'] = 'euler'
    q['evaluate.step.duration_s'] = 15.0
    sc = step_scenario(q, v)
    s = summarise(run_closed_loop(q, sc, 'mpc_du', 'error'), sc)
    assert s['overshoot_pct'] < 15.0 and s['settling_time_s'] is not None
