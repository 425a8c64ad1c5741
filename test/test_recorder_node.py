"""recorder node in-process (namespace, discovery, globs, errors) and `slungload record`.

In-process tests run the recorder and a publisher node on a private context and domain,
spun with spin_once in the test thread. The CLI tests start `slungload record` as a process
(sqlite3 storage, --duration, SIGTERM) against a publisher in this process.
"""

import os
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
import yaml

from slungload_ros.core.errors import ParameterError
from slungload_ros.nodes.qos import EVENTS, STREAM
from slungload_ros.nodes.recorder_node import Recorder, default_topics
from slungload_ros.io.bag import BagError, bag_info, read_bag

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOMAIN_ID = 93


@pytest.fixture(scope='module')
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


def _recorder(context, output, topics, namespace='', **params):
    overrides = [Parameter('output', value=str(output)),
                 Parameter('topics', Parameter.Type.STRING_ARRAY, list(topics)),
                 Parameter('discovery_period_s', value=0.05)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return Recorder(parameter_overrides=overrides, namespace=namespace, context=context)


def _spin(ex, seconds, until=None):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.01)
        if until is not None and until():
            return True
    return until is None


def _pose(i):
    m = PoseStamped()
    m.header.stamp.sec = 100 + i
    m.header.frame_id = 'map'
    m.pose.position.x = 0.5 * i
    return m


def test_default_topics_are_the_contract():
    topics = [t.split(':')[0] for t in default_topics()]
    for name in ('mocap/quad/pose', 'mocap/load/pose', 'drone/attitude', 'drone/status',
                 'control/attitude_thrust', 'control/solver', 'estimator/state',
                 'estimator/odometry', 'estimator/swing', 'mission/state', 'mission/phase',
                 'mission/reference', 'mission/goal', '/diagnostics', 'sim/ground_truth',
                 'sim/ground_truth/load'):
        assert name in topics, name


def test_namespace_relative_names_and_absolute_diagnostics(context, tmp_path):
    bag = tmp_path / 'ns_bag'
    rec = _recorder(context, bag, ['mocap/quad/pose:geometry_msgs/msg/PoseStamped:stream',
                                   '/diagnostics:diagnostic_msgs/msg/DiagnosticArray:events'],
                    namespace='uav1')
    pubnode = rclpy.create_node('pub', namespace='uav1', context=context)
    pose = pubnode.create_publisher(PoseStamped, 'mocap/quad/pose', STREAM)
    diag = pubnode.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    ex.add_node(pubnode)
    try:
        assert _spin(ex, 10.0, lambda: pose.get_subscription_count() and
                     diag.get_subscription_count())
        _spin(ex, 0.3)
        for i in range(20):
            pose.publish(_pose(i))
            _spin(ex, 0.01)
        diag.publish(DiagnosticArray())
        assert _spin(ex, 5.0, lambda: rec.stats().received.get('/uav1/mocap/quad/pose') == 20
                     and rec.stats().received.get('/diagnostics') == 1)
    finally:
        ex.shutdown()
        rec.destroy_node()
        pubnode.destroy_node()
    data = read_bag(str(bag))
    assert sorted(data) == ['/diagnostics', '/uav1/mocap/quad/pose']
    assert [m.pose.position.x for _, m in data['/uav1/mocap/quad/pose']] == \
        [0.5 * i for i in range(20)]
    assert rec.stats().written == {'/uav1/mocap/quad/pose': 20, '/diagnostics': 1}


