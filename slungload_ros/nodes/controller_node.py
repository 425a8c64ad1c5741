"""Controller node: picks the flight law from the mission state and runs it on each estimate.

A thin node over core/flight_supervisor.py (FlightLawSupervisor), which holds the logic below.

Off -> publish nothing. Idle -> idle thrust (bounds.thrust_min_n), zero tilt, reached from a
landing by the spool-down it began (landing.spool_down_s); Idle with phase 'landing' -> core
landing law. Hover -> core hover law (PI altitude, PD x/y on the take-off point). Auto and
Manual -> the configured controller (controller.type lqi | mpc_i | mpc_du, controller.feedback),
started bumplessly from the last applied command, toward a set point that moves to each new
mission/reference along a minimum-jerk path (controller.shaping, core/reference_shaping.py).
LQI and MPC-I hold the integral of an axis whose set point moves until the vehicle arrives
(controller.integral_hold, core/integral_hold.py). The law runs once per new estimator/state
and publishes control/attitude_thrust (header.stamp = the estimate's stamp) and control/solver.

With controller.type ltv_mpc the node starts a planning process (io/plan_worker.py; planning
and condensing in this process stalled the loop by 8-13 ms) and each leg flies its plan
(core/plan_legs.py): the set point holds while the plan is made, the control loop takes it
when it comes without waiting for it, and the planned path is published on control/plan
(nav_msgs/Path, latched; an empty path when a leg's plan failed and the leg is shaped).

A watchdog (control rate, same callback group, core/upstream_watch.py) covers the nodes
before it. A silent mission (mission/heartbeat older than freshness.mission_timeout_s) in any
state but Off, or a lost estimate while flying (none for freshness.estimate_timeout_s, or one
whose health is 'lost'), makes it stop commanding, so that the drone bridge hands the vehicle
to the autopilot's land mode (landing.on_estimate_loss: open_loop flies the landing law's
open-loop descent instead, for autopilots without one). In Idle without an estimate it keeps
the idle thrust streaming.
"""

import threading
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ..core.estimator import LOST
from ..core.flight_supervisor import PENDING, PHASES, FlightLawSupervisor, LawOutput, mode_for
from ..core.metrics import percentiles
from ..io.load_id_feed import ControllerLoad
from ..io.msg_layout import COMMAND_NAMES, SOLVER_NAMES
from ..io.plan_worker import PlanWorker
from ..io.rate import RateMeter
from ..io.stamps import stamp_ns, time_from_ns
from .graph_diagnostics import (ERROR, OK, WARN, DiagnosticThresholds, above_level,
                                make_array, make_status, rate_level, ratio_level, worst)
from .params import SchemaNode
from .executors import run_node
from .intra import LinkNodeMixin
from .qos import EVENTS, LATCHED, STREAM
from .state_codec import StateDecoder

__all__ = ['ControllerNode', 'SOLVER_NAMES', 'PHASES', 'PENDING', 'mode_for', 'main']


