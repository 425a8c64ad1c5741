"""Publisher process -> recorder process -> rosbag2 folder -> rosbags AnyReader, exactly.

A publisher process (this module run with ``--publish``) offers the contract's types on the
contract's topics with the contract's QoS: a 500 Hz Imu, 100 Hz commands and odometry, 50 Hz
mocap poses (best effort), latched mission state, reference and drone status (one reference
published before the recorder exists, so only transient-local durability can deliver it), a
topic configured latched but published volatile (the recorder must subscribe again) and a
ground-truth companion that only a glob pattern of config/recorder.yaml names. The recorder
runs as ``python -m slungload_ros.nodes.recorder_node`` with config/recorder.yaml. The bag must
hold every topic with its type name, exactly the published counts (loopback), every field as
published, and a metadata.yaml that says what Jazzy's rosbag2 would say.
"""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HERE = os.path.dirname(os.path.abspath(__file__))
DOMAIN_ID = '91'
SECONDS = 2.0
TICK_S = 0.002                     # 500 Hz base tick

#: topic -> (type, qos name, every n ticks, or None for the hand-published ones)
PLAN = {
    'drone/attitude': ('sensor_msgs/msg/Imu', 'stream', 1),
    'control/attitude_thrust': ('sensor_msgs/msg/JointState', 'stream', 5),
    'estimator/odometry': ('nav_msgs/msg/Odometry', 'stream', 5),
    'mocap/quad/pose': ('geometry_msgs/msg/PoseStamped', 'stream', 10),
    'mocap/load/pose': ('geometry_msgs/msg/PoseStamped', 'stream', 10),
    'sim/ground_truth/extra': ('sensor_msgs/msg/JointState', 'stream', 20),
    '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', 'events', 250),
    'mission/state': ('std_msgs/msg/String', 'latched', None),
    'mission/reference': ('geometry_msgs/msg/PointStamped', 'latched', None),
    'mission/phase': ('std_msgs/msg/String', 'events', None),
    'drone/status': ('diagnostic_msgs/msg/DiagnosticStatus', 'latched', None),
}
STATES = ['Off', 'Idle', 'Hover']
#: Published volatile although config/recorder.yaml says latched, and only after the
#: recorder subscribed: the recorder has to notice and subscribe again.
LATE = ('mission/phase',)
PHASES = ['off', 'idle', 'taking_off', 'hovering']


def expected_fields(topic: str, i: int) -> dict:
    """The values of message i of a topic (flat dotted field names)."""
    sec, nsec = 1_700_000_000 + i // 7, (i * 1_234_567) % 1_000_000_000
    stamp = {'header.stamp.sec': sec, 'header.stamp.nanosec': nsec}
    a = 0.001 * i
    if topic == 'drone/attitude':
        c, s = math.cos(a / 2), math.sin(a / 2)
        return {**stamp, 'header.frame_id': 'base_link', 'orientation.x': s, 'orientation.y': 0.0,
                'orientation.z': 0.0, 'orientation.w': c, 'angular_velocity.x': a,
                'angular_velocity.y': -a, 'angular_velocity.z': 0.5,
                'orientation_covariance': [0.0] * 9,
                'linear_acceleration_covariance': [-1.0] + [0.0] * 8}
    if topic in ('control/attitude_thrust', 'sim/ground_truth/extra'):
        return {**stamp, 'header.frame_id': '',
                'name': ['thrust_n', 'phi_ref_rad', 'theta_ref_rad', 'yaw_ref_rad'],
                'position': [4.866 + a, -a, 2 * a, 0.0], 'velocity': [], 'effort': []}
    if topic == 'estimator/odometry':
        return {**stamp, 'header.frame_id': 'map', 'child_frame_id': 'quad',
                'pose.pose.position.x': a, 'pose.pose.position.y': 2 * a,
                'pose.pose.position.z': 1.0, 'twist.twist.linear.x': 0.25,
                'pose.covariance': [float(k) for k in range(36)]}
    if topic.startswith('mocap/'):
        off = 0.0 if 'quad' in topic else -1.12
        return {**stamp, 'header.frame_id': 'map', 'pose.position.x': a,
                'pose.position.y': -a, 'pose.position.z': 1.0 + off,
                'pose.orientation.w': 1.0}
    if topic == '/diagnostics':
        return {**stamp, 'status.name': f'sim: {i}', 'status.level': 1,
                'status.key': 'rate_hz', 'status.value': f'{50 + i}'}
    if topic == 'mission/state':
        return {'data': STATES[i]}
    if topic == 'mission/phase':
        return {'data': PHASES[i]}
    if topic == 'mission/reference':
        return {**stamp, 'header.frame_id': 'map', 'point.x': 1.0 + i, 'point.y': 0.5,
                'point.z': 1.0}
    if topic == 'drone/status':
        return {'name': 'drone', 'level': 0, 'message': f'link up {i}', 'key': 'armed',
                'value': 'false'}
    raise KeyError(topic)


