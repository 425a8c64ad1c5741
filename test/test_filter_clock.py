"""The phase-locked filter clock (core/filter_clock.py), in logical time."""

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.filter_clock import PhaseLockedClock


def simulate(clock, frames, t_end, wake_jitter=0.0, seed=0):
    """Event loop like the node's: wake at each frame arrival and at each deadline."""
    rng = np.random.default_rng(seed)
    steps, frame_steps = [], []
    frames = list(frames)
    pending = None
    t = 0.0
    while t < t_end:
        nxt_frame = frames[0] if frames else np.inf
        dl = clock.deadline if clock.deadline is not None else np.inf
        if nxt_frame == np.inf and dl == np.inf:
            break
        if nxt_frame <= dl:
            t = frames.pop(0)
            pending = t
        else:
            t = dl + abs(rng.normal(0.0, wake_jitter))
        if clock.wake(t, pending is not None):
            steps.append(t)
            if pending is not None:
                frame_steps.append(t - pending)
            pending = None
    return np.array(steps), np.array(frame_steps)


@pytest.mark.parametrize('mocap_hz', [50.0, 100.0, 25.0])
def test_frames_step_on_arrival_and_the_period_stays_ts(mocap_hz):
    rng = np.random.default_rng(1)
    n = int(20 * mocap_hz)
    frames = np.arange(n) / mocap_hz + rng.normal(0.0, 3e-4, n) + 1.0
    steps, delays = simulate(PhaseLockedClock(0.01, 1.0 / mocap_hz), frames,
                             frames[-1] + 1e-3, wake_jitter=5e-4)
    assert len(delays) >= n - 1
    assert np.max(delays) == 0.0                     # a frame never waits for a step
    periods = np.diff(steps[10:])
    # The graph's target: the control period within 2 ms of Ts at the 99th percentile.
    assert np.percentile(np.abs(periods - 0.01), 99) < 0.002


def test_a_late_wake_does_not_lose_the_phase():
    # The deadline between two 50 Hz frames fires 4 ms late once: the next frame still
    # steps on arrival (a free-running clock would keep the bad phase).
    clock = PhaseLockedClock(0.01, 0.02)
    assert clock.wake(0.0, True)
    assert clock.wake(0.014, False)                  # late deadline step
    assert clock.wake(0.020, True)                   # frame 6 ms later still steps at once
    assert clock.deadline == pytest.approx(0.030)


def test_lost_frame_steps_after_a_quarter_period():
    clock = PhaseLockedClock(0.01, 0.02)
    assert clock.wake(0.0, True)
    assert clock.wake(0.010, False)
    assert clock.deadline == pytest.approx(0.0225)   # waits for the frame due at 0.020
    assert not clock.wake(0.021, False)
    assert clock.wake(0.0225, False)                 # frame lost: step anyway


def test_fast_mocap_steps_every_ts():
    frames = np.arange(0.0, 5.0, 1.0 / 360.0)
    steps, _ = simulate(PhaseLockedClock(0.01, 1.0 / 360.0), frames, 5.0)
    periods = np.diff(steps[5:])
    assert np.allclose(periods, 0.01, atol=1e-9)


def test_bad_periods_are_rejected():
    with pytest.raises(ParameterError, match='periods'):
        PhaseLockedClock(0.0, 0.02)
    with pytest.raises(ParameterError, match='lock_ratio'):
        PhaseLockedClock(0.01, 0.02, lock_ratio=0.0)
