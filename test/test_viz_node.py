"""viz node in-process (tier 2): markers follow the mocap poses, the fence comes from the
mission node's parameters, the flown path grows and starts again at take-off."""

import os
import time

import pytest

ENV = {'ROS_DOMAIN_ID': '177', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}
CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
FENCE = ([-1.5, -2.0, 0.7], [2.5, 1.0, 2.2])


class Rig:
    """The viz node, a stand-in mission node with a geofence, and a probe."""

    def __init__(self, ctx, ns):
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray
        from slungload_ros.nodes.qos import LATCHED, STREAM
        from slungload_ros.nodes.viz_node import VizNode
        args = ['--ros-args', '--params-file', os.path.join(CONFIG, 'viz.yaml'),
                '-p', 'viz.rate_hz:=20.0']
        self.node = VizNode(context=ctx, namespace=ns, cli_args=args)
        self.mission = Node('mission', context=ctx, namespace=ns, parameter_overrides=[
            Parameter('geofence.min_m', value=FENCE[0]),
            Parameter('geofence.max_m', value=FENCE[1])],
            automatically_declare_parameters_from_overrides=True)
        self.probe = Node('probe', context=ctx, namespace=ns)
        self.pubs = {b: self.probe.create_publisher(PoseStamped, f'mocap/{b}/pose', STREAM)
                     for b in ('quad', 'load')}
        self.pub_state = self.probe.create_publisher(String, 'mission/state', LATCHED)
        self.pub_solver = self.probe.create_publisher(JointState, 'control/solver', STREAM)
        self.markers, self.paths = [], []
        self.probe.create_subscription(MarkerArray, 'viz/markers', self.markers.append, LATCHED)
        self.probe.create_subscription(Path, 'viz/flown_path', self.paths.append, LATCHED)
        self.ex = SingleThreadedExecutor(context=ctx)
        for n in (self.node, self.mission, self.probe):
            self.ex.add_node(n)
        self._String, self._Pose, self._Joint = String, PoseStamped, JointState

    def pose(self, body, xyz):
        m = self._Pose()
        m.header.frame_id = 'map'
        m.header.stamp = self.probe.get_clock().now().to_msg()
        m.pose.position.x, m.pose.position.y, m.pose.position.z = map(float, xyz)
        m.pose.orientation.w = 1.0
        self.pubs[body].publish(m)

    def state(self, name):
        self.pub_state.publish(self._String(data=name))

    def spin_until(self, cond, timeout=5.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.ex.spin_once(timeout_sec=0.02)
            if cond():
                return True
        return False

    def last(self, ns):
        for m in self.markers[-1].markers:
            if m.ns == ns:
                return m
        raise AssertionError(f'no marker {ns}')

    def close(self):
        self.ex.shutdown()
        for n in (self.node, self.mission, self.probe):
            n.destroy_node()


@pytest.fixture
def rig(ros):
    r = Rig(ros, '/uav_viz')
    yield r
    r.close()


def test_markers_follow_the_poses_and_the_cable_joins_the_bodies(rig):
    from visualization_msgs.msg import Marker
    assert rig.spin_until(lambda: rig.markers)
    assert rig.last('quad').action == Marker.DELETE       # nothing seen yet
    quad, load = (0.4, -0.3, 1.2), (0.42, -0.28, 0.08)

    def seen():
        rig.pose('quad', quad)
        rig.pose('load', load)
        return rig.markers and rig.last('cable').action == Marker.ADD
    assert rig.spin_until(seen)
    q = rig.last('quad')
    assert q.header.frame_id == 'map' and q.type == Marker.CUBE
    assert (q.pose.position.x, q.pose.position.y, q.pose.position.z) == pytest.approx(quad)
    ends = [(p.x, p.y, p.z) for p in rig.last('cable').points]
    assert ends == [pytest.approx(quad), pytest.approx(load)]
    # A new pose moves the marker.
    quad = (0.9, -0.3, 1.2)
    assert rig.spin_until(lambda: (rig.pose('quad', quad), rig.last('quad').pose.position.x
                                   == pytest.approx(0.9))[1])


def test_the_fence_is_the_mission_nodes_geofence(rig):
    from visualization_msgs.msg import Marker

    def fence_drawn():
        return rig.markers and rig.last('fence').action == Marker.ADD
    assert rig.spin_until(fence_drawn, timeout=8.0)
    pts = [(p.x, p.y, p.z) for p in rig.last('fence').points]
    assert len(pts) == 24
    for axis in range(3):
        assert min(p[axis] for p in pts) == pytest.approx(FENCE[0][axis])
        assert max(p[axis] for p in pts) == pytest.approx(FENCE[1][axis])


def test_the_flown_path_grows_and_starts_again_at_take_off(rig):
    rig.state('Idle')
    x = [0.0]

    def fly():
        x[0] += 0.05
        rig.pose('quad', (x[0], 0.0, 1.0))
        return rig.paths and len(rig.paths[-1].poses) >= 10
    assert rig.spin_until(fly)
    xs = [p.pose.position.x for p in rig.paths[-1].poses]
    assert xs == sorted(xs) and rig.paths[-1].header.frame_id == 'map'
    rig.state('Hover')                                    # take-off: a new flight

    def restarted():
        rig.pose('quad', (x[0], 0.0, 1.0))
        return rig.paths and 0 < len(rig.paths[-1].poses) <= 2
    assert rig.spin_until(restarted)


def test_an_undeclared_key_stops_the_node_with_its_name(ros, tmp_path):
    from slungload_ros.core.errors import ParameterError
    from slungload_ros.nodes.viz_node import VizNode
    bad = tmp_path / 'viz.yaml'
    bad.write_text('viz:\n  ros__parameters:\n    viz:\n      rate_hzz: 5.0\n')
    with pytest.raises(ParameterError, match='rate_hzz.*viz.rate_hz'):
        VizNode(context=ros, cli_args=['--ros-args', '--params-file', str(bad)])
