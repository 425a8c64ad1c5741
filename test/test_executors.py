"""Executors in-process (tier 2): GraphExecutor's inline callbacks run in the spinning thread,
and keep running while a blocking callback of another group holds a pool thread;
BoundedEventsExecutor serves timers, subscriptions and services without ever waiting
unbounded, and the nodes it would break refuse it."""

import threading
import time

import pytest

ENV = {'ROS_DOMAIN_ID': '175', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}


def test_inline_group_runs_in_the_spinning_thread_beside_a_blocked_pool_callback(ros):
    import rclpy
    from rclpy.callback_groups import ReentrantCallbackGroup
    from std_msgs.msg import Int32
    from std_srvs.srv import Trigger
    from slungload_ros.nodes.executors import GraphExecutor, InlineCallbackGroup
    from slungload_ros.nodes.qos import EVENTS
    node = rclpy.create_node('inline_probe', namespace='/exec', context=ros)
    executor = GraphExecutor(num_threads=2, context=ros)
    executor.add_node(node)
    release = threading.Event()
    inline_threads, got, blocked_in = set(), [], []

    def on_msg(msg):
        inline_threads.add(threading.get_ident())
        got.append(msg.data)

    def on_call(_req, res):
        blocked_in.append(threading.get_ident())
        release.wait(5.0)  # an arm waiting for its ACK
        res.success = True
        return res

    node.create_subscription(Int32, 'value', on_msg, EVENTS,
                             callback_group=InlineCallbackGroup())
    node.create_service(Trigger, 'slow', on_call, callback_group=ReentrantCallbackGroup())
    pub = node.create_publisher(Int32, 'value', EVENTS)
    client = node.create_client(Trigger, 'slow')
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + 5.0
        while not blocked_in and time.monotonic() < deadline:
            time.sleep(0.01)
        assert blocked_in, 'the service callback never started'
        for k in range(20):
            pub.publish(Int32(data=k))
            time.sleep(0.005)
        deadline = time.monotonic() + 5.0
        while len(got) < 20 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got == list(range(20))       # delivered while the service is still blocked
        assert not future.done()
        assert inline_threads == {spinner.ident}
        assert spinner.ident not in blocked_in
        release.set()
        deadline = time.monotonic() + 5.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert future.done() and future.result().success
    finally:
        release.set()
        executor.shutdown()
        node.destroy_node()
        spinner.join(timeout=5.0)


def test_shutdown_waits_for_a_running_callback_before_the_node_goes(ros):
    import rclpy
    from std_msgs.msg import Int32
    from slungload_ros.nodes.executors import GraphExecutor
    from slungload_ros.nodes.qos import EVENTS
    node = rclpy.create_node('shutdown_probe', namespace='/exec', context=ros)
    executor = GraphExecutor(num_threads=2, context=ros)
    executor.add_node(node)
    pub = node.create_publisher(Int32, 'echo', EVENTS)
    started, ended, failures = threading.Event(), threading.Event(), []

    def on_tick():
        if started.is_set():
            return
        started.set()
        time.sleep(0.3)     # a callback in flight when the shutdown comes
        try:
            pub.publish(Int32(data=1))  # uses the node: fails if it is already destroyed
        except Exception as exc:  # noqa: BLE001 - recorded for the assertion
            failures.append(exc)
        ended.set()
    node.create_timer(0.01, on_tick)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        assert started.wait(5.0)
        t0 = time.monotonic()
        assert executor.shutdown(timeout_sec=5.0) is True
        assert ended.is_set() and time.monotonic() - t0 < 1.0
    finally:
        node.destroy_node()
        spinner.join(timeout=5.0)
    assert failures == []


def test_shutdown_gives_up_after_its_timeout(ros):
    import rclpy
    from slungload_ros.nodes.executors import GraphExecutor
    node = rclpy.create_node('shutdown_timeout_probe', namespace='/exec', context=ros)
    executor = GraphExecutor(num_threads=2, context=ros)
    executor.add_node(node)
    started, release = threading.Event(), threading.Event()

    def on_tick():
        if not started.is_set():
            started.set()
            release.wait(5.0)   # an arm that never gets its ACK
    node.create_timer(0.01, on_tick)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        assert started.wait(5.0)
        t0 = time.monotonic()
        assert executor.shutdown(timeout_sec=0.2) is False
        assert 0.15 < time.monotonic() - t0 < 4.0
    finally:
        release.set()
        spinner.join(timeout=5.0)
        node.destroy_node()


