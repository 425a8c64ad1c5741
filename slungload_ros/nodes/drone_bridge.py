"""drone_bridge node: ``control/attitude_thrust`` to MAVLink, telemetry and status back.

The MAVLink socket lives in the endpoint's own threads (reader, streamer) and a link thread
that asks for the telemetry streams; executor callbacks never wait on the socket except the
services, which run in their own reentrant callback group on a multi-threaded executor, so a
``drone/kill`` is served while a ``drone/arm`` is still warming up.

* Each valid command is sent at once; the endpoint's streamer re-sends the newest one when none
  came for ``1 / mavlink.setpoint_rate_hz`` (steady stream for offboard). ``time_boot_ms`` of
  SET_ATTITUDE_TARGET carries the low 32 bits of the command's header.stamp in epoch
  milliseconds, so the vehicle side can trace latency back to the mocap frame.
* A malformed command (names, lengths, non-finite values) is rejected, counted by reason and
  logged (throttled); values outside ``bounds.*`` are clamped and counted.
* ``drone/attitude`` (Imu) is published from the endpoint's reader thread for every ATTITUDE
  (``Publisher.publish`` is thread-safe); ``drone/status`` (latched DiagnosticStatus) on change
  and at 1 Hz; ``/diagnostics`` at ``diagnostics.period_s``.
* ``drone/land`` and the command-loss watchdog hand the vehicle to the autopilot's own landing
  (:mod:`slungload_ros.links.mavlink_safety`): the stream stops, the autopilot is asked for its
  land mode, and a HEARTBEAT must confirm it. The watchdog trips when the controller stops
  commanding while the vehicle is armed in offboard, and runs the sequence in a worker thread.

Details in msg_docs/bridges.md.
"""

from dataclasses import dataclass, field
import math
import threading
import time
from typing import Dict, Optional, Tuple

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from ..core.errors import ParameterError
from ..core.thrust_map import ThrustMap
from ..links.mavlink_endpoint import (AttitudeSample, AttitudeSetpoint, CommandResult,
                                      MavlinkConfig, MavlinkEndpoint)
from ..links.mavlink_safety import command_loss_reason, land_and_confirm, unsigned_link_warning
from .params import declare_from_schema, reject_runtime_changes, static_keys
from .executors import GraphExecutor, InlineCallbackGroup, run_node
from .msg_layout import COMMAND_NAMES
from .qos import EVENTS, LATCHED, STREAM

__all__ = ['DroneBridge', 'StampedEndpoint', 'CommandCounters', 'COMMAND_NAMES',
           'validate_command', 'stamp_to_ms', 'rpy_to_quaternion', 'main']


_OK, _WARN, _ERROR = 0, 1, 2


