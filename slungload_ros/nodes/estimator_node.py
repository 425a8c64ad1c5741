"""Estimator node: the dual-rate Kalman filter of core/estimator.py on the ROS graph.

Subscribes mocap/quad/pose and mocap/load/pose (paired by stamp: one mocap measurement needs
both bodies of the same frame), drone/attitude (Imu quaternion -> thesis phi, theta) and
control/attitude_thrust (the input applied over the last period; u_eq before the first
command or when commands stop). Publishes estimator/state, estimator/odometry and
estimator/swing, and /diagnostics at 1 Hz.

Clock (msg_docs/topics.md): the filter steps every Ts, phase-locked to motion capture: a new
mocap frame triggers a step when at least ``phase_lock_ratio * Ts`` has passed since the
last one, otherwise a timer steps Ts after the last step. The estimate's header.stamp is the
stamp of the mocap frame used in the step, else the step time.

Only the mocap poses wake the executor. Attitude (500 Hz) and commands are polled
(nodes/polled.py): each step first takes every sample queued since the last one, which is
what the dual-rate filter corrects with, and the clock thread takes them at least every
0.1 s while no step runs. That saves ~600 executor wakes a second on the critical path.

Bad input (NaN, wrong frame_id, out-of-order stamps, zero quaternions, malformed commands)
is dropped with a throttled log and counted in /diagnostics; it never stops the node.
"""

import math
import threading
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import Imu, JointState

from ..core.errors import SlungLoadError
from ..core.estimator import MEASURED
from ..core.factory import needs_disturbance_states
from ..core.filter_clock import PhaseLockedClock
from ..core.filter_feed import FilterFeed
from ..core.params import VehicleParams, default_config_dir, rates
from ..links.attitude_frames import AttitudeError, quaternion_to_matrix
from ..io.estimator_monitor import EstimatorMonitor, FilterCounts
from ..io.filter_thread import FilterClockThread
from ..io.load_id_feed import LoadIdFeed
from ..io.load_msg import describe_load
from ..io.msg_layout import COMMAND_NAMES, STATE_FIELDS
from ..io.stamps import stamp_ns, time_from_ns
from .estimator_msgs import EstimatorOutputs
from .executors import run_node
from .graph_diagnostics import (ERROR, OK, WARN, above_level, make_array, make_status,
                                rate_level, ratio_level, worst)
from .params import SchemaNode
from .intra import LinkNodeMixin
from .polled import POLLED, PollingNode, receive_time_s, take_queued
from .qos import EVENTS, STREAM
from .state_codec import parse_command

__all__ = ['EstimatorNode', 'STATE_FIELDS', 'COMMAND_NAMES', 'main']


