"""Controller node: picks the flight law from the mission state and runs it on each estimate.

Off -> publish nothing. Idle -> idle thrust (bounds.thrust_min_n), zero tilt, reached from a
landing by the spool-down it began (landing.spool_down_s); Idle with phase 'landing' -> core
landing law. Hover -> core hover law (PI altitude, PD x/y on the take-off point). Auto and
Manual -> the configured controller (controller.type lqi | mpc_i | mpc_du, controller.feedback),
started bumplessly from the last applied command, toward a set point that moves to each new
mission/reference along a minimum-jerk path (controller.shaping, core/reference_shaping.py).
LQI and MPC-I hold the integral of an axis whose set point moves until the vehicle arrives
(controller.integral_hold, core/integral_hold.py). The law runs once per new estimator/state
and publishes control/attitude_thrust (header.stamp = the estimate's stamp) and control/solver.

A watchdog (control rate, same callback group, core/upstream_watch.py) covers the nodes
before it. A silent mission (mission/heartbeat older than freshness.mission_timeout_s) in any
state but Off, or a lost estimate while flying (none for freshness.estimate_timeout_s, or one
whose health is 'lost'), makes it stop commanding, so that the drone bridge hands the vehicle
to the autopilot's land mode (landing.on_estimate_loss: open_loop flies the landing law's
open-loop descent instead, for autopilots without one). In Idle without an estimate it keeps
the idle thrust streaming.
"""

import math
import threading
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ..core.commands import Command, Reference
from ..core.errors import SlungLoadError
from ..core.estimator import LOST, StateEstimate, health_from_code
from ..core.factory import build_controller, build_model
from ..core.flight_laws import (LAW_HOVER, LAW_IDLE, LAW_LAND, LAW_TRACK, HoverController,
                                HoverGains, IdleLaw, LandingController, LandingParams,
                                bumpless_start)
from ..core.metrics import percentiles
from ..core.params import ControllerParams, VehicleParams
from ..core.integral_hold import IntegralHold, IntegralHoldParams
from ..core.reference_shaping import ReferenceShaper, ShapingParams
from ..core.upstream_watch import UpstreamWatch, WatchLimits
from .estimator_node import ns_to_time, stamp_ns
from .graph_diagnostics import (ERROR, OK, WARN, DiagnosticThresholds, RateMeter, above_level,
                                make_array, make_status, rate_level, ratio_level, worst)
from .params import declare_from_schema, reject_runtime_changes, static_keys
from .executors import run_node
from .msg_layout import COMMAND_NAMES, SOLVER_NAMES, STATE_FIELDS
from .qos import EVENTS, LATCHED, STREAM

__all__ = ['ControllerNode', 'SOLVER_NAMES', 'PHASES', 'PENDING', 'mode_for', 'main']

#: control/solver's set point under every law but tracking (read only, never modified).
_NO_SET_POINT = np.full(3, np.nan)
_LAW_CODE = {'idle': LAW_IDLE, 'hover': LAW_HOVER, 'land': LAW_LAND, 'open_loop': LAW_LAND,
             'track': LAW_TRACK}
#: Laws under which the vehicle flies (a lost estimate there is the measurement chain's loss).
_AIRBORNE = ('hover', 'track', 'track_fallback', 'land', 'open_loop')


#: Phases the mission publishes with each state (mission/state and mission/phase are two
#: topics, so for a moment after a change the controller can hold a new state with an old phase).
PHASES = {'Idle': ('idle', 'landing', 'landed'), 'Hover': ('taking_off', 'hovering'),
          'Auto': ('holding',), 'Manual': ('manual',)}
PENDING = 'pending'


def mode_for(state: Optional[str], phase: Optional[str]) -> Optional[str]:
    """The flight law for a mission state and phase: None (publish nothing), 'idle', 'land',
    'hover', 'track', or PENDING while the phase does not belong to the state yet."""
    if state not in PHASES:
        return None  # Off (at once, whatever the phase), or no state yet
    if phase not in PHASES[state] and not (state == 'Auto' and str(phase).startswith('waypoint')):
        return PENDING
    if state == 'Idle':
        return 'land' if phase == 'landing' else 'idle'
    if state == 'Hover':
        return 'hover'
    return 'track'