def stamp_to_ms(stamp: TimeMsg) -> int:
    """Low 32 bits of a header stamp in epoch milliseconds (the time_boot_ms trace)."""
    return (int(stamp.sec) * 1000 + int(stamp.nanosec) // 1_000_000) & 0xFFFFFFFF


def _stamp_from_ns(ns: int) -> TimeMsg:
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def rpy_to_quaternion(roll: float, pitch: float, yaw: float) -> Tuple[float, float, float, float]:
    """(x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll) (thesis Eq. 2-1, ENU/FLU), w >= 0."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q = (sr * cp * cy - cr * sp * sy,
         cr * sp * cy + sr * cp * sy,
         cr * cp * sy - sr * sp * cy,
         cr * cp * cy + sr * sp * sy)
    return q if q[3] >= 0.0 else tuple(-v for v in q)


def validate_command(msg: JointState) -> Tuple[Optional[Tuple[float, float, float, float]], str]:
    """Check a control/attitude_thrust message.

    Returns:
        ((thrust_n, phi, theta, psi), '') when valid, else (None, reason) with reason one of
        'names', 'length', 'non_finite'.
    """
    names = list(msg.name)
    if len(names) != len(COMMAND_NAMES) or set(names) != set(COMMAND_NAMES):
        return None, 'names'
    if len(msg.position) != len(names):
        return None, 'length'
    by_name = dict(zip(names, msg.position))
    values = tuple(float(by_name[n]) for n in COMMAND_NAMES)
    if not all(math.isfinite(v) for v in values):
        return None, 'non_finite'
    return values, ''


class StampedEndpoint(MavlinkEndpoint):
    """MavlinkEndpoint that sends a new setpoint at once and traces its stamp.

    Two additions the bridge needs and the link layer does not offer:

    * :meth:`send_now` sends the newest setpoint immediately (from the caller's thread); the
      streamer then only re-sends when nothing was sent for one stream period.
    * ``time_boot_ms`` of every SET_ATTITUDE_TARGET is the ``stamp_ms`` given with the setpoint
      (low 32 bits of the command stamp in epoch ms) instead of the time since start.

    Both hook into the endpoint's streamer (``_stream_tick``, ``_time_boot_ms``).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._tx_lock = threading.Lock()
        self._last_tx: Optional[float] = None  # last send_now() that sent
        self._stamp_ms: Optional[int] = None
        self.immediate_sends = 0
        self.keepalive_sends = 0

    def set_setpoint(self, sp: AttitudeSetpoint, stamp_ms: Optional[int] = None) -> None:
        """Replace the streamed setpoint; ``stamp_ms`` goes into time_boot_ms (None: own)."""
        super().set_setpoint(sp)
        with self._sp_lock:
            self._stamp_ms = None if stamp_ms is None else int(stamp_ms) & 0xFFFFFFFF

    def send_now(self) -> None:
        """Send the newest setpoint now if streaming is on (no-op otherwise)."""
        with self._tx_lock:
            now = time.monotonic()
            before = self.stats().tx_setpoints
            super()._stream_tick(now)
            if self.stats().tx_setpoints != before:
                self._last_tx = now
                self.immediate_sends += 1

    def _stream_tick(self, now: float) -> None:
        period = 1.0 / self.config.setpoint_rate_hz
        with self._tx_lock:
            # Only a command sent at once makes the keep-alive redundant; the streamer's own
            # sends must not, or its wake-up jitter would skip every other tick.
            if self._last_tx is not None and now - self._last_tx < period:
                return
            before = self.stats().tx_setpoints
            super()._stream_tick(now)
            if self.stats().tx_setpoints != before:
                self.keepalive_sends += 1

    def _time_boot_ms(self) -> int:
        with self._sp_lock:
            ms = self._stamp_ms
        return super()._time_boot_ms() if ms is None else ms


@dataclass
class CommandCounters:
    """What happened to control/attitude_thrust messages.

    Attributes:
        received: Messages received.
        accepted: Valid messages passed to the endpoint.
        rejected: Rejected messages by reason ('names', 'length', 'non_finite').
        clamped: Accepted messages with at least one value clamped to ``bounds.*``.
        not_streamed: Accepted while streaming is off (kept as the setpoint, not sent).

    Counters are updated before the setpoint is sent.
    """

    received: int = 0
    accepted: int = 0
    rejected: Dict[str, int] = field(
        default_factory=lambda: {'names': 0, 'length': 0, 'non_finite': 0})
    clamped: int = 0
    not_streamed: int = 0

    @property
    def rejected_total(self) -> int:
        """All rejected messages."""
        return sum(self.rejected.values())


class DroneBridge(Node):
    """The drone_bridge node (module docstring, msg_docs/bridges.md).

    Args:
        node_name: ROS node name.
        **kwargs: Passed to rclpy Node (``parameter_overrides``, ``namespace``, ``context``).

    Raises:
        ParameterError: On a bad parameter, or when the MAVLink URL cannot be bound.
    """

    def __init__(self, node_name: str = 'drone_bridge', **kwargs):
        super().__init__(node_name, automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        self._cli_args = kwargs.get('cli_args')
        p = self._declare()
        self._check_bounds(p)
        self._params = p
        self._config = MavlinkConfig.from_params(
            {k: v for k, v in p.items() if k.startswith('mavlink.')}, prefix='mavlink.')
        self._thrust_map = ThrustMap.from_params(p)
        self._lock = threading.Lock()
        self._counters = CommandCounters()
        self._stop = threading.Event()
        self._abort = threading.Event()
        self._arm_lock = threading.Lock()
        self._land_lock = threading.Lock()
        self._land_worker: Optional[threading.Thread] = None
        self._command_loss_landings = 0
        self._last_command_time = -math.inf
        self._idle_hold_until = 0.0
        self._attitude_count = 0
        self._attitude_last = -math.inf
        self._imu_errors = 0
        self._last_stream_request = -math.inf
        self._stream_requests_ok = 0
        self._stream_requests_failed = 0
        self._status_key = None
        self._status_sent_at = -math.inf
        self._prev_diag = None

        self._imu_pub = self.create_publisher(Imu, 'drone/attitude', STREAM)
        self._status_pub = self.create_publisher(DiagnosticStatus, 'drone/status', LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)

        self._endpoint = StampedEndpoint(self._config, self._thrust_map,
                                         on_attitude=self._on_attitude)
        # The setpoint path runs in the executor's thread (no pool hand-off): it only
        # validates, stores and sends a datagram, and never blocks.
        self._cmd_group = InlineCallbackGroup()
        self._timer_group = MutuallyExclusiveCallbackGroup()
        self._srv_group = ReentrantCallbackGroup()
        self.create_subscription(JointState, 'control/attitude_thrust', self._on_command,
                                 STREAM, callback_group=self._cmd_group)
        self.create_service(Trigger, 'drone/arm', self._on_arm, callback_group=self._srv_group)
        self.create_service(Trigger, 'drone/disarm', self._on_disarm,
                            callback_group=self._srv_group)
        self.create_service(Trigger, 'drone/kill', self._on_kill, callback_group=self._srv_group)
        self.create_service(Trigger, 'drone/land', self._on_land, callback_group=self._srv_group)
        self.create_timer(0.05, self._on_fast_timer, callback_group=self._timer_group)
        self.create_timer(float(p['diagnostics.period_s']), self._publish_diagnostics,
                          callback_group=self._timer_group)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._endpoint.start()
        self._link_thread = threading.Thread(target=self._link_loop, name='drone-link',
                                             daemon=True)
        self._link_thread.start()
        self.get_logger().info(
            f'drone_bridge: {self._config.url} (profile {self._config.profile}, bound '
            f'{self._endpoint.local_address[0]}:{self._endpoint.local_address[1]}), target '
            f'{self._config.target_system}/{self._config.target_component}')
        exposure = unsigned_link_warning(self._endpoint)
        if exposure is not None:
            loud, text = exposure
            # rclpy loggers bind one severity to each call site, hence two calls.
            if loud:
                self.get_logger().error(text)
            else:
                self.get_logger().warning(text)

    # ---- parameters --------------------------------------------------------------------

    def _declare(self) -> dict:
        """Declare every parameter from the schema (descriptions, ranges, read-only) and
        return the values; an integer given for a double is taken as a double."""
        p = declare_from_schema(self, 'drone_bridge', cli_args=self._cli_args)
        reject_runtime_changes(self, static_keys('drone_bridge'))
        return p

    @staticmethod
    def _check_bounds(p: dict) -> None:
        if not p['bounds.thrust_max_n'] > p['bounds.thrust_min_n']:
            raise ParameterError(f"bounds.thrust_max_n: must be > bounds.thrust_min_n, got "
                                 f"{p['bounds.thrust_max_n']} <= {p['bounds.thrust_min_n']}")

    def _on_set_parameters(self, params) -> SetParametersResult:
        trial = dict(self._params)
        for prm in params:
            if prm.name in trial:
                trial[prm.name] = prm.value
        try:
            self._check_bounds(trial)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._params = trial
        return SetParametersResult(successful=True)

    # ---- public helpers (tests, harness) -----------------------------------------------

    @property
    def endpoint(self) -> StampedEndpoint:
        """The MAVLink endpoint (its stats() and vehicle_status())."""
        return self._endpoint

    def command_counters(self) -> CommandCounters:
        """A copy of the command counters."""
        with self._lock:
            c = self._counters
            return CommandCounters(c.received, c.accepted, dict(c.rejected), c.clamped,
                                   c.not_streamed)

    # ---- commands ----------------------------------------------------------------------

    def _on_command(self, msg: JointState) -> None:
        with self._lock:
            self._counters.received += 1
        values, reason = validate_command(msg)
        if values is None:
            with self._lock:
                self._counters.rejected[reason] += 1
                total = self._counters.rejected_total
            self.get_logger().warning(
                f'control/attitude_thrust rejected ({reason}; {total} so far): names '
                f'{list(msg.name)}, positions {list(msg.position)}', throttle_duration_sec=1.0)
            return
        p = self._params
        thrust, phi, theta, psi = values
        lim = float(p['bounds.angle_max_rad'])
        c_thrust = min(max(thrust, float(p['bounds.thrust_min_n'])),
                       float(p['bounds.thrust_max_n']))
        c_phi = min(max(phi, -lim), lim)
        c_theta = min(max(theta, -lim), lim)
        clamped = (c_thrust, c_phi, c_theta) != (thrust, phi, theta)
        stamp = msg.header.stamp
        if stamp.sec == 0 and stamp.nanosec == 0:
            stamp = self.get_clock().now().to_msg()
        sp = AttitudeSetpoint(c_phi, c_theta, psi, c_thrust,
                              stamp=stamp.sec + stamp.nanosec * 1e-9)
        self._endpoint.set_setpoint(sp, stamp_to_ms(stamp))
        streaming = self._endpoint.vehicle_status().streaming
        with self._lock:
            self._counters.accepted += 1
            self._counters.clamped += int(clamped)
            self._counters.not_streamed += int(not streaming)
            self._last_command_time = time.monotonic()
        if streaming:
            self._endpoint.send_now()
        if clamped:
            self.get_logger().warning(
                f'command clamped to bounds: thrust {thrust:.3f} N, phi {phi:.4f}, theta '
                f'{theta:.4f} rad', throttle_duration_sec=1.0)

    def _set_idle(self) -> None:
        p = self._params
        now_ns = time.time_ns()
        sp = AttitudeSetpoint(0.0, 0.0, float(p['vehicle.yaw_rad']),
                              float(p['bounds.thrust_min_n']), stamp=now_ns * 1e-9)
        self._endpoint.set_setpoint(sp, stamp_to_ms(_stamp_from_ns(now_ns)))

    def _command_fresh(self, within_s: float = 0.2) -> bool:
        with self._lock:
            return time.monotonic() - self._last_command_time < within_s

    # ---- services (reentrant group, worker threads) ------------------------------------

    def _answer(self, response, ok: bool, message: str):
        response.success = bool(ok)
        response.message = message
        # rclpy loggers bind one severity to each call site, hence two calls.
        if ok:
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)
        return response

    def _on_arm(self, request, response):
        if not self._arm_lock.acquire(blocking=False):
            return self._answer(response, False, 'drone/arm refused: an arm is in progress')
        try:
            return self._arm(response)
        finally:
            self._arm_lock.release()

    def _arm(self, response):
        ep = self._endpoint
        cfg = self._config
        st = ep.vehicle_status()
        if not st.connected:
            return self._answer(response, False, 'drone/arm refused: link down (no HEARTBEAT '
                                f'for {st.heartbeat_age_s:.1f} s)')
        in_mode = cfg.profile == 'generic' or st.mode in ('OFFBOARD', 'GUIDED_NOGPS')
        if st.armed and in_mode and st.streaming:
            return self._answer(response, True, f'drone/arm: already armed in {st.mode}')
        self._abort.clear()
        was_streaming = st.streaming
        if not self._command_fresh():
            self._set_idle()
        ep.set_streaming(True)
        ep.send_now()

        def fail(reason: str):
            if not was_streaming:
                ep.set_streaming(False)
            return self._answer(response, False, 'drone/arm failed: ' + reason)

        p = self._params
        need = cfg.offboard_warmup_s + 0.05 if cfg.profile == 'px4' else 0.0
        deadline = time.monotonic() + need + float(p['bridge.arm_timeout_s'])
        if cfg.profile == 'px4':
            while ep.stream_running_s() < need:
                if self._abort.is_set():
                    return fail('aborted by drone/kill or drone/disarm')
                if time.monotonic() > deadline or self._stop.is_set():
                    return fail(f'setpoint stream did not run {need:.2f} s (stream '
                                f'{ep.stream_running_s():.2f} s)')
                if not self._command_fresh():
                    self._set_idle()
                self._abort.wait(0.05)
        if self._abort.is_set():
            return fail('aborted by drone/kill or drone/disarm')
        while not in_mode:
            res = ep.set_mode()
            if res.ok:
                break
            # PX4 times the warm-up on its own clock; a vehicle (or simulator) that runs
            # behind ours denies OFFBOARD a little longer, so keep streaming and ask again.
            retry = res.result in ('denied', 'temporarily_rejected', 'refused_locally')
            if not retry or time.monotonic() + 0.2 > deadline or self._abort.is_set():
                return fail(f'mode: {res.result}: {res.detail}')
            if not self._command_fresh():
                self._set_idle()
            self._abort.wait(0.2)
        if self._abort.is_set():
            return fail('aborted by drone/kill or drone/disarm')
        res = ep.arm()
        if not res.ok:
            return fail(f'arm: {res.result}: {res.detail}')
        with self._lock:
            self._idle_hold_until = time.monotonic() + float(p['bridge.idle_hold_s'])
        self._publish_status(force=True)
        mode = 'OFFBOARD' if cfg.profile == 'px4' else (
            'GUIDED_NOGPS' if cfg.profile == 'ardupilot' else 'generic')
        return self._answer(response, True, f'drone/arm: armed ({cfg.profile}, {mode})')

    def _stop_stream(self) -> None:
        self._endpoint.set_streaming(False)
        with self._lock:
            self._idle_hold_until = 0.0

    def _on_disarm(self, request, response):
        self._abort.set()
        res = self._endpoint.disarm()
        if res.ok:
            self._stop_stream()
            self._publish_status(force=True)
            return self._answer(response, True, 'drone/disarm: disarmed')
        return self._answer(response, False, f'drone/disarm failed: {res.result}: {res.detail}')

    def _on_kill(self, request, response):
        self._abort.set()
        # The stream stops whatever the ACK says: without setpoints the autopilot's own
        # offboard-loss failsafe takes over even if the kill command itself was lost.
        self._stop_stream()
        res: CommandResult = self._endpoint.kill()
        self._publish_status(force=True)
        if res.ok:
            return self._answer(response, True, 'drone/kill: motors stopped')
        return self._answer(response, False, f'drone/kill failed: {res.result}: {res.detail} '
                            '(setpoint stream stopped)')

    def _on_land(self, request, response):
        ok, message = self._land('drone/land')
        return self._answer(response, ok, message)

    def _land(self, who: str) -> Tuple[bool, str]:
        """The land sequence (service thread or watchdog worker); one at a time."""
        with self._land_lock:
            self._abort.set()  # an arm in progress must not restart the stream
            out = land_and_confirm(self._endpoint,
                                   float(self._params['bridge.land_confirm_timeout_s']),
                                   stop=self._stop)
            with self._lock:
                self._idle_hold_until = 0.0
        self._publish_status(force=True)
        if out.ok:
            return True, f'{who}: {out.message}'
        return False, f'{who} failed: {out.message}'

    def _start_command_loss_landing(self, reason: str) -> None:
        """Watchdog trip (timer thread): log, count, and land from a worker thread."""
        self._command_loss_landings += 1
        self.get_logger().error(reason)
        if self._config.profile == 'generic':
            self._stop_stream()
            self.get_logger().error(
                'command loss: setpoint stream stopped; the generic profile has no land mode, '
                "so the autopilot's own setpoint timeout now decides")
            return

        def work():
            ok, message = self._land('command-loss watchdog')
            if ok:
                self.get_logger().warning(message)
            else:
                self.get_logger().error(message)

        self._land_worker = threading.Thread(target=work, name='drone-land', daemon=True)
        self._land_worker.start()

    # ---- telemetry (endpoint reader thread) --------------------------------------------

    def _on_attitude(self, s: AttitudeSample) -> None:
        msg = Imu()
        msg.header.stamp = _stamp_from_ns(time.time_ns())
        msg.header.frame_id = 'base_link'
        q = rpy_to_quaternion(s.roll, s.pitch, s.yaw)
        msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = q
        msg.angular_velocity.x = s.roll_rate
        msg.angular_velocity.y = s.pitch_rate
        msg.angular_velocity.z = s.yaw_rate
        msg.linear_acceleration_covariance[0] = -1.0
        if not _publish_unless_shut_down(self, self._imu_pub, msg):
            return
        with self._lock:
            self._attitude_count += 1
            self._attitude_last = time.monotonic()

    # ---- link thread: telemetry stream requests ----------------------------------------

    def _link_loop(self) -> None:
        ep = self._endpoint
        p = self._params
        log = self.get_logger()
        period = float(p['bridge.stream_request_period_s'])
        timeout = max(float(p['status.attitude_timeout_s']), 0.5)
        while not self._stop.wait(0.1):
            st = ep.vehicle_status()
            with self._lock:
                att_age = time.monotonic() - self._attitude_last
            now = time.monotonic()
            if not st.connected or att_age < timeout or now - self._last_stream_request < period:
                continue
            self._last_stream_request = now
            res = ep.request_attitude_stream()
            if float(p['bridge.sys_status_rate_hz']) > 0.0 and res.ok:
                res2 = ep.request_message_interval('SYS_STATUS',
                                                   float(p['bridge.sys_status_rate_hz']))
                if not res2.ok:
                    log.warning(f'SYS_STATUS stream request: {res2.result}: {res2.detail}')
            if res.ok:
                self._stream_requests_ok += 1
                log.info(f'ATTITUDE requested at {self._config.attitude_rate_hz:g} Hz')
            else:
                self._stream_requests_failed += 1
                log.warning(f'ATTITUDE stream request: {res.result}: {res.detail}',
                            throttle_duration_sec=5.0)

    # ---- status and diagnostics (timer group) ------------------------------------------

    def _on_fast_timer(self) -> None:
        now = time.monotonic()
        with self._lock:
            hold_until = self._idle_hold_until
            last_command = self._last_command_time
        st = self._endpoint.vehicle_status()
        if now < hold_until and not self._command_fresh(0.1) and st.streaming:
            self._set_idle()
            self._endpoint.send_now()
        worker = self._land_worker
        if (hold_until > 0.0 and (worker is None or not worker.is_alive())
                and not self._land_lock.locked()):
            reason = command_loss_reason(now, last_command, hold_until,
                                         float(self._params['bridge.command_loss_s']), st)
            if reason is not None:
                self._start_command_loss_landing(reason)
        self._publish_status()

    def _status(self) -> Tuple[int, str, Dict[str, str]]:
        p = self._params
        st = self._endpoint.vehicle_status()
        with self._lock:
            att_age = time.monotonic() - self._attitude_last
        level, why = _OK, []
        if not st.connected:
            level = _ERROR
            why.append('link down' if math.isfinite(st.heartbeat_age_s)
                       else 'no HEARTBEAT yet')
        elif att_age > float(p['status.attitude_timeout_s']):
            level = _WARN
            why.append('no ATTITUDE' if not math.isfinite(att_age)
                       else f'ATTITUDE {att_age:.2f} s old')
        batt = st.battery
        volt = batt.voltage_v if batt is not None else None
        pct = batt.remaining_pct if batt is not None else None
        if st.connected and pct is not None and pct < int(p['status.battery_warn_pct']):
            level = max(level, _WARN)
            why.append(f'battery {pct} %')
        values = {
            'link': 'up' if st.connected else 'down',
            'armed': 'true' if st.armed else 'false',
            'mode': st.mode,
            'offboard': 'true' if st.offboard else 'false',
            'battery_v': 'unknown' if volt is None else f'{volt:.2f}',
            'battery_pct': 'unknown' if pct is None else str(pct),
            'heartbeat_age_s': ('inf' if not math.isfinite(st.heartbeat_age_s)
                                else f'{st.heartbeat_age_s:.2f}'),
            'profile': self._config.profile,
            'streaming': 'true' if st.streaming else 'false',
            'attitude_age_s': 'inf' if not math.isfinite(att_age) else f'{att_age:.3f}',
            'signed': 'true' if st.signed else 'false',
            'landing': 'true' if st.landing else 'false',
        }
        return level, '; '.join(why) or 'ok', values

    def _publish_status(self, force: bool = False) -> None:
        level, message, values = self._status()
        key = (level, values['link'], values['armed'], values['mode'], values['streaming'],
               values['landing'])
        now = time.monotonic()
        if (not force and key == self._status_key
                and now - self._status_sent_at < float(self._params['status.period_s'])):
            return
        self._status_key = key
        self._status_sent_at = now
        msg = DiagnosticStatus()
        msg.level = bytes([level])
        msg.name = 'drone'
        msg.message = message
        msg.hardware_id = self._config.url
        msg.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self._status_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        p = self._params
        now = time.monotonic()
        st = self._endpoint.stats()
        with self._lock:
            n_att = self._attitude_count
            cmd = self._counters
            cmd_vals = (cmd.received, cmd.accepted, cmd.rejected_total, cmd.clamped)
            rejected = dict(cmd.rejected)
        prev, self._prev_diag = self._prev_diag, (now, n_att, st.tx_setpoints)
        if prev is None:
            return
        dt = max(now - prev[0], 1e-6)
        att_rate = (n_att - prev[1]) / dt
        sp_rate = (st.tx_setpoints - prev[2]) / dt
        level, message, values = self._status()
        reasons = [] if message == 'ok' else [message]
        expected = float(p['rates.attitude_hz'])
        slow = att_rate < float(p['diagnostics.rate_warn_ratio']) * expected
        if values['link'] == 'up' and slow:
            level = max(level, _WARN)
            reasons.append(f'ATTITUDE {att_rate:.0f} Hz < {expected:.0f} Hz')
        values.update({
            'attitude_rate_hz': f'{att_rate:.1f}',
            'setpoint_tx_rate_hz': f'{sp_rate:.1f}',
            'commands_received': str(cmd_vals[0]),
            'commands_accepted': str(cmd_vals[1]),
            'commands_rejected': str(cmd_vals[2]),
            'commands_clamped': str(cmd_vals[3]),
            'immediate_sends': str(self._endpoint.immediate_sends),
            'keepalive_sends': str(self._endpoint.keepalive_sends),
            'stream_requests_failed': str(self._stream_requests_failed),
            'command_loss_landings': str(self._command_loss_landings),
        })
        values.update({f'commands_rejected_{k}': str(v) for k, v in rejected.items()})
        values.update({k: str(getattr(st, k)) for k in (
            'rx_datagrams', 'rx_accepted', 'rx_foreign', 'rx_bad', 'rx_invalid',
            'rx_unsigned_rejected', 'rx_bad_signature', 'tx_setpoints', 'tx_setpoints_stale',
            'tx_no_peer', 'tx_errors', 'callback_errors', 'rx_wrong_endpoint',
            'heartbeat_unconfirmed', 'peer_relearned')})
        status = DiagnosticStatus()
        status.level = bytes([level])
        status.name = f'{self.get_fully_qualified_name()}: mavlink'
        status.message = '; '.join(reasons) or 'ok'
        status.hardware_id = self._config.url
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        self._diag_pub.publish(arr)

    # ---- lifecycle ---------------------------------------------------------------------

    def destroy_node(self) -> None:
        """Stop the link thread and the endpoint (threads joined) before the publishers."""
        self._stop.set()
        self._abort.set()
        if self._link_thread is not None:
            self._link_thread.join(timeout=10.0)
            self._link_thread = None
        worker = self._land_worker
        if worker is not None:
            worker.join(timeout=10.0)
        self._endpoint.close()
        super().destroy_node()


def _publish_unless_shut_down(node: Node, publisher, msg) -> bool:
    """Publish from a non-executor thread; False (and nothing raised) once the context is
    shut down, which SIGINT does before destroy_node() can stop the link threads."""
    if not node.context.ok():
        return False
    try:
        publisher.publish(msg)
    except Exception:  # noqa: BLE001 - rclpy raises RCLError (private type) on a dead context
        if node.context.ok():
            raise
        return False
    return True


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros drone_bridge``."""
    run_node('drone_bridge', DroneBridge, lambda: GraphExecutor(num_threads=4), args)


if __name__ == '__main__':
    main()
