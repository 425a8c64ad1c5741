"""Tier 3: a short mission through the real node graph, every node its own process.

`slungload fly --sim` runs as a subprocess (as a user would run it) with a short plan, its own
ROS domain and ports moved by a free offset, so it can run next to other tests. Selected with
``-m graph``; it also runs by default.
"""

import json
import os
import subprocess
import sys
import time

import pytest

from slungload_ros.tools.fly_cmd import EXPECTED_STATES, SUMMARY_KEYS
from slungload_ros.tools.graph import free_port_offset, group_alive

pytestmark = pytest.mark.graph

DOMAIN_ID = 73
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLAN = '''plan:
  waypoints_m: [0.0, 0.0, 1.0, 0.5, 0.0, 1.0]
  dwell_s: [1.0, 2.0]
'''


def fly(tmp_path, *extra, timeout=150.0):
    plan = tmp_path / 'plan.yaml'
    plan.write_text(PLAN)
    log_dir = tmp_path / 'logs'
    offset = free_port_offset(100 + os.getpid() % 50)
    cmd = [sys.executable, '-m', 'slungload_ros.tools.cli', 'fly', '--sim', '--json',
           '--plan', str(plan), '--port-offset', str(offset), '--domain-id', str(DOMAIN_ID),
           '--log-dir', str(log_dir)] + list(extra)
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=ROOT)
    return proc, time.monotonic() - t0, log_dir


def groups_left(log_dir):
    pids = (log_dir / 'graph.pids').read_text().split('\n')
    groups = [int(line.split()[2]) for line in pids if line.strip()]
    assert len(groups) == 6
    return [g for g in groups if group_alive(g)]


def test_short_mission_through_the_graph(tmp_path):
    proc, elapsed, log_dir = fly(tmp_path, '--controller', 'mpc_du')
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    assert tuple(summary) == SUMMARY_KEYS
    assert summary['success'] is True
    assert summary['states_visited'] == EXPECTED_STATES
    # The plan settles within 0.1 m of each waypoint before moving on.
    assert summary['delivery_error_m'] < 0.15
    assert 0.0 <= summary['max_swing_transport_deg'] < 20.0
    assert summary['residual_swing_deg'] < 5.0
    assert 5.0 < summary['control_period_ms']['p50'] < 20.0
    assert summary['latency_ms']['p50'] is not None and summary['latency_ms']['p50'] > 0.0
    assert summary['fallbacks'] is not None
    assert elapsed < 90.0
    assert groups_left(log_dir) == []
    # Each node logged into its own file.
    for name in ('sim', 'mocap_bridge', 'drone_bridge', 'estimator', 'controller', 'mission'):
        assert (log_dir / f'{name}.log').stat().st_size > 0


def test_failure_is_reported_and_nothing_is_left_running(tmp_path):
    # A simulator that cannot start (rate out of range) must fail the flight quickly.
    proc, elapsed, log_dir = fly(tmp_path, '--sim-set', 'sim.rate_hz=-5.0',
                                 '--ready-timeout', '30', timeout=60.0)
    assert proc.returncode == 1
    assert 'mission failed' in proc.stderr and 'sim exited' in proc.stderr, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary['success'] is False
    assert summary['states_visited'] == [] or summary['states_visited'][-1] == 'Off'
    assert elapsed < 45.0
    assert groups_left(log_dir) == []
