"""LiveParams of io/live_params.py: checked, whole-set run-time parameter changes (tier 1)."""

import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.io.live_params import LiveParams


def _ordered(p):
    if not p['max'] > p['min']:
        raise ParameterError(f"max: must be > min, got {p['max']} <= {p['min']}")


def test_a_valid_change_replaces_the_values_and_an_invalid_one_changes_nothing():
    live = LiveParams({'min': 1.0, 'max': 5.0, 'other': 'x'}, _ordered)
    before = live.values
    assert live.propose({'max': 8.0, 'unrelated.key': 3}) is None
    assert live() == {'min': 1.0, 'max': 8.0, 'other': 'x'}
    # Replaced, not modified: a reader holding the old dict keeps a consistent set.
    assert before == {'min': 1.0, 'max': 5.0, 'other': 'x'} and live.values is not before
    reason = live.propose({'min': 9.0})
    assert reason == 'max: must be > min, got 8.0 <= 9.0'
    assert live.values == {'min': 1.0, 'max': 8.0, 'other': 'x'}


def test_the_start_up_values_are_checked_and_copied():
    with pytest.raises(ParameterError, match='max'):
        LiveParams({'min': 2.0, 'max': 2.0}, _ordered)
    start = {'min': 0.0, 'max': 1.0}
    live = LiveParams(start, _ordered)
    start['max'] = -1.0
    assert live.values['max'] == 1.0
