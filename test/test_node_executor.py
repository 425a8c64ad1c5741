"""scheduling.executor in node processes (tier 2): the controller really spins the
EventsExecutor and serves its inputs and timers with it, stops cleanly on SIGINT and SIGTERM,
the estimator and the mission spin it by default, the mission and serves its services
from its companion node; a bad value is one line on stderr and exit status 1.

Each node runs in a child process (run_node owns rclpy.init and the signal handlers) on a
domain of its own; the probe is this process's context on the same domain.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, 'config')
ENV = {'ROS_DOMAIN_ID': '89', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}

# The child reports which executor run_node hands to rclpy.spin, then runs the node's main.
CHILD = textwrap.dedent('''
    import importlib, sys
    import rclpy
    _spin = rclpy.spin

    def spin(node, executor=None):
        inner = getattr(executor, '_executor', None)
        print(f'spin: {type(executor).__name__} {type(inner).__name__}', flush=True)
        return _spin(node, executor)

    rclpy.spin = spin
    importlib.import_module(f'slungload_ros.nodes.{sys.argv[1]}').main(sys.argv[2:])
''')


def _node(module, *params, files=('vehicle.yaml', 'controller.yaml', 'mission.yaml')):
    args = ['--ros-args', '-r', '__ns:=/exectest']
    for f in files:
        args += ['--params-file', os.path.join(CONFIG, f)]
    # Time sharing: the test must not depend on the privilege for SCHED_FIFO.
    for p in ('scheduling.policy:=other', 'scheduling.priority:=0') + params:
        args += ['-p', p]
    env = dict(os.environ, PYTHONPATH=ROOT, PYTHONUNBUFFERED='1', **ENV)
    return subprocess.Popen([sys.executable, '-c', CHILD, module] + args, cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _stop(proc, sig):
    proc.send_signal(sig)
    try:
        return proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f'no exit 10 s after {sig.name}: {err[-2000:]}')


def _commands_from(ros, seconds):
    """Hold the controller in Idle (mission heartbeat, state and phase) and collect its
    commands for ``seconds`` from the first one."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from slungload_ros.nodes.qos import LATCHED, STREAM
    probe = Node('exec_probe', namespace='/exectest', context=ros)
    ex = SingleThreadedExecutor(context=ros)
    ex.add_node(probe)
    got = []
    probe.create_subscription(JointState, 'control/attitude_thrust',
                              lambda m: got.append(time.monotonic()), STREAM)
    pub_state = probe.create_publisher(String, 'mission/state', LATCHED)
    pub_phase = probe.create_publisher(String, 'mission/phase', LATCHED)
    pub_hb = probe.create_publisher(String, 'mission/heartbeat', STREAM)
    first = None
    start = time.monotonic()
    end = start + 20.0
    try:
        while time.monotonic() < end:
            pub_hb.publish(String(data='Idle'))
            if start is not None and time.monotonic() > start + 1.0:
                # Heartbeats first, so that the controller never sees a silent mission.
                pub_state.publish(String(data='Idle'))
                pub_phase.publish(String(data='idle'))
                start = None
            ex.spin_once(timeout_sec=0.02)
            if got and first is None:
                first = time.monotonic()     # commands flow: count a window from here
                end = first + seconds
        return [t for t in got if first is not None and t >= first]
    finally:
        ex.shutdown()
        probe.destroy_node()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_the_controller_spins_the_events_executor_and_serves_its_loop(ros, sig):
    proc = _node('controller_node', 'scheduling.executor:=events')
    try:
        assert proc.stdout.readline().strip() == 'spin: BoundedEventsExecutor EventsExecutor'
        stamps = _commands_from(ros, 2.0)
    finally:
        out, err = _stop(proc, sig)
    # Idle thrust at the control rate (100 Hz): subscriptions and the watchdog timer run.
    assert len(stamps) >= 150, (len(stamps), err[-2000:])
    assert proc.returncode == 0, err[-2000:]
    assert 'spinning with the EventsExecutor' in err
    # A signal in a callback once surfaced as "[FATAL] Exception in 'timers' callback".
    assert 'Traceback' not in err and 'FATAL' not in err, err[-2000:]


