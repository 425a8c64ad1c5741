"""The estimator node's ROS-free parts (tier 1): filter feed, filter clock thread, monitor,
odometry fields."""

import math
import os
import threading
import time

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError, SlungLoadError
from slungload_ros.core.estimator import LOST, MEASURED, PREDICTING
from slungload_ros.core.factory import build_estimator
from slungload_ros.core.filter_clock import PhaseLockedClock
from slungload_ros.core.filter_feed import FilterFeed, tilt_from_rotation
from slungload_ros.core.ground_contact import GroundContact
from slungload_ros.core.params import ControllerParams, EstimatorParams, load_param_files
from slungload_ros.core.rotation import thesis_rotation
from slungload_ros.io.estimator_monitor import (EstimatorMonitor, FilterCounts, HealthLog,
                                                InputLedger)
from slungload_ros.io.filter_thread import FilterClockThread
from slungload_ros.io.odometry import odometry_fields

MS = 1_000_000
CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')


@pytest.fixture
def feed(vehicle, params):
    kf = build_estimator(vehicle, ControllerParams(kind='lqi', ts=0.01),
                         EstimatorParams.from_params(params))
    contact = GroundContact(0.0, 0.0, vehicle.f_eq)  # 0 m: no ground contact
    return FilterFeed(kf, vehicle.u_eq, contact, pair_tolerance_ns=2 * MS,
                      command_timeout_ns=100 * MS, cable_length_m=vehicle.l)


def test_tilt_inverts_the_thesis_rotation():
    phi, theta = tilt_from_rotation(thesis_rotation(0.1, -0.2, 0.7))
    assert phi == pytest.approx(0.1) and theta == pytest.approx(-0.2)


def test_a_frame_needs_both_bodies_and_initialises_the_filter(feed):
    assert feed.add_pose('quad', 10 * MS, (0.0, 0.0, 1.0)) is None
    pair = feed.add_pose('load', 11 * MS, (0.0, 0.0, -0.1))
    assert pair is not None and pair[0] == 10 * MS
    assert feed.add_mocap(*pair)
    assert feed.kf.initialised
    step = feed.step(20 * MS, 20 * MS)
    assert step.estimate.xi[2] == pytest.approx(1.0, abs=1e-3)
    assert step.orientation is None and np.array_equal(step.rot, np.eye(3))
    # A load where no cable can hold it is refused with the reason.
    with pytest.raises(SlungLoadError):
        feed.add_mocap(30 * MS, (0.0, 0.0, 1.0), (0.0, 0.0, 1.0))


def test_attitude_sample_is_measured_and_kept_for_the_odometry(feed):
    feed.add_mocap(10 * MS, (0.0, 0.0, 1.0), (0.0, 0.0, -0.1))
    rot = thesis_rotation(0.05, -0.03, 0.0)
    assert feed.add_attitude(12 * MS, rot, (0.0, 0.0, 0.0, 1.0))
    step = feed.step(20 * MS, 20 * MS)
    assert step.orientation == (0.0, 0.0, 0.0, 1.0)
    np.testing.assert_allclose(step.rot, rot)
    # The copy does not change with the next sample.
    feed.add_attitude(14 * MS, np.eye(3), (0.0, 0.0, 0.0, 1.0))
    np.testing.assert_allclose(step.rot, rot)


def test_the_applied_input_is_the_newest_command_until_it_times_out(feed, vehicle):
    np.testing.assert_allclose(feed.applied_input(0), vehicle.u_eq)
    feed.set_command(np.array([3.0, 0.01, -0.01]), 50 * MS)
    np.testing.assert_allclose(feed.applied_input(150 * MS), [3.0, 0.01, -0.01])
    np.testing.assert_allclose(feed.applied_input(151 * MS), vehicle.u_eq)
    assert feed.u_ns == 50 * MS


def test_the_clock_thread_steps_at_deadlines_and_leaves_due_frames_to_the_caller():
    steps, idles, errors = [], [], []

    def step():
        steps.append(time.monotonic())
        if len(steps) == 3:
            raise RuntimeError('one bad step')

    clock = PhaseLockedClock(0.01, 0.02, 0.75)
    th = FilterClockThread(clock, step, lambda: idles.append(1), errors.append)
    th.start()
    try:
        time.sleep(0.25)
        # No frame yet: no deadline, so the thread only idles (at least every 0.1 s).
        assert not steps and idles
        # The first frame is due at once: the caller steps, the thread takes the deadlines.
        assert th.frame(123)
        assert th.take_frame() == 123 and th.take_frame() is None
        deadline = time.monotonic() + 2.0
        while len(steps) < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(steps) >= 5
        assert [str(e) for e in errors] == ['one bad step']
    finally:
        th.stop()
    n = len(steps)
    time.sleep(0.05)
    assert len(steps) == n
    assert not any(t.name == 'estimator-clock' and t.is_alive()
                   for t in threading.enumerate())


