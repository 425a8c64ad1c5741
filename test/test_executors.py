"""GraphExecutor in-process (tier 2): inline callbacks run in the spinning thread, and keep
running while a blocking callback of another group holds a pool thread."""

import threading
import time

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


def _config(tmp_path, body):
    (tmp_path / 'scheduling.yaml').write_text(body)
    return str(tmp_path)


def test_scheduling_parameters_come_from_yaml_are_read_only_and_overridable(ros, tmp_path):
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from slungload_ros.nodes.executors import configure_scheduling
    d = _config(tmp_path, 'probe_sched:\n  ros__parameters:\n'
                '    scheduling: {policy: other, priority: 0, nice: 3}\n')
    # The override wins over the file, as a --params-file or -p would.
    node = Node('probe_sched', context=ros,
                parameter_overrides=[Parameter('scheduling.nice', value=0)])
    try:
        result = configure_scheduling(node, 'probe_sched', config_dir=d)
        assert result.ok and result.request.nice == 0 and result.policy == 'other'
        assert node.get_parameter('scheduling.policy').value == 'other'
        desc = node.describe_parameter('scheduling.priority')
        assert desc.read_only
        assert (desc.integer_range[0].from_value, desc.integer_range[0].to_value) == (0, 99)
        res = node.set_parameters([Parameter('scheduling.nice', value=5)])[0]
        assert not res.successful and 'read-only' in res.reason
    finally:
        node.destroy_node()


def test_a_scheduling_section_without_keys_means_time_sharing(ros, tmp_path):
    from rclpy.node import Node
    from slungload_ros.nodes.executors import configure_scheduling
    d = _config(tmp_path, 'someone_else:\n  ros__parameters:\n'
                '    scheduling: {policy: fifo, priority: 50, nice: 0}\n')
    node = Node('probe_sched2', context=ros)
    try:
        result = configure_scheduling(node, 'probe_sched2', config_dir=d)
        assert result.ok and result.threads == 0
        assert [node.get_parameter(f'scheduling.{k}').value
                for k in ('policy', 'priority', 'nice')] == ['other', 0, 0]
    finally:
        node.destroy_node()


def test_invalid_scheduling_yaml_is_a_parameter_error(ros, tmp_path):
    import pytest
    from rclpy.node import Node
    from slungload_ros.core.errors import ParameterError
    from slungload_ros.nodes.executors import configure_scheduling
    for body, words in (('{policy: fast, priority: 0, nice: 0}', 'expected one of'),
                        ('{policy: fifo, priority: 0, nice: 0}', '1..99'),
                        ('{policy: other, priority: 0, nice: 40}', 'scheduling.nice')):
        d = _config(tmp_path, f'probe_sched3:\n  ros__parameters:\n    scheduling: {body}\n')
        node = Node('probe_sched3', context=ros)
        try:
            with pytest.raises(ParameterError) as err:
                configure_scheduling(node, 'probe_sched3', config_dir=d)
            assert 'scheduling.' in str(err.value) and words in str(err.value), err.value
        finally:
            node.destroy_node()
