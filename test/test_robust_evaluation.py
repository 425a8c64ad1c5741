"""The offline loop starts without a spike, and `evaluate --robust` runs the documented
mismatches (sim/offline.py, sim/robust.py, tools/evaluate_cmd.py)."""

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.params import VehicleParams
from slungload_ros.core.registry import controller_kinds
from slungload_ros.sim.offline import disturbance_scenario, run_closed_loop, step_scenario
from slungload_ros.sim.robust import Mismatch, robust_cases, worst_of
from slungload_ros.tools.evaluate_cmd import evaluate, evaluate_robust

#: Short runs: the start-up is what is looked at.
SHORT = {'evaluate.step.duration_s': 0.5, 'evaluate.disturbance.ramp_start_s': 0.2,
         'evaluate.disturbance.ramp_end_s': 0.3, 'evaluate.disturbance.off_s': 0.4,
         'evaluate.disturbance.duration_s': 0.5}


@pytest.mark.parametrize('scenario', ['step', 'disturbance'])
@pytest.mark.parametrize('feedback', ['error', 'position'])
@pytest.mark.parametrize('kind', controller_kinds())
def test_no_command_above_hover_plus_2_n_in_the_first_tenth_of_a_second(
        params, kind, feedback, scenario):
    p = {**params, **SHORT}
    if kind == 'mpc_du' and feedback == 'position':
        pytest.skip('MPC-du has error feedback only')
    _, trace, _ = evaluate(p, kind, feedback, scenario)
    early = trace.t < 0.1
    hover = VehicleParams.from_params(p).f_eq
    assert early.sum() == 10
    # The filter starts from the first measurements: the first estimate is where the plant
    # is, not at the origin 1 m below it (which commanded the full 8 N).
    assert np.max(np.abs(trace.xi_hat[0, 0:3] - trace.x[0, 0:3])) < 0.01
    assert np.max(trace.u[early, 0]) < hover + 2.0


def test_no_start_up_spike_with_mocap_latency_either(params):
    p = {**params, **SHORT}
    latency = [c for c in robust_cases(p) if c.mocap_latency_s > 0.0][0]
    _, trace, _ = evaluate(p, 'mpc_du', 'error', 'step', mismatch=latency)
    hover = VehicleParams.from_params(p).f_eq
    assert np.max(trace.u[trace.t < 0.1, 0]) < hover + 2.0


def test_the_documented_set_of_mismatches(params):
    cases = {c.name: c for c in robust_cases(params)}
    assert set(cases) == {'attitude_bw_x0.8', 'attitude_bw_x1.2', 'mocap_latency',
                          'cable_x0.8', 'cable_x1.2', 'load_mass_x2', 'pivot_offset'}
    assert cases['attitude_bw_x0.8'].command_delay_s == pytest.approx(0.02)
    assert cases['attitude_bw_x1.2'].command_delay_s == pytest.approx(0.02)
    assert cases['mocap_latency'].mocap_latency_s == pytest.approx(0.02)
    assert cases['mocap_latency'].mocap_noise_m == pytest.approx(0.001)
    assert cases['load_mass_x2'].load_mass_factor == 2.0
    assert any(cases['pivot_offset'].pivot_offset_m)
    with pytest.raises(ParameterError, match='evaluate.robust.load_mass_factor'):
        robust_cases({'evaluate.robust.load_mass_factor': -1.0})


def test_a_faster_attitude_loop_keeps_its_gain_and_scales_its_poles(params):
    v = VehicleParams.from_params(params)
    fast = Mismatch('x', attitude_bandwidth=1.2, cable_length_factor=0.8,
                    load_mass_factor=2.0).plant_vehicle(v)
    for a, b in ((v.roll, fast.roll), (v.pitch, fast.pitch)):
        assert b.dc_gain == pytest.approx(a.dc_gain)
        assert np.sort_complex(np.linalg.eigvals(b.A)) == pytest.approx(
            1.2 * np.sort_complex(np.linalg.eigvals(a.A)))
    assert fast.l == pytest.approx(0.8 * v.l) and fast.m_l == pytest.approx(2.0 * v.m_l)
    assert fast.m_q == v.m_q


def test_a_late_command_reaches_the_plant_late(params):
    p = {**params, 'evaluate.step.duration_s': 1.0, 'evaluate.mocap_noise_m': 0.0,
         'evaluate.attitude_noise_rad': 0.0, 'evaluate.step.theta_l0_rad': 0.0,
         'evaluate.step.phi_l0_rad': 0.0}
    v = VehicleParams.from_params(p)
    sc = step_scenario(p, v)
    now = run_closed_loop(p, sc, 'lqi', 'error')
    late = run_closed_loop(p, sc, 'lqi', 'error', mismatch=Mismatch('d', command_delay_s=0.05))
    # The first step's command moves the attitude of the plant 50 ms later.
    moved = lambda tr: tr.t[np.argmax(np.abs(tr.attitude[:, 1]) > 1e-4)]  # noqa: E731
    assert moved(late) - moved(now) == pytest.approx(0.05, abs=0.011)


def test_worst_is_each_key_s_worst_and_null_when_a_case_never_got_there():
    a = {'overshoot_pct': 7.0, 'settling_time_s': 6.0, 'solve_time_ms': {'p99': 1.0},
         'rise_time_s': None}
    b = {'overshoot_pct': 14.0, 'settling_time_s': None, 'solve_time_ms': {'p99': 0.5},
         'rise_time_s': None}
    assert worst_of([a, b]) == {'overshoot_pct': 14.0, 'settling_time_s': None,
                                'solve_time_ms': {'p99': 1.0}, 'rise_time_s': None}


def test_evaluate_robust_reports_nominal_worst_and_every_case(params):
    p = {**params, 'evaluate.step.duration_s': 2.0}
    out = evaluate_robust(p, 'lqi', 'error', 'step')
    assert set(out) == {'nominal', 'worst', 'cases'}
    nominal, _, _ = evaluate(p, 'lqi', 'error', 'step')
    assert set(out['nominal']) == set(nominal) == set(out['worst'])
    assert [c['name'] for c in out['cases']] == [c.name for c in robust_cases(p)]
    for key in ('overshoot_pct', 'max_swing_deg', 'steady_state_error_m'):
        values = [out['nominal'][key]] + [c[key] for c in out['cases']]
        assert out['worst'][key] == max(values)
    assert out['nominal']['overshoot_pct'] == nominal['overshoot_pct']
    # The mismatches change the run.
    assert len({c['steady_state_error_m'] for c in out['cases']}) == len(out['cases'])


def test_disturbance_scenario_that_ends_before_the_ramp_is_off_is_refused(params):
    v = VehicleParams.from_params(params)
    with pytest.raises(ParameterError, match='duration_s'):
        disturbance_scenario({**params, 'evaluate.disturbance.duration_s': 10.0}, v)


def test_table_robust_adds_the_worst_case_to_each_row(capsys):
    from slungload_ros.tools.cli import main
    short = ['--set', 'evaluate.step.duration_s=1.0']
    assert main(['table', '--robust', '--json'] + short) == 0
    import json
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 5
    for r in rows:
        w = r['robust_worst']
        assert set(w) == {'overshoot_pct', 'settling_time_s', 'swing_after_settling_deg',
                          'residual_swing_deg', 'max_swing_deg'}
        assert w['overshoot_pct'] >= r['overshoot_pct']
    assert main(['table', '--robust', '--markdown'] + short) == 0
    head = capsys.readouterr().out.splitlines()[0]
    assert 'worst overshoot %' in head and 'worst swing after settling deg' in head
