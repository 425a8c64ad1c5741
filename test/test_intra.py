"""The intra-process path of the composed chain (nodes/intra.py), in-process (tier 2).

Two nodes of one process on an IntraBus, and a probe node that observes over DDS as the
mission or a recorder would.
"""

import threading
import time

import pytest

ENV = {'ROS_DOMAIN_ID': '178', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}


class _LinkNode:
    """A bare node with the link calls (built lazily: rclpy is imported by the fixture)."""

    @staticmethod
    def make(name, ctx, ns, bus):
        from rclpy.node import Node
        from slungload_ros.nodes.intra import LinkNodeMixin

        class Bare(LinkNodeMixin, Node):
            pass
        return Bare(name, context=ctx, namespace=ns, intra=bus)


def _state(i):
    from sensor_msgs.msg import JointState
    m = JointState()
    m.name = ['k']
    m.position = [float(i)]
    return m


def _spin_until(executor, predicate, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


class _Rig:
    """Two link nodes on ``bus`` and a DDS probe, in a namespace of their own."""

    def __init__(self, ros, bus, ns, names=('sender', 'receiver')):
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        self.nodes = [_LinkNode.make(n, ros, ns, bus) for n in names]
        self.probe = Node('probe', context=ros, namespace=ns)
        self.ex = SingleThreadedExecutor(context=ros)
        for n in self.nodes + [self.probe]:
            self.ex.add_node(n)

    def close(self):
        self.ex.shutdown()
        for n in self.nodes + [self.probe]:
            n.destroy_node()


@pytest.fixture
def rig(ros):
    from slungload_ros.nodes.intra import IntraBus
    rig_id = rig.count = getattr(rig, 'count', 0) + 1
    bus = IntraBus()
    r = _Rig(ros, bus, f'/intra{rig_id}')
    yield (bus, *r.nodes, r.probe, r.ex)
    r.close()


def test_a_message_reaches_the_process_at_once_and_the_observer_over_dds(rig):
    from sensor_msgs.msg import JointState
    from slungload_ros.nodes.qos import STREAM, profile
    bus, a, b, probe, ex = rig
    got = []
    b.create_link_subscription(JointState, 'estimator/state',
                               lambda m: got.append((m, threading.get_ident())), STREAM)
    seen = []
    # Deep enough to hold every sample until the probe spins.
    probe.create_subscription(JointState, 'estimator/state', seen.append, profile(100))
    pub = a.create_link_publisher(JointState, 'estimator/state', STREAM)
    # The receiver has no DDS reader: only the probe's is matched.
    assert _spin_until(ex, lambda: pub.publisher.get_subscription_count() == 1)
    assert pub.get_subscription_count() == 2
    bus.open()
    sent = [_state(i) for i in range(20)]
    for m in sent:
        pub.publish(m)
        time.sleep(0.002)
    # In the process: the same objects, in order, in the publisher's thread, before any spin.
    assert [m for m, _ in got] == sent
    assert {t for _, t in got} == {threading.get_ident()}
    # Outside: every one of them over DDS, decoded to equal values.
    assert _spin_until(ex, lambda: len(seen) == len(sent))
    assert [m.position[0] for m in seen] == [float(i) for i in range(20)]


def test_nothing_is_delivered_in_the_process_before_the_bus_opens(rig):
    from sensor_msgs.msg import JointState
    from slungload_ros.nodes.qos import STREAM
    bus, a, b, _probe, _ex = rig
    got = []
    b.create_link_subscription(JointState, 'control/attitude_thrust', got.append, STREAM)
    pub = a.create_link_publisher(JointState, 'control/attitude_thrust', STREAM)
    pub.publish(_state(1))
    assert got == [] and bus.closed_drops == 1
    bus.open()
    pub.publish(_state(2))
    assert [m.position[0] for m in got] == [2.0]
    bus.close()
    pub.publish(_state(3))
    assert len(got) == 1 and bus.closed_drops == 2


def test_a_polled_queue_keeps_the_newest_depth_messages_oldest_first(rig):
    from sensor_msgs.msg import Imu
    from slungload_ros.nodes.polled import POLLED, take_queued
    from slungload_ros.nodes.qos import STREAM
    bus, a, b, _probe, _ex = rig
    q = b.create_link_subscription(Imu, 'drone/attitude', None, POLLED, polled=True)
    assert q.depth == POLLED.depth
    pub = a.create_link_publisher(Imu, 'drone/attitude', STREAM)
    bus.open()
    sent = []
    for i in range(POLLED.depth + 7):
        m = Imu()
        m.orientation.w = float(i)
        sent.append(m)
        pub.publish(m)
    assert q.dropped == 7
    first = take_queued(q, limit=10)
    assert [m for m, _ in first] == sent[7:17]
    now = time.time_ns()
    assert all(0 < info['received_timestamp'] <= now for _, info in first)
    rest = take_queued(q)
    assert [m for m, _ in rest] == sent[17:]
    assert take_queued(q) == []


def test_a_callback_that_raises_is_counted_and_the_next_receiver_still_served(rig):
    from sensor_msgs.msg import JointState
    from slungload_ros.nodes.qos import STREAM
    bus, a, b, _probe, _ex = rig

    def broken(_msg):
        raise ValueError('bad estimate')
    got = []
    b.create_link_subscription(JointState, 'estimator/state', broken, STREAM)
    b.create_link_subscription(JointState, 'estimator/state', got.append, STREAM)
    pub = a.create_link_publisher(JointState, 'estimator/state', STREAM)
    bus.open()
    for i in range(3):
        pub.publish(_state(i))
    assert len(got) == 3
    assert bus.failures == {f'{a.get_namespace()}/estimator/state': 3}


def test_a_publisher_outside_the_process_is_named_and_a_destroyed_node_leaves_the_bus(rig):
    from sensor_msgs.msg import JointState
    from slungload_ros.nodes.qos import STREAM
    bus, a, b, probe, ex = rig
    got = []
    b.create_link_subscription(JointState, 'control/attitude_thrust', got.append, STREAM)
    a.create_link_publisher(JointState, 'control/attitude_thrust', STREAM)
    topic = f'{a.get_namespace()}/control/attitude_thrust'
    assert bus.foreign_publishers(a) == {}
    probe.create_publisher(JointState, 'control/attitude_thrust', STREAM)
    assert _spin_until(ex, lambda: bus.foreign_publishers(a) == {topic: 1})
    b.destroy_node()
    assert bus.subscribers(topic) == ()


def test_without_a_bus_the_same_calls_make_plain_dds_entities(ros):
    from rclpy.node import Node
    from rclpy.publisher import Publisher
    from rclpy.subscription import Subscription
    from sensor_msgs.msg import Imu
    from slungload_ros.nodes.intra import LinkNodeMixin
    from slungload_ros.nodes.polled import POLLED, PolledGroup
    from slungload_ros.nodes.qos import STREAM

    class Bare(LinkNodeMixin, Node):
        pass
    node = Bare('alone', context=ros, namespace='/intra_alone')
    try:
        pub = node.create_link_publisher(Imu, 'drone/attitude', STREAM)
        sub = node.create_link_subscription(Imu, 'drone/attitude', None, POLLED, polled=True)
        assert isinstance(pub, Publisher) and isinstance(sub, Subscription)
        assert isinstance(sub.callback_group, PolledGroup)
    finally:
        node.destroy_node()


def test_deferred_copies_wait_for_a_command_then_reach_the_observer_in_order(ros):
    from sensor_msgs.msg import Imu, JointState
    from slungload_ros.nodes.intra import IntraBus
    from slungload_ros.nodes.qos import STREAM, profile
    bus = IntraBus(defer_limit=8)
    r = _Rig(ros, bus, '/intra_defer', ('bridge', 'ctl'))
    (bridge, ctl), probe, ex = r.nodes, r.probe, r.ex
    try:
        got = []
        probe.create_subscription(Imu, 'drone/attitude',
                                  lambda m: got.append(m.orientation.w), profile(100))
        att = bridge.create_link_publisher(Imu, 'drone/attitude', STREAM)
        cmd = ctl.create_link_publisher(JointState, 'control/attitude_thrust', STREAM)
        assert _spin_until(ex, lambda: att.publisher.get_subscription_count() == 1)
        bus.open()
        for i in range(5):
            m = Imu()
            m.orientation.w = float(i)
            att.publish(m)
        # Nothing on DDS before a command has gone out.
        _spin_until(ex, lambda: bool(got), timeout_s=0.5)
        assert got == [] and bus.waiting == 5
        cmd.publish(_state(0))
        assert bus.waiting == 0
        assert _spin_until(ex, lambda: len(got) == 5)
        assert got == [0.0, 1.0, 2.0, 3.0, 4.0]
        # Without commands, the limit sends them: never more than defer_limit wait.
        for i in range(5, 5 + 8):
            m = Imu()
            m.orientation.w = float(i)
            att.publish(m)
        assert bus.waiting == 0
        assert _spin_until(ex, lambda: len(got) == 13)
        assert got == [float(i) for i in range(13)]
        # The flush that the chain's timer calls sends what waits.
        m = Imu()
        m.orientation.w = 13.0
        att.publish(m)
        assert bus.waiting == 1 and bus.flush_deferred() == 1
        assert _spin_until(ex, lambda: len(got) == 14)
    finally:
        r.close()