def test_samples_queued_since_the_last_batch_are_recorded_at_the_close(context, tmp_path):
    bag = tmp_path / 'close_bag'
    rec = _recorder(context, bag, ['mocap/quad/pose:geometry_msgs/msg/PoseStamped:stream'],
                    batch_period_s=0.5)
    pubnode = rclpy.create_node('pub_close', context=context)
    pose = pubnode.create_publisher(PoseStamped, 'mocap/quad/pose', STREAM)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    try:
        assert _spin(ex, 10.0, lambda: pose.get_subscription_count())
        assert rec.stats().received.get('/mocap/quad/pose', 0) == 0
        for i in range(5):
            pose.publish(_pose(i))
        time.sleep(0.2)               # in the recorder's history; no spin, so no batch took them
        assert rec.stats().received.get('/mocap/quad/pose', 0) == 0
    finally:
        ex.shutdown()
        rec.destroy_node()
        pubnode.destroy_node()
    assert [m.pose.position.x for _, m in read_bag(str(bag))['/mocap/quad/pose']] == \
        [0.5 * i for i in range(5)]


def test_latched_changes_between_two_batches_are_all_recorded(context, tmp_path):
    # Samples wait in the subscription's history until the next batch: a latched topic
    # (publisher depth 1) that changes twice meanwhile must still give both changes.
    from std_msgs.msg import String
    from slungload_ros.nodes.qos import LATCHED
    bag = tmp_path / 'latched_bag'
    rec = _recorder(context, bag, ['mission/state:std_msgs/msg/String:latched'])
    pubnode = rclpy.create_node('latched_pub', context=context)
    pub = pubnode.create_publisher(String, 'mission/state', LATCHED)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    ex.add_node(pubnode)
    states = ['Off', 'Idle', 'Hover', 'Auto', 'Idle', 'Off']
    try:
        assert _spin(ex, 10.0, lambda: pub.get_subscription_count())
        _spin(ex, 0.3)
        for state in states:       # no spin in between: one batch takes them all
            pub.publish(String(data=state))
        time.sleep(0.1)
        assert _spin(ex, 5.0, lambda: rec.stats().received.get('/mission/state') == 6)
    finally:
        ex.shutdown()
        rec.destroy_node()
        pubnode.destroy_node()
    assert [m.data for _, m in read_bag(str(bag))['/mission/state']] == states


def test_bare_names_and_globs_wait_for_a_publisher_and_take_its_qos(context, tmp_path):
    bag = tmp_path / 'discovered'
    rec = _recorder(context, bag, ['late/topic', 'extra/*'])
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    pubnode = rclpy.create_node('late_pub', context=context)
    ex.add_node(pubnode)
    try:
        _spin(ex, 0.3)
        assert rec.stats().subscribed == {}            # nothing known yet: nothing subscribed
        late = pubnode.create_publisher(JointState, 'late/topic', STREAM)
        extra = pubnode.create_publisher(PoseStamped, 'extra/one', EVENTS)
        assert _spin(ex, 10.0, lambda: late.get_subscription_count() and
                     extra.get_subscription_count())
        _spin(ex, 0.3)
        for i in range(5):
            late.publish(JointState(name=['a'], position=[float(i)]))
            extra.publish(_pose(i))
        assert _spin(ex, 5.0, lambda: sum(rec.stats().received.values()) == 10)
    finally:
        ex.shutdown()
        rec.destroy_node()
        pubnode.destroy_node()
    assert rec.stats().subscribed == {'/late/topic': 'sensor_msgs/msg/JointState',
                                      '/extra/one': 'geometry_msgs/msg/PoseStamped'}
    info = {t.name: t for t in bag_info(str(bag)).topics}
    assert info['/late/topic'].offered_qos[0]['reliability'] == 'best_effort'
    assert info['/extra/one'].offered_qos[0]['reliability'] == 'reliable'
    assert info['/late/topic'].count == 5 and info['/extra/one'].count == 5


def test_bad_parameters_and_existing_folder(context, tmp_path):
    existing = tmp_path / 'exists'
    existing.mkdir()
    with pytest.raises(BagError, match='exists already'):
        _recorder(context, existing, ['/diagnostics'])
    with pytest.raises(ParameterError, match='storage'):
        _recorder(context, tmp_path / 'a', ['/diagnostics'], storage='zip')
    with pytest.raises(ParameterError, match='topics'):
        _recorder(context, tmp_path / 'b', ['x:not a type'])
    with pytest.raises(ParameterError, match='nothing to record'):
        _recorder(context, tmp_path / 'c', [''])