class EstimatorNode(LinkNodeMixin, PollingNode, SchemaNode):
    """Dual-rate KF node. Keyword arguments go to :class:`rclpy.node.Node`; ``intra`` (an
    :class:`~.intra.IntraBus`) takes its poses, attitude and commands from the nodes of its
    process and hands its estimates to them (the composed chain, nodes/chain.py)."""

    def __init__(self, **kwargs):
        super().__init__('estimator', **kwargs)
        p = self.params
        kind = str(p['controller.type'])
        # An unknown kind raises ParameterError here, before anything is built.
        needs_disturbance_states(kind)
        self.vehicle = VehicleParams.from_params(p)
        self.control_hz, self.mocap_hz, self.attitude_hz = rates(p)
        self.ts = 1.0 / self.control_hz
        self.feed = FilterFeed.from_params(p, self.vehicle)
        self.kf = self.feed.kf
        self.world = str(p['frames.world'])
        self.base = str(p['frames.base'])
        self.child = str(p['frames.child'])
        self.lock_ratio = float(p['estimator_node.phase_lock_ratio'])
        self.monitor = EstimatorMonitor(self._now_ns() * 1e-9, self.mocap_hz, self.attitude_hz,
                                        self.control_hz)

        self._fast = MutuallyExclusiveCallbackGroup()
        self._slow = MutuallyExclusiveCallbackGroup()
        self._pose_subs = {
            body: self.create_link_subscription(PoseStamped, f'mocap/{body}/pose',
                                                lambda m, b=body: self._on_pose(b, m), STREAM,
                                                callback_group=self._fast)
            for body in ('quad', 'load')}
        # In the chain process (a bus) the drone bridge's reader thread hands each attitude
        # sample over as it comes, so the step that a mocap frame triggers has none left to
        # take (0.2 ms of its latency, measured). Commands stay queued: they are published
        # from inside a step (estimate -> controller -> command), under the step lock.
        self._att_sub = self.create_link_subscription(
            Imu, 'drone/attitude', self._on_attitude_locked, POLLED,
            polled=self.intra is None)
        self._cmd_sub = self.create_link_subscription(JointState, 'control/attitude_thrust',
                                                      None, POLLED, polled=True)
        self.out = EstimatorOutputs(self, self.world, self.child)
        self.load_id = LoadIdFeed(p, self.vehicle, self.feed, self._log)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        # A thread, not an executor timer, runs the filter clock (io/filter_thread.py).
        self._step_lock = threading.Lock()
        self._filter_clock = FilterClockThread(
            PhaseLockedClock(self.ts, 1.0 / self.mocap_hz, self.lock_ratio),
            lambda: self._step(self._now_ns()), self._take_inputs_locked, self._step_failed)
        self._filter_clock.start()
        self.create_timer(self.diagnostic_thresholds().period_s, self._on_diagnostics,
                          callback_group=self._slow)
        self.create_timer(0.5, self._publish_load, callback_group=self._slow)
        self.refuse_static_changes()
        self.get_logger().info(
            f'estimator: Ts {self.ts * 1e3:.1f} ms, controller.type {kind} '
            f'({"with" if self.kf.with_disturbance else "without"} disturbance states), '
            f'gain {self.kf.params.gain}; defaults from {default_config_dir()}')

    # ------------------------------------------------------------ input checks
    def _log(self, level: str, text: str) -> None:
        if level == 'error':
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)

    def _publish_load(self) -> None:
        self.out.publish_load(self._now_ns(), self.load_id.estimate())

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # Counts under the names the tier-2 tests and tools read.
    received = property(lambda self: self.monitor.ledger.received)
    rejected = property(lambda self: self.monitor.ledger.rejected)

    def _reject(self, what: str, reason: str, detail: str) -> None:
        self.monitor.ledger.reject(what, reason)
        self.get_logger().warning(f'{what} rejected ({reason}): {detail}',
                                  throttle_duration_sec=1.0)

    def _in_order(self, what: str, ns: int) -> bool:
        late = self.monitor.ledger.out_of_order(what, ns)
        if late is not None:
            self._reject(what, 'out_of_order', late)
        return late is None

    def _on_pose(self, body: str, msg: PoseStamped) -> None:
        """A pose callback; it also takes the other body's poses that are already queued.

        The bridge publishes both poses of a frame back to back, so the partner is usually
        queued by the time this runs: taking it here completes the pair (and steps the
        filter) without a second executor wake, about 0.2 ms of the latency budget.
        """
        self._handle_pose(body, msg)
        other = 'load' if body == 'quad' else 'quad'
        for queued, _info in take_queued(self._pose_subs[other]):
            self._handle_pose(other, queued)

    def _handle_pose(self, body: str, msg: PoseStamped) -> None:
        what = f'{body}_pose'
        self.monitor.ledger.receive(what)
        if msg.header.frame_id != self.world:
            self._reject(what, 'frame_id', f'{msg.header.frame_id!r}, expected {self.world!r}')
            return
        p = msg.pose.position
        o = msg.pose.orientation
        pos = (p.x, p.y, p.z)
        if not all(math.isfinite(v) for v in pos + (o.x, o.y, o.z, o.w)):
            self._reject(what, 'not_finite', f'position {pos}, orientation '
                                             f'{(o.x, o.y, o.z, o.w)}')
            return
        ns = stamp_ns(msg.header.stamp)
        if not self._in_order(what, ns):
            return
        pair = self.feed.add_pose(body, ns, pos)
        if pair is not None:
            self._add_mocap(*pair)

    def _add_mocap(self, frame_ns: int, quad, load) -> None:
        try:
            ok = self.feed.add_mocap(frame_ns, quad, load)
        except SlungLoadError as exc:
            self._reject('load_pose', 'geometry', str(exc))
            return
        if not ok:
            self.get_logger().warning(f'mocap frame at {frame_ns * 1e-9:.6f} s rejected by '
                                      'the filter (stale or out of order)',
                                      throttle_duration_sec=1.0)
            return
        self.monitor.tick('pairs')
        if self._filter_clock.frame(frame_ns):
            # Stepping here, in the callback that brought the frame, saves the hand-off to
            # the clock thread (which waits for the GIL up to the switch interval).
            self._step(self._now_ns())
        # After the step: the identification (core/load_id.py) never delays an estimate.
        if self.load_id.add_mocap(frame_ns, quad, load):
            self._publish_load()

    def _on_attitude(self, msg: Imu) -> None:
        what = 'attitude'
        self.monitor.ledger.receive(what)
        if msg.header.frame_id != self.base:
            self._reject(what, 'frame_id', f'{msg.header.frame_id!r}, expected {self.base!r}')
            return
        q = msg.orientation
        try:
            R = quaternion_to_matrix((q.w, q.x, q.y, q.z))
        except AttitudeError as exc:
            self._reject(what, 'quaternion', str(exc))
            return
        ns = stamp_ns(msg.header.stamp)
        if not self._in_order(what, ns):
            return
        if self.feed.add_attitude(ns, R, (q.x, q.y, q.z, q.w)):
            self.monitor.tick('attitude')

    def _on_attitude_locked(self, msg: Imu) -> None:
        with self._step_lock:
            self._on_attitude(msg)

    def _take_inputs(self) -> None:
        """Hand the attitude and command samples queued since the last call to their handlers."""
        for msg, _info in take_queued(self._att_sub):
            self._on_attitude(msg)
        sim_time = self.get_clock().ros_time_is_active
        for msg, info in take_queued(self._cmd_sub):
            now = self._now_ns()
            arrival = now if sim_time else min(int(receive_time_s(info, now * 1e-9) * 1e9), now)
            self._on_command(msg, arrival)

    def _on_command(self, msg: JointState, arrival_ns: Optional[int] = None) -> None:
        what = 'command'
        self.monitor.ledger.receive(what)
        u, reason, detail = parse_command(msg.name, msg.position)
        if u is None:
            self._reject(what, reason, detail)
            return
        # A command carries the stamp of the estimate it came from (latency tracing), which
        # need not increase; the drone applies commands in arrival order, and so does this.
        arrival_ns = self._now_ns() if arrival_ns is None else arrival_ns
        self.feed.set_command(u, arrival_ns)
        self.load_id.add_thrust(arrival_ns, float(u[0]))
        self.monitor.tick('command')

    # ------------------------------------------------------------ filter clock
    def _take_inputs_locked(self) -> None:
        # No step due: keep the polled queues short all the same.
        with self._step_lock:
            self._take_inputs()

    def _step_failed(self, exc: Exception) -> None:
        self.get_logger().error(f'filter step failed: {exc}', throttle_duration_sec=1.0)

    def destroy_node(self):
        self._filter_clock.stop()
        self.load_id.stop()
        return super().destroy_node()

    def _step(self, now: int) -> None:
        with self._step_lock:
            self._take_inputs()
            if not self.kf.initialised:
                return
            mocap = self._filter_clock.take_frame()
            # The frame's own stamp traces latency from the camera to the command; it may be
            # a few ms older than the previous (timer) step's time, which consumers accept.
            stamp = mocap if mocap is not None else now
            step = self.feed.step(stamp, now)
            est = step.estimate
            self.monitor.tick('steps')
            note = self.monitor.health.update(est.health, est.mocap_age_s)
            # rclpy binds one severity to each logging call site, hence two calls.
            if note is not None and note[0] == 'error':
                self.get_logger().error(note[1])
            elif note is not None:
                self.get_logger().warning(note[1])
            self.out.publish(stamp, step)

    # ------------------------------------------------------------ diagnostics
    def _on_diagnostics(self) -> None:
        th = self.diagnostic_thresholds()
        now = self._now_ns()
        with self.feed.lock:
            counts = FilterCounts.of(self.kf)
        w = self.monitor.window(now * 1e-9, counts, self.feed.pairer.unpaired)
        r, ex = w.rates, w.expected
        lv_in = worst([rate_level(r['pairs'], ex['pairs'], th),
                       rate_level(r['attitude'], ex['attitude'], th),
                       ratio_level(w.rejected, w.received, th.rejected_warn_ratio,
                                   th.rejected_error_ratio)])
        msg_in = ('inputs nominal' if lv_in == OK else
                  f'mocap {r["pairs"]:.0f}/{ex["pairs"]:.0f} Hz, attitude '
                  f'{r["attitude"]:.0f}/{ex["attitude"]:.0f} Hz, {w.rejected} rejected')
        hw = self.get_fully_qualified_name()
        s_in = make_status(f'{hw}: inputs', hw, lv_in, msg_in, w.input_values)
        lv_f = worst([rate_level(r['steps'], ex['steps'], th),
                      above_level(w.nis_mocap, th.nis_warn, th.nis_error),
                      above_level(w.nis_attitude, th.nis_warn, th.nis_error)]
                     + ([WARN] if w.gated else []))
        if not w.initialised:
            lv_f, msg_f = WARN, 'waiting for the first motion-capture frame (both bodies)'
        elif w.health != MEASURED:
            lv_f = worst([lv_f, WARN if w.health == 'predicting' else ERROR])
            msg_f = f'estimate {w.health}: no motion-capture correction for a while'
        elif w.gated:
            msg_f = f'{w.gated} motion-capture poses rejected by the innovation gate'
        else:
            msg_f = ('filter nominal' if lv_f == OK else
                     f'steps {r["steps"]:.0f}/{ex["steps"]:.0f} Hz, NIS per value '
                     f'mocap {w.nis_mocap:.2f} attitude {w.nis_attitude:.2f}')
        s_f = make_status(f'{hw}: filter', hw, lv_f, msg_f, w.filter_values)
        load = self.load_id.estimate()
        lv_l = {'converged': OK, 'waiting': OK, 'out_of_limits': ERROR,
                'failed': ERROR}.get(load.status, WARN)
        s_l = make_status(f'{hw}: load', hw, lv_l, describe_load(load),
                          {'status': load.status, 'cable_length_m': load.cable_length_m,
                           'load_mass_kg': load.load_mass_kg,
                           'vehicle_mass_kg': load.vehicle_mass_kg, 'windows': load.windows,
                           'rejected': self.load_id.rejected,
                           'rebuilt': self.load_id.rebuilder.built})
        self.pub_diag.publish(make_array(time_from_ns(now), [s_in, s_f, s_l]))


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros estimator``."""
    # One thread serves the callbacks (the filter clock has its own): the multi-threaded
    # executor's hand-off cost more latency than it saved here.
    run_node('estimator', EstimatorNode, SingleThreadedExecutor, args)


if __name__ == '__main__':
    main()
