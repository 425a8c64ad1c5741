"""`slungload call / echo / topics` as processes against a fake graph in another process.

The fake graph (a script run with the venv's Python) serves std_srvs/Trigger services in the
root namespace and under 'uav1', publishes a PoseStamped stream (best effort) at 50 Hz and a
latched std_msgs/String, then prints READY. Every command runs as its own process, as a user
would start it, on this module's private ROS domain.
"""

import os
import subprocess
import sys
import time

import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOMAIN_ID = '92'

GRAPH = r'''
import sys
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import String
from std_srvs.srv import Trigger
from slungload_ros.nodes.qos import LATCHED, STREAM

rclpy.init()
root = rclpy.create_node('fake_mission')
ns = rclpy.create_node('fake_mission', namespace='uav1')


def answer(ok, text):
    def cb(request, response):
        response.success = ok
        response.message = text
        return response
    return cb


root.create_service(Trigger, 'mission/takeoff', answer(True, 'taking off'))
root.create_service(Trigger, 'mission/land', answer(False, "refused: not flying (state 'Idle')"))
ns.create_service(Trigger, 'mission/takeoff', answer(True, 'uav1 taking off'))
state = root.create_publisher(String, 'mission/state', LATCHED)
state.publish(String(data='Idle'))
pose = root.create_publisher(PoseStamped, 'mocap/quad/pose', STREAM)
count = [0]


def tick():
    count[0] += 1
    m = PoseStamped()
    m.header.stamp.sec = 1700000000 + count[0]
    m.header.stamp.nanosec = 250000000
    m.header.frame_id = 'map'
    m.pose.position.x = 1.25
    m.pose.position.y = -0.5
    m.pose.position.z = 1.0
    m.pose.orientation.w = 1.0
    pose.publish(m)


root.create_timer(0.02, tick)
ex = SingleThreadedExecutor()
ex.add_node(root)
ex.add_node(ns)
print('READY', flush=True)
try:
    ex.spin()
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    root.destroy_node()
    ns.destroy_node()
    rclpy.try_shutdown()
'''


def _env():
    return dict(os.environ, ROS_DOMAIN_ID=DOMAIN_ID, PYTHONPATH=ROOT)


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    script = tmp_path_factory.mktemp('graph') / 'fake_graph.py'
    script.write_text(GRAPH)
    proc = subprocess.Popen([sys.executable, str(script)], cwd=ROOT, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    assert line.strip() == 'READY', proc.stderr.read()
    yield proc
    proc.send_signal(subprocess.signal.SIGINT)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    proc.stdout.close()
    proc.stderr.close()


def slungload(*argv, timeout=30):
    return subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', *argv], cwd=ROOT,
                          env=_env(), capture_output=True, text=True, timeout=timeout)


def test_call_success_prints_the_response_like_ros2_service_call(graph):
    out = slungload('call', 'mission/takeoff')
    assert out.returncode == 0, out.stderr
    assert 'requester: making request: std_srvs.srv.Trigger_Request()' in out.stdout
    assert ("response:\nstd_srvs.srv.Trigger_Response(success=True, message='taking off')"
            in out.stdout)


def test_call_refused_exits_1_with_the_reason(graph):
    out = slungload('call', '/mission/land')
    assert out.returncode == 1
    assert 'success=False' in out.stdout
    assert "/mission/land refused: refused: not flying (state 'Idle')" in out.stderr


def test_call_unknown_service_exits_2_after_the_timeout(graph):
    t0 = time.monotonic()
    out = slungload('call', 'mission/nothing', '--timeout', '1.0')
    assert out.returncode == 2
    assert 'service /mission/nothing not available after 1 s' in out.stderr
    assert time.monotonic() - t0 < 15


def test_call_in_a_namespace(graph):
    out = slungload('call', 'mission/takeoff', '--ns', 'uav1')
    assert out.returncode == 0, out.stderr
    assert "message='uav1 taking off'" in out.stdout


def test_echo_once_latched_topic(graph):
    out = slungload('echo', 'mission/state', '--once', '--timeout', '10')
    assert out.returncode == 0, out.stderr
    assert out.stdout == 'data: Idle\n---\n'


def test_echo_once_best_effort_stream_in_ros2_format(graph):
    out = slungload('echo', 'mocap/quad/pose', '--once', '--timeout', '10')
    assert out.returncode == 0, out.stderr
    body, sep, rest = out.stdout.partition('---\n')
    assert sep and rest == ''
    assert body.startswith('header:\n  stamp:\n    sec: 17000')
    assert '\n    nanosec: 250000000\n  frame_id: map\npose:\n  position:\n    x: 1.25\n' \
        '    y: -0.5\n    z: 1.0\n  orientation:\n    x: 0.0\n' in body
    msg = yaml.safe_load(body)
    assert msg['pose']['orientation'] == {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}


def test_echo_count_prints_separated_messages(graph):
    out = slungload('echo', 'mocap/quad/pose', '--count', '3', '--timeout', '10')
    assert out.returncode == 0, out.stderr
    docs = out.stdout.split('---\n')
    assert len(docs) == 4 and docs[-1] == ''
    secs = [yaml.safe_load(d)['header']['stamp']['sec'] for d in docs[:3]]
    assert secs == sorted(secs) and len(set(secs)) == 3


def test_echo_rate_measures_50_hz(graph):
    out = slungload('echo', 'mocap/quad/pose', '--rate', '--duration', '2.5', '--timeout', '10')
    assert out.returncode == 0, out.stderr
    rates = [float(line.split(':')[1]) for line in out.stdout.splitlines()
             if line.startswith('average rate:')]
    assert rates, out.stdout
    assert 35.0 < rates[-1] < 55.0           # 50 Hz timer in a process on a busy machine
    assert '\tmin: ' in out.stdout and 'std dev: ' in out.stdout and 'window: ' in out.stdout


def test_echo_missing_topic_exits_2(graph):
    out = slungload('echo', 'no/such/topic', '--timeout', '1')
    assert out.returncode == 2
    assert 'topic /no/such/topic not published within 1 s' in out.stderr


def test_topics_lists_types_and_rates(graph):
    out = slungload('topics', '--rates', '2', '--wait', '4')
    assert out.returncode == 0, out.stderr
    lines = {line.split(' ', 1)[0]: line for line in out.stdout.splitlines()}
    assert lines['/mocap/quad/pose'].startswith('/mocap/quad/pose [geometry_msgs/msg/PoseStamped]')
    assert lines['/mission/state'].startswith('/mission/state [std_msgs/msg/String]')
    hz = float(lines['/mocap/quad/pose'].split(']')[1].split('Hz')[0])
    assert 35.0 < hz < 55.0
    out = slungload('topics', '--json', '--wait', '4')
    assert out.returncode == 0, out.stderr
    rows = {r['topic']: r for r in yaml.safe_load(out.stdout)}
    assert rows['/mission/state']['types'] == ['std_msgs/msg/String']
    assert rows['/mocap/quad/pose']['publishers'] == 1