def test_type_outside_the_jazzy_typestore_is_skipped_not_fatal(context, tmp_path):
    rec = _recorder(context, tmp_path / 'skip', ['custom:my_pkg/msg/Custom:stream',
                                                 '/diagnostics'])
    try:
        assert rec.stats().skipped == {'/custom': 'my_pkg/msg/Custom'}
        assert '/custom' not in rec.stats().subscribed
    finally:
        rec.destroy_node()
    assert os.path.isfile(tmp_path / 'skip' / 'metadata.yaml')


def test_duration_finishes_the_recording(context, tmp_path):
    rec = _recorder(context, tmp_path / 'timed', ['/diagnostics'], duration_s=0.3)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rec)
    try:
        t0 = time.monotonic()
        assert _spin(ex, 5.0, rec.finished.done)
        assert 0.25 < time.monotonic() - t0 < 3.0
    finally:
        ex.shutdown()
        rec.destroy_node()
    assert bag_info(str(tmp_path / 'timed')).storage == 'mcap'


class Streamer:
    """A PoseStamped publisher at 50 Hz in a thread of this process."""

    def __init__(self, context):
        self.node = rclpy.create_node('streamer', context=context)
        self.pub = self.node.create_publisher(PoseStamped, 'mocap/quad/pose', STREAM)
        self.sent = 0
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name='streamer')
        self.thread.start()

    def _run(self):
        while not self._stop.is_set():
            self.pub.publish(_pose(self.sent))
            self.sent += 1
            time.sleep(0.02)

    def close(self):
        self._stop.set()
        self.thread.join()
        self.node.destroy_node()


def _record_cmd(*argv):
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), PYTHONPATH=ROOT)
    return subprocess.Popen([sys.executable, '-m', 'slungload_ros.tools.cli', 'record', *argv],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def test_record_cli_sqlite3_with_duration(context, tmp_path):
    bag = tmp_path / 'cli_sqlite'
    streamer = Streamer(context)
    try:
        proc = _record_cmd('-o', str(bag), '--topics', 'mocap/quad/pose', 'mission/state',
                           '-s', 'sqlite3', '--duration', '8')
        out, err = proc.communicate(timeout=60)
    finally:
        streamer.close()
    assert proc.returncode == 0, err
    meta = yaml.safe_load(open(bag / 'metadata.yaml'))['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'sqlite3'
    assert meta['relative_file_paths'] == ['cli_sqlite.db3']
    data = read_bag(str(bag))
    n = len(data['/mocap/quad/pose'])
    # At most 8 s of 50 Hz; start-up and discovery take a variable part of it.
    assert 1 <= n <= 8 * 50 + 10, (n, err)
    times = [t for t, _ in data['/mocap/quad/pose']]
    assert (times[-1] - times[0]) * 1e-9 <= 8.5     # the timer fires late under load
    assert '/mission/state' in data and data['/mission/state'] == []
    # The YAML's type and QoS were used for the names given on the command line.
    assert 'Topic: /mocap/quad/pose | Type: geometry_msgs/msg/PoseStamped' in out
    assert 'Storage id:        sqlite3' in out


def test_record_cli_sigterm_closes_the_bag(context, tmp_path):
    bag = tmp_path / 'cli_term'
    streamer = Streamer(context)
    try:
        proc = _record_cmd('-o', str(bag), '--topics', 'mocap/quad/pose')
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not streamer.pub.get_subscription_count():
            time.sleep(0.05)
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        streamer.close()
    assert proc.returncode == 0, err
    assert 'stopping (SIGTERM)' in err
    info = bag_info(str(bag))
    assert info.topics[0].count >= 20
    assert info.topics[0].count == len(read_bag(str(bag))['/mocap/quad/pose'])
    exists = _record_cmd('-o', str(bag))
    _out, err = exists.communicate(timeout=60)
    assert exists.returncode == 2
    assert 'exists already' in err