def test_the_controller_default_is_the_events_executor_and_default_is_honoured():
    proc = _node('controller_node')
    try:
        assert proc.stdout.readline().strip() == 'spin: BoundedEventsExecutor EventsExecutor'
    finally:
        _stop(proc, signal.SIGINT)
    proc = _node('controller_node', 'scheduling.executor:=default')
    try:
        assert proc.stdout.readline().strip() == 'spin: SingleThreadedExecutor NoneType'
    finally:
        out, err = _stop(proc, signal.SIGINT)
    assert proc.returncode == 0 and 'EventsExecutor' not in err, err[-2000:]


def test_the_estimator_spins_the_events_executor_by_default():
    # Its polled subscriptions are hidden from the executor (PollingNode), so it may.
    proc = _node('estimator_node', files=('vehicle.yaml', 'estimator.yaml', 'controller.yaml'))
    try:
        assert proc.stdout.readline().strip() == 'spin: BoundedEventsExecutor EventsExecutor'
    finally:
        out, err = _stop(proc, signal.SIGTERM)
    assert proc.returncode == 0 and 'Traceback' not in err and 'FATAL' not in err, err[-2000:]


def test_the_mission_spins_the_events_executor_and_its_services_answer(ros):
    # The services wait on drone/kill (absent here: refused after its 1 s wait) on the
    # companion node's executor; the heartbeat comes from the update on the EventsExecutor.
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from slungload_ros.nodes.qos import STREAM
    proc = _node('mission_node')
    probe = Node('exec_mission_probe', namespace='/exectest', context=ros)
    ex = SingleThreadedExecutor(context=ros)
    ex.add_node(probe)
    beats = []
    probe.create_subscription(String, 'mission/heartbeat',
                              lambda m: beats.append((time.monotonic(), m.data)), STREAM)
    client = probe.create_client(Trigger, 'mission/kill')
    try:
        assert proc.stdout.readline().strip() == 'spin: BoundedEventsExecutor EventsExecutor'
        end = time.monotonic() + 20.0
        while time.monotonic() < end and not client.service_is_ready():
            ex.spin_once(timeout_sec=0.05)
        assert client.service_is_ready(), 'mission/kill is not served'
        t_call = time.monotonic()
        future = client.call_async(Trigger.Request())
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not future.done():
            ex.spin_once(timeout_sec=0.05)
        assert future.done(), 'mission/kill did not answer'
        res = future.result()
        assert not res.success and 'drone/kill is not available' in res.message, res.message
        # The update went on while kill waited (1 s) for the absent bridge.
        during = [b for t, b in beats if t_call + 0.2 < t < t_call + 0.8]
        assert len(during) >= 3 and set(during) == {'Off'}, (during, beats[-5:])
    finally:
        ex.shutdown()
        probe.destroy_node()
        out, err = _stop(proc, signal.SIGINT)
    assert proc.returncode == 0, err[-2000:]
    assert 'Traceback' not in err and 'FATAL' not in err, err[-2000:]


@pytest.mark.parametrize('module, value, words', [
    ('controller_node', 'fast', "scheduling.executor: expected one of default, events, "
                                "got 'fast'"),
    ('mission_node', 'fast', "scheduling.executor: expected one of default, events, "
                             "got 'fast'"),
])
def test_a_bad_or_refused_executor_is_one_line_and_exit_status_1(module, value, words):
    files = ('vehicle.yaml', 'estimator.yaml', 'controller.yaml', 'mission.yaml')
    proc = _node(module, f'scheduling.executor:={value}', files=files)
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f'{module} did not exit with scheduling.executor {value}')
    assert proc.returncode == 1, err[-2000:]
    assert out == ''       # refused before it spins
    last = err.strip().splitlines()[-1]
    assert last.startswith(f'{module.replace("_node", "")}: ') and words in last, last
    assert 'Traceback' not in err
