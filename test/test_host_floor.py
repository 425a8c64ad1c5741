"""`slungload bench host`: the statistics alone (tier 1), then the real relay chain (tier 3).

The figures themselves depend on the machine, so the chain test asserts what must hold on
any machine: every datagram is accounted for, the round trip is positive and ordered, the
sender keeps its rate on the median, the relays run at the configured scheduling and are
gone when the command returns.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.tools.graph import config_files
from slungload_ros.links.deadlines import next_deadline
from slungload_ros.tools.host_floor import HostFloor, TimingSamples, floor_from_config, summarize

DOMAIN_ID = 95
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_deadlines_follow_the_period_and_restart_after_a_stall():
    assert next_deadline(None, 0.01, 5.0) == pytest.approx(5.01)
    # Late by less than a period: keep the grid (the next frame comes early to catch up).
    assert next_deadline(5.01, 0.01, 5.015) == pytest.approx(5.02)
    # A stall of more than a period: restart from now, no burst of frames.
    assert next_deadline(5.01, 0.01, 5.08) == pytest.approx(5.09)


def test_summarize_gives_milliseconds_and_the_tail_above_a_limit():
    rng = np.random.default_rng(4)
    s = np.concatenate([np.full(990, 0.010), 0.010 + rng.uniform(0.005, 0.05, 10)])
    out = summarize(s, 12.0)
    assert out['n'] == 1000
    assert out['p50'] == pytest.approx(10.0)
    assert out['p99'] <= out['p99.9'] <= out['max']
    assert out['max'] == pytest.approx(1e3 * s.max(), abs=1e-3)
    assert out['over_limit'] == pytest.approx(0.01)


def test_summarize_of_nothing_is_none_not_a_perfect_machine():
    out = summarize([], 5.0)
    assert out['n'] == 0
    assert out['p99'] is None and out['max'] is None and out['over_limit'] is None


def test_summarize_names_the_shape_it_refuses():
    with pytest.raises(ParameterError, match=r'\(2, 2\)'):
        summarize(np.zeros((2, 2)))


def test_samples_account_for_every_datagram():
    s = TimingSamples(sent={0: 1.0, 1: 1.01, 2: 1.02, 3: 1.03}, received={0: 1.002, 2: 1.031})
    assert s.periods() == pytest.approx([0.01, 0.01, 0.01])
    assert s.latencies() == pytest.approx([0.002, 0.011])
    assert s.lost() == 2


@pytest.mark.parametrize('kw, match', [({'rate_hz': 0.0}, '--rate'),
                                       ({'rate_hz': 5000.0}, '--rate'),
                                       ({'seconds': 0.0}, '--seconds'),
                                       ({'warmup_s': -1.0}, 'warm-up'),
                                       ({'chain_policy': 'fast'}, 'scheduling.policy'),
                                       ({'sim_priority': 0}, 'scheduling.priority')])
def test_bad_parameters_are_refused_with_their_name(kw, match):
    with pytest.raises(ParameterError, match=match):
        HostFloor(**kw)


def test_scheduling_comes_from_the_node_config():
    floor = floor_from_config(config_files(os.path.join(ROOT, 'config')), 100.0, 1.0)
    assert (floor.chain_policy, floor.chain_priority) == ('fifo', 50)
    assert (floor.sim_policy, floor.sim_priority) == ('fifo', 40)


def _bench(*args, timeout=120.0):
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    return subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'bench', 'host',
                           *args], capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=ROOT)


def _relays_running():
    out = subprocess.run(['pgrep', '-f', 'slungload_ros.tools.host_floor'],
                         capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


@pytest.mark.graph
def test_chain_round_trip_through_four_relay_processes(tmp_path):
    png = tmp_path / 'floor.png'
    r = _bench('--seconds', '3', '--json', '--plot', str(png))
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out['sent'] == 300
    lat, per = out['chain_latency_ms'], out['timer_period_ms']
    # Every datagram came back once or is counted lost; none twice, none garbled.
    assert lat['n'] + out['lost'] == out['sent']
    # Best-effort streams drop what a relay paused by the VM could not take (a loaded CI
    # host lost 9 %); the chain still carried the stream if most of it came back.
    assert out['lost'] < 0.5 * out['sent']
    assert out['duplicates'] == 0 and out['malformed'] == 0
    assert 0.0 < lat['p50'] <= lat['p99'] <= lat['p99.9'] <= lat['max']
    assert per['n'] == out['sent'] - 1
    # The median period is the rate even on a paused VM: pauses are rare, not the rule.
    assert per['p50'] == pytest.approx(10.0, abs=0.5)
    assert set(out['scheduling']) == {'sender', 'mocap_bridge', 'estimator', 'controller',
                                      'drone_bridge'}
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert _relays_running() == []


def test_a_bad_rate_exits_non_zero_with_the_reason():
    r = _bench('--rate', '0', '--seconds', '1')
    assert r.returncode != 0
    assert '--rate' in r.stderr
    assert _relays_running() == []


def test_each_link_timeout_is_set_against_the_longest_pause_of_the_host():
    from slungload_ros.tools.host_floor import FRESHNESS_KEYS, freshness_headroom
    figures = {'timer_period_ms': {'max': 30.0}, 'chain_latency_ms': {'max': 12.0}}
    got = freshness_headroom(config_files(), figures)
    assert set(got) == set(FRESHNESS_KEYS)
    # The shipped estimate timeout, 0.3 s, over the 30 ms pause (the larger of the two).
    assert got['freshness.estimate_timeout_s'] == {'timeout_s': 0.3, 'headroom': 10.0}
    assert got['freshness.mocap_timeout_s']['headroom'] == pytest.approx(500 / 30, abs=0.01)
    empty = {'timer_period_ms': {'max': None}, 'chain_latency_ms': {'max': None}}
    assert all(v['headroom'] is None for v in freshness_headroom(config_files(), empty).values())
