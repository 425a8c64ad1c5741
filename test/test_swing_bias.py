"""The bias of the measured swing angles (core/swing_bias.py) and what it does in the loop."""

import math

import numpy as np
import pytest

from slungload_ros.core.errors import ShapeError
from slungload_ros.core.swing_bias import SwingBias, SwingBiasParams, cable_taut
from slungload_ros.sim.robust import robust_cases
from slungload_ros.tools.evaluate_cmd import evaluate

ONE_DEG = math.radians(1.0)


def _settled(summary):
    t = summary['settling_time_s']
    return t is not None and math.isfinite(t)


def _feed(bias, n, offset, rate=(0.0, 0.0), speed=0.0, taut=True, t0=0.0, dt=0.02):
    for k in range(n):
        bias.observe(t0 + k * dt, offset, speed, rate, taut)


def test_a_constant_reading_of_a_still_taut_cable_becomes_the_bias():
    b = SwingBias(SwingBiasParams(tau_s=2.0))
    _feed(b, 1000, [0.5 * ONE_DEG, -ONE_DEG])            # 20 s, 10 time constants
    assert b.bias == pytest.approx([0.5 * ONE_DEG, -ONE_DEG], abs=1e-6)
    assert b.frames == 1000


def test_it_rises_as_a_first_order_low_pass():
    b = SwingBias(SwingBiasParams(tau_s=2.0))
    _feed(b, 101, [ONE_DEG, 0.0])                        # 100 periods of 20 ms: 2 s = tau
    # The first frame weighs 0.1 s (no period before it), each next one 20 ms.
    assert b.bias[0] == pytest.approx(ONE_DEG * (1 - 0.95 * 0.99 ** 100), rel=1e-9)
    assert b.bias[0] == pytest.approx(ONE_DEG * (1 - 0.95 * math.exp(-1.0)), rel=0.01)


@pytest.mark.parametrize('gate', [
    {'speed': 0.2},                                      # the pivot moves
    {'rate': (math.radians(10.0), 0.0)},                 # the load swings
    {'taut': False},                                     # the load on the floor
    {'offset': [math.radians(20.0), 0.0]},               # no hook sits 20 deg off
])
def test_it_learns_nothing_while_the_load_need_not_hang_vertically(gate):
    b = SwingBias(SwingBiasParams(tau_s=2.0))
    args = {'offset': [ONE_DEG, ONE_DEG], **gate}
    _feed(b, 500, **args)
    assert b.frames == 0 and not b.bias.any()


def test_off_by_default_in_the_thesis_sense_when_tau_is_zero():
    b = SwingBias(SwingBiasParams(tau_s=0.0))
    _feed(b, 500, [ONE_DEG, ONE_DEG])
    assert not b.bias.any()


def test_a_gap_weighs_as_at_most_a_tenth_of_a_second():
    b = SwingBias(SwingBiasParams(tau_s=2.0))
    b.observe(0.0, [ONE_DEG, 0.0], 0.0, [0.0, 0.0], True)
    first = b.bias[0]
    b.observe(100.0, [ONE_DEG, 0.0], 0.0, [0.0, 0.0], True)
    assert first == pytest.approx(0.05 * ONE_DEG)      # the first frame, like one after a gap
    assert b.bias[0] == pytest.approx(first + 0.05 * (ONE_DEG - first))


def test_shapes_are_checked():
    b = SwingBias(SwingBiasParams())
    with pytest.raises(ShapeError, match=r'measured: expected shape \(2,\), got \(3,\)'):
        b.observe(0.0, [0.0, 0.0, 0.0], 0.0, [0.0, 0.0], True)


def test_taut_from_the_measured_distance():
    assert cable_taut([0, 0, 1.5], [0, 0.1, 0.4], 1.12, 0.9)
    assert not cable_taut([0, 0, 0.5], [0.3, 0, 0.0], 1.12, 0.9)


def test_mpc_du_reaches_its_target_with_the_cable_hung_off_the_centre_of_mass(params):
    # The robust set's pivot offset reads as a constant 1 deg swing. Without the bias the
    # controller stops centimetres off (it never enters the 2 % band); with it, it settles.
    pivot = [c for c in robust_cases(params) if c.name == 'pivot_offset'][0]
    off = {**params, 'estimator.swing_bias.tau_s': 0.0}
    without, _, _ = evaluate(off, 'mpc_du', 'error', 'step', mismatch=pivot)
    with_bias, trace, _ = evaluate(params, 'mpc_du', 'error', 'step', mismatch=pivot)
    assert without['steady_state_error_m'] > 0.03 and not _settled(without)
    assert with_bias['steady_state_error_m'] < 0.005 and _settled(with_bias)
    assert with_bias['swing_after_settling_deg'] <= 2.0


def test_the_bias_changes_nothing_without_an_offset(params):
    off = {**params, 'estimator.swing_bias.tau_s': 0.0}
    a, _, _ = evaluate(off, 'mpc_du', 'error', 'step')
    b, _, _ = evaluate(params, 'mpc_du', 'error', 'step')
    for key in ('overshoot_pct', 'settling_time_s', 'swing_after_settling_deg'):
        assert b[key] == pytest.approx(a[key], abs=0.05 * abs(a[key]) + 1e-9)
    assert np.isfinite(b['steady_state_error_m'])
