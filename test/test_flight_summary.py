"""The summary of `slungload fly` from a made-up probe record (no ROS, no graph): the
transport figures of core/transport_metrics.py on the ground truth, and the timing figures."""

import math

import numpy as np
import pytest

from slungload_ros.core.transport_metrics import MetricsParams
from slungload_ros.tools.fly_cmd import (EXPECTED_STATES, FlightRecord, SUMMARY_KEYS,
                                         delivery_index, mocap_periods, summarise_flight)

WPS = np.array([[0.0, 0.0, 1.0], [1.5, 1.0, 1.0], [0.0, 0.0, 1.0]])
BOUNDS = ((0.4, -0.0873, -0.0873), (8.0, 0.0873, 0.0873))


def _record():
    rec = FlightRecord()
    rec.states = [(0.0, 'Off'), (1.0, 'Idle'), (2.0, 'Hover'), (5.0, 'Auto'), (30.0, 'Idle'),
                  (40.0, 'Off')]
    rec.phases = [(5.0, 'waypoint 1/3'), (6.0, 'waypoint 2/3'), (20.0, 'waypoint 3/3'),
                  (28.0, 'holding')]
    rec.events = [(2.0, 'takeoff'), (30.0, 'land')]
    # The quad flies to waypoint 2 from 6 s to 12 s and is within 5 cm of it from 11.84 s;
    # swing 10 deg in transport, 1.5 deg shortly after arrival, 0.2 deg otherwise; the last
    # 10 ms of the leg 3 cm away from it.
    for k in range(0, 2501):
        t = k * 0.01
        x = min(1.5, 1.5 * max(t - 6.0, 0.0) / 6.0)
        pos = (x, x / 1.5, 1.0) if t < 19.985 else (1.47, 1.0, 1.0)
        swing = math.radians(10.0 if 8.0 < t < 9.0 else (1.5 if 12.5 < t < 13.0 else 0.2))
        rec.truth.append((t, pos, swing))
    # Descent at 0.2 m/s after the land call (30 s), then a drop reaching 0.6 m/s; a faster
    # one before the call does not count.
    rec.vertical_speed = ([(29.0, -1.5)] + [(30.0 + 0.01 * k, -0.2) for k in range(400)]
                          + [(34.0, -0.45), (34.01, -0.6), (34.02, 0.0)])
    rec.command_times = [2.0 + 0.01 * i for i in range(2801)]
    # Ten commands at the pitch bound in Auto, and some before it that do not count.
    rec.commands = [(t, 4.9, 0.0, 0.0873 if 10.0 <= t < 10.1 or t < 4.0 else 0.0)
                    for t in rec.command_times]
    # (frame time, latency): only the frames between the takeoff and land calls count.
    rec.latency_s = [(1.0, 0.05), (2.5, 0.002), (3.0, 0.003), (29.0, 0.004), (31.0, 0.05)]
    rec.fallbacks_total = 3
    # Frames sent every 10 ms from 1 s, one 40 ms late at 10 s, frame 1500 (15 s) without a
    # setpoint (not in the record), and frames before takeoff and after the land call that do
    # not count.
    rec.mocap_frames = [(100 + k, 1.0 + 0.01 * k + (0.04 if k >= 900 else 0.0))
                        for k in range(3500) if k != 1400]
    return rec


