"""Tier 3: the pip-only stand-ins for the ros2 CLI against the real graph.

The simulator and every node run as their own processes (tools/graph.py, as `slungload fly`
starts them); `slungload call`, `echo` and `topics` run as a user would type them.
"""

import os
import subprocess
import sys
import time

import pytest

from slungload_ros.tools.graph import (Graph, config_files, free_port_offset, graph_specs,
                                       port_offset_overrides)

pytestmark = pytest.mark.graph

DOMAIN_ID = 74
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def slungload(*args, timeout=30.0):
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
               PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    return subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', *args],
                          capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    log_dir = str(tmp_path_factory.mktemp('graph_cli'))
    files = config_files()
    node_ov, sim_ov = port_offset_overrides(free_port_offset(200 + os.getpid() % 50), files)
    g = Graph(graph_specs(log_dir, '', node_ov, sim_ov, files=files), log_dir,
              env={'ROS_DOMAIN_ID': str(DOMAIN_ID)})
    g.start()
    try:
        # Up when the estimator publishes (mocap from the simulator at rest initialises it).
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            g.check()
            if slungload('echo', 'estimator/swing', '--once', '--timeout', '3').returncode == 0:
                break
        else:
            pytest.fail('the graph did not come up within 60 s')
        yield g
    finally:
        g.stop()


def test_call_refused_event_exits_nonzero_with_the_reason(graph):
    p = slungload('call', 'mission/land')
    assert p.returncode == 1, p.stdout + p.stderr
    assert 'success=False' in p.stdout
    assert 'Off' in p.stdout  # the reason names the state that refuses it


def test_call_allowed_event_succeeds_and_changes_state(graph):
    p = slungload('call', 'mission/init')
    for _ in range(3):
        # A paused process can leave a link silent past its timeout at that moment (CI:
        # 'motion capture of the load: none for 0.62 s'); the mission is right to refuse
        # then, and the call is right to report it. Once the link is back, init is allowed.
        if p.returncode == 0 or 'none for' not in p.stderr:
            break
        time.sleep(1.0)
        p = slungload('call', 'mission/init')
    assert p.returncode == 0, p.stdout + p.stderr
    assert 'success=True' in p.stdout
    p = slungload('echo', 'mission/state', '--once')
    assert p.returncode == 0 and "data: Idle" in p.stdout, p.stdout
    p = slungload('call', 'mission/kill')
    assert p.returncode == 0, p.stdout + p.stderr


def test_echo_once_prints_one_message_like_ros2_topic_echo(graph):
    p = slungload('echo', 'estimator/swing', '--once')
    assert p.returncode == 0, p.stderr
    out = p.stdout
    assert out.count('header:') == 1
    assert 'stamp:' in out and 'name:' in out and '- theta_l' in out and '- phi_l' in out
    assert out.rstrip().endswith('---')


def test_topics_lists_types_and_rates(graph):
    # Discovery announces endpoints one by one; a stalled VM needs more than a few seconds.
    p = slungload('topics', '--wait', '8', '--rates', '2')
    assert p.returncode == 0, p.stderr
    for line in ('/mocap/quad/pose', '/drone/attitude', '/estimator/state', '/mission/state'):
        assert line in p.stdout
    assert 'sensor_msgs/msg/Imu' in p.stdout


def test_call_and_echo_json(graph):
    import json
    p = slungload('call', 'mission/land', '--json')
    assert p.returncode == 1
    out = json.loads(p.stdout)
    assert out['success'] is False and 'refused' in out['message']
    assert out['service'].endswith('mission/land')
    p = slungload('echo', 'estimator/swing', '--once', '--json')
    assert p.returncode == 0, p.stderr
    msg = json.loads(p.stdout)
    assert msg['name'] == ['theta_l', 'phi_l'] and len(msg['position']) == 2
