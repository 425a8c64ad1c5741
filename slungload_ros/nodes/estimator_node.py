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
import time
from typing import Dict, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

from ..core.errors import SlungLoadError
from ..core.estimator import ATTITUDE, LOST, MEASURED, MOCAP, PREDICTING
from ..core.factory import build_estimator, needs_disturbance_states
from ..core.filter_clock import PhaseLockedClock
from ..core.ground_contact import GroundContact
from ..core.kinematics import swing_angles
from ..core.params import (ControllerParams, EstimatorParams, VehicleParams, default_config_dir,
                           rates)
from ..core.pose_pairing import PosePairer
from ..links.attitude_frames import AttitudeError, quaternion_to_matrix
from .graph_diagnostics import (ERROR, OK, WARN, DiagnosticThresholds, above_level,
                                make_array, make_status, rate_level, ratio_level, worst)
from .params import declare_from_schema, reject_runtime_changes, static_keys
from .executors import run_node
from ..io.msg_layout import COMMAND_NAMES, STATE_FIELDS
from ..io.rate import RateMeter
from ..io.stamps import stamp_ns, time_from_ns
from .polled import POLLED, PolledGroup, receive_time_s, take_queued
from .qos import EVENTS, STREAM
from .state_codec import parse_command, state_positions

__all__ = ['EstimatorNode', 'STATE_FIELDS', 'COMMAND_NAMES', 'main']


_INPUTS = ('quad_pose', 'load_pose', 'attitude', 'command')


