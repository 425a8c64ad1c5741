"""viz node: RViz and Foxglove views of one vehicle (``ros2 run slungload_ros viz``).

Publishes, in frame ``frames.world`` at ``viz.rate_hz`` (<= 20 Hz):

* ``viz/markers`` (visualization_msgs/MarkerArray): the quadrotor (a box with its mocap
  attitude), the load, the cable between them, the controller's set point, the mission's
  target and the geofence box, one stable id each (io/viz_scene.py); a part whose input has
  not come yet is sent as DELETE.
* ``viz/flown_path`` and ``viz/reference_path`` (nav_msgs/Path): the quadrotor's path and the
  set point's, decimated by ``viz.path_min_step_m``; both start again at each take-off.

It subscribes to ``mocap/quad/pose``, ``mocap/load/pose``, ``control/solver``,
``mission/reference`` and ``mission/state``, which the graph publishes anyway, and asks the
mission node (``viz.mission_node``) for its ``geofence.min_m`` and ``geofence.max_m`` until it
answers. No process of the control chain waits for it, and it runs time-shared at nice 15.
"""

from typing import Optional

from geometry_msgs.msg import Point, PointStamped, PoseStamped
from nav_msgs.msg import Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from ..core.errors import SlungLoadError
from ..io.msg_layout import SOLVER_NAMES
from ..io.stamps import time_from_ns
from ..io.viz_scene import PathTrail, Primitive, VizScene
from .executors import run_node
from .params import declare_from_schema, reject_runtime_changes, static_keys
from .qos import LATCHED, STREAM

__all__ = ['VizNode', 'main']

_KINDS = {'cube': Marker.CUBE, 'sphere': Marker.SPHERE, 'line_strip': Marker.LINE_STRIP,
          'line_list': Marker.LINE_LIST}
_SET_POINT = tuple(SOLVER_NAMES.index(f'set_point_{a}') for a in 'xyz')
_FENCE_KEYS = ['geofence.min_m', 'geofence.max_m']


