"""The transport scenario of `slungload evaluate --scenario transport` (sim/transport.py)."""

import json
import subprocess
import sys

import pytest

from slungload_ros.core.params import VehicleParams
from slungload_ros.core.reference_shaping import ShapingParams
from slungload_ros.sim.transport import run_transport, transport_scenario

KEYS = ('transport_time_s', 'max_swing_deg', 'max_tilt_deg', 'residual_swing_deg',
        'bound_violations', 'fallbacks', 'planner_time_ms', 'solve_time_ms',
        'min_time_bound_s')


@pytest.fixture(scope='module')
def short(params):
    p = dict(params)
    p['evaluate.transport.duration_s'] = 6.0
    p['evaluate.transport.t_move_s'] = 0.5
    # Without the pivot offset: the filter learns the swing-measurement bias it causes only
    # while the load hangs still (core/swing_bias.py, a 4 s time constant), longer than
    # this short hover; these tests are about the scenario's machinery.
    p['evaluate.transport.pivot_offset_m'] = [0.0, 0.0, 0.0]
    return p


def test_the_leg_runs_along_the_direction_for_the_distance(short):
    sc = transport_scenario(short, 0.6)
    assert sc.x0[3:].any() == False  # noqa: E712 - rest, no initial swing
    d = sc.info['target'] - sc.info['start']
    assert abs(float((d @ d) ** 0.5) - 0.6) < 1e-12
    assert abs(d[0] - d[1]) < 1e-12 and d[2] == 0.0


def test_ltv_mpc_reports_the_transport_figures(short):
    run = run_transport(short, 'ltv_mpc', distance=0.6)
    s = run.summary
    for key in KEYS:
        assert key in s, key
    assert s['controller'] == 'ltv_mpc' and s['plan_optimal'] is True
    assert s['planner_time_ms'] > 0.0 and s['prepare_ms'] > 0.0
    assert set(s['solve_time_ms']) == {'p50', 'p99', 'max'}
    assert s['fallbacks'] == 0 and s['bound_violations'] == 0
    assert s['transport_time_s'] is not None
    # It cannot arrive before the planner's own limit allows (less the arrival tolerance).
    assert s['transport_time_s'] > 0.5 * s['min_time_bound_s']
    assert s['max_swing_deg'] <= s['swing_limit_deg'] + 1.0
    json.dumps(s, allow_nan=False)
    _no_start_up_spike(short, run.trace)


def _no_start_up_spike(p, trace):
    # As in the other scenarios (test_robust_evaluation.py): the filter starts from the first
    # measurements, so the first commands stay near hover.
    hover = VehicleParams.from_params(p).f_eq
    early = trace.t < 0.1
    assert early.sum() == 10 and trace.u[early, 0].max() < hover + 2.0


def test_mpc_du_with_shaping_is_the_comparison(short):
    run = run_transport(short, 'mpc_du', distance=0.6, shaping=ShapingParams(1.0, 1.2))
    _no_start_up_spike(short, run.trace)
    s = run.summary
    for key in KEYS:
        assert key in s, key
    assert s['planner_time_ms'] is None and s['angle_bound_deg'] == pytest.approx(5.0)
    assert s['min_time_bound_s'] is not None


def test_the_cli_prints_the_figures(tmp_path):
    out = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'evaluate',
                          '--scenario', 'transport', '--controller', 'mpc_du', '--distance',
                          '0.4', '--set', 'evaluate.transport.duration_s=3.0', '--json'],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert s['distance_m'] == 0.4 and all(k in s for k in KEYS)
    bad = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'evaluate',
                          '--distance', '0.4'], capture_output=True, text=True, timeout=300)
    assert bad.returncode != 0 and '--distance: only with --scenario transport' in bad.stderr