class EstimatorNode(Node):
    """Dual-rate KF node. Keyword arguments go to :class:`rclpy.node.Node`."""

    def __init__(self, **kwargs):
        super().__init__('estimator', automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        self._cli_args = kwargs.get('cli_args')
        self.params = declare_from_schema(self, 'estimator', cli_args=self._cli_args)
        p = self.params
        kind = str(p['controller.type'])
        # An unknown kind raises ParameterError here, before anything is built.
        needs_disturbance_states(kind)
        self.vehicle = VehicleParams.from_params(p)
        control_hz, self.mocap_hz, self.attitude_hz = rates(p)
        self.control_hz = control_hz
        self.ts = 1.0 / control_hz
        # The estimator knows the controller's type and discretisation only, which is all
        # the model and the disturbance states depend on.
        ctrl = ControllerParams(kind=kind, ts=self.ts,
                                discretisation=str(p['controller.discretisation']))
        self.kf = build_estimator(self.vehicle, ctrl, EstimatorParams.from_params(p))
        self.world = str(p['frames.world'])
        self.base = str(p['frames.base'])
        self.child = str(p['frames.child'])
        self.pair_tol_ns = int(float(p['estimator_node.pair_tolerance_s']) * 1e9)
        self.lock_ratio = float(p['estimator_node.phase_lock_ratio'])
        self.cmd_timeout_ns = int(float(p['estimator_node.command_timeout_s']) * 1e9)
        self.contact = GroundContact(float(p['flight.ground_z_m']),
                                     float(p['estimator_node.ground_contact_m']),
                                     self.vehicle.f_eq)

        self._lock = threading.Lock()
        self._pairer = PosePairer(self.pair_tol_ns)
        self._last_in: Dict[str, int] = {k: -1 for k in _INPUTS}
        self._pending_mocap_ns: Optional[int] = None
        self._u = self.vehicle.u_eq.copy()
        self._u_ns: Optional[int] = None
        self._orientation = None  # latest Imu quaternion (x, y, z, w)
        self._rot = np.eye(3)
        self.received = {k: 0 for k in _INPUTS}
        self.rejected: Dict[str, Dict[str, int]] = {k: {} for k in _INPUTS}
        self._health = 'none'
        self.predicting_episodes = 0
        t0 = self._now_ns() * 1e-9
        self._meters = {k: RateMeter(t0) for k in ('pairs', 'attitude', 'command', 'steps')}
        self._win = {'rx': dict(self.received), 'rej': 0, 'nis': (0, 0.0, 0, 0.0)}

        self._fast = MutuallyExclusiveCallbackGroup()
        self._slow = MutuallyExclusiveCallbackGroup()
        self._pose_subs = {
            body: self.create_subscription(PoseStamped, f'mocap/{body}/pose',
                                           lambda m, b=body: self._on_pose(b, m), STREAM,
                                           callback_group=self._fast)
            for body in ('quad', 'load')}
        polled = PolledGroup()
        self._att_sub = self.create_subscription(Imu, 'drone/attitude', self._on_attitude,
                                                 POLLED, callback_group=polled)
        self._cmd_sub = self.create_subscription(JointState, 'control/attitude_thrust',
                                                 self._on_command, POLLED,
                                                 callback_group=polled)
        self.pub_state = self.create_publisher(JointState, 'estimator/state', STREAM)
        self.pub_odom = self.create_publisher(Odometry, 'estimator/odometry', STREAM)
        self.pub_swing = self.create_publisher(JointState, 'estimator/swing', STREAM)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        # The filter clock is a thread of its own, not an executor timer: a mocap frame wakes
        # it at once (a timer queued behind 500 Hz attitude callbacks added up to a period of
        # latency), and between frames it keeps Ts from the last step (phase lock).
        self._wake = threading.Condition()
        self._mocap_ready = False
        self._step_lock = threading.Lock()
        self._pclock = PhaseLockedClock(self.ts, 1.0 / self.mocap_hz, self.lock_ratio)
        self._stop = threading.Event()
        self._clock_thread = threading.Thread(target=self._clock_loop,
                                              name='estimator-clock', daemon=True)
        self._clock_thread.start()
        th = DiagnosticThresholds.from_params(p)
        self.create_timer(th.period_s, self._on_diagnostics, callback_group=self._slow)
        reject_runtime_changes(self, static_keys('estimator'))
        self.get_logger().info(
            f'estimator: Ts {self.ts * 1e3:.1f} ms, controller.type {kind} '
            f'({"with" if self.kf.with_disturbance else "without"} disturbance states), '
            f'gain {self.kf.params.gain}; defaults from {default_config_dir()}')

    # ------------------------------------------------------------ input checks
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _reject(self, what: str, reason: str, detail: str) -> None:
        with self._lock:
            self.rejected[what][reason] = self.rejected[what].get(reason, 0) + 1
        self.get_logger().warning(f'{what} rejected ({reason}): {detail}',
                                  throttle_duration_sec=1.0)

    def _in_order(self, what: str, ns: int) -> bool:
        if ns <= self._last_in[what]:
            self._reject(what, 'out_of_order', f'stamp {ns * 1e-9:.6f} s is not after '
                                               f'{self._last_in[what] * 1e-9:.6f} s')
            return False
        self._last_in[what] = ns
        return True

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
        self.received[what] += 1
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
        pair = self._pairer.add(body, ns, pos)
        if pair is not None:
            self._add_mocap(*pair)

    def _add_mocap(self, frame_ns: int, quad, load) -> None:
        try:
            theta_l, phi_l = swing_angles(quad, load)
        except SlungLoadError as exc:
            self._reject('load_pose', 'geometry', str(exc))
            return
        with self._lock:
            ok = self.kf.add_measurement(MOCAP, frame_ns * 1e-9,
                                         [quad[0], quad[1], quad[2], theta_l, phi_l])
        if not ok:
            self.get_logger().warning(f'mocap frame at {frame_ns * 1e-9:.6f} s rejected by '
                                      'the filter (stale or out of order)',
                                      throttle_duration_sec=1.0)
            return
        self._meters['pairs'].tick()
        with self._wake:
            self._pending_mocap_ns = frame_ns
            step = self._pclock.wake(time.monotonic(), True)
            self._mocap_ready = not step
            # The deadline moved: let the clock thread wait for the new one.
            self._wake.notify()
        if step:
            # Stepping here, in the callback that brought the frame, saves the hand-off to
            # the clock thread (which waits for the GIL up to the switch interval).
            self._step(self._now_ns())

    def _on_attitude(self, msg: Imu) -> None:
        what = 'attitude'
        self.received[what] += 1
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
        # R = Rz(psi) Ry(theta) Rx(phi) (Eq. 2-1): row 3 is [-s_th, c_th s_phi, c_th c_phi].
        phi = math.atan2(R[2, 1], R[2, 2])
        theta = -math.asin(min(max(R[2, 0], -1.0), 1.0))
        with self._lock:
            ok = self.kf.add_measurement(ATTITUDE, ns * 1e-9, [phi, theta])
            if ok:
                self._orientation = (q.x, q.y, q.z, q.w)
                self._rot = R
        if ok:
            self._meters['attitude'].tick()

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
        self.received[what] += 1
        u, reason, detail = parse_command(msg.name, msg.position)
        if u is None:
            self._reject(what, reason, detail)
            return
        # A command carries the stamp of the estimate it came from (latency tracing), which
        # need not increase; the drone applies commands in arrival order, and so does this.
        self._u = u
        self._u_ns = self._now_ns() if arrival_ns is None else arrival_ns
        self._meters['command'].tick()

    # ------------------------------------------------------------ filter clock
    def _clock_loop(self) -> None:
        """Deadline steps of the filter clock (frames step in their own callback)."""
        clock = self._pclock
        while not self._stop.is_set():
            with self._wake:
                d = clock.deadline
                self._wake.wait(0.1 if d is None else max(0.0, d - time.monotonic()))
                if self._stop.is_set():
                    return
                step = clock.wake(time.monotonic(), self._mocap_ready)
                if step:
                    self._mocap_ready = False
            if not step:
                # No step due: keep the polled queues short all the same.
                with self._step_lock:
                    self._take_inputs()
                continue
            try:
                self._step(self._now_ns())
            except Exception as exc:  # noqa: BLE001 - the clock must outlive one bad step.
                self.get_logger().error(f'filter step failed: {exc}',
                                        throttle_duration_sec=1.0)

    def destroy_node(self):
        self._stop.set()
        with self._wake:
            self._wake.notify()
        if self._clock_thread.is_alive():
            self._clock_thread.join(timeout=1.0)
        return super().destroy_node()

    def _applied_input(self, now: int) -> np.ndarray:
        if self._u_ns is None or now - self._u_ns > self.cmd_timeout_ns:
            return self.vehicle.u_eq
        return self._u

    def _step(self, now: int) -> None:
        with self._step_lock:
            self._step_locked(now)

    def _step_locked(self, now: int) -> None:
        self._take_inputs()
        if not self.kf.initialised:
            return
        with self._wake:
            mocap = self._pending_mocap_ns
            self._pending_mocap_ns = None
        # The frame's own stamp traces latency from the camera to the command; it may be a
        # few ms older than the previous (timer) step's time, which the consumers accept.
        stamp = mocap if mocap is not None else now
        with self._lock:
            # On the floor with idle thrust the floor carries the weight (core/ground_contact).
            u = self.contact.input(self._applied_input(now), self.kf.x[2])
            est = self.kf.step(stamp * 1e-9, u)
            var = est.covariance_diag.copy()
            rot = self._rot.copy()
            orientation = self._orientation
        self._meters['steps'].tick()
        if est.health != self._health:
            # Short gaps (predicting) are counted, not logged: only the loss and the return
            # from it are news.
            if LOST in (est.health, self._health):
                text = (f'estimate {self._health} -> {est.health} (newest motion-capture '
                        f'correction {est.mocap_age_s:.2f} s old)')
                # rclpy binds one severity to each logging call site, hence two calls.
                if est.health == LOST:
                    self.get_logger().error(text)
                else:
                    self.get_logger().warning(text)
            if est.health == PREDICTING:
                self.predicting_episodes += 1
            self._health = est.health
        self._publish(stamp, est, var, rot, orientation)

    def _publish(self, stamp: int, est, var, rot, orientation) -> None:
        t = time_from_ns(stamp)
        xi = est.xi
        st = JointState()
        st.header.stamp = t
        st.header.frame_id = self.world
        st.name = list(STATE_FIELDS)
        st.position = state_positions(est)
        self.pub_state.publish(st)

        od = Odometry()
        od.header.stamp = t
        od.header.frame_id = self.world
        od.child_frame_id = self.child
        od.pose.pose.position.x, od.pose.pose.position.y, od.pose.pose.position.z = (
            float(xi[0]), float(xi[1]), float(xi[2]))
        if orientation is not None:
            o = od.pose.pose.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in orientation)
        # nav_msgs/Odometry carries the twist in the child (body) frame.
        v_body = rot.T @ xi[5:8]
        tw = od.twist.twist.linear
        tw.x, tw.y, tw.z = (float(v) for v in v_body)
        pc = [0.0] * 36
        for i in range(3):
            pc[i * 7] = float(var[i])
        od.pose.covariance = pc
        tcov = rot.T @ np.diag(var[5:8]) @ rot
        tc = [0.0] * 36
        for i in range(3):
            for j in range(3):
                tc[i * 6 + j] = float(tcov[i, j])
        od.twist.covariance = tc
        self.pub_odom.publish(od)

        sw = JointState()
        sw.header.stamp = t
        sw.header.frame_id = self.world
        sw.name = ['theta_l', 'phi_l']
        sw.position = [float(xi[3]), float(xi[4])]
        sw.velocity = [float(xi[8]), float(xi[9])]
        self.pub_swing.publish(sw)

    # ------------------------------------------------------------ diagnostics
    def _on_diagnostics(self) -> None:
        th = DiagnosticThresholds.from_params(
            {n: self.get_parameter(n).value for n in self.params if n.startswith('diag')})
        now = self._now_ns()
        t = now * 1e-9
        rates_now = {k: m.sample(t)[0] for k, m in self._meters.items()}
        with self._lock:
            stats = self.kf.stats
            rms = self.kf.innovation_rms()
            rejected = {k: dict(v) for k, v in self.rejected.items()}
            received = dict(self.received)
            initialised = self.kf.initialised
            n_m, m_m = stats.mocap_updates, stats.nis_mocap_mean
            n_a, m_a = stats.attitude_updates, stats.nis_attitude_mean
            kf_rej = (stats.rejected_stale, stats.rejected_out_of_order, stats.rejected_invalid)
            gate = (stats.rejected_gate, stats.reacquisitions)
            health = self._health
        d_gate = gate[0] - self._win.get('gate', 0)
        rej_total = sum(sum(v.values()) for v in rejected.values())
        rx_total = sum(received.values())
        w = self._win
        d_rx = rx_total - sum(w['rx'].values())
        d_rej = rej_total - w['rej']
        pn_m, pm_m, pn_a, pm_a = w['nis']
        # Windowed NIS from the running means: (n2 m2 - n1 m1) / (n2 - n1).
        nis_m = (n_m * m_m - pn_m * pm_m) / (n_m - pn_m) / 5.0 if n_m > pn_m else 0.0
        nis_a = (n_a * m_a - pn_a * pm_a) / (n_a - pn_a) / 2.0 if n_a > pn_a else 0.0
        self._win = {'rx': received, 'rej': rej_total, 'nis': (n_m, m_m, n_a, m_a),
                     'gate': gate[0]}

        levels = [rate_level(rates_now['pairs'], self.mocap_hz, th),
                  rate_level(rates_now['attitude'], self.attitude_hz, th),
                  ratio_level(d_rej, d_rx, th.rejected_warn_ratio, th.rejected_error_ratio)]
        lv_in = worst(levels)
        msg_in = ('inputs nominal' if lv_in == OK else
                  f'mocap {rates_now["pairs"]:.0f}/{self.mocap_hz:.0f} Hz, attitude '
                  f'{rates_now["attitude"]:.0f}/{self.attitude_hz:.0f} Hz, {d_rej} rejected')
        vals = {'mocap_frames_hz': rates_now['pairs'], 'mocap_expected_hz': self.mocap_hz,
                'attitude_hz': rates_now['attitude'], 'attitude_expected_hz': self.attitude_hz,
                'command_hz': rates_now['command'], 'unpaired_poses': self._pairer.unpaired,
                'rejected_total': rej_total}
        for k in _INPUTS:
            vals[f'{k}_received'] = received[k]
            for reason, n in sorted(rejected[k].items()):
                vals[f'{k}_rejected_{reason}'] = n
        hw = self.get_fully_qualified_name()
        s_in = make_status(f'{hw}: inputs', hw, lv_in, msg_in, vals)

        lv_f = worst([rate_level(rates_now['steps'], self.control_hz, th),
                      above_level(nis_m, th.nis_warn, th.nis_error),
                      above_level(nis_a, th.nis_warn, th.nis_error)])
        if d_gate:
            lv_f = worst([lv_f, WARN])
        if not initialised:
            lv_f, msg_f = WARN, 'waiting for the first motion-capture frame (both bodies)'
        elif health != MEASURED:
            lv_f = worst([lv_f, WARN if health == 'predicting' else ERROR])
            msg_f = f'estimate {health}: no motion-capture correction for a while'
        elif d_gate:
            msg_f = f'{d_gate} motion-capture poses rejected by the innovation gate'
        else:
            msg_f = ('filter nominal' if lv_f == OK else
                     f'steps {rates_now["steps"]:.0f}/{self.control_hz:.0f} Hz, NIS per value '
                     f'mocap {nis_m:.2f} attitude {nis_a:.2f}')
        fvals = {'steps_hz': rates_now['steps'], 'expected_hz': self.control_hz,
                 'disturbance_states': self.kf.with_disturbance,
                 'nis_per_value_mocap': nis_m, 'nis_per_value_attitude': nis_a,
                 'mocap_updates': n_m, 'attitude_updates': n_a,
                 'rejected_stale': kf_rej[0], 'rejected_out_of_order': kf_rej[1],
                 'rejected_invalid': kf_rej[2], 'health': health,
                 'rejected_gate': gate[0], 'rejected_gate_window': d_gate,
                 'reacquisitions': gate[1], 'predicting_episodes': self.predicting_episodes}
        for i, name in enumerate(('x', 'y', 'z', 'theta_l', 'phi_l')):
            fvals[f'innovation_rms_{name}'] = float(rms[MOCAP][i])
        for i, name in enumerate(('phi', 'theta')):
            fvals[f'innovation_rms_{name}'] = float(rms[ATTITUDE][i])
        s_f = make_status(f'{hw}: filter', hw, lv_f, msg_f, fvals)
        self.pub_diag.publish(make_array(time_from_ns(now), [s_in, s_f]))


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros estimator``."""
    # One thread serves the callbacks (the filter clock has its own): the multi-threaded
    # executor's hand-off cost more latency than it saved here.
    run_node('estimator', EstimatorNode, SingleThreadedExecutor, args)


if __name__ == '__main__':
    main()
