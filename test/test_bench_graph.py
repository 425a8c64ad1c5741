"""`slungload bench graph` (tools/bench_graph.py): the per-node figures and one short run.

The arithmetic and the /proc sampling are tier 1; the benchmark itself flies the simulator
(tier 3) and is checked only for reporting what its JSON promises, since its figures depend on
the machine.
"""

import json
import os
import subprocess
import sys

import pytest

from slungload_ros.io.bag import BagWriter, QosSpec, jazzy_typestore, message_times
from slungload_ros.tools.bench_graph import (ProcessSample, node_rates, node_usage,
                                             sample_process, top_functions)
from slungload_ros.tools.graph import free_port_offset

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_rates_follow_the_topics_and_share_a_topic_among_its_publishers():
    topics = {'estimator': {'out': ['/estimator/state', '/diagnostics'],
                            'in': ['/mocap/quad/pose', '/drone/attitude']},
              'controller': {'out': ['/control/attitude_thrust', '/diagnostics'],
                             'in': ['/estimator/state']},
              'recorder': {'out': [], 'in': ['/estimator/state', '/mocap/quad/pose']}}
    rates = {'/estimator/state': 100.0, '/diagnostics': 2.0, '/mocap/quad/pose': 50.0,
             '/drone/attitude': 500.0, '/control/attitude_thrust': 100.0}
    got = node_rates(topics, rates)
    assert got['estimator'] == {'in': 550.0, 'out': 101.0}
    assert got['controller'] == {'in': 100.0, 'out': 101.0}
    assert got['recorder'] == {'in': 150.0, 'out': 0.0}


def test_usage_is_cpu_time_over_wall_time_and_wakeups_per_second():
    a = ProcessSample(t=10.0, cpu_s=1.0, wakeups=100)
    b = ProcessSample(t=12.0, cpu_s=1.5, wakeups=700)
    assert node_usage(a, b) == {'cpu_pct': 25.0, 'wakeups_per_s': 300.0}


def test_a_sample_of_a_busy_child_counts_its_cpu_and_an_exited_one_gives_none():
    # A child that spins 0.5 s of CPU, then sleeps in short steps (voluntary switches), then
    # says so and waits.
    code = ('import sys, time\nt = time.process_time()\n'
            'while time.process_time() - t < 0.5: pass\n'
            'for _ in range(50): time.sleep(0.002)\nprint("done", flush=True)\ntime.sleep(60)\n')
    child = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        s0 = sample_process(child.pid)
        assert child.stdout.readline().strip() == 'done'
        s1 = sample_process(child.pid)
        assert s0 is not None and s1 is not None
        assert s1.cpu_s - s0.cpu_s >= 0.4
        assert s1.wakeups - s0.wakeups >= 40
    finally:
        child.kill()
        child.wait()
    assert sample_process(child.pid) is None


def test_message_times_of_a_bag_are_its_receive_times_per_topic(tmp_path):
    store = jazzy_typestore()
    bag = str(tmp_path / 'bag')
    with BagWriter(bag) as w:
        w.add_topic('/mission/state', 'std_msgs/msg/String', [QosSpec.named('latched')])
        for i in range(3):
            msg = store.types['std_msgs/msg/String'](data=f's{i}')
            w.write('/mission/state', 1_000 + i, bytes(store.serialize_cdr(
                msg, 'std_msgs/msg/String')))
    assert message_times(bag) == {'/mission/state': [1_000, 1_001, 1_002]}


@pytest.mark.graph
def test_bench_graph_reports_every_figure_it_promises(tmp_path):
    plan = tmp_path / 'plan.yaml'
    plan.write_text('plan:\n  waypoints_m: [0.0, 0.0, 1.0, 0.5, 0.0, 1.0]\n'
                    '  dwell_s: [1.0, 2.0]\n')
    offset = free_port_offset(300 + os.getpid() % 50)
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'bench', 'graph',
                           '--json', '--seconds', '1', '--plan', str(plan), '--domain-id', '75',
                           '--port-offset', str(offset)], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    r = json.loads(proc.stdout)
    assert set(r['latency_ms']) >= {'p50', 'p99', 'p99_9'}
    assert r['latency_ms']['n'] > 50 and 0 < r['latency_ms']['p50'] <= r['latency_ms']['p99']
    assert set(r['control_period_ms']) >= {'p50', 'p99'}
    for side in ('before', 'after'):
        assert {'chain_latency_ms', 'timer_period_ms'} <= set(r['floor'][side])
    chain = {'mocap_bridge', 'estimator', 'controller', 'drone_bridge', 'mission'}
    assert chain <= set(r['nodes'])
    for name in chain:
        n = r['nodes'][name]
        assert {'cpu_pct', 'wakeups_per_s', 'msgs_in_per_s', 'msgs_out_per_s'} <= set(n)
        assert n['cpu_pct'] > 0 and n['wakeups_per_s'] > 0
        assert n['msgs_in_per_s'] > 0 and n['msgs_out_per_s'] > 0, (name, n)
    # The estimator takes every NatNet frame's two poses (50 Hz each) and the attitude.
    assert r['nodes']['estimator']['msgs_in_per_s'] > 100
    assert r['flight']['success'] is True
    # Reported, not judged: both read best effort, so a probe that missed a few makes it pass
    # 100 % (seen: 100.7) and a recorder starved on a loaded CI host loses some (seen: 98.7).
    # The benchmark's text output warns below 99 %.
    assert r['bag_kept_pct'] > 0


def test_top_functions_count_the_samples_of_the_innermost_frame_per_function(tmp_path):
    raw = tmp_path / 'estimator.txt'
    raw.write_text('main (a/node.py:10);spin (rclpy/executors.py:300);'
                   'wait (rclpy/executors.py:700) 60\n'
                   'main (a/node.py:10);step (core/estimator.py:40);'
                   'dot (core/estimator.py:41) 30\n'
                   'main (a/node.py:10);step (core/estimator.py:40);'
                   'dot (core/estimator.py:45) 10\n'
                   ' 99\n')
    got = top_functions(str(raw))
    assert got['samples'] == 100
    assert got['top_self'] == [['wait (rclpy/executors.py)', 60.0],
                               ['dot (core/estimator.py)', 40.0]]
