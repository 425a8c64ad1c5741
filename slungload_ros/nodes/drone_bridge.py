"""drone_bridge node: ``control/attitude_thrust`` to MAVLink, telemetry and status back.

A thin node over :class:`~slungload_ros.links.drone_link.DroneLink`, whose endpoint threads
(reader, streamer) and link thread hold the socket; executor callbacks never wait on it except
the services (arm: :class:`~slungload_ros.links.arm_sequence.ArmSequence`), which wait for
the vehicle's ACK.

The services therefore live on a companion node in the same process,
``<name>_services`` (:attr:`DroneBridge.service_node`), spun by a multi-threaded executor
of its own in a reentrant group, so a ``drone/kill`` is served mid-arm. The bridge itself
(setpoints, timers, parameters) has nothing that blocks and is spun by rclpy's C++
EventsExecutor (``scheduling.executor: events``), which does not rebuild a wait set in
Python at each of its 100-120 wake-ups a second (:func:`~.executors.run_node`).

* Each valid command is sent at once (streamer keep-alive after ``1 / setpoint_rate_hz``);
  ``time_boot_ms`` carries the low 32 bits of its header.stamp in epoch ms (latency trace).
* A malformed command is rejected, counted by reason and logged (throttled); values outside
  ``bounds.*`` are clamped and counted.
* ``drone/attitude`` (Imu) is published from the reader thread for every ATTITUDE;
  ``drone/status`` (latched) on change and every ``status.period_s``; ``/diagnostics``.
* ``drone/land`` and the command-loss watchdog hand the vehicle to the autopilot's own landing
  (:mod:`slungload_ros.links.mavlink_safety`), confirmed by HEARTBEAT. See msg_docs/bridges.md.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from ..core.errors import ParameterError
from ..core.rotation import rpy_to_quaternion
from ..core.thrust_map import ThrustMap
from ..links.arm_sequence import ArmOutcome
from ..links.drone_link import CommandCounters, DroneLink, validate_command
from ..links.mavlink_endpoint import MavlinkConfig, MavlinkEndpoint
from ..links.mavlink_messages import AttitudeSample
from ..io.live_params import LiveParams
from ..io.msg_layout import COMMAND_NAMES
from ..io.stamps import stamp_ms32, stamp_seconds, time_from_ns
from .executors import GraphExecutor, InlineCallbackGroup, publish_unless_shut_down, run_node
from .graph_diagnostics import make_array, make_status
from .intra import LinkNodeMixin
from .node_hooks import ServiceNodeMixin, declare_static, level_log, watch_parameters
from .qos import EVENTS, LATCHED, STREAM

__all__ = ['DroneBridge', 'CommandCounters', 'COMMAND_NAMES', 'validate_command', 'main']


class DroneBridge(LinkNodeMixin, ServiceNodeMixin, Node):
    """The drone_bridge node (module docstring, msg_docs/bridges.md).

    Messages in, calls of :class:`~slungload_ros.links.drone_link.DroneLink` (which holds the
    endpoint, the arm sequence, landing and the command-loss watchdog), messages out.

    Args:
        node_name: ROS node name.
        **kwargs: Passed to rclpy Node (``parameter_overrides``, ``namespace``, ``context``);
            ``intra`` (an :class:`~.intra.IntraBus`) takes the commands from the controller
            of its process and hands it the attitude (the composed chain, nodes/chain.py).

    Raises:
        ParameterError: On a bad parameter, or when the MAVLink URL cannot be bound.
    """

    def __init__(self, node_name: str = 'drone_bridge', **kwargs):
        super().__init__(node_name, automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        p = declare_static(self, 'drone_bridge', cli_args=kwargs.get('cli_args'))
        self._params = LiveParams(p, _check_bounds)
        self._log = level_log(self, 5.0)
        self._config = MavlinkConfig.from_params(
            {k: v for k, v in p.items() if k.startswith('mavlink.')}, prefix='mavlink.')
        self._thrust_map = ThrustMap.from_params(p)
        self._imu_pub = self.create_link_publisher(Imu, 'drone/attitude', STREAM)
        self._status_pub = self.create_publisher(DiagnosticStatus, 'drone/status', LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        self._link = DroneLink(self._config, self._thrust_map, self._params,
                               self._on_attitude, self._log,
                               on_landed=lambda: self._publish_status(force=True))
        # The setpoint path runs in the executor's thread (no pool hand-off): it only
        # validates, stores and sends a datagram, and never blocks.
        self._cmd_group = InlineCallbackGroup()
        self._timer_group = MutuallyExclusiveCallbackGroup()
        self.create_link_subscription(JointState, 'control/attitude_thrust', self._on_command,
                                      STREAM, callback_group=self._cmd_group)
        # drone/arm, disarm, kill and land block: on the companion node, spun apart.
        services = self.add_service_node()
        srv_group = ReentrantCallbackGroup()
        for name, cb in (('arm', self._on_arm), ('disarm', self._on_disarm),
                         ('kill', self._on_kill), ('land', self._on_land)):
            services.create_service(Trigger, f'drone/{name}', cb, callback_group=srv_group)
        self.create_timer(0.05, self._on_fast_timer, callback_group=self._timer_group)
        self.create_timer(float(p['diagnostics.period_s']), self._publish_diagnostics,
                          callback_group=self._timer_group)
        watch_parameters(self, self._params)
        self._link.start()

    # ---- public helpers (tests, harness) -----------------------------------------------

    @property
    def endpoint(self) -> MavlinkEndpoint:
        """The MAVLink endpoint (its stats() and vehicle_status())."""
        return self._link.endpoint

    def command_counters(self) -> CommandCounters:
        """A copy of the command counters."""
        return self._link.counters()

    #: Times the command-loss watchdog tripped.
    command_loss_landings = property(lambda self: self._link.command_loss_landings)

    # ---- commands ----------------------------------------------------------------------

    def _on_command(self, msg: JointState) -> None:
        self._link.received()
        values, reason = validate_command(msg)
        if values is None:
            total = self._link.reject(reason)
            self.get_logger().warning(
                f'control/attitude_thrust rejected ({reason}; {total} so far): names '
                f'{list(msg.name)}, positions {list(msg.position)}', throttle_duration_sec=1.0)
            return
        stamp = msg.header.stamp
        if stamp.sec == 0 and stamp.nanosec == 0:
            stamp = self.get_clock().now().to_msg()
        c = self._link.submit(values, stamp_seconds(stamp), stamp_ms32(stamp))
        if c.clamped:
            thrust, phi, theta, _psi = values
            self.get_logger().warning(
                f'command clamped to bounds: thrust {thrust:.3f} N, phi {phi:.4f}, theta '
                f'{theta:.4f} rad', throttle_duration_sec=1.0)

    # ---- services (service_node: reentrant group, worker threads) -----------------------

    def _answer(self, response, ok: bool, message: str):
        response.success = bool(ok)
        response.message = message
        self._log('info' if ok else 'warning', message)
        return response

    def _answer_outcome(self, response, service: str, out: ArmOutcome, publish: bool):
        if publish:
            self._publish_status(force=True)
        word = ':' if out.ok else ' refused:' if out.refused else ' failed:'
        return self._answer(response, out.ok, f'{service}{word} {out.message}')

    def _on_arm(self, request, response):
        out = self._link.arm()
        return self._answer_outcome(response, 'drone/arm', out, out.ok and not out.already)

    def _on_disarm(self, request, response):
        out = self._link.arming.disarm()
        return self._answer_outcome(response, 'drone/disarm', out, out.ok)

    def _on_kill(self, request, response):
        return self._answer_outcome(response, 'drone/kill', self._link.arming.kill(), True)

    def _on_land(self, request, response):
        ok, message = self._link.land('drone/land')
        return self._answer(response, ok, message)

    # ---- telemetry (endpoint reader thread) --------------------------------------------

    def _on_attitude(self, s: AttitudeSample) -> bool:
        msg = Imu()
        msg.header.stamp = time_from_ns(time.time_ns())
        msg.header.frame_id = 'base_link'
        o = msg.orientation
        o.w, o.x, o.y, o.z = rpy_to_quaternion(s.roll, s.pitch, s.yaw)
        msg.angular_velocity.x = s.roll_rate
        msg.angular_velocity.y = s.pitch_rate
        msg.angular_velocity.z = s.yaw_rate
        msg.linear_acceleration_covariance[0] = -1.0
        return publish_unless_shut_down(self, self._imu_pub, msg)

    # ---- status and diagnostics (timer group) ------------------------------------------

    def _on_fast_timer(self) -> None:
        self._link.tick()
        self._publish_status()

    def _status_msg(self, name: str, status) -> DiagnosticStatus:
        level, message, values = status
        return make_status(name, self._config.url, bytes([level]), message, values)

    def _publish_status(self, force: bool = False) -> None:
        status = self._link.status_due(force)
        if status is not None:
            self._status_pub.publish(self._status_msg('drone', status))

    def _publish_diagnostics(self) -> None:
        diag = self._link.diagnostics()
        if diag is None:
            return
        name = f'{self.get_fully_qualified_name()}: mavlink'
        self._diag_pub.publish(make_array(self.get_clock().now().to_msg(),
                                          [self._status_msg(name, diag)]))

    def destroy_node(self) -> None:
        """Stop the link threads and the endpoint (threads joined) before the publishers."""
        self._link.close()
        super().destroy_node()


def _check_bounds(p: dict) -> None:
    if not p['bounds.thrust_max_n'] > p['bounds.thrust_min_n']:
        raise ParameterError(f"bounds.thrust_max_n: must be > bounds.thrust_min_n, got "
                             f"{p['bounds.thrust_max_n']} <= {p['bounds.thrust_min_n']}")


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros drone_bridge``."""
    # The arm / kill / land services wait for the vehicle's ACK: they are on service_node,
    # which run_node spins on a multi-threaded executor of its own (side_nodes).
    run_node('drone_bridge', DroneBridge, lambda: GraphExecutor(num_threads=4), args)


if __name__ == '__main__':
    main()