def test_scheduling_defaults_come_from_the_schema_are_read_only_and_overridable(ros):
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from slungload_ros.nodes.executors import configure_scheduling
    # The recorder's defaults (other, 0, nice 10); the override wins, as -p would.
    node = Node('probe_sched', context=ros,
                parameter_overrides=[Parameter('scheduling.nice', value=0)])
    try:
        result = configure_scheduling(node, 'recorder')
        assert result.ok and result.request.nice == 0 and result.policy == 'other'
        assert node.get_parameter('scheduling.policy').value == 'other'
        desc = node.describe_parameter('scheduling.priority')
        assert desc.read_only
        assert (desc.integer_range[0].from_value, desc.integer_range[0].to_value) == (0, 99)
        res = node.set_parameters([Parameter('scheduling.nice', value=5)])[0]
        assert not res.successful and 'read-only' in res.reason
    finally:
        node.destroy_node()


def test_a_reader_without_scheduling_defaults_means_time_sharing(ros):
    from rclpy.node import Node
    from slungload_ros.nodes.executors import configure_scheduling
    node = Node('probe_sched2', context=ros)
    try:
        result = configure_scheduling(node, 'teleop')
        assert result.ok and result.threads == 0
        assert [node.get_parameter(f'scheduling.{k}').value
                for k in ('policy', 'priority', 'nice')] == ['other', 0, 0]
    finally:
        node.destroy_node()


def test_invalid_scheduling_values_are_a_parameter_error(ros):
    import pytest
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from slungload_ros.core.errors import ParameterError
    from slungload_ros.nodes.executors import configure_scheduling
    for values, words in (({'policy': 'fast'}, 'expected one of'),
                          ({'policy': 'fifo', 'priority': 0}, '1..99'),
                          ({'nice': 40}, 'scheduling.nice'),
                          ({'executor': 'fast'}, 'expected one of default, events')):
        node = Node('probe_sched3', context=ros, parameter_overrides=[
            Parameter(f'scheduling.{k}', value=v) for k, v in values.items()])
        try:
            with pytest.raises(ParameterError) as err:
                configure_scheduling(node, 'teleop')
            assert 'scheduling.' in str(err.value) and words in str(err.value), err.value
        finally:
            node.destroy_node()


def test_bounded_events_executor_serves_timers_subscriptions_and_services(ros):
    import rclpy
    from std_msgs.msg import Int32
    from std_srvs.srv import Trigger
    from slungload_ros.nodes.executors import BoundedEventsExecutor
    from slungload_ros.nodes.qos import EVENTS
    node = rclpy.create_node('events_probe', namespace='/exec', context=ros)
    executor = BoundedEventsExecutor(context=ros)
    executor.add_node(node)
    ticks, got, threads = [], [], set()

    def on_call(_req, res):
        res.success, res.message = True, 'served'
        return res
    node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    node.create_subscription(Int32, 'events_value',
                             lambda m: (got.append(m.data), threads.add(threading.get_ident())),
                             EVENTS)
    node.create_service(Trigger, 'events_slow', on_call)
    pub = node.create_publisher(Int32, 'events_value', EVENTS)
    client = node.create_client(Trigger, 'events_slow')
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        assert client.wait_for_service(timeout_sec=5.0)
        n0 = len(ticks)
        time.sleep(1.0)
        assert len(ticks) - n0 >= 70         # a 100 Hz timer, on a busy 2-core machine
        for k in range(50):
            pub.publish(Int32(data=k))
            time.sleep(0.002)
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + 5.0
        while (len(got) < 50 or not future.done()) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got == list(range(50))        # reliable, in order, none lost
        assert threads == {spinner.ident}
        assert future.done() and future.result().message == 'served'
    finally:
        t0 = time.monotonic()
        assert executor.shutdown(timeout_sec=2.0) is True
        spinner.join(timeout=5.0)
        node.destroy_node()
    assert not spinner.is_alive() and time.monotonic() - t0 < 2.0


