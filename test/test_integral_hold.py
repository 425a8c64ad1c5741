"""Integral hold: which axes stop integrating over a set-point move, and what it buys LQI/MPC-I."""

import math

import numpy as np
import pytest

from slungload_ros.core import (IntegralHold, IntegralHoldParams, IntegralState,
                                ParameterError, Reference, ShapeError, ShapingParams)

A = np.array([0.0, 0.0, 1.0])
B = np.array([1.5, 1.0, 1.0])  # the default plan's delivery leg


def _hold(zone=0.05, max_hold=3.0):
    return IntegralHold(IntegralHoldParams(zone, max_hold))


def test_off_by_default_and_with_zone_zero():
    assert not IntegralHoldParams().enabled
    # A missing key takes the schema's default (config/controller.yaml: on, 0.05 m).
    assert IntegralHoldParams.from_params({}).enabled
    h = IntegralHold(IntegralHoldParams(0.0, 3.0))
    for k, x in enumerate(np.linspace(0.0, 1.0, 50)):
        assert not h.update(0.01 * k, [x, 0.0, 1.0], A, moving=True).any()


def test_only_the_axes_that_move_hold_and_only_until_arrival():
    h = _hold()
    assert not h.update(0.0, A, A, moving=False).any()
    # x moves, y and z stay: x holds for the whole move even where the vehicle is close.
    for k in range(1, 50):
        sp = A + [0.01 * k, 0.0, 0.0]
        held = h.update(0.01 * k, sp, sp, moving=True)
        assert held.tolist() == [True, False, False]
    sp = A + [0.5, 0.0, 0.0]
    # At rest but 0.2 m short: still held.
    assert h.update(0.50, sp, A + [0.3, 0.0, 0.0], moving=False).tolist() == [True, False, False]
    assert h.held.tolist() == [True, False, False]
    # Inside the zone: released, and it stays released while the set point rests.
    assert not h.update(0.51, sp, A + [0.46, 0.0, 0.0], moving=False).any()
    assert not h.update(0.52, sp, A + [0.3, 0.0, 0.0], moving=False).any()
    assert h.timeouts == 0
    # A new move holds again; a reset forgets it.
    assert h.update(0.53, sp + [0.0, 0.01, 0.0], A, moving=True).tolist() == [False, True, False]
    h.reset()
    assert not h.held.any()
    assert not h.update(0.54, sp, A, moving=False).any()


def test_a_hold_that_never_arrives_ends_after_max_hold_s():
    h = _hold(zone=0.05, max_hold=0.5)
    h.update(0.0, A, A, moving=False)
    h.update(0.01, B, A, moving=False)  # a step (no shaping): held from here
    for t in np.arange(0.02, 0.505, 0.01):
        assert h.update(t, B, A, moving=False).tolist() == [True, True, False]
    assert not h.update(0.52, B, A, moving=False).any()
    assert h.timeouts == 1
    # The time-out counts from when the set point stopped, not from when it started.
    h.update(1.0, B + [0.1, 0.0, 0.0], A, moving=True)
    for t in np.arange(1.01, 3.0, 0.01):
        assert h.update(t, B + [0.1, 0.0, 0.0], A, moving=True)[0]
    assert h.update(3.4, B + [0.1, 0.0, 0.0], A, moving=False)[0]
    assert not h.update(3.51, B + [0.1, 0.0, 0.0], A, moving=False).any()
    assert h.timeouts == 2


def test_bad_parameters_and_shapes_are_refused():
    with pytest.raises(ParameterError, match='zone_m'):
        IntegralHoldParams(-0.1, 3.0)
    with pytest.raises(ParameterError, match='zone_m'):
        IntegralHoldParams(math.nan, 3.0)
    with pytest.raises(ParameterError, match='max_hold_s'):
        IntegralHoldParams(0.05, 0.0)
    with pytest.raises(ParameterError, match='controller.integral_hold.zone_m'):
        IntegralHoldParams.from_params({'controller.integral_hold.zone_m': 'wide'})
    p = IntegralHoldParams.from_params({'controller.integral_hold.zone_m': 0.1,
                                        'controller.integral_hold.max_hold_s': 2.0})
    assert (p.zone_m, p.max_hold_s) == (0.1, 2.0)
    with pytest.raises(ShapeError, match=r'\(3,\).*\(2,\)'):
        _hold().update(0.0, [1.0, 2.0], A, moving=False)
    with pytest.raises(ShapeError, match=r'position'):
        _hold().update(0.0, A, [[1.0, 2.0, 3.0]], moving=False)


def test_the_integral_does_not_grow_on_held_axes_with_error_feedback():
    K = np.ones((3, 17))
    xi = np.zeros(14)
    xi[0:3] = [0.3, -0.2, 0.9]
    held = np.array([True, False, False])
    s = IntegralState()
    x0 = s.augmented(xi, Reference(A, 0.0, held), 'error', K)
    assert s.v.tolist() == pytest.approx([0.0, -0.2, -0.1])
    assert x0[14:17].tolist() == pytest.approx(s.v.tolist())
    # None integrates every axis (the thesis).
    s.augmented(xi, Reference(A, 0.0), 'error', K)
    assert s.v.tolist() == pytest.approx([0.3, -0.4, -0.2])
    # Position feedback carries the set point in v alone, so it ignores the hold.
    s = IntegralState()
    s.started = True
    s.augmented(xi, Reference(A, 0.0, held), 'position', K)
    assert s.v.tolist() == pytest.approx([0.3, -0.2, -0.1])


def _step(params, kind, hold, mismatch=0.1):
    from slungload_ros.core import VehicleParams
    from slungload_ros.sim.offline import run_closed_loop, step_scenario, summarise
    sc = step_scenario(params, VehicleParams.from_params(params))
    tr = run_closed_loop(params, sc, kind, 'error', mass_mismatch=mismatch,
                         shaping=ShapingParams.from_params(params), integral_hold=hold)
    return summarise(tr, sc), tr


@pytest.mark.parametrize('kind', ['lqi', 'mpc_i'])
def test_the_hold_removes_the_windup_overshoot_of_a_shaped_step(params, kind):
    """Table 3-1's step (10 % heavier quadrotor, thesis initial swing) on the shaped path:
    integrating through the move overshoots by more than 30 %; the default hold keeps it under
    10 %, and the integral still removes the mass-mismatch offset."""
    hold = IntegralHoldParams.from_params(params)
    assert hold.enabled
    off, off_tr = _step(params, kind, None)
    on, tr = _step(params, kind, hold)
    assert off['overshoot_pct'] > 30.0
    assert on['overshoot_pct'] < 10.0
    assert on['steady_state_error_m'] < 0.005 and off['steady_state_error_m'] < 0.005
    # The altitude set point never moved, so its integral carried the mismatch throughout:
    # the sag of the heavier quadrotor is the same with and without the hold.
    assert np.min(tr.x[:, 2]) == pytest.approx(np.min(off_tr.x[:, 2]), abs=0.01)


def test_mpc_du_has_no_integral_to_hold(params):
    off, a = _step(params, 'mpc_du', None)
    on, b = _step(params, 'mpc_du', IntegralHoldParams.from_params(params))
    # The same run to rounding: two identical runs of this closed loop differ by up to ~1e-15
    # once in a while (the BLAS and solver kernels' summation order); a hold acting on MPC-du
    # would move the states by millimetres.
    np.testing.assert_allclose(a.x, b.x, rtol=0.0, atol=1e-9)
