"""Tier 3: two vehicles, each with its own simulator, namespace and ports, on one ROS domain.

Two full flights at once need about three cores of this project's Python processes, more than
this 2-core CI machine has (msg_docs/bridges.md gives the command for a real two-vehicle
flight). This test starts both complete graphs (12 processes) and checks that nothing crosses
over: every graph topic is under its namespace, each vehicle's motion capture reports its own
simulator's position, and arming vehicle 1 arms only simulator 1.
"""

import math
import os
import tempfile
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from slungload_ros.nodes.qos import LATCHED, STREAM
from slungload_ros.tools.graph import (Graph, config_files, free_port_offset, graph_specs,
                                       group_alive, port_offset_overrides)

pytestmark = pytest.mark.graph

DOMAIN_ID = 74
START_XY = {'uav1': (0.0, 0.0), 'uav2': (1.0, 0.5)}
SHARED = ('/diagnostics', '/parameter_events', '/rosout')


class Vehicle:
    """What the probe sees of one namespace."""

    def __init__(self, node, ns):
        self.ns = ns
        self.pose = None
        self.link = None
        self.armed = None
        node.create_subscription(PoseStamped, f'/{ns}/mocap/quad/pose', self._on_pose, STREAM)
        node.create_subscription(DiagnosticStatus, f'/{ns}/drone/status', self._on_status,
                                 LATCHED)
        node.create_subscription(JointState, f'/{ns}/sim/ground_truth/status',
                                 self._on_truth, STREAM)
        self.arm = node.create_client(Trigger, f'/{ns}/drone/arm')
        self.kill = node.create_client(Trigger, f'/{ns}/drone/kill')

    def _on_pose(self, msg):
        self.pose = (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z)

    def _on_status(self, msg):
        self.link = {kv.key: kv.value for kv in msg.values}.get('link')

    def _on_truth(self, msg):
        self.armed = msg.position[list(msg.name).index('armed')] > 0.5


def _spin(ex, seconds, until):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
        if until():
            return True
    return False


def _call(ex, client):
    assert _spin(ex, 10.0, client.service_is_ready)
    future = client.call_async(Trigger.Request())
    assert _spin(ex, 10.0, future.done)
    return future.result()


@pytest.fixture
def graphs():
    files = config_files()
    started, dirs = [], []
    offset = free_port_offset(300 + os.getpid() % 40)
    for i, ns in enumerate(('uav1', 'uav2')):
        node_ov, sim_ov = port_offset_overrides(offset + 3 * i, files)
        sim_ov['sim.start_xy_m'] = list(START_XY[ns])
        log_dir = tempfile.mkdtemp(prefix=f'slungload_two_{ns}_')
        dirs.append(log_dir)
        g = Graph(graph_specs(log_dir, ns, node_ov, sim_ov, files=files), log_dir,
                  env={'ROS_DOMAIN_ID': str(DOMAIN_ID)})
        started.append(g)
        g.start()
    yield started
    groups = [p.pgid for g in started for p in g.procs]
    for g in started:
        g.stop()
    assert not [pgid for pgid in groups if group_alive(pgid)]


def test_two_graphs_stay_isolated(graphs):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    node = rclpy.create_node('two_vehicle_probe', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    vehicles = {ns: Vehicle(node, ns) for ns in ('uav1', 'uav2')}
    try:
        def up():
            for g in graphs:
                g.check()
            return all(v.pose is not None and v.link == 'up' and v.armed is not None
                       for v in vehicles.values())
        assert _spin(ex, 60.0, up), {ns: (v.pose, v.link, v.armed)
                                     for ns, v in vehicles.items()}
        # Each vehicle's mocap comes from its own simulator (start positions differ).
        for ns, v in vehicles.items():
            x, y = START_XY[ns]
            assert math.hypot(v.pose[0] - x, v.pose[1] - y) < 0.05, (ns, v.pose)
        # Every topic of the graphs lives under a namespace.
        names = [n for n, _ in node.get_topic_names_and_types()]
        stray = [n for n in names if n not in SHARED
                 and not n.startswith(('/uav1/', '/uav2/'))]
        assert not stray, stray
        for ns in ('uav1', 'uav2'):
            for topic in ('mocap/quad/pose', 'mocap/load/pose', 'drone/attitude',
                          'drone/status', 'estimator/state', 'mission/state'):
                assert f'/{ns}/{topic}' in names, (ns, topic)
        # MAVLink: arming vehicle 1 arms simulator 1 only.
        res = _call(ex, vehicles['uav1'].arm)
        assert res.success, res.message
        assert _spin(ex, 5.0, lambda: vehicles['uav1'].armed)
        _spin(ex, 1.0, lambda: False)
        assert vehicles['uav2'].armed is False
        res = _call(ex, vehicles['uav1'].kill)
        assert res.success, res.message
        assert _spin(ex, 5.0, lambda: vehicles['uav1'].armed is False)
        for g in graphs:
            g.check()
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
