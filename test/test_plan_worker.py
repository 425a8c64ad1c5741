"""Tier 1: the plan worker process (io/plan_worker.py), no ROS."""

import dataclasses
import os
import signal
import time

import numpy as np
import pytest

from slungload_ros.core.factory import build_controller, build_model
from slungload_ros.core.ltv_mpc import PlanTables, prepare_plan
from slungload_ros.core.params import ControllerParams
from slungload_ros.core.trajectory_planner import TrajectoryPlanner
from slungload_ros.io.plan_worker import SHM_DIR, PlanWorker

START = np.array([0.0, 0.0, 1.0])
GOAL = np.array([1.2, 0.4, 1.0])


@pytest.fixture(scope='module')
def ltv(params, vehicle):
    cp = ControllerParams.from_params(params, kind='ltv_mpc')
    return build_controller(vehicle, cp, build_model(vehicle, cp))


@pytest.fixture(scope='module')
def worker(ltv):
    w = PlanWorker(ltv.vehicle, ltv.params, timeout_s=30.0)
    assert w.wait_ready(120.0), w.death_reason
    yield w
    w.stop()


def _wait(w, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        r = w.poll()
        if r is not None:
            return r
        time.sleep(0.005)
    raise AssertionError('no reply')


def _request(w, ltv, start, goal):
    return w.request(start, goal, ltv.vehicle, ltv.params, ltv.model.A, ltv.model.B)


def _files(w):
    return [n for n in os.listdir(SHM_DIR) if n.startswith(w._prefix)]


def test_a_plan_through_the_worker_equals_one_made_in_process(worker, ltv):
    seq = _request(worker, ltv, START, GOAL)
    assert isinstance(seq, int)
    r = _wait(worker)
    assert r.ok and r.seq == seq, r.reason
    pp = ltv.params.planner
    planner = TrajectoryPlanner(ltv.vehicle, pp.intervals)
    local = planner.plan(START, GOAL, pp)
    tables = prepare_plan(local, ltv.vehicle, ltv.params, ltv.model.A, ltv.model.B)
    got = r.tables
    assert got.plan.optimal == local.optimal and got.plan.status == local.status
    assert got.plan.duration_s == pytest.approx(local.duration_s, abs=1e-9)
    for name in ('t', 'x', 'u'):
        np.testing.assert_allclose(getattr(got.plan, name), getattr(local, name), atol=1e-9,
                                   rtol=0.0, err_msg=name)
    for f in dataclasses.fields(PlanTables):
        if f.name in ('plan', 'prepare_ms'):
            continue
        np.testing.assert_allclose(getattr(got, f.name), getattr(tables, f.name), atol=1e-9,
                                   rtol=0.0, err_msg=f.name)
    # Mapped read-only, and the name is gone once taken: nothing is left in /dev/shm.
    assert not got.H.flags.writeable
    assert _files(worker) == []
    # Taking the plan is a map and views, not an unpickling of 25 MB.
    assert got.H.nbytes > 5e6
    assert r.take_cpu_ms < 5.0, r.take_cpu_ms


def test_the_controller_flies_the_tables_it_took(worker, ltv):
    r = (_request(worker, ltv, START, GOAL), _wait(worker))[1]
    assert r.ok, r.reason
    ltv.set_plan(r.tables, 10.0)
    from slungload_ros.core.commands import Reference
    from slungload_ros.core.estimator import StateEstimate
    k = 50
    xi = r.tables.plan.x[k]
    est = StateEstimate(10.0 + k * ltv.params.ts, xi.copy(), r.tables.plan.u[k - 1].copy(),
                        np.zeros(3), np.ones(17))
    ltv.reset(r.tables.plan.u[k - 1])
    cmd = ltv.compute(est, Reference(GOAL, 0.0))
    # On the plan, the command is the planned input (test_ltv_mpc holds it in process).
    np.testing.assert_allclose(cmd.u, r.tables.plan.u[k], atol=5e-3)
    ltv.set_plan(None, 0.0)


def test_a_superseded_request_is_dropped(worker, ltv):
    first = _request(worker, ltv, START, GOAL)
    second = _request(worker, ltv, START, np.array([0.0, 1.0, 1.0]))
    assert second == first + 1
    r = _wait(worker)
    assert r.ok and r.seq == second, r.reason
    np.testing.assert_allclose(r.tables.plan.x[-1, 0:3], [0.0, 1.0, 1.0], atol=1e-9)
    # The first one's reply, if the worker had begun it, is read and dropped unmapped.
    time.sleep(0.5)
    assert worker.poll() is None
    assert _files(worker) == []


def test_a_killed_worker_gives_the_fallback_with_the_reason_and_starts_again(ltv):
    w = PlanWorker(ltv.vehicle, ltv.params, timeout_s=30.0)
    try:
        assert w.wait_ready(120.0), w.death_reason
        seq = _request(w, ltv, START, GOAL)
        os.kill(w.pid, signal.SIGKILL)
        r = _wait(w, 10.0)
        assert r.seq == seq and not r.ok
        assert 'died' in r.reason and 'exit code -9' in r.reason, r.reason
        assert w.state == 'dead'
        again = _request(w, ltv, START, GOAL)
        assert not again.ok and 'started again' in again.reason
        assert w.state == 'starting' and w.starts == 2
        assert w.wait_ready(120.0)
    finally:
        w.stop()
    assert w.state == 'stopped'


def test_a_request_before_ready_fails_at_once_and_a_slow_one_times_out(ltv):
    w = PlanWorker(ltv.vehicle, ltv.params, timeout_s=0.05)
    try:
        r = _request(w, ltv, START, GOAL)
        assert not r.ok and r.reason == 'plan worker starting'
        assert w.wait_ready(120.0)
        seq = _request(w, ltv, START, GOAL)
        r = _wait(w, 10.0)
        assert r.seq == seq and not r.ok and 'timed out after 0.05 s' in r.reason
        # Its late reply is dropped (and its file removed).
        time.sleep(2.0)
        assert w.poll() is None and _files(w) == []
    finally:
        w.stop()


def test_bad_settings_give_a_clear_error(params, vehicle):
    from slungload_ros.core.errors import ParameterError
    cp = ControllerParams.from_params(params, kind='mpc_du')
    with pytest.raises(ParameterError, match='ltv_mpc'):
        PlanWorker(vehicle, cp, 1.0, start=False)
    cp = ControllerParams.from_params(params, kind='ltv_mpc')
    with pytest.raises(ParameterError, match='timeout'):
        PlanWorker(vehicle, cp, 0.0, start=False)


def test_a_new_vehicle_is_built_ahead_and_does_not_drop_a_request(worker, ltv):
    heavier = dataclasses.replace(ltv.vehicle, m_l=ltv.vehicle.m_l * 1.2)
    seq = _request(worker, ltv, START, GOAL)
    worker.prepare(heavier, ltv.params)
    r = _wait(worker)
    assert r.ok and r.seq == seq, r.reason
    # Built in the background: the next leg on the new vehicle is planned in the usual time.
    time.sleep(4.0)
    seq = worker.request(START, GOAL, heavier, ltv.params, ltv.model.A, ltv.model.B)
    r = _wait(worker)
    assert r.ok and r.seq == seq, r.reason
    assert worker.notes == []
    pp = ltv.params.planner
    local = TrajectoryPlanner(heavier, pp.intervals).plan(START, GOAL, pp)
    np.testing.assert_allclose(r.tables.plan.x, local.x, atol=1e-9, rtol=0.0)
