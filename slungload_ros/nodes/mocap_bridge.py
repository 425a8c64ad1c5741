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

from dataclasses import dataclass, field, replace
import math
import threading
import time
from typing import Dict, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rcl_interfaces.msg import SetParametersResult
from scipy.spatial.transform import Rotation

from ..core.errors import ParameterError
from ..links.natnet_client import NatNetClient, NatNetConfig, NatNetConnectionError
from ..links.natnet_frames import MocapFrame
from ..links.natnet_protocol import yup_to_enu_position, yup_to_enu_quaternion
from ..io.stamps import stamp_seconds, time_from_seconds
from .params import declare_from_schema, reject_runtime_changes, static_keys
from .executors import publish_unless_shut_down, run_node
from .graph_diagnostics import make_array, make_status
from .qos import EVENTS, STREAM

__all__ = ['MocapBridge', 'BridgeCounters', 'SOURCES', 'FRAME_CONVERSIONS', 'main',
           'convert_pose']

SOURCES = ('natnet', 'relay')
#: Relay input frames: ``none`` (already ENU/FLU), ``yup_to_enu`` (raw Motive Y-up),
#: ``ned_to_enu`` (NED world, FRD body, as PX4-oriented drivers publish).
FRAME_CONVERSIONS = ('none', 'yup_to_enu', 'ned_to_enu')
BODIES = ('quad', 'load')
_OK, _WARN, _ERROR = 0, 1, 2  # DiagnosticStatus levels as ints (the message wants bytes)

# Client drops that are not frames of the stream going missing but datagrams nobody should
# have sent us (another host, another port, a frame number nothing confirmed): they do not
# count as frame loss, they raise a WARN of their own.
_INJECTED = ('dropped_foreign', 'dropped_wrong_port', 'dropped_unconfirmed')