class ControllerNode(Node):
    """Flight-law node. Keyword arguments go to :class:`rclpy.node.Node`."""

    def __init__(self, **kwargs):
        super().__init__('controller', automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        self._cli_args = kwargs.get('cli_args')
        self.params = declare_from_schema(self, 'controller', cli_args=self._cli_args)
        p = self.params
        self.vehicle = VehicleParams.from_params(p)
        self.cp = ControllerParams.from_params(p)
        self.ts = self.cp.ts
        self.control_hz = 1.0 / self.ts
        model = build_model(self.vehicle, self.cp)
        self.tracker = build_controller(self.vehicle, self.cp, model)
        gains = HoverGains.from_params(p)
        self.landing_params = LandingParams.from_params(p)
        self.hover = HoverController(self.vehicle, gains, self.ts,
                                     self.landing_params.ground_z_m)
        self.landing = LandingController(self.vehicle, gains, self.landing_params, self.ts)
        self.idle = IdleLaw(self.vehicle, self.landing_params.spool_down_s)
        self.shaper = ReferenceShaper(ShapingParams.from_params(p))
        self.integral_hold = IntegralHold(IntegralHoldParams.from_params(p))
        # Only LQI and MPC-I with error feedback have an integral the hold applies to.
        self._holds = (self.integral_hold.params.enabled and self.cp.kind != 'mpc_du'
                       and self.cp.feedback == 'error')
        #: The position set point the tracking law follows (nan outside Auto and Manual).
        self.set_point = _NO_SET_POINT
        self.world = str(p['frames.world'])
        self.watch = UpstreamWatch(WatchLimits.from_params(p))
        self.est_timeout_s = self.watch.limits.estimate_timeout_s
        self.est_timeout_ns = int(self.est_timeout_s * 1e9)
        #: Why the controller does not command now ('' while it commands).
        self.stop_reason = ''

        self._lock = threading.Lock()
        self.mission_state: Optional[str] = None
        self.mission_phase: Optional[str] = None
        self.reference: Optional[np.ndarray] = None
        self.mode: Optional[str] = None
        self._selected: Optional[str] = None
        self.u_last: Optional[np.ndarray] = None
        self._last_rx_ns: Optional[int] = None
        self._last_est_ns = -1
        self._last_est: Optional[StateEstimate] = None
        self._index = None
        self.fallbacks_total = 0
        self.rejected = {}
        self.received = 0
        self._win_solve = []
        self._win = {'solves': 0, 'fallbacks': 0, 'received': 0, 'rejected': 0, 'overruns': 0}
        self._solves = 0
        self._mismatch_logged = False
        t0 = self._now_ns() * 1e-9
        self._meters = {'estimates': RateMeter(t0), 'commands': RateMeter(t0)}

        self._ctrl_group = MutuallyExclusiveCallbackGroup()
        self._mission_group = MutuallyExclusiveCallbackGroup()
        self._diag_group = MutuallyExclusiveCallbackGroup()
        self.create_subscription(JointState, 'estimator/state', self._on_state, STREAM,
                                 callback_group=self._ctrl_group)
        self.create_subscription(String, 'mission/state', self._on_mission_state, LATCHED,
                                 callback_group=self._mission_group)
        self.create_subscription(String, 'mission/phase', self._on_mission_phase, LATCHED,
                                 callback_group=self._mission_group)
        self.create_subscription(String, 'mission/heartbeat', self._on_mission_heartbeat,
                                 STREAM, callback_group=self._mission_group)
        self.create_subscription(PointStamped, 'mission/reference', self._on_reference,
                                 LATCHED, callback_group=self._mission_group)
        self.pub_cmd = self.create_publisher(JointState, 'control/attitude_thrust', STREAM)
        self.pub_solver = self.create_publisher(JointState, 'control/solver', STREAM)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        self.create_timer(self.ts, self._on_watchdog, callback_group=self._ctrl_group)
        th = DiagnosticThresholds.from_params(p)
        self.create_timer(th.period_s, self._on_diagnostics, callback_group=self._diag_group)
        reject_runtime_changes(self, static_keys('controller'))
        self.get_logger().info(f'controller: {self.cp.kind} ({self.cp.feedback} feedback), '
                               f'N {self.cp.horizon}, Ts {self.ts * 1e3:.1f} ms')

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # ------------------------------------------------------------ mission inputs
    def _on_mission_state(self, msg: String) -> None:
        with self._lock:
            if msg.data != self.mission_state:
                self.get_logger().info(f'mission state {self.mission_state} -> {msg.data}')
            self.mission_state = msg.data

    def _on_mission_heartbeat(self, msg: String) -> None:
        with self._lock:
            self.watch.mission(self._now_ns() * 1e-9)

    def _on_mission_phase(self, msg: String) -> None:
        with self._lock:
            self.mission_phase = msg.data

    def _on_reference(self, msg: PointStamped) -> None:
        pt = np.array([msg.point.x, msg.point.y, msg.point.z])
        if msg.header.frame_id != self.world or not np.all(np.isfinite(pt)):
            self._reject('reference', f'frame {msg.header.frame_id!r}, point {pt.tolist()}')
            return
        with self._lock:
            self.reference = pt

    def _reject(self, reason: str, detail: str) -> None:
        with self._lock:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
        self.get_logger().warning(f'input rejected ({reason}): {detail}',
                                  throttle_duration_sec=1.0)

    # ------------------------------------------------------------ estimate -> law
    def _parse(self, msg: JointState) -> Optional[StateEstimate]:
        names = tuple(msg.name)
        if self._index is None or self._index[0] != names:
            if not set(STATE_FIELDS[:14]).issubset(names) or len(msg.position) != len(names):
                self._reject('names', f'estimator/state names {list(names)[:4]}... with '
                                      f'{len(msg.position)} values')
                return None
            self._index = (names, [names.index(n) for n in STATE_FIELDS if n in names])
        idx = self._index[1]
        vals = np.array([msg.position[i] for i in idx], dtype=float)
        xi = vals[:14]
        if not np.all(np.isfinite(xi)):
            self._reject('not_finite', f'state {np.round(xi, 3).tolist()}')
            return None
        u_hat = vals[14:17] if len(vals) >= 17 and np.all(np.isfinite(vals[14:17])) else None
        d = vals[17:20] if len(vals) >= 20 and np.all(np.isfinite(vals[17:20])) else np.zeros(3)
        # An estimator that does not say what its estimate is built on cannot be trusted.
        health = health_from_code(vals[21]) if len(vals) >= 22 else LOST
        age = float(vals[20]) if len(vals) >= 21 and vals[20] >= 0.0 else float('inf')
        return StateEstimate(stamp_ns(msg.header.stamp) * 1e-9, xi, u_hat, d, np.zeros(14),
                             mocap_age_s=age, health=health)

    def _select(self) -> Optional[str]:
        """The law for the mission state now; while the phase lags the state, the last one."""
        with self._lock:
            state, phase = self.mission_state, self.mission_phase
        mode = mode_for(state, phase)
        if mode == PENDING:
            return self._selected
        self._selected = mode
        return mode

    def _on_state(self, msg: JointState) -> None:
        self.received += 1
        est = self._parse(msg)
        if est is None:
            return
        ns = stamp_ns(msg.header.stamp)
        # A step corrected by a mocap frame carries the frame's stamp, which can be a little
        # older than the previous step's: only repeats and truly old estimates are refused.
        if ns == self._last_est_ns or ns < self._last_est_ns - self.est_timeout_ns:
            self._reject('out_of_order', f'stamp {ns * 1e-9:.6f} s after '
                                         f'{self._last_est_ns * 1e-9:.6f} s')
            return
        self._last_est_ns = max(ns, self._last_est_ns)
        now = self._now_ns()
        self._meters['estimates'].tick()
        with self._lock:
            self.watch.estimate(now * 1e-9, lost=est.health == LOST)
        if est.health == LOST:
            return
        self._last_rx_ns = now
        self._last_est = est
        if self.stop_reason:
            return
        mode = self._select()
        with self._lock:
            ref = self.reference
        if mode is None:
            self.mode = None
            return
        cmd, law = self._run(mode, est, ref)
        self._publish(cmd, law, msg.header.stamp)

    def _enter_idle(self, stamp: float) -> None:
        # From a landing (closed or open loop) the spool-down it began goes on; from anything
        # else (init) idle thrust applies at once.
        if self.mode in ('land', 'open_loop') and self.u_last is not None:
            self.idle.spool_from(stamp, float(self.u_last[0]))
        else:
            self.idle.reset()

    def _enter(self, mode: str, est: StateEstimate, ref: np.ndarray) -> None:
        if mode == 'idle':
            self._enter_idle(est.stamp)
        elif mode == 'hover':
            self.hover.reset(est)
        elif mode == 'land':
            self.landing.reset(est, self.u_last)
        elif mode == 'track':
            # The shaped set point starts where the vehicle is, so the law starts on zero
            # position error and the move to the target follows the minimum-jerk path.
            self.shaper.reset(est.xi[0:3])
            self.integral_hold.reset()
            sp = self.shaper.update(est.stamp, ref)
            bumpless_start(self.tracker, est, Reference(sp, self.vehicle.yaw), self.u_last)
        self.get_logger().info(f'flight law {self.mode} -> {mode}')
        self.mode = mode

    def _run(self, mode: str, est: StateEstimate, ref: Optional[np.ndarray]):
        if ref is None:
            # No reference yet (a mission that has not taken off): hold where the vehicle is.
            ref = est.xi[0:3].copy()
        if mode != self.mode and not (mode == 'track' and self.mode == 'track_fallback'):
            self._enter(mode, est, ref)
        yaw = self.vehicle.yaw
        if mode != 'track':
            self.set_point = _NO_SET_POINT
        if mode == 'idle':
            return self.idle.compute(est.stamp, yaw), LAW_IDLE
        if mode == 'land':
            return self.landing.compute(est, yaw), LAW_LAND
        if mode == 'hover':
            return self.hover.compute(est, Reference(ref, yaw)), LAW_HOVER
        return self._track(est, ref)

    def _track(self, est: StateEstimate, ref: np.ndarray):
        self.set_point = self.shaper.update(est.stamp, ref)
        held = None
        if self._holds:
            held = self.integral_hold.update(est.stamp, self.set_point, est.xi[0:3],
                                             self.shaper.moving)
        r = Reference(self.set_point, self.vehicle.yaw, held)
        if self.mode == 'track_fallback':
            # Stays on the hover law until the mission leaves Auto/Manual: flipping back and
            # forth between laws would be worse than holding.
            return self._fallback(est, r, 'held')
        if self.cp.kind == 'mpc_du' and est.u_hat is None:
            if not self._mismatch_logged:
                self.get_logger().error(
                    'controller.type mpc_du but estimator/state has no u_hat (estimator runs '
                    'without disturbance states; give it controller.type mpc_du): holding '
                    'with the hover law')
                self._mismatch_logged = True
            return self._fallback(est, r, 'no_u_hat')
        try:
            cmd = self.tracker.compute(est, r)
        except SlungLoadError as exc:
            self.get_logger().error(f'{self.cp.kind} failed: {exc}', throttle_duration_sec=1.0)
            return self._fallback(est, r, 'error')
        self._solves += 1
        self._win_solve.append(cmd.solve_time_ms)
        if cmd.fallback:
            self.fallbacks_total += 1
            self.get_logger().warning(f'{self.cp.kind}: {cmd.status}',
                                      throttle_duration_sec=1.0)
        return cmd, LAW_TRACK

    def _fallback(self, est: StateEstimate, ref: Reference, why: str):
        if self.mode != 'track_fallback':
            self.hover.reset(est)
            self.mode = 'track_fallback'
            self.get_logger().warning(f'flight law track -> hover law ({why})')
        self.fallbacks_total += 1
        self._solves += 1
        cmd = self.hover.compute(est, ref)
        cmd.fallback = True
        cmd.status = f'fallback:{why}'
        return cmd, LAW_HOVER

    def _on_watchdog(self) -> None:
        now = self._now_ns()
        t = now * 1e-9
        with self._lock:
            gap = self.watch.clock.update(t)
            state = self.mission_state
        if gap > self.watch.clock.resume_gap_s:
            self.get_logger().warning(f'the controller did not run for {gap:.2f} s (station '
                                      'stall): input timeouts count from now',
                                      throttle_duration_sec=1.0)
        mode = self._select()
        with self._lock:
            verdict = self.watch.check(t, state, airborne=mode in _AIRBORNE)
        if verdict.action == 'stop':
            if not self.stop_reason:
                self.get_logger().error(f'{verdict.reason}: stopped commanding; the drone '
                                        'bridge hands the vehicle to the autopilot\'s landing')
                self.stop_reason = verdict.reason
                self.get_logger().info(f'flight law {self.mode} -> stopped')
                self.mode = 'stopped'
                self.set_point = _NO_SET_POINT
            return
        if self.stop_reason:
            if mode is not None:
                self.get_logger().warning(f'inputs back after "{self.stop_reason}": '
                                          'commanding again')
            self.stop_reason = ''
            self.mode = None
        if mode is None:
            self.mode = None
            return
        if verdict.action == 'open_loop':
            if self.mode != 'open_loop':
                self.get_logger().error(f'{verdict.reason}: open-loop descent '
                                        '(landing.on_estimate_loss open_loop)')
                if self.mode != 'land':
                    # A closed-loop landing in progress keeps its touchdown; anything else
                    # starts a fresh descent.
                    self.landing.reset_open_loop()
                self.mode = 'open_loop'
            last = self._last_est
            height = (math.inf if last is None
                      else float(last.xi[2]) - self.landing_params.ground_z_m)
            cmd, law = self.landing.open_loop(t, height, self.vehicle.yaw), LAW_LAND
        elif mode == 'idle' and self.watch.estimate_age(t) > self.est_timeout_s:
            # On the ground without an estimate: idle thrust keeps the vehicle armed and still.
            if self.mode != 'idle':
                self.get_logger().info(f'flight law {self.mode} -> idle (no estimate)')
                self._enter_idle(t)
                self.mode = 'idle'
            cmd, law = self.idle.compute(t, self.vehicle.yaw), LAW_IDLE
        else:
            return
        self.set_point = _NO_SET_POINT
        self._publish(cmd, law, ns_to_time(now))

    def _publish(self, cmd: Command, law: int, stamp) -> None:
        self.u_last = cmd.u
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
        sp = self.set_point
        s.position = [float(cmd.solve_time_ms), float(cmd.iterations),
                      float(self.fallbacks_total), 1.0 if cmd.fallback else 0.0, float(law),
                      float(sp[0]), float(sp[1]), float(sp[2])]
        self.pub_solver.publish(s)
        self._meters['commands'].tick()

    # ------------------------------------------------------------ diagnostics
    def _on_diagnostics(self) -> None:
        th = DiagnosticThresholds.from_params(
            {n: self.get_parameter(n).value for n in self.params if n.startswith('diag')})
        now = self._now_ns()
        t = now * 1e-9
        r_est = self._meters['estimates'].sample(t)[0]
        r_cmd = self._meters['commands'].sample(t)[0]
        with self._lock:
            state, phase = self.mission_state, self.mission_phase
            rejected = dict(self.rejected)
        solves, self._win_solve = self._win_solve, []
        w = self._win
        d_solves = self._solves - w['solves']
        d_fb = self.fallbacks_total - w['fallbacks']
        d_rx = self.received - w['received']
        rej_total = sum(rejected.values())
        d_rej = rej_total - w['rejected']
        overruns = self.tracker.stats.overruns
        d_over = overruns - w['overruns']
        self._win = {'solves': self._solves, 'fallbacks': self.fallbacks_total,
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
        pc = percentiles(solves, (50, 99))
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
        s_solver = make_status(f'{hw}: solver', hw, lv_s, msg_s, svals)
        self.pub_diag.publish(make_array(ns_to_time(now), [s_loop, s_solver]))


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros controller``."""
    # Every callback here is short (an MPC solve is well under a millisecond), so one thread
    # serves them with the least hand-off latency; the groups keep their meaning if a
    # multi-threaded executor is used instead.
    run_node('controller', ControllerNode, SingleThreadedExecutor, args)


if __name__ == '__main__':
    main()
