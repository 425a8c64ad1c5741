"""sim node: the simulated world in a ROS graph, and its ground truth (msg_docs/sim.md).

The node declares its keys from the parameter schema (``params/schema/sim.yaml`` and the
shared vehicle keys of ``vehicle.yaml``; :func:`~slungload_ros.nodes.params.declare_from_schema`:
default, description, range; ports and addresses read-only). The vehicle keys must be given
(``--params-file config/vehicle.yaml``): the world simulates the vehicle the graph flies, never
a default one. It builds a :class:`~slungload_ros.sim.world.SimWorld` from the values and
starts it. The world
serves MAVLink and NatNet on UDP like a real vehicle and Motive; the node only adds:

* ``sim/ground_truth`` (nav_msgs/Odometry, the quadrotor), ``sim/ground_truth/load``
  (nav_msgs/Odometry), ``sim/ground_truth/swing`` (sensor_msgs/JointState) and
  ``sim/ground_truth/status`` (sensor_msgs/JointState, labelled flags) at
  ``sim.ground_truth_rate_hz``, STREAM QoS, published from the world thread (rclpy's
  ``publish`` is thread-safe) and stamped with the node clock;
* ``/diagnostics`` once a second: real-time lateness, overruns, link and fault counters.

Live parameters (disturbance forces, attitude bias: the node's dynamic keys in
``params/schema/nodes.yaml``) reach the running world; the others are read at start and a
change is refused with the reason.
"""

import math
from typing import Any, Dict, List

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..core.errors import ParameterError
from ..core.rotation import rpy_to_quaternion
from ..params.schema import load_schema
from ..sim.scenario import SimScenario, live_keys
from ..sim.world import SimWorld
from ..sim.world_report import GroundTruth
from .executors import run_node
from .graph_diagnostics import ERROR, OK, WARN, make_array, make_status
from .params import declare_from_schema, reject_runtime_changes, static_keys, to_python
from .qos import EVENTS, STREAM

__all__ = ['SimNode', 'main', 'STATUS_NAMES', 'WORLD_FRAME']

WORLD_FRAME = 'map'
#: Labels of ``sim/ground_truth/status`` (JointState.position; flags are 0.0 or 1.0).
STATUS_NAMES = ('thrust_n', 'tension_n', 'roll', 'pitch', 'armed', 'killed', 'cable_taut',
                'quad_on_ground', 'load_on_ground', 'failsafe', 'held')


