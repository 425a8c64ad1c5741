"""mocap_bridge node: motion capture in, ``mocap/quad/pose`` and ``mocap/load/pose`` out.

Two sources (``mocap.source``), same output (msg_docs/bridges.md):

* ``natnet``: the project's NatNet client (:mod:`slungload_ros.links.natnet_client`) talks to
  Motive or the simulator. Frames arrive in the client's receive thread; that thread builds the
  PoseStamped messages and calls ``Publisher.publish`` (thread-safe in rclpy, it goes straight to
  rcl) and touches nothing else of rclpy. The stamp is the frame's receive time (the kernel's
  arrival timestamp where the platform has one, so it does not include how late the thread
  read the datagram; wall clock, the ROS clock of a node without sim time) minus Motive's
  reported latency (transmit minus mid-exposure), i.e. the mocap time of the frame.
* ``relay``: subscribes to PoseStamped topics of another mocap driver (vrpn_mocap, mocap4r2,
  natnet_ros2, ...) with configurable names, converts the frame if asked (Y-up or NED to ENU) and
  republishes under the contract names, frame 'map'.

Only tracking-valid bodies are published; everything else is counted. Rates, drops and the age
of the newest frame go to ``/diagnostics`` once per ``diagnostics.period_s`` with levels from the
YAML thresholds. Datagrams the client rejected as foreign, wrong port or unconfirmed are not
frame loss; any of them in a window raises a WARN of its own (and a throttled log line).
"""

from dataclasses import replace
import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from ..io.live_params import LiveParams
from ..io.stamps import stamp_seconds, time_from_seconds
from ..links.mocap_health import MocapHealth, check_thresholds
from ..links.mocap_tracking import (BODIES, FRAME_CONVERSIONS, SOURCES, BodyPose,
                                    BridgeCounters, MocapTracker, body_key, check_relay,
                                    check_source, convert_pose)
from ..links.natnet_client import NatNetClient, NatNetConfig
from ..links.natnet_session import NatNetSession
from .executors import publish_unless_shut_down, run_node
from .graph_diagnostics import make_array, make_status
from .intra import LinkNodeMixin
from .node_hooks import declare_static, level_log, watch_parameters
from .qos import EVENTS, STREAM

__all__ = ['MocapBridge', 'BridgeCounters', 'SOURCES', 'FRAME_CONVERSIONS', 'main',
           'convert_pose']