_ENU_FROM_NED = Rotation.from_matrix([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_FROM_FRD = Rotation.from_matrix([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def convert_pose(position, quat_xyzw, conversion: str
                 ) -> Tuple[Tuple[float, float, float], Tuple[float, float, float, float]]:
    """Convert a pose into ENU (world) / FLU (body).

    Args:
        position: (x, y, z) [m] in the input frame.
        quat_xyzw: Body-to-world quaternion (x, y, z, w) in the input frames.
        conversion: One of :data:`FRAME_CONVERSIONS`.

    Returns:
        (position, quaternion) in ENU/FLU.

    Raises:
        ParameterError: For an unknown conversion.
    """
    if conversion == 'none':
        return tuple(float(v) for v in position), tuple(float(v) for v in quat_xyzw)
    if conversion == 'yup_to_enu':
        return yup_to_enu_position(position), yup_to_enu_quaternion(quat_xyzw)
    if conversion == 'ned_to_enu':
        p = (float(position[1]), float(position[0]), -float(position[2]))
        # R_enu_flu = T R_ned_frd F (msg_docs/mavlink.md, Frames).
        r = _ENU_FROM_NED * Rotation.from_quat(quat_xyzw) * _FLU_FROM_FRD
        q = r.as_quat()
        if q[3] < 0.0:
            q = -q
        return p, tuple(float(v) for v in q)
    raise ParameterError(f'relay.frame_conversion: expected one of {FRAME_CONVERSIONS}, '
                         f'got {conversion!r}')


def _valid_pose(position, quat) -> bool:
    if not all(math.isfinite(float(v)) for v in tuple(position) + tuple(quat)):
        return False
    return abs(math.sqrt(sum(float(v) ** 2 for v in quat)) - 1.0) <= 0.1


@dataclass
class BridgeCounters:
    """Counters of the bridge itself (the NatNet client keeps its own, see NatNetStats).

    Attributes:
        published: Poses published per body ('quad', 'load').
        invalid: Samples not published because tracking was lost or the pose is degenerate.
        missing: Frames that did not contain the body at all.
        latency_unknown: NatNet frames without latency information (stamp = receive time).
        latency_sum_s: Sum of the NatNet latencies subtracted from the stamps [s].
        latency_count: Frames in ``latency_sum_s``.
        frames: Frames (NatNet) or input messages (relay) handled.
        connects: Successful NatNet handshakes.
        connect_failures: Failed NatNet handshakes.
        reconnects: Reconnections after frames stopped.
        out_of_order: Relay inputs whose stamp is older than the previous one (dropped).
        last_pose_time: Monotonic time of the newest published pose per body.
        last_frame_time: Monotonic time of the newest frame or input, valid or not.
    """

    published: Dict[str, int] = field(default_factory=lambda: dict.fromkeys(BODIES, 0))
    invalid: Dict[str, int] = field(default_factory=lambda: dict.fromkeys(BODIES, 0))
    missing: Dict[str, int] = field(default_factory=lambda: dict.fromkeys(BODIES, 0))
    latency_unknown: int = 0
    latency_sum_s: float = 0.0
    latency_count: int = 0
    frames: int = 0
    connects: int = 0
    connect_failures: int = 0
    reconnects: int = 0
    out_of_order: int = 0
    last_pose_time: Dict[str, Optional[float]] = field(
        default_factory=lambda: dict.fromkeys(BODIES, None))
    last_frame_time: Optional[float] = None

    def copy(self) -> 'BridgeCounters':
        """A copy with its own dicts."""
        return replace(self, published=dict(self.published), invalid=dict(self.invalid),
                       missing=dict(self.missing), last_pose_time=dict(self.last_pose_time))


def _body_key(value: str):
    text = str(value).strip()
    return int(text) if text.isdigit() else text


class MocapBridge(Node):
    """The mocap_bridge node (see the module docstring and msg_docs/bridges.md).

    Args:
        node_name: ROS node name.
        **kwargs: Passed to rclpy Node (e.g. ``parameter_overrides``, ``namespace``).

    Raises:
        ParameterError: On a bad parameter value.
    """

    def __init__(self, node_name: str = 'mocap_bridge', **kwargs):
        super().__init__(node_name, automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        self._cli_args = kwargs.get('cli_args')
        self._lock = threading.Lock()
        self._counters = BridgeCounters()
        self._stop = threading.Event()
        self._client: Optional[NatNetClient] = None
        self._connected = False
        self._last_error = ''
        flat = self._declare()
        self._params = flat
        self._source = str(flat['mocap.source'])
        if self._source not in SOURCES:
            raise ParameterError(f'mocap.source: expected one of {SOURCES}, '
                                 f'got {self._source!r}')
        self._check_thresholds(flat)
        self._pubs = {'quad': self.create_publisher(PoseStamped, 'mocap/quad/pose', STREAM),
                      'load': self.create_publisher(PoseStamped, 'mocap/load/pose', STREAM)}
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        self._group = MutuallyExclusiveCallbackGroup()
        self._prev_report: Optional[Tuple[float, BridgeCounters, int, int,
                                          Dict[str, int]]] = None
        self._connect_thread: Optional[threading.Thread] = None
        if self._source == 'natnet':
            natnet_flat = {k: v for k, v in flat.items() if k.startswith('natnet.')}
            self._natnet_config = NatNetConfig.from_params(natnet_flat, prefix='natnet.')
            names = {'quad': _body_key(flat['mocap.quad_body']),
                     'load': _body_key(flat['mocap.load_body'])}
            self._natnet_config = _with_bodies(self._natnet_config,
                                               (names['quad'], names['load']))
            self._body_of = {v: k for k, v in names.items()}
            self._connect_thread = threading.Thread(target=self._connect_loop,
                                                    name='mocap-connect', daemon=True)
            self._connect_thread.start()
        else:
            conv = str(flat['relay.frame_conversion'])
            if conv not in FRAME_CONVERSIONS:
                raise ParameterError(f'relay.frame_conversion: expected one of '
                                     f'{FRAME_CONVERSIONS}, got {conv!r}')
            if str(flat['relay.stamp']) not in ('source', 'receive'):
                raise ParameterError(f"relay.stamp: expected 'source' or 'receive', "
                                     f"got {flat['relay.stamp']!r}")
            self._relay_last_stamp: Dict[str, float] = dict.fromkeys(BODIES, -math.inf)
            # Best effort subscriptions match both reliable and best-effort publishers.
            self._relay_subs = [
                self.create_subscription(
                    PoseStamped, str(flat[f'relay.{body}_topic']),
                    lambda msg, b=body: self._on_relay(b, msg), STREAM,
                    callback_group=self._group)
                for body in BODIES]
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._diag_timer = self.create_timer(float(flat['diagnostics.period_s']),
                                             self._publish_diagnostics,
                                             callback_group=self._group)
        self.get_logger().info(
            f'mocap_bridge: source {self._source}, publishing mocap/quad/pose and '
            f'mocap/load/pose' + (f' from NatNet {self._natnet_config.server_address}:'
                                  f'{self._natnet_config.command_port}'
                                  if self._source == 'natnet' else
                                  f" relayed from {flat['relay.quad_topic']} and "
                                  f"{flat['relay.load_topic']}"))

    # ---- parameters --------------------------------------------------------------------

    def _declare(self) -> dict:
        """Declare every parameter from the schema (descriptions, ranges, read-only) and
        return the values; an integer given for a double is taken as a double."""
        p = declare_from_schema(self, 'mocap_bridge', cli_args=self._cli_args)
        reject_runtime_changes(self, static_keys('mocap_bridge'))
        return p

    @staticmethod
    def _check_thresholds(p: dict) -> None:
        if p['diagnostics.rate_error_ratio'] > p['diagnostics.rate_warn_ratio']:
            raise ParameterError('diagnostics.rate_error_ratio: must be <= '
                                 'diagnostics.rate_warn_ratio')
        if p['diagnostics.drop_warn_ratio'] > p['diagnostics.drop_error_ratio']:
            raise ParameterError('diagnostics.drop_warn_ratio: must be <= '
                                 'diagnostics.drop_error_ratio')

    def _on_set_parameters(self, params) -> SetParametersResult:
        trial = dict(self._params)
        for prm in params:
            if prm.name in trial:
                trial[prm.name] = prm.value
        try:
            self._check_thresholds(trial)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._params = trial
        return SetParametersResult(successful=True)

    # ---- NatNet source (runs in the connect thread and the client's receive thread) ----

    def _connect_loop(self) -> None:
        log = self.get_logger()
        p = self._params
        while not self._stop.is_set():
            client = NatNetClient(self._natnet_config, on_frame=self._on_frame)
            try:
                info = client.start()
            except (NatNetConnectionError, OSError) as exc:
                with self._lock:
                    self._counters.connect_failures += 1
                    failures = self._counters.connect_failures
                self._last_error = str(exc)
                if failures == 1 or failures % 10 == 0:
                    log.warning(f'NatNet connection failed ({failures} so far): {exc}')
                self._stop.wait(float(p['mocap.reconnect_period_s']))
                continue
            with self._lock:
                self._client = client
                self._connected = True
                self._counters.connects += 1
            self._last_error = ''
            log.info(f'NatNet connected to {info.app_name} {info.app_version}')
            connected_at = time.monotonic()
            while not self._stop.wait(0.1):
                with self._lock:
                    last = self._counters.last_frame_time
                last = connected_at if last is None else max(last, connected_at)
                if time.monotonic() - last > float(p['mocap.reconnect_after_s']):
                    with self._lock:
                        self._counters.reconnects += 1
                    log.warning('no NatNet frame for '
                                f"{p['mocap.reconnect_after_s']:g} s: reconnecting")
                    break
            with self._lock:
                self._connected = False
                self._client = None
            client.close()

    def _on_frame(self, frame: MocapFrame) -> None:
        received = frame.received_time if frame.received_time is not None else time.time()
        latency = frame.server_latency_s
        stamp = time_from_seconds(received - (latency or 0.0))
        now = time.monotonic()
        seen = set()
        out = []
        for body in frame.bodies:
            key = self._body_of.get(body.name, self._body_of.get(body.id))
            if key is None:
                continue
            seen.add(key)
            if not body.tracking_valid:
                out.append((key, None))
                continue
            msg = PoseStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = 'map'
            _fill_pose(msg, body.position, body.quaternion_xyzw)
            out.append((key, msg))
        with self._lock:
            c = self._counters
            c.frames += 1
            if latency is None:
                c.latency_unknown += 1
            else:
                c.latency_sum_s += latency
                c.latency_count += 1
            for key in BODIES:
                if key not in seen:
                    c.missing[key] += 1
            for key, msg in out:
                if msg is None:
                    c.invalid[key] += 1
                else:
                    c.published[key] += 1
                    c.last_pose_time[key] = now
            c.last_frame_time = now
        for key, msg in out:
            if msg is not None and not publish_unless_shut_down(self, self._pubs[key], msg):
                return

    # ---- relay source (executor thread) ------------------------------------------------

    def _on_relay(self, body: str, msg: PoseStamped) -> None:
        p = self._params
        conv = str(p['relay.frame_conversion'])
        pos = (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z)
        q = (msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z,
             msg.pose.orientation.w)
        now = time.monotonic()
        with self._lock:
            self._counters.frames += 1
            self._counters.last_frame_time = now
        if not _valid_pose(pos, q):
            with self._lock:
                self._counters.invalid[body] += 1
            return
        src = stamp_seconds(msg.header.stamp)
        if str(p['relay.stamp']) == 'receive' or src <= 0.0:
            stamp = self.get_clock().now().to_msg()
        else:
            stamp = msg.header.stamp
        t = stamp_seconds(stamp)
        if t < self._relay_last_stamp[body]:
            with self._lock:
                self._counters.out_of_order += 1
            return
        self._relay_last_stamp[body] = t
        pos, q = convert_pose(pos, q, conv)
        out = PoseStamped()
        out.header.stamp = stamp
        out.header.frame_id = 'map'
        _fill_pose(out, pos, q)
        self._pubs[body].publish(out)
        with self._lock:
            self._counters.published[body] += 1
            self._counters.last_pose_time[body] = now

    # ---- diagnostics -------------------------------------------------------------------

    def counters(self) -> BridgeCounters:
        """A copy of the bridge counters."""
        with self._lock:
            return self._counters.copy()

    def natnet_stats(self):
        """The NatNet client's counters (None while not connected or in relay mode)."""
        with self._lock:
            client = self._client
        return client.stats() if client is not None else None

    def _publish_diagnostics(self) -> None:
        p = self._params
        now = time.monotonic()
        with self._lock:
            cur = self._counters.copy()
            connected = self._connected
            client = self._client
        st = client.stats() if client is not None else None
        gaps = st.gaps if st is not None else 0
        injected = {k: getattr(st, k) if st is not None else 0 for k in _INJECTED}
        dropped = (st.dropped - sum(injected.values()) if st is not None
                   else cur.out_of_order)
        prev = self._prev_report
        self._prev_report = (now, cur, gaps, dropped, injected)
        if prev is None or prev[1].connects != cur.connects:
            # First report, or the client (and its counters) changed: rates need a window.
            return
        dt = max(now - prev[0], 1e-6)
        expected = float(p['rates.mocap_hz'])
        rates = {b: (cur.published[b] - prev[1].published[b]) / dt for b in BODIES}
        d_frames = cur.frames - prev[1].frames
        d_lost = max(gaps - prev[2], 0) + max(dropped - prev[3], 0)
        drop_ratio = d_lost / max(d_frames + d_lost, 1)
        ages = {b: (math.inf if cur.last_pose_time[b] is None else now - cur.last_pose_time[b])
                for b in BODIES}
        level, reasons = _OK, []

        def raise_to(lvl, why):
            nonlocal level
            level = max(level, lvl)
            reasons.append(why)

        if self._source == 'natnet' and not connected:
            raise_to(_ERROR, 'NatNet not connected'
                     + (f': {self._last_error}' if self._last_error else ''))
        for b in BODIES:
            if ages[b] > float(p['diagnostics.stale_error_s']):
                raise_to(_ERROR, f'{b}: no pose for {ages[b]:.2f} s')
            elif rates[b] < float(p['diagnostics.rate_error_ratio']) * expected:
                raise_to(_ERROR, f'{b}: {rates[b]:.1f} Hz')
            elif rates[b] < float(p['diagnostics.rate_warn_ratio']) * expected:
                raise_to(_WARN, f'{b}: {rates[b]:.1f} Hz')
        if drop_ratio > float(p['diagnostics.drop_error_ratio']):
            raise_to(_ERROR, f'drops {drop_ratio * 100:.1f} %')
        elif drop_ratio > float(p['diagnostics.drop_warn_ratio']):
            raise_to(_WARN, f'drops {drop_ratio * 100:.1f} %')
        d_injected = {k: max(injected[k] - prev[4][k], 0) for k in _INJECTED}
        if any(d_injected.values()):
            text = ', '.join(f'{n} {k[len("dropped_"):].replace("_", " ")}'
                             for k, n in d_injected.items() if n)
            raise_to(_WARN, f'rejected datagrams: {text}')
            self.get_logger().warning(
                f'NatNet rejected datagrams in the last {dt:.1f} s: {text} (another sender on '
                'the mocap network, or a replay?)', throttle_duration_sec=5.0)
        lat = (cur.latency_sum_s - prev[1].latency_sum_s)
        n_lat = cur.latency_count - prev[1].latency_count
        values = {
            'source': self._source,
            'connected': str(connected if self._source == 'natnet' else True).lower(),
            'quad_rate_hz': f"{rates['quad']:.2f}",
            'load_rate_hz': f"{rates['load']:.2f}",
            'expected_rate_hz': f'{expected:.2f}',
            'quad_age_s': f"{ages['quad']:.3f}",
            'load_age_s': f"{ages['load']:.3f}",
            'frames_total': str(cur.frames),
            'frames_lost_window': str(d_lost),
            'rejected_window': str(sum(d_injected.values())),
            'drop_ratio_window': f'{drop_ratio:.4f}',
            'gaps_total': str(gaps),
            'dropped_total': str(dropped),
            'rejected_total': str(sum(injected.values())),
            'quad_invalid_total': str(cur.invalid['quad']),
            'load_invalid_total': str(cur.invalid['load']),
            'quad_missing_total': str(cur.missing['quad']),
            'load_missing_total': str(cur.missing['load']),
            'latency_ms_mean': f'{lat / n_lat * 1e3:.3f}' if n_lat else 'unknown',
            'latency_unknown_total': str(cur.latency_unknown),
            'connects': str(cur.connects),
            'connect_failures': str(cur.connect_failures),
            'reconnects': str(cur.reconnects),
            'out_of_order_total': str(cur.out_of_order),
        }
        if st is not None:
            values.update({'natnet_' + k: str(getattr(st, k)) for k in
                           ('packets', 'dropped_malformed', 'dropped_foreign',
                            'dropped_wrong_port', 'dropped_stale', 'dropped_unconfirmed',
                            'dropped_unknown_message', 'dropped_not_ready',
                            'dropped_unsolicited', 'resyncs')})
            values['natnet_data_source_port'] = (str(st.data_source_port)
                                                 if st.data_source_port is not None
                                                 else 'unknown')
        hardware_id = (f'natnet://{self._natnet_config.server_address}:'
                       f'{self._natnet_config.command_port}'
                       if self._source == 'natnet' else 'relay')
        status = make_status(f'{self.get_fully_qualified_name()}: mocap', hardware_id,
                             bytes([level]), 'ok' if not reasons else '; '.join(reasons), values)
        self._diag_pub.publish(make_array(self.get_clock().now().to_msg(), [status]))

    # ---- lifecycle ---------------------------------------------------------------------

    def destroy_node(self) -> None:
        """Stop the NatNet threads (joined) before the publishers go away."""
        self._stop.set()
        if self._connect_thread is not None:
            self._connect_thread.join(timeout=10.0)
            self._connect_thread = None
        with self._lock:
            client, self._client = self._client, None
        if client is not None:
            client.close()
        super().destroy_node()


def _fill_pose(msg: PoseStamped, position, quat) -> None:
    msg.pose.position.x = float(position[0])
    msg.pose.position.y = float(position[1])
    msg.pose.position.z = float(position[2])
    msg.pose.orientation.x = float(quat[0])
    msg.pose.orientation.y = float(quat[1])
    msg.pose.orientation.z = float(quat[2])
    msg.pose.orientation.w = float(quat[3])


def _with_bodies(config: NatNetConfig, bodies) -> NatNetConfig:
    return replace(config, bodies=tuple(bodies))


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros mocap_bridge``."""
    run_node('mocap_bridge', MocapBridge, SingleThreadedExecutor, args)


if __name__ == '__main__':
    main()