class SimNode(Node):
    """The ``sim`` node; see the module docstring.

    Args:
        **kwargs: Passed to :class:`rclpy.node.Node` (context, parameter_overrides, namespace).

    Raises:
        ParameterError: A parameter is missing or invalid, or a port cannot be bound.
    """

    def __init__(self, **kwargs):
        super().__init__('sim', automatically_declare_parameters_from_overrides=True, **kwargs)
        self._world = None
        self._require_vehicle_keys()
        flat = declare_from_schema(self, 'sim', cli_args=kwargs.get('cli_args'))
        self._world = SimWorld(flat)
        try:
            self._pub_quad = self.create_publisher(Odometry, 'sim/ground_truth', STREAM)
            self._pub_load = self.create_publisher(Odometry, 'sim/ground_truth/load', STREAM)
            self._pub_swing = self.create_publisher(JointState, 'sim/ground_truth/swing',
                                                    STREAM)
            self._pub_status = self.create_publisher(JointState, 'sim/ground_truth/status',
                                                     STREAM)
            self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
            # Reliable: the flight harness computes its latency percentiles from every sample.
            self._pub_latency = self.create_publisher(Float64MultiArray, 'sim/latency', EVENTS)
            self._latency_sent = -1
            self.create_timer(0.5, self._publish_latency)
            # Refusals first (rclpy calls the last added callback first); the world takes a
            # live value only once every parameter of the request has been accepted.
            self.add_on_set_parameters_callback(self._check_live)
            reject_runtime_changes(self, static_keys('sim'))
            self.add_post_set_parameters_callback(self._apply_live)
            self._world.on_ground_truth = self._publish_ground_truth
            self.create_timer(1.0, self._publish_diagnostics)
            self._world.start()
        except BaseException:
            self._world.stop()
            raise
        self.get_logger().info('sim serving: ' + self._world.describe_ports())

    @property
    def world(self) -> SimWorld:
        """The running world."""
        return self._world

    # ---- parameters --------------------------------------------------------------------

    def _require_vehicle_keys(self) -> None:
        """Refuse to start without the vehicle keys (the overrides are declared by now).

        Raises:
            ParameterError: Naming the first vehicle key not given.
        """
        given = self.get_parameters_by_prefix('')
        missing = [k for k in load_schema().node('sim').keys
                   if not k.startswith(('sim.', 'scheduling.')) and k not in given]
        if missing:
            raise ParameterError(f'{missing[0]}: missing parameter ({len(missing)} vehicle '
                                 'keys unset); pass --ros-args --params-file '
                                 'config/vehicle.yaml')

    def _check_live(self, params: List[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name in live_keys():
                try:
                    SimScenario.check_live(p.name, to_python(p.value))
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_live(self, params: List[Parameter]) -> None:
        changes: Dict[str, Any] = {p.name: SimScenario.check_live(p.name, to_python(p.value))
                                   for p in params if p.name in live_keys()}
        if changes and self._world is not None:
            self._world.set_disturbance(
                force_quad=changes.get('sim.force_quad_n'),
                force_load=changes.get('sim.force_load_n'),
                attitude_bias=changes.get('sim.attitude_bias_rad'))

    # ---- publishing --------------------------------------------------------------------

    def _publish_ground_truth(self, gt: GroundTruth) -> None:
        stamp = self.get_clock().now().to_msg()
        # nav_msgs/Odometry: the twist is in the child frame (body FLU).
        quad = _odometry(stamp, 'quad', gt.quad_pos, rpy_to_quaternion(gt.roll, gt.pitch, gt.yaw),
                         _world_to_body(gt.quad_vel, gt.roll, gt.pitch, gt.yaw))
        cph, sph = math.cos(gt.roll), math.sin(gt.roll)
        ang = quad.twist.twist.angular
        ang.x, ang.y, ang.z = gt.roll_rate, cph * gt.pitch_rate, -sph * gt.pitch_rate
        self._pub_quad.publish(quad)
        # The load is a point: identity orientation, its velocity is the same in any frame.
        self._pub_load.publish(_odometry(stamp, 'load', gt.load_pos, (1.0, 0.0, 0.0, 0.0),
                                         gt.load_vel))

        swing = JointState()
        swing.header.stamp = stamp
        swing.header.frame_id = WORLD_FRAME
        swing.name = ['theta_l', 'phi_l']
        swing.position = [gt.theta_l, gt.phi_l]
        swing.velocity = [gt.dtheta_l, gt.dphi_l]
        self._pub_swing.publish(swing)

        status = JointState()
        status.header.stamp = stamp
        status.header.frame_id = WORLD_FRAME
        status.name = list(STATUS_NAMES)
        status.position = [float(gt.thrust_n), float(gt.tension_n), gt.roll, gt.pitch,
                           float(gt.armed), float(gt.killed), float(gt.cable_taut),
                           float(gt.quad_on_ground), float(gt.load_on_ground),
                           float(gt.failsafe), float(gt.held)]
        self._pub_status.publish(status)

    def _publish_latency(self) -> None:
        """New frame-to-setpoint latencies as rows [frame_number, latency_s, frame_send_time_s]."""
        rows = [(smp.frame_number, smp.latency_s, smp.frame_send_time)
                for smp in self._world.new_latency_samples()
                if smp.frame_number > self._latency_sent]
        if not rows:
            return
        self._latency_sent = max(r[0] for r in rows)
        msg = Float64MultiArray()
        msg.layout.dim = [
            MultiArrayDimension(label='sample', size=len(rows), stride=3 * len(rows)),
            MultiArrayDimension(label='frame_number,latency_s,frame_send_time_s', size=3,
                                stride=3)]
        msg.data = [float(v) for r in rows for v in r]
        self._pub_latency.publish(msg)

    def _publish_diagnostics(self) -> None:
        w = self._world
        rep = w.realtime_report()
        st = w.stats()
        gt = w.ground_truth()
        ok = w.running and rep.integration.p99_ms < 1.0
        level = OK if ok else (WARN if w.running else ERROR)
        message = 'running in real time' if ok else (
            'steps late (p99 >= 1 ms)' if w.running else 'world loop stopped')
        values = {
            'mode': gt.mode if gt else '', 'armed': str(bool(gt and gt.armed)),
            'failsafe': str(bool(gt and gt.failsafe)),
            'cable_taut': str(bool(gt and gt.cable_taut)),
            'step_p50_ms': f'{rep.integration.p50_ms:.3f}',
            'step_p99_ms': f'{rep.integration.p99_ms:.3f}',
            'step_max_ms': f'{rep.integration.max_ms:.3f}',
            'overruns': str(rep.integration.overruns), 'resyncs': str(rep.resyncs),
            'telemetry_p99_ms': f'{rep.telemetry.p99_ms:.3f}',
            'telemetry_sent': str(rep.telemetry.count),
            'frames_published': str(st.frames_published),
            'setpoints_received': str(st.vehicle.setpoints_received),
            'natnet_clients': str(st.natnet.clients),
            # Where the frames go and in which layout: the fault harness (slungload fault)
            # sends its stray datagrams to the same client the frames reach.
            'natnet_client_addresses': ','.join(f'{h}:{port}' for h, port in w.natnet.clients),
            'natnet_version': str(w.natnet.natnet_version),
            'natnet_frame_number': str(w.natnet.frame_number),
            'failsafe_activations': str(st.failsafe_activations),
        }
        for link, f in st.faults.items():
            values[f'faults_{link}_dropped'] = str(f.dropped_loss + f.dropped_overflow)
        w.reset_realtime_stats()
        status = make_status(f'{self.get_fully_qualified_name()}: sim', 'sim', level, message,
                             values)
        self._pub_diag.publish(make_array(self.get_clock().now().to_msg(), [status]))

    def destroy_node(self) -> None:
        """Stop the world (joins its thread, frees the ports), then destroy the node."""
        if self._world is not None:
            self._world.on_ground_truth = None
            self._world.stop()
        super().destroy_node()


def _odometry(stamp, child: str, position, orientation_wxyz, linear) -> Odometry:
    """An Odometry in :data:`WORLD_FRAME` of ``child``: pose (position [m], orientation as
    w, x, y, z) and linear twist [m/s]; the angular twist is left zero."""
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = child
    pos = msg.pose.pose.position
    pos.x, pos.y, pos.z = position
    o = msg.pose.pose.orientation
    o.w, o.x, o.y, o.z = orientation_wxyz
    lin = msg.twist.twist.linear
    lin.x, lin.y, lin.z = linear
    return msg


def _world_to_body(v, roll: float, pitch: float, yaw: float):
    """R^T v for R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    # Columns of R are the body axes in the world; R^T v takes their dot products with v.
    bx = (cy * cp, sy * cp, -sp)
    by = (cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr)
    bz = (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)
    return tuple(float(a[0] * v[0] + a[1] * v[1] + a[2] * v[2]) for a in (bx, by, bz))


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros sim``."""
    run_node('sim', SimNode, SingleThreadedExecutor, args)


if __name__ == '__main__':
    main()
