"""The harness's probe of a flight: one rclpy node that watches the graph and calls it.

``slungload fly`` and ``slungload fault`` (tools/fly_cmd.py, tools/fault_cmd.py) start the
graph, then this probe: it calls the mission's services, and records on this process's wall
clock what a person watching the flight would want to know afterwards (:class:`FlightRecord`):
the mission's states and phases, the simulator's ground truth and vehicle status, the commands
and their latency, and every WARN or ERROR on /diagnostics. rclpy is imported when a probe is
built, not with the module: the CLI imports every subcommand module.
"""

from dataclasses import dataclass, field, fields
import math
import threading
import time
from typing import Dict, List, Optional, Tuple

from ..core.metrics import cable_angle
from ..io.mission_monitor import STREAMS as MISSION_STREAMS
from ..io.msg_layout import COMMAND_NAMES
from ..io.transition_msg import transition_of
from ..io.stamps import header_ns
from ..links.attitude_frames import quaternion_to_matrix

__all__ = ['FlightRecord', 'FlightProbe']


@dataclass
class FlightRecord:
    """What the probe saw, on the wall clock of this process (``time.time()``) [s].

    Attributes:
        states: (t, state) on every change of mission/state.
        phases: (t, phase) on every change of mission/phase.
        truth: (simulator stamp t [s], quad position (3,), cable angle [rad]) per ground-truth
            sample.
        vertical_speed: (simulator stamp t [s], quad world vz [m/s]) per ground-truth sample,
            from its velocity (a difference of positions would carry the stamps' jitter).
        command_times: Publish times of control/attitude_thrust (the middleware's source
            timestamp, written by the controller's process; the receive time without one).
        commands: (publish time [s], thrust [N], phi_ref [rad], theta_ref [rad]) of each.
        estimate_times: Publish times of estimator/state (source timestamps, as
            ``command_times``).
        fallbacks_total: Latest ``fallbacks_total`` of control/solver (None if never seen).
        latency_s: (frame stamp, latency) [s]: mocap stamp to command arrival at the probe,
            first command per frame.
        sim_latency_s: (frame send time, latency) [s] from the simulator (``sim/latency``):
            a mocap frame leaving the simulator to the first setpoint computed from it
            reaching it. The summary's latency uses these when there are any (the probe's
            misses both UDP hops).
        mocap_frames: (frame number, send time [s]) of the frames in ``sim_latency_s``: the
            simulator's own frame timing.
        events: (t, event name) of the service calls that succeeded.
        diagnostics: Every WARN or ERROR seen on /diagnostics, one entry per status name and
            message: ``{'name', 'level' ('WARN'|'ERROR'), 'message', 'count', 'first_s'}``.
        diagnostic_values: The latest key/values of each status name on /diagnostics (the
            counters at the end of the flight).
        vehicle: (simulator stamp t [s], armed, quad on the ground) per
            ``sim/ground_truth/status`` sample.
        load: (names, values) of the newest ``estimator/load`` (None before one).
    """

    states: List[Tuple[float, str]] = field(default_factory=list)
    phases: List[Tuple[float, str]] = field(default_factory=list)
    truth: List[Tuple[float, Tuple[float, float, float], float]] = field(default_factory=list)
    vertical_speed: List[Tuple[float, float]] = field(default_factory=list)
    command_times: List[float] = field(default_factory=list)
    commands: List[Tuple[float, float, float, float]] = field(default_factory=list)
    estimate_times: List[float] = field(default_factory=list)
    fallbacks_total: Optional[int] = None
    latency_s: List[Tuple[float, float]] = field(default_factory=list)
    events: List[Tuple[float, str]] = field(default_factory=list)
    sim_latency_s: List[Tuple[float, float]] = field(default_factory=list)
    mocap_frames: List[Tuple[int, float]] = field(default_factory=list)
    diagnostics: List[Dict[str, object]] = field(default_factory=list)
    diagnostic_values: Dict[str, Dict[str, str]] = field(default_factory=dict)
    vehicle: List[Tuple[float, bool, bool]] = field(default_factory=list)
    load: Optional[Tuple[List[str], List[float]]] = None