def test_summary_definitions_on_a_synthetic_record():
    assert delivery_index(WPS, -1) == 2
    rec = _record()
    s = summarise_flight(rec, WPS, MetricsParams(), None, True, 41.0, BOUNDS)
    assert tuple(s) + ('bag', 'scheduling', 'churn', 'load') == SUMMARY_KEYS
    assert s['states_visited'] == EXPECTED_STATES
    # Waypoint 2 is the farthest from where the transport began.
    assert s['delivery_waypoint'] == 2
    # Mean over the last second of the leg (19 s to 20 s): 1 of 100 samples 3 cm off.
    assert s['delivery_error_m'] == pytest.approx(0.0003)
    assert s['initial_swing_deg'] == pytest.approx(0.2)
    assert s['max_swing_transport_deg'] == pytest.approx(10.0)
    assert s['arrival_s'] == pytest.approx(5.84)
    # The largest over the 2 s after arrival, not the 0.2 deg of its last sample.
    assert s['residual_swing_deg'] == pytest.approx(1.5)
    assert s['altitude_max_deviation_m'] == 0.0 and s['altitude_recovery_s'] == 0.0
    # Each leg's transport time: leg 1 starts at its waypoint, leg 2 arrives 5.84 s after its
    # start (11.84 s), leg 3 (its holding included, until Auto ends) never comes back.
    level = {'altitude_max_deviation_m': 0.0, 'altitude_recovery_s': 0.0}
    assert s['legs'] == [dict({'waypoint': 1, 'length_s': 1.0, 'transport_time_s': 0.0}, **level),
                         dict({'waypoint': 2, 'length_s': 14.0, 'transport_time_s': 5.84},
                              **level),
                         dict({'waypoint': 3, 'length_s': 10.0, 'transport_time_s': None},
                              **level)]
    # 10 of the 2501 commands of Auto (5 s to 30 s) at the pitch bound.
    assert s['input_at_bound_pct'] == {'thrust': 0.0, 'roll': 0.0,
                                       'pitch': round(1000 / 2501, 3),
                                       'any': round(1000 / 2501, 3)}
    assert abs(s['control_period_ms']['p50'] - 10.0) < 1e-6
    assert s['latency_ms'] == {'p50': 3.0, 'p99': 3.98, 'max': 4.0}
    # 2.0 s to 30.0 s: about 2800 periods of 10 ms, less the two around the missing frame
    # (no 20 ms period), and the late one of 50 ms.
    assert s['mocap_period_ms']['p50'] == pytest.approx(10.0)
    assert s['mocap_period_ms']['p99'] == pytest.approx(10.0)
    periods = mocap_periods(rec.mocap_frames, 2.0, 30.0)
    assert len(periods) == 2794 and max(periods) == pytest.approx(0.05)
    assert not any(0.015 < p < 0.045 for p in periods)
    assert s['fallbacks'] == 3 and s['duration_s'] == 41.0
    assert s['touchdown_speed_mps'] == pytest.approx(0.6, abs=1e-6)
    # A chosen delivery waypoint: the return leg (0-based index 2), still 3 cm from its end.
    back = summarise_flight(rec, WPS, MetricsParams(), 2, True, 41.0, BOUNDS)
    assert back['delivery_waypoint'] == 3
    # No land call, no touchdown figure.
    rec.events = [(2.0, 'takeoff')]
    assert summarise_flight(rec, WPS, MetricsParams(), None, True, 41.0)[
        'touchdown_speed_mps'] is None


def test_a_plan_that_does_not_start_at_take_off_delivers_at_the_farthest_from_take_off():
    """Waypoints (1, 0, 1), (1, 3, 1), (-1.5, 0, 1) from a take-off at (0, 0, 1): farthest
    from the first waypoint is the third (3.9 m), from where the transport began the second."""
    wps = np.array([[1.0, 0.0, 1.0], [1.0, 3.0, 1.0], [-1.5, 0.0, 1.0]])
    rec = FlightRecord()
    rec.states = [(0.0, 'Hover'), (1.0, 'Auto'), (40.0, 'Idle')]
    rec.phases = [(1.0, 'waypoint 1/3'), (10.0, 'waypoint 2/3'), (20.0, 'waypoint 3/3'),
                  (30.0, 'holding')]
    for k in range(4000):
        t = k * 0.01
        wp = wps[0] if t < 10.0 else (wps[1] if t < 20.0 else wps[2])
        pos = (0.0, 0.0, 1.0) if t < 1.5 else tuple(wp + [0.0, 0.002, 0.0])
        rec.truth.append((t, pos, 0.001))
    s = summarise_flight(rec, wps, MetricsParams(), None, True, 40.0)
    assert s['delivery_waypoint'] == 2
    assert s['delivery_error_m'] == pytest.approx(0.002)


def test_each_leg_has_its_own_altitude_dip_and_recovery():
    """The flight's recovery runs until the altitude stays in the band for the rest of Auto,
    so the return leg's dip counts in the outbound one's (10.5-11 s reported for ltv_mpc's
    two 3.2 s legs); each leg's figures are its own."""
    rec = _record()
    truth = []
    for t, (x, y, z), swing in rec.truth:
        if 8.0 <= t < 9.0:
            z = 0.94
        elif 22.0 <= t < 22.5:
            z = 0.95
        truth.append((t, (x, y, z), swing))
    rec.truth = truth
    s = summarise_flight(rec, WPS, MetricsParams(), None, True, 41.0, BOUNDS)
    assert s['altitude_max_deviation_m'] == pytest.approx(0.06)
    assert s['altitude_recovery_s'] == pytest.approx(14.5)
    legs = s['legs']
    assert [leg['altitude_max_deviation_m'] for leg in legs] == pytest.approx([0.0, 0.06, 0.05])
    assert [leg['altitude_recovery_s'] for leg in legs] == pytest.approx([0.0, 1.0, 0.5])
