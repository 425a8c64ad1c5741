"""MocapHealth of links/mocap_health.py: the mocap bridge's diagnostics windows (tier 1)."""

import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.links.mocap_health import ERROR, OK, WARN, MocapHealth, check_thresholds
from slungload_ros.links.mocap_tracking import BridgeCounters
from slungload_ros.links.natnet_stats import NatNetStats

PARAMS = {'rates.mocap_hz': 100.0, 'diagnostics.stale_error_s': 0.5,
          'diagnostics.rate_warn_ratio': 0.9, 'diagnostics.rate_error_ratio': 0.5,
          'diagnostics.drop_warn_ratio': 0.05, 'diagnostics.drop_error_ratio': 0.2}


def _counters(frames, quad, load, now, connects=1, latency_s=0.0):
    c = BridgeCounters(connects=connects, frames=frames)
    c.published = {'quad': quad, 'load': load}
    c.last_pose_time = {'quad': now if quad else None, 'load': now if load else None}
    c.latency_sum_s, c.latency_count = latency_s * frames, frames
    return c


def test_a_healthy_window_is_ok_with_rates_and_latency():
    health = MocapHealth('natnet', lambda: PARAMS)
    assert health.report(10.0, _counters(0, 0, 0, 10.0), NatNetStats(), True) is None
    r = health.report(11.0, _counters(100, 100, 100, 11.0, latency_s=0.007), NatNetStats(),
                      True)
    assert (r.level, r.message, r.rejected) == (OK, 'ok', '')
    assert r.window_s == pytest.approx(1.0)
    assert r.values['quad_rate_hz'] == '100.00' and r.values['load_rate_hz'] == '100.00'
    assert r.values['latency_ms_mean'] == '7.000' and r.values['connected'] == 'true'
    assert r.values['natnet_packets'] == '0' and r.values['natnet_data_source_port'] == 'unknown'


def test_lost_body_slow_rate_and_frame_loss_raise_the_level():
    health = MocapHealth('natnet', lambda: PARAMS)
    health.report(10.0, _counters(0, 0, 0, 10.0), NatNetStats(), True)
    # 80 Hz quad (WARN), load never seen (ERROR: no pose), 10 frames skipped of 90 (WARN).
    r = health.report(11.0, _counters(80, 80, 0, 11.0), NatNetStats(gaps=10), True)
    assert r.level == ERROR
    assert 'quad: 80.0 Hz' in r.message and 'load: no pose for inf s' in r.message
    assert 'drops 11.1 %' in r.message
    assert r.values['frames_lost_window'] == '10' and r.values['drop_ratio_window'] == '0.1111'


def test_rejected_datagrams_warn_but_are_not_frame_loss():
    health = MocapHealth('natnet', lambda: PARAMS)
    health.report(10.0, _counters(0, 0, 0, 10.0), NatNetStats(), True)
    st = NatNetStats(dropped_wrong_port=40, dropped_foreign=2)
    r = health.report(11.0, _counters(100, 100, 100, 11.0), st, True)
    assert r.level == WARN and r.rejected == '2 foreign, 40 wrong port'
    assert r.message == 'rejected datagrams: 2 foreign, 40 wrong port'
    assert r.values['rejected_window'] == '42' and r.values['dropped_total'] == '0'
    assert r.values['drop_ratio_window'] == '0.0000'
    # The next window has no new rejections: back to OK.
    r = health.report(12.0, _counters(200, 200, 200, 12.0), st, True)
    assert r.level == OK and r.rejected == '' and r.values['rejected_total'] == '42'


def test_a_new_connection_only_starts_a_window_and_a_lost_one_is_an_error():
    health = MocapHealth('natnet', lambda: PARAMS)
    health.report(10.0, _counters(0, 0, 0, 10.0), NatNetStats(), True)
    assert health.report(11.0, _counters(100, 100, 100, 11.0, connects=2), NatNetStats(),
                         True) is None
    r = health.report(12.0, _counters(200, 200, 200, 12.0, connects=2), None, False,
                      'timed out')
    assert r.level == ERROR and r.message.startswith('NatNet not connected: timed out')
    assert 'natnet_packets' not in r.values and r.values['connected'] == 'false'


def test_relay_counts_out_of_order_as_drops_and_reads_parameters_each_time():
    params = dict(PARAMS)
    health = MocapHealth('relay', lambda: params)
    health.report(10.0, _counters(0, 0, 0, 10.0), None, False)
    cur = _counters(100, 95, 95, 11.0)
    cur.out_of_order = 5
    r = health.report(11.0, cur, None, False)
    assert r.values['connected'] == 'true' and r.values['dropped_total'] == '5'
    assert r.level == OK                    # 95 Hz against 100, 4.8 % drops: within the limits
    params['rates.mocap_hz'] = 200.0
    cur = _counters(200, 190, 190, 12.0)
    cur.out_of_order = 5
    r = health.report(12.0, cur, None, False)
    assert r.level == ERROR and r.values['expected_rate_hz'] == '200.00'


def test_threshold_order_is_checked():
    check_thresholds(PARAMS)
    with pytest.raises(ParameterError, match='rate_error_ratio'):
        check_thresholds(dict(PARAMS, **{'diagnostics.rate_error_ratio': 0.95}))
    with pytest.raises(ParameterError, match='drop_warn_ratio'):
        check_thresholds(dict(PARAMS, **{'diagnostics.drop_warn_ratio': 0.3}))
