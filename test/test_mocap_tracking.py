"""MocapTracker and the pose helpers of links/mocap_tracking.py (tier 1, no ROS)."""

import math

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.links.mocap_tracking import (BODIES, MocapTracker, body_key, check_relay,
                                                check_source, convert_pose, valid_pose)
from slungload_ros.links.natnet_frames import MocapFrame, RigidBodySample

UNIT = (0.0, 0.0, 0.0, 1.0)


def _frame(*bodies, latency_ticks=0, received=1000.0):
    # 1 MHz server clock: ticks are microseconds.
    return MocapFrame(7, 0.0, bodies=tuple(bodies), clock_frequency_hz=1_000_000,
                      camera_mid_exposure_ticks=5_000_000 if latency_ticks else 0,
                      transmit_ticks=5_000_000 + latency_ticks, received_time=received)


def _body(id_, name, p=(1.0, 2.0, 3.0), valid=True):
    return RigidBodySample(id_, name, p, UNIT, valid)


def test_natnet_frame_picks_bodies_by_name_or_id_and_stamps_the_mocap_time():
    tracker = MocapTracker({'quad': 'quad_asset', 'load': 2})
    frame = _frame(_body(1, 'quad_asset', (0.1, 0.2, 0.3)), _body(2, '', (4.0, 5.0, 6.0)),
                   _body(3, 'stranger'), latency_ticks=7000)
    stamp, poses = tracker.natnet_frame(frame, now=50.0)
    assert stamp == pytest.approx(1000.0 - 0.007)
    assert [(p.body, p.position) for p in poses] == [('quad', (0.1, 0.2, 0.3)),
                                                     ('load', (4.0, 5.0, 6.0))]
    c = tracker.counters()
    assert c.frames == 1 and c.published == {'quad': 1, 'load': 1}
    assert c.missing == {'quad': 0, 'load': 0} and c.invalid == {'quad': 0, 'load': 0}
    assert c.latency_count == 1 and c.latency_sum_s == pytest.approx(0.007)
    assert c.last_pose_time == {'quad': 50.0, 'load': 50.0} and c.last_frame_time == 50.0


def test_natnet_frame_counts_lost_tracking_missing_bodies_and_unknown_latency():
    tracker = MocapTracker({'quad': 'q', 'load': 'l'})
    stamp, poses = tracker.natnet_frame(_frame(_body(1, 'q', valid=False)), now=3.0)
    assert poses == [] and stamp == 1000.0      # no latency known: the receive time
    c = tracker.counters()
    assert c.invalid == {'quad': 1, 'load': 0} and c.missing == {'quad': 0, 'load': 1}
    assert c.published == {'quad': 0, 'load': 0} and c.latency_unknown == 1
    assert c.last_pose_time == dict.fromkeys(BODIES, None) and c.last_frame_time == 3.0


def test_counters_are_a_copy():
    tracker = MocapTracker({'quad': 'q', 'load': 'l'})
    snapshot = tracker.counters()
    tracker.natnet_frame(_frame(_body(1, 'q')), now=1.0)
    assert snapshot.published['quad'] == 0 and tracker.counters().published['quad'] == 1


def test_relay_stamps_orders_and_converts():
    tracker = MocapTracker()
    out = tracker.relay('quad', (1.0, 2.0, -3.0), UNIT, 10.0, 99.0, 'source', 'ned_to_enu',
                        now=1.0)
    assert out.source_stamp and out.position == (2.0, 1.0, 3.0)
    # Older than the previous one on the same body: dropped and counted.
    assert tracker.relay('quad', (0, 0, 0), UNIT, 9.5, 99.0, 'source', 'none', now=2.0) is None
    # Another body has its own order.
    assert tracker.relay('load', (0, 0, 0), UNIT, 9.5, 99.0, 'source', 'none', now=2.0)
    # No source stamp: the receive time, in either mode.
    assert not tracker.relay('quad', (0, 0, 0), UNIT, 0.0, 100.0, 'source', 'none').source_stamp
    assert not tracker.relay('quad', (0, 0, 0), UNIT, 50.0, 101.0, 'receive',
                             'none').source_stamp
    c = tracker.counters()
    assert c.frames == 5 and c.out_of_order == 1
    assert c.published == {'quad': 3, 'load': 1}


def test_relay_drops_degenerate_poses():
    tracker = MocapTracker()
    assert tracker.relay('load', (0, 0, 0), (0, 0, 0, 0), 1.0, 1.0, 'source', 'none') is None
    assert tracker.relay('load', (math.nan, 0, 0), UNIT, 1.0, 1.0, 'source', 'none') is None
    c = tracker.counters()
    assert c.invalid['load'] == 2 and c.published['load'] == 0 and c.frames == 2


def test_frames_stopped_counts_from_the_newer_of_handshake_and_last_frame():
    tracker = MocapTracker({'quad': 'q', 'load': 'l'})
    assert not tracker.frames_stopped(connected_at=10.0, now=10.4, after_s=0.5)
    assert tracker.frames_stopped(connected_at=10.0, now=10.6, after_s=0.5)
    tracker.natnet_frame(_frame(_body(1, 'q')), now=20.0)
    assert not tracker.frames_stopped(connected_at=10.0, now=20.4, after_s=0.5)
    assert tracker.frames_stopped(connected_at=10.0, now=20.6, after_s=0.5)
    assert tracker.counters().reconnects == 2


def test_connection_counters():
    tracker = MocapTracker()
    assert [tracker.connect_failed() for _ in range(3)] == [1, 2, 3]
    tracker.connected()
    c = tracker.counters()
    assert c.connect_failures == 3 and c.connects == 1


def test_convert_pose_frames():
    assert convert_pose([1, 2, 3], UNIT, 'none') == ((1.0, 2.0, 3.0), UNIT)
    p, q = convert_pose((1.0, 2.0, 3.0), UNIT, 'yup_to_enu')
    assert p == (1.0, -3.0, 2.0) and np.allclose(q, UNIT)
    # NED yaw 30 deg (from north, clockwise) is ENU yaw 60 deg (from east, counter-clockwise).
    yaw = math.radians(30.0)
    _, q = convert_pose((0, 0, 0), (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)),
                        'ned_to_enu')
    assert 2.0 * math.atan2(q[2], q[3]) == pytest.approx(math.radians(60.0))
    with pytest.raises(ParameterError, match='frame_conversion'):
        convert_pose((0, 0, 0), UNIT, 'zup')


def test_parameter_checks_and_body_keys():
    assert check_source({'mocap.source': 'relay'}) == 'relay'
    with pytest.raises(ParameterError, match='mocap.source'):
        check_source({'mocap.source': 'vicon'})
    check_relay({'relay.frame_conversion': 'none', 'relay.stamp': 'receive'})
    with pytest.raises(ParameterError, match='relay.stamp'):
        check_relay({'relay.frame_conversion': 'none', 'relay.stamp': 'now'})
    with pytest.raises(ParameterError, match='relay.frame_conversion'):
        check_relay({'relay.frame_conversion': 'enu', 'relay.stamp': 'source'})
    assert body_key(' 12 ') == 12 and body_key('quad') == 'quad'
    assert valid_pose((0, 0, 0), (0.0, 0.0, 0.0, 1.05))
    assert not valid_pose((0, 0, 0), (0.0, 0.0, 0.0, 1.2))