class MocapBridge(LinkNodeMixin, Node):
    """The mocap_bridge node (see the module docstring and msg_docs/bridges.md).

    Messages in, calls of :class:`~slungload_ros.links.mocap_tracking.MocapTracker` (body
    selection, frames, counters), :class:`~slungload_ros.links.natnet_session.NatNetSession`
    (the NatNet connection) and :class:`~slungload_ros.links.mocap_health.MocapHealth`
    (diagnostics), messages out.

    Args:
        node_name: ROS node name.
        **kwargs: Passed to rclpy Node (e.g. ``parameter_overrides``, ``namespace``);
            ``intra`` (an :class:`~.intra.IntraBus`) hands the poses to the estimator of its
            process (the composed chain, nodes/chain.py).

    Raises:
        ParameterError: On a bad parameter value.
    """

    def __init__(self, node_name: str = 'mocap_bridge', **kwargs):
        super().__init__(node_name, automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        flat = declare_static(self, 'mocap_bridge', cli_args=kwargs.get('cli_args'))
        self._source = check_source(flat)
        self._params = LiveParams(flat, check_thresholds)
        self._pubs = {body: self.create_link_publisher(PoseStamped, f'mocap/{body}/pose', STREAM)
                      for body in BODIES}
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        self._group = MutuallyExclusiveCallbackGroup()
        self._health = MocapHealth(self._source, self._params)
        self._natnet = None
        if self._source == 'natnet':
            natnet_flat = {k: v for k, v in flat.items() if k.startswith('natnet.')}
            names = {'quad': body_key(flat['mocap.quad_body']),
                     'load': body_key(flat['mocap.load_body'])}
            config = replace(NatNetConfig.from_params(natnet_flat, prefix='natnet.'),
                             bodies=(names['quad'], names['load']))
            self._tracker = MocapTracker(names)
            self._natnet = NatNetSession(config, self._tracker, self._params,
                                         self._publish_poses, level_log(self, 5.0)).start()
        else:
            check_relay(flat)
            self._tracker = MocapTracker()
            # Best effort subscriptions match both reliable and best-effort publishers.
            self._relay_subs = [
                self.create_subscription(
                    PoseStamped, str(flat[f'relay.{body}_topic']),
                    lambda msg, b=body: self._on_relay(b, msg), STREAM,
                    callback_group=self._group)
                for body in BODIES]
        watch_parameters(self, self._params)
        self._diag_timer = self.create_timer(float(flat['diagnostics.period_s']),
                                             self._publish_diagnostics,
                                             callback_group=self._group)
        self.get_logger().info(
            f'mocap_bridge: source {self._source}, publishing mocap/quad/pose and '
            f'mocap/load/pose' + (f' from NatNet {self._natnet.config.server_address}:'
                                  f'{self._natnet.config.command_port}'
                                  if self._natnet is not None else
                                  f" relayed from {flat['relay.quad_topic']} and "
                                  f"{flat['relay.load_topic']}"))

    # ---- NatNet source (the client's receive thread) -----------------------------------

    def _publish_poses(self, stamp_s: float, poses: List[BodyPose]) -> bool:
        stamp = time_from_seconds(stamp_s)
        msgs = [(self._pubs[pose.body], _pose_msg(stamp, pose.position, pose.quaternion_xyzw))
                for pose in poses]
        if self.intra is not None:
            # The chain process: both poses of the frame reach the estimator (the pair
            # triggers its step) before either is serialised for the observers.
            if not self.context.ok():
                return False
            for pub, msg in msgs:
                pub.deliver(msg)
            msgs = [(pub.observers, msg) for pub, msg in msgs]
        for pub, msg in msgs:
            if not publish_unless_shut_down(self, pub, msg):
                return False
        return True

    # ---- relay source (executor thread) ------------------------------------------------

    def _on_relay(self, body: str, msg: PoseStamped) -> None:
        p = self._params.values
        now = self.get_clock().now().to_msg()
        pos, q = msg.pose.position, msg.pose.orientation
        out = self._tracker.relay(body, (pos.x, pos.y, pos.z), (q.x, q.y, q.z, q.w),
                                  stamp_seconds(msg.header.stamp), stamp_seconds(now),
                                  str(p['relay.stamp']), str(p['relay.frame_conversion']))
        if out is not None:
            stamp = msg.header.stamp if out.source_stamp else now
            self._pubs[body].publish(_pose_msg(stamp, out.position, out.quaternion_xyzw))

    # ---- diagnostics -------------------------------------------------------------------

    def counters(self) -> BridgeCounters:
        """A copy of the bridge counters."""
        return self._tracker.counters()

    def natnet_client(self) -> Optional[NatNetClient]:
        """The connected NatNet client (None while not connected or in relay mode)."""
        return self._natnet.client if self._natnet is not None else None

    def natnet_stats(self):
        """The NatNet client's counters (None while not connected or in relay mode)."""
        return self._natnet.stats() if self._natnet is not None else None

    def _publish_diagnostics(self) -> None:
        if self._natnet is not None:
            connected, client = self._natnet.state()
            last_error = self._natnet.last_error
        else:
            connected, client, last_error = False, None, ''
        cur = self._tracker.counters()
        st = client.stats() if client is not None else None
        report = self._health.report(time.monotonic(), cur, st, connected, last_error)
        if report is None:
            return
        if report.rejected:
            self.get_logger().warning(
                f'NatNet rejected datagrams in the last {report.window_s:.1f} s: '
                f'{report.rejected} (another sender on the mocap network, or a replay?)',
                throttle_duration_sec=5.0)
        hardware_id = (f'natnet://{self._natnet.config.server_address}:'
                       f'{self._natnet.config.command_port}'
                       if self._natnet is not None else 'relay')
        status = make_status(f'{self.get_fully_qualified_name()}: mocap', hardware_id,
                             bytes([report.level]), report.message, report.values)
        self._diag_pub.publish(make_array(self.get_clock().now().to_msg(), [status]))

    # ---- lifecycle ---------------------------------------------------------------------

    def destroy_node(self) -> None:
        """Stop the NatNet threads (joined) before the publishers go away."""
        if self._natnet is not None:
            self._natnet.close()
        super().destroy_node()


def _pose_msg(stamp, position, quat) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = 'map'
    msg.pose.position.x = float(position[0])
    msg.pose.position.y = float(position[1])
    msg.pose.position.z = float(position[2])
    msg.pose.orientation.x = float(quat[0])
    msg.pose.orientation.y = float(quat[1])
    msg.pose.orientation.z = float(quat[2])
    msg.pose.orientation.w = float(quat[3])
    return msg


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros mocap_bridge``."""
    # Single threaded: the NatNet frames are published from the client's thread, the
    # executor serves the diagnostics timer, the relay and the parameter services, so the
    # single-threaded C++ EventsExecutor (scheduling.executor: events) can spin it.
    run_node('mocap_bridge', MocapBridge, SingleThreadedExecutor, args)


if __name__ == '__main__':
    main()