class VizNode(Node):
    """Marker and path publisher. Keyword arguments go to :class:`rclpy.node.Node`."""

    def __init__(self, **kwargs):
        super().__init__('viz', automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        p = declare_from_schema(self, 'viz', cli_args=kwargs.get('cli_args'))
        self.world = str(p['frames.world'])
        self.scene = VizScene(quad_size_m=p['viz.quad_size_m'],
                              load_size_m=p['viz.load_size_m'])
        self.trails = {name: PathTrail(p['viz.path_min_step_m'], p['viz.path_max_points'])
                       for name in ('flown', 'reference')}
        self.quad: Optional[PoseStamped] = None
        self.load: Optional[PoseStamped] = None
        self.set_point = None
        self.target = None
        self.mission_state = ''
        self.fence_known = False
        #: Paths changed since they were last published.
        self._dirty = set()
        self.create_subscription(PoseStamped, 'mocap/quad/pose',
                                 lambda m: setattr(self, 'quad', m), STREAM)
        self.create_subscription(PoseStamped, 'mocap/load/pose',
                                 lambda m: setattr(self, 'load', m), STREAM)
        self.create_subscription(JointState, 'control/solver', self._on_solver, STREAM)
        self.create_subscription(PointStamped, 'mission/reference', self._on_reference,
                                 LATCHED)
        self.create_subscription(String, 'mission/state', self._on_state, LATCHED)
        self.pub_markers = self.create_publisher(MarkerArray, 'viz/markers', LATCHED)
        self.pub_paths = {'flown': self.create_publisher(Path, 'viz/flown_path', LATCHED),
                          'reference': self.create_publisher(Path, 'viz/reference_path',
                                                             LATCHED)}
        self._params = AsyncParameterClient(self, str(p['viz.mission_node']))
        self._fence_future = None
        self.create_timer(1.0 / p['viz.rate_hz'], self._on_timer)
        reject_runtime_changes(self, static_keys('viz'))
        self.get_logger().info(f'viz: viz/markers and paths in {self.world!r} at '
                               f'{p["viz.rate_hz"]:.0f} Hz')

    # ------------------------------------------------------------ inputs
    def _on_solver(self, msg: JointState) -> None:
        if len(msg.position) == len(SOLVER_NAMES):
            self.set_point = [msg.position[i] for i in _SET_POINT]

    def _on_reference(self, msg: PointStamped) -> None:
        self.target = [msg.point.x, msg.point.y, msg.point.z]

    def _on_state(self, msg: String) -> None:
        # A new flight draws a new path.
        if msg.data == 'Hover' and self.mission_state in ('Off', 'Idle', ''):
            for name, trail in self.trails.items():
                trail.clear()
                self._dirty.add(name)
        self.mission_state = msg.data

    def _ask_fence(self) -> None:
        if self._fence_future is None:
            if self._params.services_are_ready():
                self._fence_future = self._params.get_parameters(_FENCE_KEYS)
            return
        if not self._fence_future.done():
            return
        future, self._fence_future = self._fence_future, None
        try:
            values = [v.double_array_value for v in future.result().values]
            self.scene.set_fence(list(values[0]), list(values[1]))
        except (SlungLoadError, IndexError, AttributeError, TypeError) as exc:
            self.get_logger().warning(f'viz: no geofence from {self._params.remote_node_name}: '
                                      f'{exc}', throttle_duration_sec=10.0)
            return
        self.fence_known = True
        self.get_logger().info(f'viz: geofence {list(values[0])} .. {list(values[1])}')

    # ------------------------------------------------------------ output
    def _on_timer(self) -> None:
        if not self.fence_known:
            self._ask_fence()
        now = self.get_clock().now()
        stamp = now.to_msg()
        quad = _position(self.quad)
        t = now.nanoseconds * 1e-9
        for name, point in (('flown', quad), ('reference', self.set_point)):
            if point is not None and self.trails[name].add(t, point):
                self._dirty.add(name)
        orientation = None
        if self.quad is not None:
            o = self.quad.pose.orientation
            orientation = (o.x, o.y, o.z, o.w)
        prims = self.scene.primitives(quad, orientation, _position(self.load), self.set_point,
                                      self.target)
        self.pub_markers.publish(MarkerArray(markers=[self._marker(x, stamp) for x in prims]))
        # A latched path is sent again only when it changed: at 10 Hz a 3000-point path
        # rebuilt every tick would be most of this node's work.
        for name in sorted(self._dirty):
            path = Path()
            path.header.stamp, path.header.frame_id = stamp, self.world
            for t, pt in self.trails[name].points:
                ps = PoseStamped()
                ps.header.stamp, ps.header.frame_id = time_from_ns(int(t * 1e9)), self.world
                ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = pt
                ps.pose.orientation.w = 1.0
                path.poses.append(ps)
            self.pub_paths[name].publish(path)
        self._dirty.clear()

    def _marker(self, prim: Primitive, stamp) -> Marker:
        m = Marker()
        m.header.stamp, m.header.frame_id = stamp, self.world
        m.ns, m.id, m.type = prim.name, prim.id, _KINDS[prim.kind]
        if not prim.visible:
            m.action = Marker.DELETE
            return m
        m.action = Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = prim.position
        (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
         m.pose.orientation.w) = prim.orientation
        m.scale.x, m.scale.y, m.scale.z = prim.scale
        m.color = ColorRGBA(r=prim.colour[0], g=prim.colour[1], b=prim.colour[2],
                            a=prim.colour[3])
        m.points = [Point(x=a, y=b, z=c) for a, b, c in prim.points]
        return m


def _position(msg: Optional[PoseStamped]):
    if msg is None:
        return None
    p = msg.pose.position
    return [p.x, p.y, p.z]


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros viz``."""
    run_node('viz', VizNode, SingleThreadedExecutor, args)


if __name__ == '__main__':
    main()
