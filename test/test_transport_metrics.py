"""The one definition of each transport figure (core/transport_metrics.py), on made-up
samples whose figures are known by construction."""

import math

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError, ShapeError
from slungload_ros.core.transport_metrics import (
    MetricsParams, TransportLeg, altitude_figures, arrival_time, bound_share, delivery_leg,
    residual_swing, transport_figures, transport_max_swing, waypoint_phases)
from slungload_ros.params.schema import load_schema

DT = 0.01
M = MetricsParams()
TARGET = (1.5, 1.0, 1.0)


def _leg_samples(arrive_at=6.0, end=12.0):
    """Hover at (0, 0, 1), fly to TARGET, arriving at ``arrive_at``, swing 0.5 deg after."""
    t = np.round(np.arange(0.0, end, DT), 6)
    frac = np.clip(t / arrive_at, 0.0, 1.0)
    pos = np.outer(frac, TARGET) + np.outer(1.0 - frac, (0.0, 0.0, 1.0))
    swing = np.where(t < arrive_at, math.radians(3.0) * np.minimum(1.0, 10.0 * frac),
                     math.radians(0.5))
    return t, pos, swing


def test_the_schema_declares_every_threshold_once_with_unit_and_range():
    defs = load_schema().defs
    assert defs['metrics.residual_window_s'].default == 2.0
    assert defs['metrics.residual_window_s'].unit == 's'
    assert defs['metrics.arrival_tolerance_m'].default == 0.05
    assert defs['metrics.arrival_swing_deg'].default == 1.0
    assert (M.residual_window_s, M.arrival_tolerance_m, M.arrival_swing_deg) == (2.0, 0.05, 1.0)
    with pytest.raises(ParameterError, match='metrics.residual_window_s'):
        MetricsParams.from_params({'metrics.residual_window_s': -1.0})


def test_a_swing_rising_inside_the_window_is_the_residual_not_one_sample_of_it():
    t, pos, swing = _leg_samples()
    arrived = arrival_time(t, pos, swing, TARGET, 0.0, t[-1], M)
    assert arrived == pytest.approx(6.0)
    # The load swings up to 3 deg one second after arrival and is back at 0.5 deg when the
    # window ends: the sample at the end of the window (the old figure) says 0.5.
    bump = (t > arrived + 0.8) & (t < arrived + 1.2)
    swing = swing.copy()
    swing[bump] = math.radians(3.0)
    end = int(np.argmin(np.abs(t - (arrived + M.residual_window_s))))
    assert math.degrees(swing[end]) == pytest.approx(0.5)
    assert residual_swing(t, swing, arrived, M.residual_window_s) == pytest.approx(3.0)
    # A rise after the window is not the residual.
    late = swing.copy()
    late[bump] = math.radians(0.5)
    late[t > arrived + 2.5] = math.radians(4.0)
    assert residual_swing(t, late, arrived, M.residual_window_s) == pytest.approx(0.5)


def test_a_record_that_ends_inside_the_window_has_no_residual():
    t, pos, swing = _leg_samples(end=7.0)
    assert residual_swing(t, swing, 6.0, 2.0) is None
    assert residual_swing(t, swing, None, 2.0) is None


def test_arrival_needs_the_swing_below_its_bound_and_the_quadrotor_to_stay():
    t, pos, swing = _leg_samples()
    # Through the target at 3 s and out again (an overshoot): not an arrival.
    pos = pos.copy()
    pos[(t > 2.9) & (t < 3.1)] = TARGET
    assert arrival_time(t, pos, swing, TARGET, 0.0, t[-1], M) == pytest.approx(6.0)
    # Still swinging 2 deg when it gets there: arrival when the swing falls below 1 deg.
    swing = np.where((t >= 6.0) & (t < 7.5), math.radians(2.0), swing)
    assert arrival_time(t, pos, swing, TARGET, 0.0, t[-1], M) == pytest.approx(7.5)
    # Away at the end of the leg: no arrival.
    pos[-1] = (0.0, 0.0, 1.0)
    assert arrival_time(t, pos, swing, TARGET, 0.0, t[-1], M) is None


def test_max_swing_counts_from_the_first_rise_so_an_initial_swing_is_apart():
    t = np.arange(0.0, 10.0, DT)
    # Starts at 25 deg, decays to 2 deg at 1 s, then the transport swings it to 9 deg.
    swing = np.radians(np.where(t < 1.0, 25.0 - 23.0 * t,
                                2.0 + 7.0 * np.sin(np.pi * np.clip((t - 1.0) / 4.0, 0, 1))))
    assert transport_max_swing(t, swing, 0.0, 10.0) == pytest.approx(9.0, abs=1e-3)
    # Without an initial swing, the whole transport counts.
    assert transport_max_swing(t, np.radians(np.minimum(t, 5.0)), 0.0, 10.0) \
        == pytest.approx(5.0)
    legs = [TransportLeg(0.0, 10.0, (1.0, 0.0, 1.0))]
    pos = np.tile((1.0, 0.0, 1.0), (t.size, 1))
    fig = transport_figures(t, pos, swing, legs, M)
    assert fig.initial_swing_deg == pytest.approx(25.0)
    assert fig.max_swing_deg == pytest.approx(9.0, abs=1e-3)


