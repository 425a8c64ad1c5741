"""The drone bridge without ROS: command checks, arming, landing, watchdog, status; ROS-free.

:class:`DroneLink` runs the MAVLink side of ``nodes/drone_bridge.py``; the node turns messages
into its calls and its answers back into messages. Messages are read duck-typed (``name``,
``position`` of a sensor_msgs/JointState), so the checks run in tests without rclpy.
See ``msg_docs/bridges.md``.
"""

from dataclasses import dataclass, field
import math
import threading
import time
from typing import Callable, Dict, Mapping, Optional, Tuple

from ..core.station_clock import StationClock
from ..core.thrust_map import ThrustMap
from ..io.msg_layout import COMMAND_NAMES
from .arm_sequence import ArmOutcome, ArmSequence
from .mavlink_endpoint import MavlinkConfig, MavlinkEndpoint
from .mavlink_messages import AttitudeSample, AttitudeSetpoint, MavlinkStats, VehicleStatus
from .mavlink_safety import command_loss_reason, land_and_confirm, unsigned_link_warning

__all__ = ['DroneLink', 'COMMAND_NAMES', 'CommandCounters', 'ClampedCommand', 'validate_command',
           'clamp_command', 'command_angle_bound', 'link_status', 'link_diagnostics', 'OK',
           'WARN', 'ERROR', 'ENDPOINT_COUNTERS']

#: diagnostic_msgs/DiagnosticStatus levels.
OK, WARN, ERROR = 0, 1, 2
#: Endpoint counters copied into the bridge's /diagnostics.
ENDPOINT_COUNTERS = (
    'rx_datagrams', 'rx_accepted', 'rx_foreign', 'rx_bad', 'rx_invalid',
    'rx_unsigned_rejected', 'rx_bad_signature', 'tx_setpoints', 'tx_setpoints_stale',
    'tx_no_peer', 'tx_errors', 'callback_errors', 'rx_wrong_endpoint',
    'heartbeat_unconfirmed', 'peer_relearned')


