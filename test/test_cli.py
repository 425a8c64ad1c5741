"""The `slungload` command as a user runs it (subprocess, JSON output, exit codes)."""

import json
import os
import subprocess
import sys

import pytest

from conftest import ROOT


def run(*args, check=True):
    env = dict(os.environ)
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    p = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', *args], cwd=ROOT,
                       env=env, capture_output=True, text=True, timeout=300)
    if check:
        assert p.returncode == 0, p.stderr
    return p


def test_model_json_eigenvalues():
    out = json.loads(run('model', '--json').stdout)
    assert out['n_states'] == 14 and out['n_inputs'] == 3 and out['n_outputs'] == 7
    eig = [complex(re, im) for re, im in out['eigenvalues']]
    assert sum(abs(z) < 1e-6 for z in eig) == 6
    assert sum(abs(abs(z.imag) - 3.1024) / 3.1024 < 2e-3 for z in eig) == 4


def test_evaluate_json_fields_and_speed(tmp_path):
    out = json.loads(run('evaluate', '--controller', 'mpc_du', '--scenario', 'step',
                         '--set', 'evaluate.step.duration_s=10', '--plot', str(tmp_path),
                         '--json').stdout)
    for key in ('rise_time_s', 'settling_time_s', 'overshoot_pct', 'steady_state_error_m',
                'max_swing_deg', 'swing_after_settling_deg', 'solve_time_ms', 'fallbacks',
                'sim_time_s', 'wall_time_s'):
        assert key in out
    assert set(out['solve_time_ms']) == {'p50', 'p99', 'max'}
    assert out['sim_time_s'] == pytest.approx(10.0)
    for name in ('position.png', 'swing.png', 'attitude.png', 'thrust.png'):
        assert (tmp_path / name).stat().st_size > 10000


def test_evaluate_shaping_lowers_the_swing_of_the_step():
    still = ('--set', 'evaluate.step.theta_l0_rad=0', '--set', 'evaluate.step.phi_l0_rad=0',
             '--set', 'evaluate.step.duration_s=12', '--json')
    step = json.loads(run('evaluate', *still).stdout)
    shaped = json.loads(run('evaluate', '--shaping', *still).stdout)
    assert step['max_swing_deg'] > 6.0       # a step swings the load (6.8 deg with MPC-du)
    assert shaped['max_swing_deg'] < 0.6 * step['max_swing_deg']
    assert shaped['rise_time_s'] > step['rise_time_s']
    off = run('evaluate', '--shaping', '--set', 'controller.shaping.max_speed_mps=0', '--set',
              'controller.shaping.max_accel_mps2=0', '--json', check=False)
    assert off.returncode == 2 and 'shaping off' in off.stderr and 'Traceback' not in off.stderr


def test_bad_parameter_is_a_clear_error():
    p = run('evaluate', '--set', 'vehicle.mass_quad_kg=-1', '--json', check=False)
    assert p.returncode == 2
    assert 'vehicle.mass_quad_kg' in p.stderr and 'Traceback' not in p.stderr


@pytest.mark.parametrize('value', ['0', '-1', 'nan'])
def test_fly_refuses_a_touchdown_limit_that_is_not_positive(value):
    # Refused before anything starts: no graph, no log directory.
    p = run('fly', '--sim', '--max-touchdown-speed', value, check=False)
    assert p.returncode == 2
    assert '--max-touchdown-speed must be > 0 m/s' in p.stderr and 'Traceback' not in p.stderr


def test_missing_config_file_is_a_clear_error(tmp_path):
    p = run('model', '--config', str(tmp_path / 'nope.yaml'), check=False)
    assert p.returncode == 2 and 'no such file' in p.stderr


def test_thrust_map_refit_json():
    out = json.loads(run('thrust-map', '--json').stdout)
    assert out['rows'] == 58 and len(out['coefficients']) == 3
    assert out['coefficients'][0] < 0 < out['coefficients'][1]


def test_bench_solver_prints_figures():
    out = json.loads(run('bench', 'solver', '--horizons', '10', '--seconds', '2',
                         '--solvers', 'proxsuite', '--json').stdout)
    assert set(out['proxsuite']['10']) == {'p50_ms', 'p99_ms', 'max_ms'}
    assert out['problem_sizes']['10']['qps'] == 200