def test_ledger_counts_rejections_by_reason_and_wants_increasing_stamps():
    led = InputLedger(('attitude', 'command'))
    led.receive('attitude')
    assert led.out_of_order('attitude', 5) is None
    late = led.out_of_order('attitude', 5)
    assert late == 'stamp 0.000000 s is not after 0.000000 s'
    led.reject('attitude', 'out_of_order')
    led.reject('attitude', 'out_of_order')
    led.reject('command', 'names')
    received, rejected = led.counts()
    assert received == {'attitude': 1, 'command': 0}
    assert rejected == {'attitude': {'out_of_order': 2}, 'command': {'names': 1}}
    rejected['command']['names'] = 9  # a copy
    assert led.rejected['command'] == {'names': 1}


def test_health_log_reports_loss_and_return_and_counts_short_gaps():
    h = HealthLog()
    assert h.update(MEASURED, 0.01) is None
    assert h.update(PREDICTING, 0.2) is None and h.predicting_episodes == 1
    assert h.update(MEASURED, 0.01) is None
    assert h.update(MEASURED, 0.01) is None
    assert h.update(LOST, 1.234) == ('error', 'estimate measured -> lost (newest '
                                     'motion-capture correction 1.23 s old)')
    assert h.update(LOST, 2.0) is None
    level, text = h.update(MEASURED, 0.0)
    assert level == 'warning' and text.startswith('estimate lost -> measured')
    assert h.health == MEASURED and h.predicting_episodes == 1


def test_monitor_window_reports_rates_rejections_and_windowed_nis(feed):
    mon = EstimatorMonitor(0.0, mocap_hz=50.0, attitude_hz=500.0, control_hz=100.0)
    for _ in range(10):
        mon.tick('steps')
        mon.ledger.receive('quad_pose')
    mon.ledger.reject('quad_pose', 'frame_id')
    stats = feed.kf.stats
    stats.mocap_updates, stats.nis_mocap_mean = 10, 5.0
    w = mon.window(1.0, FilterCounts.of(feed.kf), unpaired=2)
    assert w.rates['steps'] == pytest.approx(10.0) and w.expected['steps'] == 100.0
    assert (w.received, w.rejected) == (10, 1)
    assert w.nis_mocap == pytest.approx(1.0) and w.nis_attitude == 0.0
    assert not w.initialised and w.health == 'none' and w.gated == 0
    assert w.input_values['unpaired_poses'] == 2
    assert w.input_values['quad_pose_rejected_frame_id'] == 1
    assert w.filter_values['nis_per_value_mocap'] == pytest.approx(1.0)
    assert w.filter_values['disturbance_states'] is False
    assert 'innovation_rms_phi_l' in w.filter_values
    # The next window counts only what came since: 10 more updates at NIS 15 per update
    # move the running mean to 10, which is 3 per value in the window.
    stats.mocap_updates, stats.nis_mocap_mean = 20, 10.0
    stats.rejected_gate = 2
    w = mon.window(2.0, FilterCounts.of(feed.kf), unpaired=0)
    assert (w.received, w.rejected, w.gated) == (0, 0, 2)
    assert w.nis_mocap == pytest.approx(3.0)
    assert mon.window(3.0, FilterCounts.of(feed.kf), 0).gated == 0


def test_odometry_twist_and_its_covariance_are_in_the_body_frame():
    xi = np.zeros(14)
    xi[:3] = (1.0, 2.0, 3.0)
    xi[5:8] = (1.0, 0.0, 0.0)
    var = np.arange(14, dtype=float) + 1.0
    yaw = math.pi / 2  # body x points along world y
    rot = thesis_rotation(0.0, 0.0, yaw)
    f = odometry_fields(xi, var, rot)
    assert f.position == (1.0, 2.0, 3.0)
    np.testing.assert_allclose(f.velocity_body, (0.0, -1.0, 0.0), atol=1e-12)
    assert [f.pose_covariance[i * 7] for i in range(3)] == [1.0, 2.0, 3.0]
    assert sum(f.pose_covariance) == 6.0 and len(f.twist_covariance) == 36
    # World vx, vy variances 6 and 7 swap axes in the body frame.
    assert f.twist_covariance[0] == pytest.approx(7.0)
    assert f.twist_covariance[7] == pytest.approx(6.0)
    assert f.twist_covariance[14] == pytest.approx(8.0)


def test_feed_from_the_node_parameters_builds_the_filter_the_controller_type_needs(vehicle):
    p = load_param_files([os.path.join(CONFIG, f)
                          for f in ('vehicle.yaml', 'estimator.yaml', 'mission.yaml',
                                    'controller.yaml')])
    feed = FilterFeed.from_params({**p, 'controller.type': 'mpc_du'}, vehicle)
    assert feed.kf.with_disturbance
    assert feed.command_timeout_ns == int(p['estimator_node.command_timeout_s'] * 1e9)
    assert not FilterFeed.from_params({**p, 'controller.type': 'lqi'}, vehicle).kf.with_disturbance
    with pytest.raises(ParameterError):
        FilterFeed.from_params({**p, 'controller.type': 'pid'}, vehicle)
