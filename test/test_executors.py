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
