"""Minimum-jerk set-point shaping: its limits, its continuity, and what it does to the swing."""

import math

import numpy as np
import pytest

from slungload_ros.core import (MinJerkSegment, ParameterError, ReferenceShaper, ShapeError,
                                ShapingParams, SlungLoadError)
from slungload_ros.core.reference_shaping import PEAK_ACCEL, PEAK_SPEED

A = np.array([0.0, 0.0, 1.0])
B = np.array([1.5, 1.0, 1.0])  # the default plan's delivery leg, 1.80 m


def _run(shaper, targets, t0=0.0, t1=10.0, dt=0.001):
    """Set points sampled every dt; targets: list of (time, target), the first at t0."""
    ts = np.arange(t0, t1, dt)
    out = []
    k = 0
    for t in ts:
        while k + 1 < len(targets) and t >= targets[k + 1][0]:
            k += 1
        out.append(shaper.update(t, targets[k][1]))
    return ts, np.array(out)


def test_rest_to_rest_meets_the_binding_limit_exactly():
    for v_max, a_max in ((1.0, 1.2), (0.5, 10.0), (10.0, 0.3)):
        p = ShapingParams(v_max, a_max)
        d = float(np.linalg.norm(B - A))
        T = p.duration(d)
        assert T == pytest.approx(max(PEAK_SPEED * d / v_max, math.sqrt(PEAK_ACCEL * d / a_max)))
        s = ReferenceShaper(p)
        s.reset(A)
        ts, x = _run(s, [(0.0, B)], t1=T + 0.5, dt=0.0005)
        v = np.linalg.norm(np.gradient(x, ts, axis=0), axis=1)
        a = np.linalg.norm(np.gradient(np.gradient(x, ts, axis=0), ts, axis=0), axis=1)
        assert np.max(v) <= v_max * 1.002 and np.max(a[5:-5]) <= a_max * 1.01
        # The limit that sets T is reached; the other is not exceeded.
        assert max(np.max(v) / v_max, np.max(a[5:-5]) / a_max) == pytest.approx(1.0, rel=0.01)
        # The path starts at A, ends at rest at B at T, and goes straight.
        assert np.allclose(x[0], A, atol=1e-9)
        i_end = int(np.searchsorted(ts, T))
        assert np.allclose(x[i_end:], B, atol=1e-9)
        assert not s.moving
        off_line = np.cross(x - A, (B - A) / d)
        assert np.max(np.abs(off_line)) < 1e-9


def test_disabled_is_the_thesis_step():
    s = ReferenceShaper(ShapingParams())
    assert not s.params.enabled
    s.reset(A)
    assert np.array_equal(s.update(0.0, B), B)
    assert not s.moving


def test_a_repeated_target_does_not_restart_the_path():
    s = ReferenceShaper(ShapingParams(1.0, 1.2))
    s.reset(A)
    s.update(0.0, B)
    seg = s.segment
    for t in np.arange(0.01, 1.0, 0.01):
        s.update(t, B.copy())
    assert s.segment is seg


def test_a_target_that_changes_mid_move_bends_the_path_without_a_jump():
    p = ShapingParams(1.0, 1.2)
    s = ReferenceShaper(p)
    s.reset(A)
    C = np.array([-1.0, 1.5, 1.2])
    dt = 0.0005
    ts, x = _run(s, [(0.0, B), (1.0, C)], t1=12.0, dt=dt)
    v = np.diff(x, axis=0) / dt
    acc = np.diff(v, axis=0) / dt
    # Continuous position, velocity and acceleration through the switch, and the bent path
    # keeps both limits (finite differences: 2 % for their own error).
    assert np.max(np.linalg.norm(v, axis=1)) <= 1.02 * p.max_speed_mps
    assert np.max(np.linalg.norm(acc, axis=1)) <= 1.02 * p.max_accel_mps2
    assert np.allclose(x[-1], C, atol=1e-9) and not s.moving
    assert np.linalg.norm(v[-1]) < 1e-9


@pytest.mark.parametrize('v_max, a_max', [(1.0, 1.2), (0.5, 0.0), (0.0, 0.8)])
def test_random_mid_move_targets_keep_the_limits(v_max, a_max):
    # Manual goals arriving in quick succession: each bends the path from a moving start.
    rng = np.random.default_rng(7)
    p = ShapingParams(v_max, a_max)
    s = ReferenceShaper(p)
    s.reset(A)
    targets = [(0.0, B)]
    t = 0.0
    for _ in range(12):
        t += rng.uniform(0.2, 1.5)
        targets.append((t, A + rng.uniform(-2.0, 2.0, 3)))
    dt = 0.0005
    ts, x = _run(s, targets, t1=t + 30.0, dt=dt)
    v = np.linalg.norm(np.diff(x, axis=0) / dt, axis=1)
    acc = np.linalg.norm(np.diff(np.diff(x, axis=0), axis=0) / dt ** 2, axis=1)
    if v_max:
        # A speed limit alone leaves the acceleration free, and a switch that finds the set
        # point speeding up at the limit cannot stop it at once: a few percent over.
        assert np.max(v) <= (1.02 if a_max else 1.05) * v_max
    if a_max:
        assert np.max(acc) <= 1.02 * a_max
    assert np.allclose(x[-1], targets[-1][1], atol=1e-9) and not s.moving