class ControllerNode(LinkNodeMixin, SchemaNode):
    """Flight-law node. Keyword arguments go to :class:`rclpy.node.Node`; ``intra`` (an
    :class:`~.intra.IntraBus`) takes its estimates from the estimator of its process and
    hands its commands to the drone bridge there (the composed chain, nodes/chain.py).

    Every callback that reads or changes the supervisor holds :attr:`_law_lock`: with a bus
    the estimates come in the estimator's thread, beside this node's executor."""

    def __init__(self, **kwargs):
        super().__init__('controller', **kwargs)
        p = self.params
        self.sup = FlightLawSupervisor(p, self._log)
        self.vehicle = self.sup.vehicle
        self.cp = self.sup.cp
        self.ts = self.sup.ts
        self.control_hz = 1.0 / self.ts
        self.landing_params = self.sup.landing_params
        self.shaper = self.sup.shaper
        self.integral_hold = self.sup.integral_hold
        self.world = str(p['frames.world'])
        self.est_timeout_ns = int(self.sup.est_timeout_s * 1e9)
        self._decoder = StateDecoder()
        self._lock = threading.Lock()
        self._law_lock = threading.Lock()
        self._last_rx_ns: Optional[int] = None
        self._last_est_ns = -1
        self.rejected = {}
        self.received = 0
        self._win = {'solves': 0, 'fallbacks': 0, 'received': 0, 'rejected': 0, 'overruns': 0}
        t0 = self._now_ns() * 1e-9
        self._meters = {'estimates': RateMeter(t0), 'commands': RateMeter(t0)}

        self._ctrl_group = MutuallyExclusiveCallbackGroup()
        self._mission_group = MutuallyExclusiveCallbackGroup()
        self._diag_group = MutuallyExclusiveCallbackGroup()
        self.create_link_subscription(JointState, 'estimator/state', self._locked(self._on_state),
                                      STREAM, callback_group=self._ctrl_group)
        for topic, cb in (('mission/state', lambda m: self.sup.set_mission_state(m.data)),
                          ('mission/phase', lambda m: self.sup.set_mission_phase(m.data))):
            self.create_subscription(String, topic, self._locked(cb), LATCHED,
                                     callback_group=self._mission_group)
        self.create_subscription(
            String, 'mission/heartbeat',
            self._locked(lambda m: self.sup.mission_heartbeat(self._now_ns() * 1e-9)),
            STREAM, callback_group=self._mission_group)
        self.create_subscription(PointStamped, 'mission/reference',
                                 self._locked(self._on_reference), LATCHED,
                                 callback_group=self._mission_group)
        self.create_subscription(Path, 'mission/plan', self._locked(self._on_route), LATCHED,
                                 callback_group=self._mission_group)
        # The identified load: the tracker is rebuilt in a thread of its own.
        self.load = ControllerLoad(self.sup, self._log)
        self.create_subscription(JointState, 'estimator/load',
                                 lambda m: self.load.on_load(m.name, m.position), LATCHED,
                                 callback_group=self._mission_group)
        self.pub_cmd = self.create_link_publisher(JointState, 'control/attitude_thrust',
                                                  STREAM)
        self.pub_solver = self.create_publisher(JointState, 'control/solver', STREAM)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        self.plan_worker: Optional[PlanWorker] = None
        self._plan_failed_seen = 0
        if self.cp.kind == 'ltv_mpc':
            lp = self.sup.leg_params
            self.plan_worker = PlanWorker(self.tracker.vehicle, self.tracker.params,
                                          lp.timeout_s, lp.nice)
            self.sup.attach_planner(self.plan_worker)
            self.pub_plan = self.create_publisher(Path, 'control/plan', LATCHED)
            # Building the path message takes a fraction of a millisecond: not in the
            # control step that takes the plan.
            self.create_timer(0.1, self._locked(self._on_plan_path),
                              callback_group=self._mission_group)
            self.get_logger().info(f'ltv_mpc: planning process started (pid '
                                   f'{self.plan_worker.pid})')
        self.create_timer(self.ts, self._locked(self._on_watchdog),
                          callback_group=self._ctrl_group)
        th = DiagnosticThresholds.from_params(p)
        self.create_timer(th.period_s, self._on_diagnostics, callback_group=self._diag_group)
        self.refuse_static_changes()
        self.get_logger().info(f'controller: {self.cp.kind} ({self.cp.feedback} feedback), '
                               f'N {self.cp.horizon}, Ts {self.ts * 1e3:.1f} ms')

    def _log(self, level: str, text: str) -> None:
        # rclpy loggers bind one severity (and throttle) to each call site, hence one each.
        log = self.get_logger()
        if level == 'info':
            log.info(text)
        elif level == 'warning':
            log.warning(text)
        elif level == 'warning_throttled':
            log.warning(text, throttle_duration_sec=1.0)
        elif level == 'error_throttled':
            log.error(text, throttle_duration_sec=1.0)
        else:
            log.error(text)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _locked(self, callback):
        """``callback`` under :attr:`_law_lock` (uncontended in its own process: ~0.1 us)."""
        def run(*args):
            with self._law_lock:
                return callback(*args)
        return run

    def destroy_node(self):
        self.load.stop()
        if self.plan_worker is not None:
            self.plan_worker.stop()
        return super().destroy_node()

    # The supervisor's state, under the names the tier-2 tests and tools read.
    mission_state = property(lambda self: self.sup.mission_state)
    mission_phase = property(lambda self: self.sup.mission_phase)
    reference = property(lambda self: self.sup.reference)
    mode = property(lambda self: self.sup.mode)
    stop_reason = property(lambda self: self.sup.stop_reason)
    set_point = property(lambda self: self.sup.set_point)
    fallbacks_total = property(lambda self: self.sup.fallbacks_total)
    u_last = property(lambda self: self.sup.u_last)
    tracker = property(lambda self: self.sup.tracker)

    # ------------------------------------------------------------ inputs
    def _on_reference(self, msg: PointStamped) -> None:
        pt = np.array([msg.point.x, msg.point.y, msg.point.z])
        if msg.header.frame_id != self.world or not np.all(np.isfinite(pt)):
            self._reject('reference', f'frame {msg.header.frame_id!r}, point {pt.tolist()}')
            return
        self.sup.set_reference(pt)

    def _on_route(self, msg: Path) -> None:
        pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                        for p in msg.poses], dtype=float).reshape(-1, 3)
        if msg.header.frame_id != self.world or not np.all(np.isfinite(pts)):
            self._reject('plan', f'mission/plan: frame {msg.header.frame_id!r}, '
                                 f'{len(pts)} waypoints, finite: {bool(np.all(np.isfinite(pts)))}')
            return
        self.sup.set_route(pts)
        self.get_logger().info(f'mission/plan: {len(pts)} waypoints')

    def _reject(self, reason: str, detail: str) -> None:
        with self._lock:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.get_logger().warning(f'input rejected ({reason}): {detail}',
                                  throttle_duration_sec=1.0)

    def _on_state(self, msg: JointState) -> None:
        self.received += 1
        ns = stamp_ns(msg.header.stamp)
        est, reason, detail = self._decoder.decode(msg.name, msg.position, ns * 1e-9)
        if est is None:
            self._reject(reason, detail)
            return
        # A step corrected by a mocap frame carries the frame's stamp, which can be a little
        # older than the previous step's: only repeats and truly old estimates are refused.
        if ns == self._last_est_ns or ns < self._last_est_ns - self.est_timeout_ns:
            self._reject('out_of_order', f'stamp {ns * 1e-9:.6f} s after '
                                         f'{self._last_est_ns * 1e-9:.6f} s')
            return
        self._last_est_ns = max(ns, self._last_est_ns)
        now = self._now_ns()
        self._meters['estimates'].tick()
        if est.health != LOST:
            self._last_rx_ns = now
        out = self.sup.on_estimate(est, now * 1e-9)
        if out is not None:
            self._publish(out, msg.header.stamp)

    def _on_watchdog(self) -> None:
        now = self._now_ns()
        out = self.sup.on_watchdog(now * 1e-9)
        if out is not None:
            self._publish(out, time_from_ns(now))

    def _publish(self, out: LawOutput, stamp) -> None:
        cmd = out.command
        m = JointState()
        m.header.stamp = stamp
        m.header.frame_id = self.world
        m.name = list(COMMAND_NAMES)
        m.position = [float(cmd.thrust_n), float(cmd.phi_ref), float(cmd.theta_ref),
                      float(cmd.yaw_ref)]
        self.pub_cmd.publish(m)
        s = JointState()
        s.header.stamp = stamp
        s.name = list(SOLVER_NAMES)
        sp = out.set_point
        s.position = [float(cmd.solve_time_ms), float(cmd.iterations),
                      float(self.sup.fallbacks_total), 1.0 if cmd.fallback else 0.0,
                      float(out.law), float(sp[0]), float(sp[1]), float(sp[2])]
        self.pub_solver.publish(s)
        self._meters['commands'].tick()

    def _on_plan_path(self) -> None:
        legs = self.sup.legs
        plan, legs.new_path = legs.new_path, None
        if plan is None:
            return
        m = Path()
        m.header.stamp = self.get_clock().now().to_msg()
        m.header.frame_id = self.world
        if plan is not False:
            step = max(1, int(round(self.sup.leg_params.path_period_s / max(plan.ts, 1e-9))))
            idx = list(range(0, plan.t.size, step))
            if idx[-1] != plan.t.size - 1:
                idx.append(plan.t.size - 1)
            t0 = self.get_clock().now().nanoseconds
            for k in idx:
                ps = PoseStamped()
                ps.header.frame_id = self.world
                ps.header.stamp = time_from_ns(t0 + int(plan.t[k] * 1e9))
                x, y, z = (float(c) for c in plan.x[k, 0:3])
                ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = x, y, z
                ps.pose.orientation.w = 1.0
                m.poses.append(ps)
        self.pub_plan.publish(m)

    # ------------------------------------------------------------ diagnostics
    def _on_diagnostics(self) -> None:
        th = self.diagnostic_thresholds()
        now = self._now_ns()
        t = now * 1e-9
        r_est = self._meters['estimates'].sample(t)[0]
        r_cmd = self._meters['commands'].sample(t)[0]
        state, phase = self.mission_state, self.mission_phase
        with self._lock:
            rejected = dict(self.rejected)
        solves = self.sup.take_solve_times()
        w = self._win
        d_solves = self.sup.solves - w['solves']
        d_fb = self.fallbacks_total - w['fallbacks']
        d_rx = self.received - w['received']
        rej_total = sum(rejected.values())
        d_rej = rej_total - w['rejected']
        overruns = self.tracker.stats.overruns
        d_over = overruns - w['overruns']
        self._win = {'solves': self.sup.solves, 'fallbacks': self.fallbacks_total,
                     'received': self.received, 'rejected': rej_total, 'overruns': overruns}
        mode = mode_for(state, phase)
        hw = self.get_fully_qualified_name()
        lv = worst([rate_level(r_est, self.control_hz, th),
                    ratio_level(d_rej, d_rx, th.rejected_warn_ratio, th.rejected_error_ratio)])
        if state is None:
            lv, msg = WARN, 'waiting for mission/state'
        elif self.stop_reason:
            lv, msg = ERROR, f'stopped commanding: {self.stop_reason}'
        elif self.mode == 'open_loop':
            lv, msg = worst([lv, WARN]), 'no estimate: open-loop descent'
        else:
            msg = ('loop nominal' if lv == OK else
                   f'estimates {r_est:.0f}/{self.control_hz:.0f} Hz, {d_rej} rejected')
        vals = {'mission_state': state or '', 'mission_phase': phase or '',
                'law': self.mode or 'none', 'estimates_hz': r_est,
                'expected_hz': self.control_hz, 'commands_hz': r_cmd,
                'estimates_received': self.received, 'rejected_total': rej_total}
        for k, n in sorted(rejected.items()):
            vals[f'rejected_{k}'] = n
        s_loop = make_status(f'{hw}: loop', hw, lv, msg, vals)
        # No solves in the window (LQI, or not tracking) report 0 ms, which is level OK.
        pc = {k: 0.0 if v is None else v for k, v in percentiles(solves, (50, 99)).items()}
        lv_s = worst([above_level(pc['p99'], th.solver_warn_ms, th.solver_error_ms),
                      ratio_level(d_fb, d_solves, th.fallback_warn_ratio,
                                  th.fallback_error_ratio)])
        if self.mode == 'track_fallback' or d_over:
            lv_s = worst([lv_s, WARN])
        msg_s = ('solver idle' if not d_solves and mode != 'track' else
                 'solver nominal' if lv_s == OK else
                 f'p99 {pc["p99"]:.2f} ms, {d_fb} fallbacks and {d_over} over budget in '
                 f'{d_solves} solves')
        svals = {'type': self.cp.kind, 'feedback': self.cp.feedback,
                 'horizon': self.cp.horizon, 'solves': d_solves,
                 'solve_ms_p50': pc['p50'], 'solve_ms_p99': pc['p99'],
                 'solve_ms_max': pc['max'], 'budget_ms': self.cp.solver.time_budget_ms,
                 'fallbacks': d_fb, 'fallbacks_total': self.fallbacks_total,
                 'overruns': d_over, 'overruns_total': overruns,
                 'integral_held': ''.join(a for a, h in zip('xyz', self.integral_hold.held)
                                          if h),
                 'integral_hold_timeouts': self.integral_hold.timeouts}
        for k, n in sorted(self.tracker.stats.fallback_reasons.items()):
            svals[f'fallback_{k}'] = n
        legs = self.sup.legs
        if legs is not None:
            w = self.plan_worker
            take = percentiles(legs.take_ms, (50, 99))
            svals.update({'plan_worker': w.state, 'plan_worker_starts': w.starts,
                          'plan_leg': legs.mode or 'none', 'plans_flown': legs.planned,
                          'plans_failed': legs.failed, 'plan_failure_last': legs.last_failure,
                          'plans_ahead_flown': legs.ahead_flown,
                          'plans_ahead_failed': legs.ahead_failed,
                          'plan_take_ms_max': take['max'] or 0.0,
                          'plan_take_cpu_ms_max': max(legs.take_cpu_ms, default=0.0),
                          'plan_wait_ms_last': legs.wait_ms[-1] if legs.wait_ms else 0.0})
            if legs.tables is not None:
                plan = legs.tables.plan
                svals.update({'plan_duration_s': plan.duration_s, 'plan_status': plan.status,
                              'plan_planner_ms': plan.planner_time_ms,
                              'plan_prepare_ms': legs.tables.prepare_ms})
            d_plan_fail = legs.failed - self._plan_failed_seen
            self._plan_failed_seen = legs.failed
            if w.state == 'dead' or d_plan_fail:
                lv_s = worst([lv_s, WARN])
                msg_s = (f'{msg_s}; planning process {w.state}, {legs.failed} legs shaped '
                         f'without a plan (last: {legs.last_failure or w.death_reason})')
        s_solver = make_status(f'{hw}: solver', hw, lv_s, msg_s, svals)
        self.pub_diag.publish(make_array(time_from_ns(now), [s_loop, s_solver]))


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros controller``."""
    # Every callback here is short (an MPC solve is well under a millisecond), so one thread
    # serves them with the least hand-off latency; the groups keep their meaning if a
    # multi-threaded executor is used instead. By default (scheduling.executor: events in
    # params/schema/nodes.yaml) the C++ EventsExecutor spins it: the Python executor's
    # wait-set rebuild at each wake-up was 40 % of this process's samples, and bench graph
    # measured the process at about half the CPU with it.
    run_node('controller', ControllerNode, SingleThreadedExecutor, args)


if __name__ == '__main__':
    main()