def test_max_swing_stops_at_arrival_and_not_at_the_first_entry():
    t, pos, swing = _leg_samples()
    swing = swing.copy()
    # 8 deg after a first pass through the tolerance (t = 3 s, an overshoot), before arrival.
    pos = pos.copy()
    pos[(t > 2.9) & (t < 3.1)] = TARGET
    swing[(t > 4.0) & (t < 4.2)] = math.radians(8.0)
    # 7 deg after arrival belongs to the residual, not to the transport.
    swing[(t > 7.0) & (t < 7.1)] = math.radians(7.0)
    fig = transport_figures(t, pos, swing, [TransportLeg(0.0, float(t[-1]), TARGET)], M)
    assert fig.max_swing_deg == pytest.approx(8.0)
    assert fig.residual_swing_deg == pytest.approx(7.0)
    assert fig.arrival_s == pytest.approx(6.0)


def test_the_delivery_leg_is_the_target_farthest_from_where_the_transport_began():
    legs = [TransportLeg(0.0, 5.0, (1.0, 0.0, 1.0)), TransportLeg(5.0, 10.0, (1.0, 3.0, 1.0)),
            TransportLeg(10.0, 15.0, (0.0, 0.0, 1.0))]
    # A plan that does not start at take-off (0, 0, 1): the farthest from the first waypoint
    # would be waypoint 3 (3.2 m), but from the take-off point it is waypoint 2.
    assert delivery_leg(legs, (0.0, 0.0, 1.0)) == 1
    assert delivery_leg(legs, (1.0, 0.0, 1.0)) == 1
    assert delivery_leg(legs, (0.0, 0.0, 1.0), index=-1) == 2
    with pytest.raises(ParameterError, match='has 3 legs'):
        delivery_leg(legs, (0.0, 0.0, 1.0), index=3)
    with pytest.raises(ParameterError, match='no legs'):
        delivery_leg([], (0.0, 0.0, 1.0))


def test_delivery_error_is_the_mean_position_over_the_window_at_the_leg_end():
    t = np.arange(0.0, 10.0, DT)
    pos = np.tile(TARGET, (t.size, 1)).astype(float)
    pos[t >= 9.0, 0] += 0.004
    pos[(t >= 8.0) & (t < 9.0), 0] += 0.5   # before the window: not counted
    fig = transport_figures(t, pos, np.zeros(t.size), [TransportLeg(0.0, 9.995, TARGET)], M)
    assert fig.delivery_error_m == pytest.approx(0.004, abs=1e-4)


def test_altitude_deviation_and_recovery():
    t = np.arange(0.0, 30.0, DT)
    # A dip of 0.3 m at 5 s that is back within 2 cm at 17 s.
    z = 1.0 - 0.3 * np.exp(-np.maximum(t - 5.0, 0.0) / 4.0) * (t >= 5.0)
    fig = altitude_figures(t, z, np.ones(t.size), 0.02)
    assert fig.max_deviation_m == pytest.approx(0.3)
    assert fig.recovery_time_s == pytest.approx(4.0 * math.log(0.3 / 0.02), abs=0.02)
    assert altitude_figures(t, np.ones(t.size), np.ones(t.size), 0.02).recovery_time_s == 0.0
    assert altitude_figures(t[:600], z[:600], np.ones(600), 0.02).recovery_time_s is None


def test_share_of_steps_with_an_input_at_its_bound():
    lo, hi = (0.4, -0.0873, -0.0873), (8.0, 0.0873, 0.0873)
    u = np.tile((4.9, 0.0, 0.0), (100, 1))
    u[:5, 1] = 0.0873
    u[3:9, 2] = -0.0872   # within 0.5 % of the range of the bound
    u[50, 0] = 8.0
    b = bound_share(u, lo, hi, 0.005)
    assert (b.thrust_pct, b.roll_pct, b.pitch_pct) == (1.0, 5.0, 6.0)
    assert (b.any_pct, b.steps) == (10.0, 100)
    assert bound_share(np.zeros((0, 3)), lo, hi, 0.005).any_pct is None


def test_waypoint_phases_make_the_legs_of_fly_and_plot():
    phases = [(1.0, 'hovering'), (5.0, 'waypoint 1/3'), (7.0, 'waypoint 2/3'),
              (15.0, 'waypoint 3/3'), (22.0, 'holding'), (30.0, 'landing')]
    assert waypoint_phases(phases, 5.0, 29.0) == [(1, 5.0, 7.0), (2, 7.0, 15.0),
                                                  (3, 15.0, 29.0)]
    assert waypoint_phases(phases, 8.0, 29.0) == [(3, 15.0, 29.0)]
    # The first waypoint's phase is published just before the Auto state.
    assert waypoint_phases(phases, 5.001, 29.0)[0] == (1, 5.0, 7.0)


def test_mismatched_sample_counts_are_an_error():
    with pytest.raises(ShapeError, match='samples'):
        arrival_time(np.arange(3.0), np.zeros((2, 3)), np.zeros(3), TARGET, 0.0, 1.0, M)