def test_segment_boundary_conditions_with_a_moving_start():
    p0, v0, a0, p1 = A, np.array([0.3, -0.2, 0.1]), np.array([0.5, 0.0, -0.4]), B
    seg = MinJerkSegment(2.0, p0, v0, a0, p1, 3.0)
    p, v, a = seg.sample(2.0)
    assert np.allclose(p, p0) and np.allclose(v, v0) and np.allclose(a, a0)
    h = 1e-5
    for t in (2.3, 3.1, 4.7):
        pm, vm, _ = seg.sample(t - h)
        pp, vp, _ = seg.sample(t + h)
        _, v, a = seg.sample(t)
        assert np.allclose((pp - pm) / (2 * h), v, atol=1e-6)
        assert np.allclose((vp - vm) / (2 * h), a, atol=1e-5)
    p, v, a = seg.sample(5.0 - 1e-12)
    assert np.allclose(p, p1) and np.allclose(v, 0.0, atol=1e-9) and np.allclose(a, 0.0, atol=1e-6)
    p, v, a = seg.sample(99.0)
    assert np.array_equal(p, p1) and not np.any(v) and not np.any(a)


def test_bad_input_is_refused_with_names_and_shapes():
    with pytest.raises(ParameterError, match='controller.shaping.max_speed_mps'):
        ShapingParams.from_params({'controller.shaping.max_speed_mps': -1.0})
    with pytest.raises(ParameterError, match='max_accel_mps2.*fast'):
        ShapingParams.from_params({'controller.shaping.max_accel_mps2': 'fast'})
    with pytest.raises(ParameterError, match='max_accel_mps2'):
        ShapingParams(1.0, math.nan)
    # A missing key takes the schema's default (config/controller.yaml's value).
    from slungload_ros.params import default_of
    assert ShapingParams.from_params({}) == ShapingParams(
        default_of('controller.shaping.max_speed_mps'),
        default_of('controller.shaping.max_accel_mps2'))
    s = ReferenceShaper(ShapingParams(1.0, 1.0))
    with pytest.raises(ShapeError, match=r'\(2,\)'):
        s.update(0.0, [1.0, 2.0])
    with pytest.raises(SlungLoadError, match='finite'):
        s.update(0.0, [1.0, math.nan, 1.0])
    with pytest.raises(ParameterError, match='duration'):
        MinJerkSegment(0.0, A, np.zeros(3), np.zeros(3), B, 0.0)


def _leg(p, shaping, kind):
    from slungload_ros.core import cable_angle, hover_state
    from slungload_ros.sim.offline import Scenario, run_closed_loop
    sc = Scenario('step', hover_state(A, 0.0, 0.0), lambda t: A if t < 1.0 else B, 11.0)
    tr = run_closed_loop(p, sc, kind, 'error', mass_mismatch=0.0, shaping=shaping)
    swing = np.degrees([cable_angle(x[3], x[4]) for x in tr.x])
    dist = np.linalg.norm(tr.x[:, 0:3] - B, axis=1)
    i_arr = int(np.argmax(dist <= 0.1))
    assert dist[i_arr] <= 0.1, 'never arrived'
    return float(swing[:i_arr + 1].max()), float(tr.t[i_arr] - 1.0), tr


@pytest.mark.parametrize('kind', ['mpc_du', 'lqi'])
def test_shaping_halves_the_transport_swing_of_a_step(params, kind):
    """The default plan's leg, offline: the step swings the load near the thesis's 10 deg;
    the default shaping keeps it under 6 deg and costs under 2 s of arrival time."""
    shaping = ShapingParams.from_params(params)
    assert shaping.enabled
    step_swing, step_arrival, _ = _leg(params, None, kind)
    swing, arrival, tr = _leg(params, shaping, kind)
    assert 8.0 < step_swing < 10.5
    assert swing < 6.0 and swing < 0.6 * step_swing
    assert step_arrival < arrival < step_arrival + 2.0
    # The trace records the shaped set point: it never jumps.
    assert np.max(np.linalg.norm(np.diff(tr.ref, axis=0), axis=1)) < 0.02