def validate_command(msg) -> Tuple[Optional[Tuple[float, float, float, float]], str]:
    """Check a control/attitude_thrust message.

    Args:
        msg: Anything with ``name`` and ``position`` sequences (sensor_msgs/JointState).

    Returns:
        ((thrust_n [N], phi [rad], theta [rad], psi [rad]), '') when valid, else
        (None, reason) with reason one of 'names', 'length', 'non_finite'.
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


@dataclass(frozen=True)
class ClampedCommand:
    """A command limited to the bridge's bounds.

    Attributes:
        thrust_n: Thrust [N]. phi, theta, psi: Attitude reference, ENU/FLU [rad].
        clamped: At least one of thrust, phi, theta was changed.
    """

    thrust_n: float
    phi: float
    theta: float
    psi: float
    clamped: bool


def command_angle_bound(p: dict) -> float:
    """The tilt bound [rad] the bridge clamps |phi|, |theta| to: the flying controller's.

    ``bounds.angle_max_rad`` (the thesis's 5 deg), or ``controller.aggressive.angle_max_rad``
    when ``controller.type`` is ``ltv_mpc``, whose plans use that bound: clamped to 5 deg,
    its 17-20 deg commands left the vehicle unable to follow the plan, and the LTV MPC
    saturated thrust between its bounds (altitude 0.7 m off, measured in the graph).
    """
    if p.get('controller.type') == 'ltv_mpc':
        return float(p['controller.aggressive.angle_max_rad'])
    return float(p['bounds.angle_max_rad'])


def clamp_command(values: Tuple[float, float, float, float], thrust_min_n: float,
                  thrust_max_n: float, angle_max_rad: float) -> ClampedCommand:
    """Clamp thrust to [min, max] [N] and |phi|, |theta| to ``angle_max_rad`` [rad]."""
    thrust, phi, theta, psi = values
    c_thrust = min(max(thrust, thrust_min_n), thrust_max_n)
    c_phi = min(max(phi, -angle_max_rad), angle_max_rad)
    c_theta = min(max(theta, -angle_max_rad), angle_max_rad)
    return ClampedCommand(c_thrust, c_phi, c_theta, psi,
                          (c_thrust, c_phi, c_theta) != (thrust, phi, theta))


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

    def copy(self) -> 'CommandCounters':
        """An independent copy."""
        return CommandCounters(self.received, self.accepted, dict(self.rejected), self.clamped,
                               self.not_streamed)


def _age(value: float, digits: int) -> str:
    return 'inf' if not math.isfinite(value) else f'{value:.{digits}f}'


def link_status(st: VehicleStatus, attitude_age_s: float, attitude_timeout_s: float,
                battery_warn_pct: int, profile: str) -> Tuple[int, str, Dict[str, str]]:
    """drone/status: level, message and key/values of the link and the vehicle.

    Args:
        st: The endpoint's vehicle status.
        attitude_age_s: Age of the newest ATTITUDE, inf before the first [s].
        attitude_timeout_s: WARN when ATTITUDE is older [s].
        battery_warn_pct: WARN below this remaining charge [%].
        profile: The link's autopilot profile.
    """
    level, why = OK, []
    if not st.connected:
        level = ERROR
        why.append('link down' if math.isfinite(st.heartbeat_age_s) else 'no HEARTBEAT yet')
    elif attitude_age_s > attitude_timeout_s:
        level = WARN
        why.append('no ATTITUDE' if not math.isfinite(attitude_age_s)
                   else f'ATTITUDE {attitude_age_s:.2f} s old')
    batt = st.battery
    volt = batt.voltage_v if batt is not None else None
    pct = batt.remaining_pct if batt is not None else None
    if st.connected and pct is not None and pct < int(battery_warn_pct):
        level = max(level, WARN)
        why.append(f'battery {pct} %')
    values = {
        'link': 'up' if st.connected else 'down',
        'armed': 'true' if st.armed else 'false',
        'mode': st.mode,
        'offboard': 'true' if st.offboard else 'false',
        'battery_v': 'unknown' if volt is None else f'{volt:.2f}',
        'battery_pct': 'unknown' if pct is None else str(pct),
        'heartbeat_age_s': _age(st.heartbeat_age_s, 2),
        'profile': profile,
        'streaming': 'true' if st.streaming else 'false',
        'attitude_age_s': _age(attitude_age_s, 3),
        'signed': 'true' if st.signed else 'false',
        'landing': 'true' if st.landing else 'false',
    }
    return level, '; '.join(why) or 'ok', values


def link_diagnostics(status: Tuple[int, str, Dict[str, str]], attitude_rate_hz: float,
                     setpoint_rate_hz: float, expected_attitude_hz: float,
                     rate_warn_ratio: float, counters: CommandCounters, stats: MavlinkStats,
                     extra: Mapping[str, int]) -> Tuple[int, str, Dict[str, str]]:
    """/diagnostics of the bridge: the drone/status values plus rates and counters.

    Args:
        status: What :func:`link_status` returned.
        attitude_rate_hz: ATTITUDE rate over the last period [Hz].
        setpoint_rate_hz: SET_ATTITUDE_TARGET send rate over the last period [Hz].
        expected_attitude_hz: The configured ATTITUDE rate [Hz].
        rate_warn_ratio: WARN when the ATTITUDE rate is below this share of the expected one.
        counters: The command counters.
        stats: The endpoint's counters.
        extra: Further counters, copied in order (sends, requests, landings).
    """
    level, message, values = status
    values = dict(values)
    reasons = [] if message == 'ok' else [message]
    slow = attitude_rate_hz < rate_warn_ratio * expected_attitude_hz
    if values['link'] == 'up' and slow:
        level = max(level, WARN)
        reasons.append(f'ATTITUDE {attitude_rate_hz:.0f} Hz < {expected_attitude_hz:.0f} Hz')
    values.update({
        'attitude_rate_hz': f'{attitude_rate_hz:.1f}',
        'setpoint_tx_rate_hz': f'{setpoint_rate_hz:.1f}',
        'commands_received': str(counters.received),
        'commands_accepted': str(counters.accepted),
        'commands_rejected': str(counters.rejected_total),
        'commands_clamped': str(counters.clamped),
    })
    values.update({k: str(v) for k, v in extra.items()})
    values.update({f'commands_rejected_{k}': str(v) for k, v in counters.rejected.items()})
    values.update({k: str(getattr(stats, k)) for k in ENDPOINT_COUNTERS})
    return level, '; '.join(reasons) or 'ok', values


class DroneLink:
    """Everything of the drone bridge but ROS: endpoint, arming, landing, watchdog, status.

    Threads: the endpoint's reader and streamer, a link thread that asks for the telemetry
    streams until ATTITUDE arrives, and a worker per command-loss landing. The owner calls
    :meth:`submit` for each valid command, :meth:`tick` every 50 ms, and the service methods
    from its service threads.

    Args:
        config: Link configuration.
        thrust_map: Newtons -> autopilot thrust units (Eq. 4-1).
        params: Returns the bridge's flat parameters (``bridge.*``, ``bounds.*``,
            ``status.*``, ``rates.attitude_hz``, ``diagnostics.rate_warn_ratio``,
            ``vehicle.yaw_rad``); read at each use, so that changed values apply.
        on_attitude: Called from the reader thread with each AttitudeSample; returns False
            when the sample could not be passed on (not counted then).
        log: ``log(level, text)`` with level 'info', 'warning', 'error' or 'warning_throttled'
            (a repeated stream-request failure, at most every 5 s).
        on_landed: Called after each land sequence, whatever its outcome (the bridge
            republishes drone/status).

    Raises:
        ParameterError: When the URL cannot be bound or the signing key is unusable.
    """

    def __init__(self, config: MavlinkConfig, thrust_map: ThrustMap,
                 params: Callable[[], Mapping[str, object]],
                 on_attitude: Callable[[AttitudeSample], bool],
                 log: Callable[[str, str], None],
                 on_landed: Callable[[], None] = lambda: None):
        self.config = config
        self._on_landed = on_landed
        self._params = params
        self._on_attitude_cb = on_attitude
        self._log = log
        self._lock = threading.Lock()
        self._counters = CommandCounters()
        self._stop = threading.Event()
        self._land_lock = threading.Lock()
        # A gap between the 50 ms ticks longer than half the allowed silence is the bridge's
        # own stall: the commands of that time may still be queued, so the silence counts
        # from the resume (as the mission and the controller count theirs).
        self._station = StationClock(0.5 * float(params()['bridge.command_loss_s']))
        self._land_worker: Optional[threading.Thread] = None
        self.command_loss_landings = 0
        self._attitude_count = 0
        self._attitude_last = -math.inf
        self._last_stream_request = -math.inf
        self.stream_requests_failed = 0
        self._status_key = None
        self._status_sent_at = -math.inf
        self._prev_diag = None
        self.endpoint = MavlinkEndpoint(config, thrust_map, on_attitude=self._on_attitude)
        self.arming = ArmSequence(self.endpoint, self._idle_setpoint, stop=self._stop)
        self._link_thread: Optional[threading.Thread] = None

    def start(self) -> None:
        """Start the endpoint and the telemetry-request thread; log the link and its exposure."""
        self.endpoint.start()
        cfg = self.config
        host, port = self.endpoint.local_address[:2]
        self._log('info', f'drone_bridge: {cfg.url} (profile {cfg.profile}, bound {host}:{port}), '
                  f'target {cfg.target_system}/{cfg.target_component}')
        exposure = unsigned_link_warning(self.endpoint)
        if exposure is not None:
            loud, text = exposure
            self._log('error' if loud else 'warning', text)
        self._link_thread = threading.Thread(target=self._link_loop, name='drone-link',
                                             daemon=True)
        self._link_thread.start()

    def close(self) -> None:
        """Stop and join every thread (an arm in progress fails), close the endpoint."""
        self._stop.set()
        self.arming.abort()
        if self._link_thread is not None:
            self._link_thread.join(timeout=10.0)
            self._link_thread = None
        worker = self._land_worker
        if worker is not None:
            worker.join(timeout=10.0)
        self.endpoint.close()

    # ---- commands ----------------------------------------------------------------------

    def counters(self) -> CommandCounters:
        """A copy of the command counters."""
        with self._lock:
            return self._counters.copy()

    def received(self) -> None:
        """Count a control/attitude_thrust message before it is checked."""
        with self._lock:
            self._counters.received += 1

    def reject(self, reason: str) -> int:
        """Count a rejected message by reason; returns all rejected so far."""
        with self._lock:
            self._counters.rejected[reason] += 1
            return self._counters.rejected_total

    def submit(self, values: Tuple[float, float, float, float], stamp_s: float,
               stamp_ms: int) -> ClampedCommand:
        """Clamp a valid command, make it the setpoint and send it at once if streaming.

        Args:
            values: (thrust [N], phi, theta, psi [rad]) as :func:`validate_command` gave them.
            stamp_s: The command's stamp, kept with the setpoint for latency tracing [s].
            stamp_ms: time_boot_ms of the SET_ATTITUDE_TARGETs of this setpoint [ms].
        """
        p = self._params()
        c = clamp_command(values, float(p['bounds.thrust_min_n']),
                          float(p['bounds.thrust_max_n']), command_angle_bound(p))
        self.endpoint.set_setpoint(AttitudeSetpoint(c.phi, c.theta, c.psi, c.thrust_n,
                                                    stamp=stamp_s), stamp_ms)
        streaming = self.endpoint.vehicle_status().streaming
        with self._lock:
            self._counters.accepted += 1
            self._counters.clamped += int(c.clamped)
            self._counters.not_streamed += int(not streaming)
        self.arming.note_command()
        if streaming:
            self.endpoint.send_setpoint_now()
        return c

    def _idle_setpoint(self) -> Tuple[float, float]:
        p = self._params()
        return float(p['bounds.thrust_min_n']), float(p['vehicle.yaw_rad'])

    # ---- services ------------------------------------------------------------------------

    def arm(self) -> ArmOutcome:
        """The arm sequence of the profile (blocks up to the warm-up + bridge.arm_timeout_s)."""
        p = self._params()
        return self.arming.arm(float(p['bridge.arm_timeout_s']), float(p['bridge.idle_hold_s']))

    def land(self, who: str) -> Tuple[bool, str]:
        """The land sequence (service thread or watchdog worker); one at a time.

        Returns:
            (ok, message), the message starting with ``who``.
        """
        with self._land_lock:
            self.arming.abort()  # an arm in progress must not restart the stream
            out = land_and_confirm(self.endpoint,
                                   float(self._params()['bridge.land_confirm_timeout_s']),
                                   stop=self._stop)
            self.arming.end_hold()
        self._on_landed()
        if out.ok:
            return True, f'{who}: {out.message}'
        return False, f'{who} failed: {out.message}'

    def _start_command_loss_landing(self, reason: str) -> None:
        self.command_loss_landings += 1
        self._log('error', reason)
        if self.config.profile == 'generic':
            self.arming.stop_stream()
            self._log('error', 'command loss: setpoint stream stopped; the generic profile has '
                      "no land mode, so the autopilot's own setpoint timeout now decides")
            return

        def work():
            ok, message = self.land('command-loss watchdog')
            self._log('warning' if ok else 'error', message)

        self._land_worker = threading.Thread(target=work, name='drone-land', daemon=True)
        self._land_worker.start()

    def tick(self) -> None:
        """The 50 ms timer: the idle hold, and the command-loss watchdog after it."""
        self.arming.hold_idle()
        hold_until = self.arming.hold_until
        worker = self._land_worker
        if (hold_until > 0.0 and (worker is None or not worker.is_alive())
                and not self._land_lock.locked()):
            loss_s = float(self._params()['bridge.command_loss_s'])
            now = time.monotonic()
            self._station.update(now)
            last = max(self.arming.last_command_time, self._station.resumed_at)
            reason = command_loss_reason(now, last, hold_until, loss_s,
                                         self.endpoint.vehicle_status())
            if reason is not None:
                self._start_command_loss_landing(reason)

    # ---- telemetry -----------------------------------------------------------------------

    def _on_attitude(self, sample: AttitudeSample) -> None:
        if not self._on_attitude_cb(sample):
            return
        with self._lock:
            self._attitude_count += 1
            self._attitude_last = time.monotonic()

    def attitude_age_s(self) -> float:
        """Age of the newest ATTITUDE passed on, inf before the first [s]."""
        with self._lock:
            return time.monotonic() - self._attitude_last

    def _link_loop(self) -> None:
        ep = self.endpoint
        p = self._params()
        period = float(p['bridge.stream_request_period_s'])
        timeout = max(float(p['status.attitude_timeout_s']), 0.5)
        sys_hz = float(p['bridge.sys_status_rate_hz'])
        while not self._stop.wait(0.1):
            now = time.monotonic()
            if (not ep.vehicle_status().connected or self.attitude_age_s() < timeout
                    or now - self._last_stream_request < period):
                continue
            self._last_stream_request = now
            res = ep.request_attitude_stream()
            if sys_hz > 0.0 and res.ok:
                res2 = ep.request_message_interval('SYS_STATUS', sys_hz)
                if not res2.ok:
                    self._log('warning', f'SYS_STATUS stream request: {res2.result}: '
                              f'{res2.detail}')
            if res.ok:
                self._log('info', f'ATTITUDE requested at {self.config.attitude_rate_hz:g} Hz')
            else:
                self.stream_requests_failed += 1
                self._log('warning_throttled',
                          f'ATTITUDE stream request: {res.result}: {res.detail}')

    # ---- status and diagnostics ----------------------------------------------------------

    def status(self) -> Tuple[int, str, Dict[str, str]]:
        """drone/status now: level, message, key/values (:func:`link_status`)."""
        p = self._params()
        return link_status(self.endpoint.vehicle_status(), self.attitude_age_s(),
                           float(p['status.attitude_timeout_s']),
                           int(p['status.battery_warn_pct']), self.config.profile)

    def status_due(self, force: bool = False) -> Optional[Tuple[int, str, Dict[str, str]]]:
        """drone/status if it is to be published now: on change, forced, or once a period.

        A change is one of level, link, armed, mode, streaming, landing; the period is
        ``status.period_s``.
        """
        level, message, values = self.status()
        key = (level, values['link'], values['armed'], values['mode'], values['streaming'],
               values['landing'])
        now = time.monotonic()
        if (not force and key == self._status_key
                and now - self._status_sent_at < float(self._params()['status.period_s'])):
            return None
        self._status_key = key
        self._status_sent_at = now
        return level, message, values

    def diagnostics(self) -> Optional[Tuple[int, str, Dict[str, str]]]:
        """/diagnostics over the time since the last call; None on the first call."""
        p = self._params()
        now = time.monotonic()
        st = self.endpoint.stats()
        with self._lock:
            n_att = self._attitude_count
            counters = self._counters.copy()
        prev, self._prev_diag = self._prev_diag, (now, n_att, st.tx_setpoints)
        if prev is None:
            return None
        dt = max(now - prev[0], 1e-6)
        ep = self.endpoint
        extra = {'immediate_sends': ep.immediate_sends, 'keepalive_sends': ep.keepalive_sends,
                 'stream_requests_failed': self.stream_requests_failed,
                 'command_loss_landings': self.command_loss_landings}
        return link_diagnostics(self.status(), (n_att - prev[1]) / dt,
                                (st.tx_setpoints - prev[2]) / dt, float(p['rates.attitude_hz']),
                                float(p['diagnostics.rate_warn_ratio']), counters, st, extra)