class FlightProbe:
    """Subscriptions and service clients of the harness, spun in a background thread."""

    MISSION_EVENTS = ('init', 'takeoff', 'automatic', 'land', 'kill')
    #: How often the probe takes the samples queued on its stream subscriptions [s].
    POLL_PERIOD_S = 0.05

    def __init__(self, domain_id: int, namespace: str):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger
        from ..nodes.polled import POLLED_DEEP, PolledGroup, take_queued
        from ..nodes.qos import EVENTS, LATCHED, TRANSITIONS, profile

        self._rclpy = rclpy
        self._Trigger = Trigger
        self.ctx = rclpy.Context()
        rclpy.init(args=[], context=self.ctx, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('fly_probe', context=self.ctx,
                                      namespace=namespace or None)
        self.lock = threading.Lock()
        self.rec = FlightRecord()
        self.state: Optional[str] = None
        self.phase: Optional[str] = None
        self.link_up = False
        self.telemetry_up = False
        self.seen = {'mocap': False, 'estimate': False, 'truth': False}
        ns = (namespace or '').strip('/')
        #: The mission's links status on /diagnostics (its name is the node's FQN).
        self._mission_links = f"/{ns + '/' if ns else ''}mission: links"
        n = self.node
        # Every change, from the mission's deep writer (io/transition_msg.py): one phase lost
        # once put the delivery's end at the landing, 1.8 m away. Changes from before the
        # probe started (an earlier flight of the same mission) count as the latched value.
        self._t_start = time.time()
        n.create_subscription(DiagnosticArray, 'mission/transitions', self._on_transition,
                              profile(TRANSITIONS.depth, reliable=True, latched=True))
        n.create_subscription(DiagnosticStatus, 'drone/status', self._on_status, LATCHED)
        n.create_subscription(JointState, 'estimator/load', self._on_load, LATCHED)
        # Absolute: the graph's nodes publish their diagnostics on /diagnostics.
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, EVENTS)
        self._diag_index: Dict[Tuple[str, str], Dict[str, object]] = {}
        self._mocap_stamps: Dict[int, bool] = {}
        self._quad_truth: Dict[int, Tuple[float, float, float]] = {}
        # A poll takes every queued sample of one stream before the next stream's: after the
        # probe was starved that can be a whole queue. The maps that pair samples across
        # streams (frames and commands, quad and swing truth) hold two queues' worth, or the
        # pairs of the oldest samples would be dropped before their partners arrive.
        self._keep = 2 * POLLED_DEEP.depth
        # The streams are polled (nodes/polled.py) with their middleware receive times: the
        # probe then wakes 20 times a second, not at every sample the graph's chain needs
        # the CPU for, and its own scheduling does not enter the figures. In this order:
        # frames before the commands that carry their stamps, quad truth before swing.
        polled = PolledGroup()
        self._take_queued = take_queued
        streams = [(PoseStamped, 'mocap/quad/pose', self._on_mocap),
                   (JointState, 'estimator/state', self._on_estimate),
                   (JointState, 'control/attitude_thrust', self._on_command),
                   (JointState, 'control/solver', self._on_solver),
                   (Odometry, 'sim/ground_truth', self._on_truth_quad),
                   (JointState, 'sim/ground_truth/swing', self._on_truth_swing),
                   (JointState, 'sim/ground_truth/status', self._on_truth_status)]
        self._streams = []
        for cls, topic, cb in streams:
            dispatch = self._dispatcher(cb)
            self._streams.append((n.create_subscription(cls, topic, dispatch, POLLED_DEEP,
                                                        callback_group=polled), dispatch))
        n.create_timer(self.POLL_PERIOD_S, self._poll)
        n.create_subscription(Float64MultiArray, 'sim/latency', self._on_sim_latency, EVENTS)
        self.clients = {e: n.create_client(Trigger, f'mission/{e}')
                        for e in self.MISSION_EVENTS}
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(n)
        self._thread = threading.Thread(target=self._spin, name='fly-probe', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - shutdown races end the spin; nothing to report
            pass

    # ---- callbacks (probe thread) ------------------------------------------------------

    def _poll(self) -> None:
        for sub, dispatch in self._streams:
            for msg, info in self._take_queued(sub):
                dispatch(msg, info)

    @staticmethod
    def _dispatcher(handle):
        """``handle(msg, receive_ns, source_ns)`` as a (msg, message info) callback."""
        def dispatch(msg, info):
            info = info if isinstance(info, dict) else {}
            ns = int(info.get('received_timestamp') or 0)
            src = int(info.get('source_timestamp') or 0)
            now = time.time_ns()
            ns = ns if ns > 0 else now
            handle(msg, ns, src if src > 0 else ns)
        return dispatch

    def _seen(self, what: str) -> None:
        self.seen[what] = True

    def _on_transition(self, msg) -> None:
        """A change of the mission's (state, phase), at the mission's stamp.

        Not at the receive time: the probe runs time-shared, and behind two real-time graphs
        it was seen to receive a phase change two seconds late; the delivery sample, taken at
        the receive time, then lay 1.4 m into the return leg.
        """
        got, why = transition_of(msg)
        if got is None:
            self.node.get_logger().warning(f'mission/transitions: message left out: {why}')
            return
        state, phase = got
        stamp = header_ns(msg) * 1e-9
        t = stamp if stamp > 0.0 else time.time()
        with self.lock:
            self._record(self.rec.states, t, state, self.state)
            self._record(self.rec.phases, t, phase, self.phase)
            self.state, self.phase = state, phase

    def _record(self, changes: List[Tuple[float, str]], t: float, value: str,
                last: Optional[str]) -> None:
        """Append a change of ``value`` at ``t``; before the probe started, only the newest
        counts (it replaces the one before)."""
        if value == last and changes:
            return
        if t < self._t_start and changes and changes[-1][0] < self._t_start:
            changes[-1] = (t, value)
        else:
            changes.append((t, value))

    def _on_status(self, msg) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        self.link_up = values.get('link') == 'up'
        # The link comes up with the first heartbeat; attitude telemetry is requested then
        # and flows a little later. mission/init refuses without it, so wait for it too.
        try:
            age = float(values.get('attitude_age_s', 'inf'))
        except ValueError:
            age = math.inf
        self.telemetry_up = self.link_up and math.isfinite(age) and 0.0 <= age < 0.2

    def _on_load(self, msg) -> None:
        with self.lock:
            self.rec.load = (list(msg.name), [float(v) for v in msg.position])

    def _on_diagnostics(self, msg) -> None:
        now = time.time()
        with self.lock:
            for st in msg.status:
                level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
                self.rec.diagnostic_values[st.name] = {kv.key: kv.value for kv in st.values}
                if level not in (1, 2):
                    continue
                key = (st.name, st.message)
                entry = self._diag_index.get(key)
                if entry is None:
                    entry = {'name': st.name, 'level': 'WARN' if level == 1 else 'ERROR',
                             'message': st.message, 'count': 0, 'first_s': now}
                    self._diag_index[key] = entry
                    self.rec.diagnostics.append(entry)
                elif level == 2:
                    entry['level'] = 'ERROR'
                entry['count'] += 1

    def _on_truth_status(self, msg, _t_ns: int, _src_ns: int) -> None:
        names = list(msg.name)
        if 'armed' not in names or 'quad_on_ground' not in names:
            return
        armed = msg.position[names.index('armed')] > 0.5
        ground = msg.position[names.index('quad_on_ground')] > 0.5
        with self.lock:
            self.rec.vehicle.append((header_ns(msg) * 1e-9, armed, ground))

    def _on_mocap(self, msg, _t_ns: int, _src_ns: int) -> None:
        self.seen['mocap'] = True
        ns = header_ns(msg)
        with self.lock:
            self._mocap_stamps[ns] = False
            if len(self._mocap_stamps) > self._keep:
                # Commands refer to recent frames only; keep the map bounded.
                for key in list(self._mocap_stamps)[:self._keep // 2]:
                    del self._mocap_stamps[key]

    def _on_estimate(self, msg, now_ns: int, src_ns: int) -> None:
        self.seen['estimate'] = True
        with self.lock:
            self.rec.estimate_times.append(src_ns * 1e-9)

    def _on_command(self, msg, now_ns: int, src_ns: int) -> None:
        ns = header_ns(msg)
        with self.lock:
            # The period is the controller's: when it published, not when this non-real-time
            # probe happened to receive (the latency figure covers the delivery).
            self.rec.command_times.append(src_ns * 1e-9)
            by = dict(zip(msg.name, msg.position))
            self.rec.commands.append((src_ns * 1e-9, *(float(by.get(n, math.nan))
                                                       for n in COMMAND_NAMES[:3])))
            # The first command carrying a mocap frame's stamp was computed from that frame.
            if self._mocap_stamps.get(ns) is False:
                self._mocap_stamps[ns] = True
                self.rec.latency_s.append((ns * 1e-9, (now_ns - ns) * 1e-9))

    def _on_sim_latency(self, msg) -> None:
        # Rows [frame_number, latency_s, frame_send_time_s] (msg_docs/sim.md).
        with self.lock:
            self.rec.sim_latency_s.extend(
                (float(t), float(lat)) for lat, t in zip(msg.data[1::3], msg.data[2::3]))
            self.rec.mocap_frames.extend(
                (int(n), float(t)) for n, t in zip(msg.data[0::3], msg.data[2::3]))

    def _on_solver(self, msg, _t_ns: int, _src_ns: int) -> None:
        if 'fallbacks_total' in msg.name:
            i = list(msg.name).index('fallbacks_total')
            if i < len(msg.position) and math.isfinite(msg.position[i]):
                with self.lock:
                    self.rec.fallbacks_total = int(msg.position[i])

    def _on_truth_quad(self, msg, _t_ns: int, _src_ns: int) -> None:
        p = msg.pose.pose.position
        q = msg.pose.pose.orientation
        v = msg.twist.twist.linear
        # The twist is in the body frame (nav_msgs/Odometry): world vz = row 3 of R(q) . v.
        vz = float(quaternion_to_matrix((q.w, q.x, q.y, q.z))[2] @ (v.x, v.y, v.z))
        with self.lock:
            self.rec.vertical_speed.append((header_ns(msg) * 1e-9, vz))
        self._quad_truth[header_ns(msg)] = (p.x, p.y, p.z)
        if len(self._quad_truth) > self._keep:
            for key in list(self._quad_truth)[:self._keep // 2]:
                del self._quad_truth[key]

    def _on_truth_swing(self, msg, _t_ns: int, _src_ns: int) -> None:
        # sim/ground_truth and .../swing of one world sample carry the same stamp.
        names = list(msg.name)
        quad = self._quad_truth.pop(header_ns(msg), None)
        if quad is None or 'theta_l' not in names or 'phi_l' not in names:
            return
        theta = msg.position[names.index('theta_l')]
        phi = msg.position[names.index('phi_l')]
        self.seen['truth'] = True
        # The simulator's stamp (its clock when it sampled the world), not the probe's receive
        # time: this time-shared probe takes samples late and in bursts, which would make
        # speeds from position differences jitter (a 0.5 m/s touchdown read as 0.8).
        with self.lock:
            self.rec.truth.append((header_ns(msg) * 1e-9, quad, cable_angle(theta, phi)))

    # ---- used by the flight sequence (main thread) -------------------------------------

    def missing(self) -> List[str]:
        """What the graph still lacks before a flight can start."""
        out = [f'service mission/{e}' for e, c in self.clients.items()
               if not c.service_is_ready()]
        if self.state is None:
            out.append('mission/transitions')
        if not self.link_up:
            out.append('drone/status link up')
        elif not self.telemetry_up:
            out.append('drone/status attitude telemetry')
        out += [{'mocap': 'mocap/quad/pose', 'estimate': 'estimator/state',
                 'truth': 'sim ground truth'}[k] for k, v in self.seen.items() if not v]
        out += self._mission_never_received()
        return out

    def _mission_never_received(self) -> List[str]:
        """The streams the mission itself has not received yet, from its links status.

        The probe seeing a stream does not mean the mission does: discovery matches each pair
        of participants on its own, and a take-off called in between is refused ("state
        estimate: never received"). The mission reports each stream's age, -1 before the
        first sample, every ``diagnostics.period_s``.
        """
        with self.lock:
            values = self.rec.diagnostic_values.get(self._mission_links)
        if values is None:
            return [f'{self._mission_links} on /diagnostics']
        out = []
        for k in MISSION_STREAMS:
            try:
                age = float(values.get(f'{k}_age_s', '-1'))
            except ValueError:
                age = -1.0
            if age < 0.0:
                out.append(f'mission: {k} stream never received')
        return out

    def call(self, event: str, timeout_s: float) -> Tuple[bool, str]:
        """Call mission/<event>; (success, message)."""
        done = threading.Event()
        future = self.clients[event].call_async(self._Trigger.Request())
        future.add_done_callback(lambda f: done.set())
        if not done.wait(timeout_s):
            future.cancel()
            return False, f'mission/{event}: no answer within {timeout_s:g} s'
        res = future.result()
        if res is None:
            return False, f'mission/{event}: call failed'
        if res.success:
            with self.lock:
                self.rec.events.append((time.time(), event))
        return bool(res.success), str(res.message)

    def wait_state_published_after(self, state: str, after_monotonic: float,
                                   timeout_s: float) -> Optional[float]:
        """When the mission published ``state`` [s, wall clock], if it did after the
        monotonic time ``after_monotonic``; waits up to ``timeout_s`` for it, else None."""
        after = time.time() - (time.monotonic() - after_monotonic)
        deadline = time.monotonic() + timeout_s
        while True:
            with self.lock:
                hit = next((t for t, s in reversed(self.rec.states)
                            if s == state and t >= after), None)
            if hit is not None or time.monotonic() >= deadline:
                return hit
            time.sleep(0.05)

    def note_event(self, event: str, t: float) -> None:
        """Record that mission/<event> was taken at ``t`` [s, wall clock]."""
        with self.lock:
            self.rec.events.append((t, event))

    def snapshot(self) -> FlightRecord:
        """A copy of the record so far."""
        with self.lock:
            r = self.rec
            # Shallow copies: the record grows to tens of thousands of samples, and the flight
            # sequence takes a snapshot every few tenths of a second while holding the lock
            # the probe's callbacks need. The samples themselves are immutable tuples; only
            # the diagnostics' entries are updated in place, so those are copied one level.
            out = {f.name: getattr(r, f.name) for f in fields(FlightRecord)}
            for name, value in out.items():
                if isinstance(value, list):
                    out[name] = list(value)
            out['diagnostics'] = [dict(d) for d in r.diagnostics]
            out['diagnostic_values'] = dict(r.diagnostic_values)
            return FlightRecord(**out)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.ctx)


# --------------------------------------------------------------------------------------------
