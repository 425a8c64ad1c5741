"""Tier 2: the `slungload fly` probe times mission events by their publication, not its receipt.

The probe runs time-shared; behind two real-time graphs it received a phase change two seconds
late, and the delivery error it then reported (1.4 m) came from the return leg. A transition
read a second after it was published must carry the publication time, and none is lost.
"""

import os
import time

import pytest

ENV = {'ROS_DOMAIN_ID': '176', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


@pytest.fixture
def env():
    saved = {k: os.environ.get(k) for k in ENV}
    os.environ.update(ENV)
    yield
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _transition(node, state, phase):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from slungload_ros.io.transition_msg import STATUS_NAME, transition_values
    msg = DiagnosticArray()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.status = [DiagnosticStatus(name=STATUS_NAME, message=f'{state}: {phase}', values=[
        KeyValue(key=k, value=v) for k, v in transition_values(state, phase)])]
    return msg


def test_a_late_read_transition_keeps_its_publication_time(env):
    """mission/transitions as the mission node publishes it (its QoS, its message): a probe
    that joins a second late gets the newest transition of before its start, at its stamp,
    and then every change, however close together; a deep late reader (the recorder) gets
    every one in order."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from slungload_ros.nodes.qos import TRANSITIONS, profile
    from slungload_ros.tools.fly_cmd import _Probe

    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, domain_id=int(ENV['ROS_DOMAIN_ID']))
    node = rclpy.create_node('mission', context=ctx, namespace='/probe_test')
    pub = node.create_publisher(DiagnosticArray, 'mission/transitions', TRANSITIONS)
    probe = None
    try:
        before = [('Off', 'off'), ('Idle', 'landed'), ('Hover', 'hovering')]
        for state, phase in before:
            pub.publish(_transition(node, state, phase))
        t_pub = time.time()
        pub.publish(_transition(node, 'Auto', 'waypoint 2/3'))
        time.sleep(1.0)
        probe = _Probe(int(ENV['ROS_DOMAIN_ID']), '/probe_test')
        got = []
        deep = node.create_subscription(
            DiagnosticArray, 'mission/transitions', lambda m: got.append(m.status[0].message),
            profile(1000, reliable=True, latched=True))
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        end = time.monotonic() + 10.0
        while time.monotonic() < end and not (probe.rec.phases and probe.rec.states
                                              and len(got) == 4):
            executor.spin_once(timeout_sec=0.05)
        t_read = time.time()
        assert probe.rec.phases and probe.rec.states, 'the latched transitions never arrived'
        (t_phase, phase), = probe.rec.phases
        (t_state, state), = probe.rec.states
        assert (phase, state) == ('waypoint 2/3', 'Auto')
        assert t_read - t_pub > 1.0
        assert abs(t_phase - t_pub) < 0.1 and abs(t_state - t_pub) < 0.1
        assert got == ['Off: off', 'Idle: landed', 'Hover: hovering', 'Auto: waypoint 2/3']
        # A burst: the probe keeps every change, and the state only when it changes.
        after = [('Auto', 'waypoint 3/3'), ('Auto', 'holding'), ('Idle', 'landing'),
                 ('Idle', 'landed')]
        for state, phase in after:
            pub.publish(_transition(node, state, phase))
        end = time.monotonic() + 10.0
        while time.monotonic() < end and len(probe.rec.phases) < 5:
            time.sleep(0.02)
        assert [p for _, p in probe.rec.phases] == ['waypoint 2/3', 'waypoint 3/3', 'holding',
                                                    'landing', 'landed']
        assert [s for _, s in probe.rec.states] == ['Auto', 'Idle']
        assert (probe.state, probe.phase) == ('Idle', 'landed')
        node.destroy_subscription(deep)
    finally:
        if probe is not None:
            probe.close()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_ground_truth_bursts_are_paired_whole(env):
    """Quad truth and swing truth of one sample meet in the probe even when a whole burst of
    one stream is read before the other (a probe that was starved)."""
    import rclpy
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from slungload_ros.nodes.qos import STREAM
    from slungload_ros.tools.fly_cmd import _Probe

    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, domain_id=int(ENV['ROS_DOMAIN_ID']))
    node = rclpy.create_node('sim', context=ctx, namespace='/probe_burst')
    pub_quad = node.create_publisher(Odometry, 'sim/ground_truth', STREAM)
    pub_swing = node.create_publisher(JointState, 'sim/ground_truth/swing', STREAM)
    probe = _Probe(int(ENV['ROS_DOMAIN_ID']), '/probe_burst')
    n = 600
    try:
        end = time.monotonic() + 10.0
        while time.monotonic() < end and (pub_quad.get_subscription_count() == 0
                                          or pub_swing.get_subscription_count() == 0):
            time.sleep(0.05)
        time.sleep(0.5)
        stamps = [Time(sec=1000 + k // 100, nanosec=(k % 100) * 10_000_000) for k in range(n)]
        for k, st in enumerate(stamps):
            m = Odometry()
            m.header.stamp = st
            m.pose.pose.position.x = 0.001 * k
            m.pose.pose.orientation.w = 1.0
            pub_quad.publish(m)
            time.sleep(0.001)
        for st in stamps:
            m = JointState()
            m.header.stamp = st
            m.name = ['theta_l', 'phi_l']
            m.position = [0.01, 0.0]
            pub_swing.publish(m)
            time.sleep(0.001)
        end = time.monotonic() + 5.0
        while time.monotonic() < end and len(probe.rec.truth) < n:
            time.sleep(0.05)
        truth = list(probe.rec.truth)
        # Best effort may lose a few samples on a busy host; an unpaired burst loses 400.
        assert len(truth) >= 0.95 * n
        for t, pos, _ in truth:
            k = round((t - 1000.0) * 100)
            assert pos[0] == pytest.approx(0.001 * k)
    finally:
        probe.close()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_the_graph_is_not_ready_until_the_mission_has_every_stream(env):
    """The probe seeing the estimate is not the mission seeing it: a take-off called in between
    was refused ("state estimate: never received", a CI run); the mission's links status says
    what it has received."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from slungload_ros.nodes.qos import EVENTS
    from slungload_ros.tools.fly_cmd import _Probe

    ctx = rclpy.Context()
    rclpy.init(args=[], context=ctx, domain_id=int(ENV['ROS_DOMAIN_ID']))
    node = rclpy.create_node('mission', context=ctx, namespace='/probe_links')
    pub = node.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
    probe = _Probe(int(ENV['ROS_DOMAIN_ID']), '/probe_links')

    def links(estimate_age):
        ages = {'quad': 0.01, 'load': 0.01, 'attitude': 0.002, 'estimate': estimate_age}
        st = DiagnosticStatus(name='/probe_links/mission: links', message='x',
                              hardware_id='/probe_links/mission',
                              values=[KeyValue(key=f'{k}_age_s', value=str(v))
                                      for k, v in ages.items()])
        pub.publish(DiagnosticArray(status=[st]))

    def mission_lacks(timeout_s=5.0, until=None):
        end = time.monotonic() + timeout_s
        while True:
            lacks = [m for m in probe.missing() if 'mission' in m and 'service' not in m
                     and m != 'mission/transitions']
            if until is None or until(lacks) or time.monotonic() > end:
                return lacks
            time.sleep(0.05)
    try:
        assert mission_lacks() == ['/probe_links/mission: links on /diagnostics']
        end = time.monotonic() + 10.0
        while time.monotonic() < end and pub.get_subscription_count() == 0:
            time.sleep(0.05)
        links(-1.0)
        assert mission_lacks(until=lambda m: m and 'on /diagnostics' not in m[0]) == [
            'mission: estimate stream never received']
        links(0.008)
        assert mission_lacks(until=lambda m: not m) == []
    finally:
        probe.close()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