def test_bounded_events_executor_never_waits_unbounded_nor_busy(ros):
    import rclpy
    from slungload_ros.nodes.executors import EVENTS_SLICE_S, BoundedEventsExecutor
    node = rclpy.create_node('events_idle_probe', namespace='/exec', context=ros)
    executor = BoundedEventsExecutor(context=ros)
    executor.add_node(node)
    try:
        # rclpy's "forever" (None): unbounded, the wheel's executor keeps a core busy and
        # never returns; here it returns after a slice, having slept.
        for timeout in (None, -1.0, 10.0):
            w0, c0 = time.monotonic(), time.process_time()
            executor.spin_once(timeout_sec=timeout)
            wall, cpu = time.monotonic() - w0, time.process_time() - c0
            assert wall < EVENTS_SLICE_S + 0.5, (timeout, wall)
            assert cpu < 0.5 * max(wall, 0.01), (timeout, wall, cpu)
        w0 = time.monotonic()
        executor.spin_once(timeout_sec=0.01)
        assert time.monotonic() - w0 < 0.2
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()


def test_events_are_refused_by_polled_subscriptions_and_guard_conditions(ros):
    import rclpy
    from std_msgs.msg import Int32
    from slungload_ros.nodes.executors import events_refusal
    from slungload_ros.nodes.polled import POLLED, PolledGroup
    from slungload_ros.nodes.qos import STREAM
    plain = rclpy.create_node('refusal_plain', namespace='/exec', context=ros)
    polled = rclpy.create_node('refusal_polled', namespace='/exec', context=ros)
    guarded = rclpy.create_node('refusal_guard', namespace='/exec', context=ros)
    try:
        plain.create_subscription(Int32, 'streamed', lambda m: None, STREAM)
        plain.create_timer(0.1, lambda: None)
        assert events_refusal(plain) is None
        polled.create_subscription(Int32, 'sampled', lambda m: None, POLLED,
                                   callback_group=PolledGroup())
        why = events_refusal(polled)
        assert '/exec/sampled' in why and 'PolledGroup' in why
        guarded.create_guard_condition(lambda: None)
        assert 'guard conditions' in events_refusal(guarded)
    finally:
        for node in (plain, polled, guarded):
            node.destroy_node()


def test_bounded_events_executor_shutdown_detaches_and_is_idempotent(ros):
    import rclpy
    from slungload_ros.nodes.executors import BoundedEventsExecutor
    node = rclpy.create_node('events_shutdown_probe', namespace='/exec', context=ros)
    executor = BoundedEventsExecutor(context=ros)
    assert executor.add_node(node) is not False
    assert list(executor.get_nodes()) == [node]
    ticks = []
    node.create_timer(0.01, lambda: ticks.append(1))
    executor.spin_once(timeout_sec=0.05)
    try:
        # The C++ executor goes with the first shutdown, while the node still exists.
        assert executor.shutdown(timeout_sec=1.0) is True
        assert list(executor.get_nodes()) == []
        assert executor.shutdown(timeout_sec=1.0) is True
        assert executor.add_node(node) is False
        executor.wake()
        executor.remove_node(node)
        n = len(ticks)
        t0 = time.monotonic()
        executor.spin_once(timeout_sec=0.2)
        assert time.monotonic() - t0 < 0.1 and len(ticks) == n    # nothing runs any more
    finally:
        node.destroy_node()


def test_a_requested_interrupt_ends_the_spin_after_the_running_callback(ros):
    import rclpy
    from slungload_ros.nodes.executors import EVENTS_SLICE_S, BoundedEventsExecutor
    node = rclpy.create_node('events_interrupt_probe', namespace='/exec', context=ros)
    executor = BoundedEventsExecutor(context=ros)
    executor.add_node(node)
    done = []

    def tick():
        # What a signal handler does when the signal lands in a callback.
        executor.request_interrupt('SIGTERM')
        done.append(time.monotonic())
    node.create_timer(0.01, tick)
    try:
        t0 = time.monotonic()
        with pytest.raises(KeyboardInterrupt, match='SIGTERM'):
            executor.spin()
        assert done and time.monotonic() - t0 < EVENTS_SLICE_S + 1.0
        executor.spin_once(timeout_sec=0.0)     # asked once, raised once
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