# ---- the publisher process -----------------------------------------------------------


def _set(msg, dotted: str, value):
    *path, last = dotted.split('.')
    for p in path:
        msg = getattr(msg, p)
    setattr(msg, last, value)


def _fill(topic: str, cls, i: int):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    f = expected_fields(topic, i)
    msg = cls()
    if topic == '/diagnostics':
        msg.header.stamp.sec = f['header.stamp.sec']
        msg.header.stamp.nanosec = f['header.stamp.nanosec']
        msg.status = [DiagnosticStatus(level=bytes([f['status.level']]), name=f['status.name'],
                                       values=[KeyValue(key=f['status.key'],
                                                        value=f['status.value'])])]
        return msg
    if topic == 'drone/status':
        return cls(level=bytes([f['level']]), name=f['name'], message=f['message'],
                   values=[KeyValue(key=f['key'], value=f['value'])])
    for key, value in f.items():
        _set(msg, key, value)
    return msg


def _matched(node, topic: str, qos: str) -> bool:
    """A subscription whose request this publisher's offer satisfies exists."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    full = node.resolve_topic_name(topic)
    for info in node.get_subscriptions_info_by_topic(full):
        q = info.qos_profile
        if qos == 'stream' and q.reliability == ReliabilityPolicy.RELIABLE:
            continue
        if qos != 'latched' and q.durability == DurabilityPolicy.TRANSIENT_LOCAL:
            continue
        return True
    return False


def publish_main() -> None:
    """Publish PLAN, print 'COUNTS {json}' and exit (run with ``--publish``)."""
    import rclpy
    from slungload_ros.nodes.rosutil import import_type, named_qos
    rclpy.init()
    node = rclpy.create_node('roundtrip_publisher')

    def make(t):
        ty, q, _n = PLAN[t]
        return node.create_publisher(import_type(ty), t, named_qos(q)), import_type(ty)
    pubs = {t: make(t) for t in PLAN if t not in LATE}
    counts = {t: 0 for t in PLAN}

    def wait_matched(topics):
        deadline = time.monotonic() + 30.0
        while not all(_matched(node, t, PLAN[t][1]) for t in topics):
            if time.monotonic() > deadline:
                print('NO SUBSCRIBERS', {t: _matched(node, t, PLAN[t][1]) for t in topics},
                      flush=True)
                sys.exit(3)
            time.sleep(0.05)

    def send(topic):
        pub, cls = pubs[topic]
        pub.publish(_fill(topic, cls, counts[topic]))
        counts[topic] += 1
    send('mission/reference')            # before any recorder exists: latched delivery only
    print('STARTED', flush=True)
    wait_matched(list(pubs))
    # Created only now, after the recorder subscribed to it with the YAML's latched QoS.
    pubs.update({t: make(t) for t in LATE})
    wait_matched(list(LATE))
    time.sleep(0.5)                      # discovery settles on the recorder's side too
    n_ticks = int(round(SECONDS / TICK_S))
    t0 = time.monotonic()
    for k in range(n_ticks):
        for topic, (_ty, _q, every) in PLAN.items():
            if every and k % every == 0:
                send(topic)
        if k in (0, 300, 600):
            send('mission/state')
        if k in (0, 200, 400, 800):
            send('mission/phase')
        if k in (100, 900):
            send('drone/status')
        if k == 700:
            send('mission/reference')
        wait = t0 + (k + 1) * TICK_S - time.monotonic()
        if wait > 0:
            time.sleep(wait)
    time.sleep(1.0)                      # let the last best-effort samples arrive
    print('COUNTS ' + json.dumps(counts), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


# ---- the test ------------------------------------------------------------------------


def _env():
    return dict(os.environ, ROS_DOMAIN_ID=DOMAIN_ID, PYTHONPATH=ROOT)


def _get(msg, dotted):
    for p in dotted.split('.'):
        msg = getattr(msg, p)
    return msg


def _compare(topic, msg, want):
    if topic == '/diagnostics':
        st = msg.status[0]
        got = {'header.stamp.sec': msg.header.stamp.sec,
               'header.stamp.nanosec': msg.header.stamp.nanosec, 'status.name': st.name,
               'status.level': int(st.level), 'status.key': st.values[0].key,
               'status.value': st.values[0].value}
        assert got == want
        return
    if topic == 'drone/status':
        got = {'name': msg.name, 'level': int(msg.level), 'message': msg.message,
               'key': msg.values[0].key, 'value': msg.values[0].value}
        assert got == want
        return
    for key, value in want.items():
        got = _get(msg, key)
        if isinstance(value, list):
            got = list(got.tolist() if hasattr(got, 'tolist') else got)
        assert got == value, (topic, key, got, value)


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    bag = str(tmp_path_factory.mktemp('roundtrip') / 'flight_bag')
    pub = subprocess.Popen([sys.executable, os.path.abspath(__file__), '--publish'], cwd=ROOT,
                           env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    assert pub.stdout.readline().strip() == 'STARTED', pub.stderr.read()
    time.sleep(1.0)                      # the latched reference was published long before
    rec = subprocess.Popen([sys.executable, '-m', 'slungload_ros.nodes.recorder_node',
                            '--ros-args', '--params-file',
                            os.path.join(ROOT, 'config', 'recorder.yaml'),
                            '-p', f'output:={bag}', '-p', 'storage:=mcap'],
                           cwd=ROOT, env=_env(), stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    try:
        out, err = pub.communicate(timeout=60)
        assert pub.returncode == 0, out + err
        counts = json.loads(out.split('COUNTS ', 1)[1])
        rec.send_signal(signal.SIGINT)
        log, _ = rec.communicate(timeout=30)
    finally:
        for p in (pub, rec):
            if p.poll() is None:
                p.kill()
                p.communicate()
    assert rec.returncode == 0, log
    return bag, counts, log


def test_every_topic_recorded_with_exact_counts_and_types(recorded):
    from slungload_ros.io.bag import read_bag
    bag, counts, log = recorded
    data = read_bag(bag)
    for topic, (msgtype, _q, _n) in PLAN.items():
        full = topic if topic.startswith('/') else '/' + topic
        assert full in data, (topic, sorted(data), log)
        assert len(data[full]) == counts[topic], (topic, len(data[full]), counts[topic], log)
    assert counts['drone/attitude'] == 1000
    assert counts['mission/reference'] == 2
    # A volatile publisher on a topic configured latched: subscribed again, nothing lost.
    assert 'subscribing again' in log and '/mission/phase' in log


def test_contents_round_trip_field_by_field(recorded):
    from slungload_ros.io.bag import read_bag
    bag, counts, _log = recorded
    data = read_bag(bag)
    for topic in PLAN:
        full = topic if topic.startswith('/') else '/' + topic
        times = [t for t, _ in data[full]]
        assert times == sorted(times)
        for i, (_t, msg) in enumerate(data[full]):
            _compare(topic, msg, expected_fields(topic, i))


def test_receive_times_follow_the_publish_rate(recorded):
    from slungload_ros.io.bag import read_bag
    bag, _counts, _log = recorded
    t = np.array([t for t, _ in read_bag(bag, ['/drone/attitude'])['/drone/attitude']]) * 1e-9
    rate = (t.size - 1) / (t[-1] - t[0])
    assert 400.0 < rate < 520.0
    assert abs(time.time() - t[-1]) < 120.0          # epoch receive times, not stamps


def test_metadata_is_what_jazzy_rosbag2_writes(recorded):
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import MessageDefinitionFormat
    from pathlib import Path
    from slungload_ros.io.bag import jazzy_typestore
    bag, counts, _log = recorded
    with open(os.path.join(bag, 'metadata.yaml')) as fh:
        meta = yaml.safe_load(fh)['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == [os.path.basename(bag) + '.mcap']
    assert os.path.isfile(os.path.join(bag, meta['relative_file_paths'][0]))
    topics = {e['topic_metadata']['name']: e for e in meta['topics_with_message_count']}
    store = jazzy_typestore()
    for topic, (msgtype, qos, _n) in PLAN.items():
        full = topic if topic.startswith('/') else '/' + topic
        tm = topics[full]['topic_metadata']
        assert tm['type'] == msgtype
        assert tm['serialization_format'] == 'cdr'
        assert tm['type_description_hash'] == store.hash_rihs01(msgtype)
        assert topics[full]['message_count'] == counts[topic]
        offered = tm['offered_qos_profiles']
        # /diagnostics also has the recorder's own status publisher (kept out of the bag).
        assert len(offered) == (2 if full == '/diagnostics' else 1), (topic, offered)
        want_rel = 'best_effort' if qos == 'stream' else 'reliable'
        want_dur = 'transient_local' if qos == 'latched' else 'volatile'
        assert (offered[0]['reliability'], offered[0]['durability']) == (want_rel, want_dur)
        # Discovery does not announce history and depth; rosbag2 writes them so too.
        assert (offered[0]['history'], offered[0]['depth']) == ('unknown', 0)
        assert offered[0]['liveliness'] == 'automatic'
    assert meta['message_count'] == sum(counts.values())
    # Contract topics nobody published are listed with zero messages, as ros2 bag does.
    assert topics['/estimator/state']['message_count'] == 0
    with AnyReader([Path(bag)]) as reader:
        for c in reader.connections:
            assert c.msgdef.format == MessageDefinitionFormat.MSG
            assert c.msgdef.data.strip(), c.topic
        imu = [c for c in reader.connections if c.topic == '/drone/attitude'][0]
        assert 'geometry_msgs/Quaternion orientation' in imu.msgdef.data
        assert reader.message_count == sum(counts.values())


if __name__ == '__main__' and '--publish' in sys.argv:
    sys.path.insert(0, ROOT)
    publish_main()
