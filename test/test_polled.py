"""Polled subscriptions in-process (tier 2): never run by the executor, read in order, no loss."""

import time

import pytest

ENV = {'ROS_DOMAIN_ID': '174', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}


@pytest.fixture
def rig(ros):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    node = rclpy.create_node('polled_probe', namespace='/polled', context=ros)
    executor = SingleThreadedExecutor(context=ros)
    executor.add_node(node)
    yield node, executor
    executor.remove_node(node)
    node.destroy_node()


def spin_for(executor, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)


def test_executor_never_runs_a_polled_subscription_and_take_gets_all_in_order(rig):
    from sensor_msgs.msg import Imu
    from slungload_ros.nodes.polled import POLLED, PolledGroup, receive_time_s, take_queued
    from slungload_ros.nodes.qos import STREAM
    node, executor = rig
    called = []
    sub = node.create_subscription(Imu, 'attitude', lambda m: called.append(m), POLLED,
                                   callback_group=PolledGroup())
    pub = node.create_publisher(Imu, 'attitude', STREAM)
    deadline = time.monotonic() + 5.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        spin_for(executor, 0.05)
    t0 = time.time()
    n = 60  # more than the sensor-data depth of 5, fewer than POLLED's 100
    for k in range(n):
        msg = Imu()
        msg.header.stamp.sec = k
        pub.publish(msg)
    spin_for(executor, 0.3)
    t1 = time.time()
    assert called == []
    got = take_queued(sub)
    assert [m.header.stamp.sec for m, _ in got] == list(range(n))
    times = [receive_time_s(info, -1.0) for _, info in got]
    assert all(t0 - 0.01 <= t <= t1 for t in times)
    assert times == sorted(times)
    assert take_queued(sub) == []


def test_take_respects_the_limit_and_a_destroyed_subscription_yields_nothing(rig):
    from std_msgs.msg import String
    from slungload_ros.nodes.polled import POLLED, PolledGroup, receive_time_s, take_queued
    node, executor = rig
    sub = node.create_subscription(String, 'text', lambda m: None, POLLED,
                                   callback_group=PolledGroup())
    pub = node.create_publisher(String, 'text', POLLED)
    deadline = time.monotonic() + 5.0
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        spin_for(executor, 0.05)
    for k in range(10):
        pub.publish(String(data=str(k)))
    spin_for(executor, 0.2)
    first = take_queued(sub, limit=4)
    rest = take_queued(sub)
    assert [m.data for m, _ in first + rest] == [str(k) for k in range(10)]
    assert len(first) == 4
    node.destroy_subscription(sub)
    assert take_queued(sub) == []
    assert receive_time_s({}, 12.5) == 12.5
    assert receive_time_s(None, 3.0) == 3.0


def test_graph_profiles_come_from_one_builder():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    from slungload_ros.nodes.polled import POLLED, POLLED_DEEP
    from slungload_ros.nodes.qos import EVENTS, LATCHED, STREAM
    assert (POLLED.depth, POLLED_DEEP.depth, LATCHED.depth, EVENTS.depth) == (100, 2000, 1, 10)
    assert STREAM.depth == 5 and STREAM.history == HistoryPolicy.KEEP_LAST
    for q in (STREAM, POLLED, POLLED_DEEP):
        assert q.reliability == ReliabilityPolicy.BEST_EFFORT
        assert q.durability == DurabilityPolicy.VOLATILE
    assert LATCHED.reliability == EVENTS.reliability == ReliabilityPolicy.RELIABLE
    assert LATCHED.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert EVENTS.durability == DurabilityPolicy.VOLATILE


def test_adapted_profile_is_reliable_or_latched_only_when_every_publisher_is():
    from types import SimpleNamespace
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from slungload_ros.nodes.qos import LATCHED, STREAM
    from slungload_ros.nodes.rosutil import adapt_qos
    q = adapt_qos([SimpleNamespace(qos_profile=LATCHED)] * 2, depth=10)
    assert q.reliability == ReliabilityPolicy.RELIABLE
    assert q.durability == DurabilityPolicy.TRANSIENT_LOCAL and q.depth == 10
    q = adapt_qos([SimpleNamespace(qos_profile=LATCHED), SimpleNamespace(qos_profile=STREAM)])
    assert q.reliability == ReliabilityPolicy.BEST_EFFORT
    assert q.durability == DurabilityPolicy.VOLATILE
    assert adapt_qos([]).reliability == ReliabilityPolicy.RELIABLE
