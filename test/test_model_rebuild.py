"""Rebuilding for an identified load (tier 1): the worker thread, the filter's adoption, and
the supervisor's swap outside tracking."""

import threading
import time

import numpy as np
import pytest

from slungload_ros.core.errors import ShapeError
from slungload_ros.core.factory import build_controller, build_estimator, build_model
from slungload_ros.core.params import ControllerParams, EstimatorParams, VehicleParams
from slungload_ros.io.model_rebuild import ModelRebuilder

from slungload_ros.params.schema import resolve

from test_flight_supervisor import Flight

EST = EstimatorParams.from_params(resolve('estimator'))


def test_the_worker_builds_the_newest_submission_and_outlives_a_failure():
    gate, started = threading.Event(), threading.Event()
    built, errors = [], []

    def build(key):
        started.set()
        gate.wait(5.0)
        if key == 'bad':
            raise ValueError('no model for that')
        return key.upper()
    r = ModelRebuilder(build, lambda k, b: built.append(b), lambda k, e: errors.append(str(e)))
    try:
        r.submit('first')
        assert started.wait(5.0)  # 'first' is being built; the next two queue, the last wins
        r.submit('second')
        r.submit('third')
        gate.set()
        end = time.monotonic() + 10.0
        while len(built) < 2 and time.monotonic() < end:
            time.sleep(0.01)
        assert built == ['FIRST', 'THIRD'] and r.built == 2
        r.submit('bad')
        r.submit('bad')
        while not errors and time.monotonic() < end + 2.0:
            time.sleep(0.01)
        r.submit('fourth')
        while len(built) < 3 and time.monotonic() < end + 4.0:
            time.sleep(0.01)
        assert errors == ['no model for that'] and built[-1] == 'FOURTH'
    finally:
        r.stop()


def test_a_filter_adopts_another_model_and_keeps_the_predicted_force():
    v = VehicleParams.from_params(resolve('estimator'))
    heavy = v.with_load(0.15, 0.8)
    cp = ControllerParams(kind='mpc_du')
    kf = build_estimator(v, cp, EST)
    kf.reset(np.r_[0.0, 0.0, 1.0, np.zeros(11)])
    kf.x[14] = -1.0  # the disturbance carried what the old hover thrust lacked
    x, P = kf.x.copy(), kf.P.copy()
    new = build_estimator(heavy, cp, EST)
    kf.adopt(new)
    assert kf.model is new.model and np.array_equal(kf.A, new.A)
    assert np.array_equal(kf.x[:14], x[:14]) and np.array_equal(kf.P, P)
    assert kf.x[14] == pytest.approx(-1.0 + (heavy.f_eq - v.f_eq))
    with pytest.raises(ShapeError):
        kf.adopt(build_estimator(v, ControllerParams(kind='lqi'), EST))


def test_with_load_refuses_a_load_the_thrust_cannot_carry():
    v = VehicleParams()
    with pytest.raises(Exception, match='hover thrust'):
        v.with_load(0.5, 1.0)
    with pytest.raises(Exception, match='load mass'):
        v.with_load(float('nan'), 1.0)


def test_the_supervisor_swaps_in_hover_keeping_the_thrust_and_never_while_tracking():
    f = Flight()
    f.mission('Hover', 'hovering', ref=(0.0, 0.0, 1.0))
    f.step(50)
    sup = f.sup
    before = sup.u_last[0]
    heavy = sup.prior.with_load(0.15, 0.8)
    tracker = build_controller(heavy, sup.cp, build_model(heavy, sup.cp))
    sup.offer_model(heavy, tracker)
    f.step(1)
    assert sup.vehicle is heavy and sup.tracker is tracker and sup.hover.v is heavy
    assert abs(sup.u_last[0] - before) < 0.05  # the integral gave up the new hover thrust
    # While tracking an offer waits for the next law outside tracking.
    f.mission('Auto', 'waypoint 1/1', ref=(0.5, 0.0, 1.0))
    f.step(20)
    light = sup.prior.with_load(0.02, 1.3)
    sup.offer_model(light, build_controller(light, sup.cp, build_model(light, sup.cp)))
    f.step(5)
    assert sup.vehicle is heavy
    f.mission('Hover', 'hovering', ref=(0.5, 0.0, 1.0))
    f.step(2)
    assert sup.vehicle is light
