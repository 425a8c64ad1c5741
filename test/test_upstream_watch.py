"""The controller's watchdog on the nodes before it (core/upstream_watch.py), without ROS."""

import math

import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.upstream_watch import UpstreamWatch, WatchLimits

LIM = WatchLimits(estimate_timeout_s=0.3, mission_timeout_s=0.5, on_estimate_loss='autopilot')


def _run(watch, t0, t1, estimate=True, mission=True, lost=False, state='Auto',
         airborne=True, dt=0.01):
    """Drive the watch from t0 to t1 at 100 Hz; returns the verdicts."""
    out = []
    n = int(round((t1 - t0) / dt))
    for k in range(n):
        t = t0 + k * dt
        watch.clock.update(t)
        if estimate:
            watch.estimate(t, lost=lost)
        if mission:
            watch.mission(t)
        out.append(watch.check(t, state, airborne))
    return out


def test_fresh_inputs_are_ok_and_off_is_always_ok():
    w = UpstreamWatch(LIM)
    assert all(v.action == 'ok' for v in _run(w, 0.0, 1.0))
    off = _run(w, 1.0, 3.0, estimate=False, mission=False, state='Off')
    assert all(v.action == 'ok' for v in off)


def test_a_silent_estimate_stops_after_its_timeout_only_in_flight():
    w = UpstreamWatch(LIM)
    _run(w, 0.0, 1.0)
    v = _run(w, 1.0, 1.5, estimate=False)
    first = next(i for i, x in enumerate(v) if x.action == 'stop')
    assert first * 0.01 == pytest.approx(0.3, abs=0.015)
    assert 'no estimate for' in v[first].reason and 'in Auto' in v[first].reason
    # On the ground (idle law) a silent estimator is not a reason to stop.
    assert all(x.action == 'ok' for x in _run(w, 1.5, 2.0, estimate=False, airborne=False))


def test_a_lost_estimate_stops_at_once_and_open_loop_is_the_alternative():
    w = UpstreamWatch(LIM)
    _run(w, 0.0, 1.0)
    v = _run(w, 1.0, 1.02, lost=True)
    assert v[0].action == 'stop' and 'estimate lost' in v[0].reason
    w2 = UpstreamWatch(WatchLimits(0.3, 0.5, 'open_loop'))
    _run(w2, 0.0, 1.0)
    assert _run(w2, 1.0, 1.02, lost=True)[0].action == 'open_loop'
    # A measured estimate again: ok.
    assert _run(w2, 1.02, 1.1)[-1].action == 'ok'


def test_a_silent_mission_stops_in_every_state_but_off():
    for state, airborne in (('Idle', False), ('Hover', True), ('Auto', True)):
        w = UpstreamWatch(LIM)
        _run(w, 0.0, 1.0, state=state, airborne=airborne)
        v = _run(w, 1.0, 1.7, mission=False, state=state, airborne=airborne)
        first = next(i for i, x in enumerate(v) if x.action == 'stop')
        assert first * 0.01 == pytest.approx(0.5, abs=0.015)
        assert 'mission silent' in v[first].reason
    w = UpstreamWatch(LIM)
    v = _run(w, 0.0, 0.1, mission=False)
    assert v[0].action == 'stop' and 'never heard' in v[0].reason


def test_a_station_stall_restarts_the_ages():
    w = UpstreamWatch(LIM)
    _run(w, 0.0, 1.0)
    # 0.6 s without running at all: longer than both timeouts, but the station's, not a link's.
    w.clock.update(1.6)
    assert w.check(1.6, 'Auto', True).action == 'ok'
    assert w.estimate_age(1.6) == 0.0 and w.mission_age(1.6) == 0.0
    assert math.isinf(UpstreamWatch(LIM).estimate_age(0.0))


def test_limits_are_checked():
    with pytest.raises(ParameterError, match='on_estimate_loss'):
        WatchLimits(0.3, 0.5, 'hope')
    with pytest.raises(ParameterError, match='mission_timeout_s'):
        WatchLimits.from_params({'freshness.estimate_timeout_s': 0.3,
                                 'freshness.mission_timeout_s': 0.0,
                                 'landing.on_estimate_loss': 'autopilot'})
    with pytest.raises(ParameterError, match='missing'):
        WatchLimits.from_params({'freshness.estimate_timeout_s': 0.3})
