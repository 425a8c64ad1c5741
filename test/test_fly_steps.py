"""`slungload fly`'s service steps without a graph (tier 1): a lost answer is judged by the
mission's latched state, a refusal is never retried into success."""

import time

import pytest

from slungload_ros.tools import fly_cmd
from slungload_ros.tools.flight_summary import unmeasured_figure


class FakeGraph:
    def check(self):
        pass


class FakeProgress:
    def __init__(self):
        self.lines = []

    def phase(self, text):
        self.lines.append(text)


class FakeProbe:
    """Answers every call with ``answer``; its state becomes ``state_after`` at the call."""

    def __init__(self, answer, state_after, published=True):
        self.answer, self.state_after, self.published = answer, state_after, published
        self.state, self.phase, self.events, self.calls = 'Idle', 'idle', [], 0

    def call(self, event, timeout_s):
        self.calls += 1
        self.t_call = time.time()
        self.state = self.state_after
        return self.answer

    def wait_state_published_after(self, state, after, timeout_s):
        return self.t_call + 0.01 if self.published and state == self.state else None

    def note_event(self, event, t):
        self.events.append((t, event))


def test_a_lost_answer_to_a_call_the_mission_took_is_taken_from_its_state():
    probe = FakeProbe((False, 'mission/takeoff: no answer within 15 s'), 'Hover')
    progress = FakeProgress()
    fly_cmd._step(FakeGraph(), probe, progress, 'takeoff', 'Hover', 1.0)
    assert probe.calls == 1                       # never sent twice
    assert [e for _, e in probe.events] == ['takeoff']
    assert any('taken' in line for line in progress.lines)


def test_a_lost_answer_without_the_state_fails_the_flight():
    probe = FakeProbe((False, 'mission/takeoff: no answer within 15 s'), 'Idle',
                      published=False)
    with pytest.raises(fly_cmd._FlightFailed, match='no answer'):
        fly_cmd._step(FakeGraph(), probe, FakeProgress(), 'takeoff', 'Hover', 1.0)
    assert probe.events == []


def test_a_refusal_fails_even_if_the_state_looks_right():
    probe = FakeProbe((False, 'geofence: goal outside'), 'Hover')
    with pytest.raises(fly_cmd._FlightFailed, match='refused: geofence'):
        fly_cmd._step(FakeGraph(), probe, FakeProgress(), 'takeoff', 'Hover', 1.0)


@pytest.mark.parametrize('delivery, touchdown, words', [
    (None, 0.3, 'delivery error was not measured'),
    (0.25, 0.3, 'delivered 0.250 m'),
    (0.002, None, 'touchdown was not measured'),
])
def test_a_figure_the_record_cannot_give_fails_the_flight(delivery, touchdown, words):
    # A hole in the probe's record once let a flight succeed with a delivery it never saw.
    summary = {'delivery_error_m': delivery, 'touchdown_speed_mps': touchdown}
    why = unmeasured_figure(summary, 0.1)
    assert why is not None and words in why


def test_measured_figures_within_the_tolerance_pass():
    summary = {'delivery_error_m': 0.002, 'touchdown_speed_mps': 0.4}
    assert unmeasured_figure(summary, 0.1) is None
