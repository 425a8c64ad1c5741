"""`slungload bench recorder` (tools/bench_recorder.py): its streams and one short run.

The streams are checked against the recorder's default topics (tier 1); the benchmark runs a
publisher process and the recorder process over DDS (tier 3) and is checked for reporting
what its JSON promises and for a bag that kept every message, since its CPU figures depend
on the machine.
"""

import json
import os
import subprocess
import sys

import pytest

from slungload_ros.io.topic_selection import default_topics
from slungload_ros.tools.bench_recorder import STREAMS, _messages

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_streams_are_recorded_topics_at_a_flights_rates():
    recorded = {t.split(':')[0] for t in default_topics()}
    assert set(STREAMS) <= recorded
    assert STREAMS['drone/attitude'][1] == 500 and STREAMS['estimator/state'][1] == 100
    assert 1400 <= sum(hz for _kind, hz in STREAMS.values()) <= 1600
    # Every rate divides the publisher's tick, so the counts are exact.
    assert all(500 % hz == 0 for _kind, hz in STREAMS.values())
    kinds = _messages()
    assert {kind for kind, _hz in STREAMS.values()} <= set(kinds)


@pytest.mark.graph
def test_bench_recorder_reports_and_its_bag_keeps_every_message():
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'bench',
                           'recorder', '--json', '--seconds', '2', '--domain-id', '74'],
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    r = json.loads(proc.stdout)
    assert {'cpu_pct', 'interpreter_cpu_pct', 'middleware_cpu_pct', 'wakeups_per_s',
            'us_per_msg', 'msgs_per_s'} <= set(r)
    assert r['cpu_pct'] > 0 and r['wakeups_per_s'] > 0 and r['us_per_msg'] > 0
    assert r['published'] == 2 * sum(hz for _kind, hz in STREAMS.values())
    assert r['lost'] == 0 and r['written'] == r['published']
