"""StationClock: a stall of the watcher restarts link ages; a silent link still times out."""

import math

import pytest

from slungload_ros.core import ParameterError, StationClock


def test_ages_count_from_the_last_sight_without_stalls():
    clock = StationClock(0.15)
    for k in range(50):
        assert clock.update(10.0 + 0.02 * k) == pytest.approx(0.0 if k == 0 else 0.02)
    assert clock.stalls == 0 and clock.resumed_at == -math.inf
    assert clock.age(11.0, 10.6) == pytest.approx(0.4)
    assert clock.age(11.0, None) == math.inf


def test_a_stall_restarts_ages_at_its_end_and_only_then():
    clock = StationClock(0.15)
    clock.update(10.0)
    assert clock.update(10.1) == pytest.approx(0.1)  # under the limit: not a stall
    assert clock.stalls == 0
    assert clock.update(10.7) == pytest.approx(0.6)
    assert clock.stalls == 1 and clock.resumed_at == 10.7
    # Last seen before the stall: the age counts from the resume, not from the sighting.
    assert clock.age(10.8, 10.05) == pytest.approx(0.1)
    # Seen after the resume: its own time counts.
    assert clock.age(11.0, 10.9) == pytest.approx(0.1)
    # A link that stays silent after the resume times out as usual.
    for k in range(1, 30):
        clock.update(10.7 + 0.02 * k)
    assert clock.stalls == 1
    assert clock.age(10.7 + 0.02 * 29, 10.05) == pytest.approx(0.58)
    # Never received stays never received.
    assert clock.age(10.8, None) == math.inf


@pytest.mark.parametrize('bad', [0.0, -0.1, math.nan, math.inf])
def test_bad_resume_gap_is_refused(bad):
    with pytest.raises(ParameterError, match='resume_gap_s'):
        StationClock(bad)
