"""Mission node: the state machine of core/mission.py behind six std_srvs/Trigger services.

Services mission/init, takeoff, manual, automatic, land, kill answer success=false with the
reason for a refused event and change nothing. init calls drone/arm and changes Off -> Idle
only if the drone bridge says yes within mission.drone_timeout_s; kill goes to Off at once
(the controller stops commanding) and then calls drone/kill, whose answer decides success.
The drone calls run in a reentrant callback group on a MultiThreadedExecutor, so waiting for
the bridge never blocks the freshness checks or the other services.

Publishes mission/state, mission/phase and mission/reference (latched) on every change;
subscribes mission/goal (Manual set points, refused outside the geofence), the mocap poses,
drone/attitude and estimator/state (freshness for the link-loss landing, take-off completion
and waypoint arrival) and drone/status (a disarm reported by the vehicle, or the vehicle
leaving offboard control for a pilot or its failsafe, means Off).
The streams (mocap, attitude, estimate) are polled at mission.update_hz (nodes/polled.py)
with their middleware receive times: the supervisor then wakes 50 times a second, not at
every frame, when the estimator and controller need the CPU.

mission/heartbeat (String, the state) is published from the same update at
mission.heartbeat_hz: the controller stops commanding when it goes silent, so a dead or hung
mission never leaves the vehicle flying unsupervised. When the measurement chain is lost in
the air the core hands the vehicle to the autopilot: this node then calls drone/land (from a
thread of its own, so the update and the heartbeat go on) and logs its answer.
"""

import math
import threading
from typing import Dict, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..core.flight_laws import LandingParams
from ..core.flight_plan import FlightPlan, Geofence
from ..core.estimator import health_from_code
from ..core.mission import Mission, MissionConfig
from ..core.mission_states import AUTOPILOT_LAND, Event, FLYING, VehicleSnapshot
from ..core.model import STATE_NAMES
from ..core.params import rates
from ..io.rate import RateMeter
from ..io.stamps import stamp_ns, time_from_ns
from .executors import GraphExecutor, run_node
from .graph_diagnostics import (ERROR, OK, WARN, DiagnosticThresholds, make_array,
                                make_status, rate_level, worst)
from .params import declare_from_schema, reject_runtime_changes, static_keys
from .polled import POLLED, PolledGroup, receive_time_s, take_queued
from .qos import EVENTS, LATCHED, STREAM

__all__ = ['MissionNode', 'main']


class MissionNode(Node):
    """Mission state-machine node. Keyword arguments go to :class:`rclpy.node.Node`."""

    def __init__(self, **kwargs):
        super().__init__('mission', automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        self._cli_args = kwargs.get('cli_args')
        self.params = declare_from_schema(self, 'mission', cli_args=self._cli_args)
        p = self.params
        self.world = str(p['frames.world'])
        self.base = str(p['frames.base'])
        self.core = Mission(MissionConfig.from_params(p), FlightPlan.from_params(p),
                            Geofence.from_params(p), LandingParams.from_params(p), self.world)
        self.control_hz, self.mocap_hz, self.attitude_hz = rates(p)
        self.drone_timeout = float(p['mission.drone_timeout_s'])
        self._lock = threading.RLock()
        self._arm_pending = False
        self._published = (None, None, None)
        self.rejected = {}
        t0 = self._now()
        self._meters = {k: RateMeter(t0) for k in ('quad', 'load', 'attitude', 'estimate')}

        self._service_group = ReentrantCallbackGroup()
        self._client_group = ReentrantCallbackGroup()
        self._input_group = MutuallyExclusiveCallbackGroup()
        self._diag_group = MutuallyExclusiveCallbackGroup()
        for event in Event:
            self.create_service(Trigger, f'mission/{event.value}', self._handler(event),
                                callback_group=self._service_group)
        self.arm_client = self.create_client(Trigger, 'drone/arm',
                                             callback_group=self._client_group)
        self.disarm_client = self.create_client(Trigger, 'drone/disarm',
                                                callback_group=self._client_group)
        self.kill_client = self.create_client(Trigger, 'drone/kill',
                                              callback_group=self._client_group)
        self.land_client = self.create_client(Trigger, 'drone/land',
                                              callback_group=self._client_group)
        self.pub_state = self.create_publisher(String, 'mission/state', LATCHED)
        self.pub_phase = self.create_publisher(String, 'mission/phase', LATCHED)
        self.pub_ref = self.create_publisher(PointStamped, 'mission/reference', LATCHED)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        self.pub_heartbeat = self.create_publisher(String, 'mission/heartbeat', STREAM)
        self._heartbeat_period = 1.0 / float(p['mission.heartbeat_hz'])
        self._next_heartbeat = 0.0
        self.handover_answers = []
        g = self._input_group
        polled = PolledGroup()
        streams = [(PoseStamped, 'mocap/quad/pose', lambda m, t=None: self._on_pose('quad', m, t)),
                   (PoseStamped, 'mocap/load/pose', lambda m, t=None: self._on_pose('load', m, t))]
        self.telemetry_source = str(p['mission.telemetry_source'])
        if self.telemetry_source == 'stream':
            streams.append((Imu, 'drone/attitude', self._on_attitude))
        streams.append((JointState, 'estimator/state', self._on_estimate))
        self._streams = [(self.create_subscription(cls, topic, cb, POLLED,
                                                   callback_group=polled), cb)
                         for cls, topic, cb in streams]
        self.create_subscription(DiagnosticStatus, 'drone/status', self._on_drone_status,
                                 LATCHED, callback_group=g)
        self.create_subscription(PointStamped, 'mission/goal', self._on_goal, EVENTS,
                                 callback_group=g)
        self.create_timer(1.0 / float(p['mission.update_hz']), self._on_update,
                          callback_group=g)
        th = DiagnosticThresholds.from_params(p)
        self.create_timer(th.period_s, self._on_diagnostics, callback_group=self._diag_group)
        reject_runtime_changes(self, static_keys('mission'))
        self._publish()
        self.get_logger().info(f'mission: {len(self.core.plan)} waypoints, hover at z '
                               f'{self.core.hover_altitude():.2f} m')
        for line in self.core.load_clearance_warnings():
            self.get_logger().warning(line)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------ publication
    def _publish(self) -> None:
        with self._lock:
            c = self.core
            ref = None if c.reference is None else tuple(float(v) for v in c.reference)
            now = (c.state.value, c.phase, ref)
            if now == self._published:
                return
            last = self._published
            self._published = now
        # Phase first: a subscriber that acts on the state then finds the phase that goes
        # with it (the controller also waits for a consistent pair).
        if now[1] != last[1]:
            self.pub_phase.publish(String(data=now[1]))
        if now[0] != last[0]:
            self.pub_state.publish(String(data=now[0]))
        if ref is not None and ref != last[2]:
            m = PointStamped()
            m.header.stamp = self.get_clock().now().to_msg()
            m.header.frame_id = self.world
            m.point.x, m.point.y, m.point.z = ref
            self.pub_ref.publish(m)

    def _log_notices(self, notices) -> None:
        for n in notices:
            # rclpy binds one severity to each logging call site, hence three calls.
            if n.level == 'info':
                self.get_logger().info(n.message)
            elif n.level == 'error':
                self.get_logger().error(n.message)
            else:
                self.get_logger().warning(n.message)
            if n.action == AUTOPILOT_LAND:
                threading.Thread(target=self._hand_over, name='mission-handover',
                                 daemon=True).start()

    def _hand_over(self) -> None:
        """Ask the drone bridge for the autopilot's land mode and log what it said."""
        ok, text = self._call_drone(self.land_client, 'drone/land')
        self.handover_answers.append((ok, text))
        if ok:
            self.get_logger().warning(f'autopilot landing: {text}')
        else:
            self.get_logger().error(f'autopilot landing not confirmed: {text}; the setpoints '
                                    'have stopped, so the autopilot\'s offboard-loss failsafe '
                                    'lands it')

    # ------------------------------------------------------------ services
    def _handler(self, event: Event):
        def cb(request, response):
            if event == Event.INIT:
                ok, text = self._init()
            elif event == Event.KILL:
                ok, text = self._kill()
            else:
                with self._lock:
                    d = self.core.request(event, self._now())
                ok, text = d.accepted, d.reason
                self._publish()
            # rclpy binds a severity to each logging call site, hence two calls.
            if ok:
                self.get_logger().info(f'mission/{event.value}: {text}')
            else:
                # Throttled: a script asking again and again must not flood the log; the
                # answer carries every reason.
                self.get_logger().warning(f'mission/{event.value}: {text}',
                                          throttle_duration_sec=1.0)
            response.success = ok
            response.message = text
            return response
        return cb

    def _call_drone(self, client, name: str) -> Tuple[bool, str]:
        """Call a drone_bridge Trigger, waiting at most mission.drone_timeout_s.

        Returns (success, text), text starting with ``name`` ('drone/arm: armed',
        'drone/arm refused: ...', 'drone/arm did not answer within 5.0 s').
        """
        deadline = self._now() + self.drone_timeout
        if not client.wait_for_service(timeout_sec=min(1.0, self.drone_timeout)):
            return False, f'{name} is not available (is drone_bridge running?)'
        future = client.call_async(Trigger.Request())
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(max(0.0, deadline - self._now())):
            client.remove_pending_request(future)
            return False, f'{name} did not answer within {self.drone_timeout:.1f} s'
        res = future.result()
        if res is None:
            return False, f'{name} failed: {future.exception()}'
        text = str(res.message)
        if text.startswith(name + ':'):
            text = text[len(name) + 1:].strip()
        if res.success:
            return True, f'{name}: {text or "ok"}'
        return False, f'{name} refused: {text or "no reason given"}'

    def _init(self) -> Tuple[bool, str]:
        with self._lock:
            if self._arm_pending:
                d = self.core.refuse('init refused: an init is already in progress')
                return False, d.reason
            d = self.core.check(Event.INIT, self._now())
            if not d.accepted:
                return False, self.core.refuse(d.reason).reason
            self._arm_pending = True
        try:
            ok, text = self._call_drone(self.arm_client, 'drone/arm')
        finally:
            with self._lock:
                self._arm_pending = False
        with self._lock:
            if not ok:
                return False, self.core.refuse(f'init refused: {text}').reason
            d = self.core.request(Event.INIT, self._now())
        if not d.accepted:
            # Armed, but the mission may not follow (killed or links lost meanwhile).
            _, dis_text = self._call_drone(self.disarm_client, 'drone/disarm')
            return False, f'{d.reason}; {dis_text}'
        self._publish()
        return True, f'{d.reason}; {text}'

    def _kill(self) -> Tuple[bool, str]:
        with self._lock:
            d = self.core.request(Event.KILL, self._now())
        self._publish()
        ok, text = self._call_drone(self.kill_client, 'drone/kill')
        if ok:
            return True, f'{d.reason}; {text}'
        return False, (f'{d.reason} (controller stopped), but {text}; the motors may still '
                       'run')

    # ------------------------------------------------------------ inputs
    def _reject(self, what: str, detail: str) -> None:
        with self._lock:
            self.rejected[what] = self.rejected.get(what, 0) + 1
        self.get_logger().warning(f'{what} rejected: {detail}', throttle_duration_sec=1.0)

    def _take_streams(self) -> None:
        """Hand the polled stream samples to their handlers with their receive times."""
        sim_time = self.get_clock().ros_time_is_active
        for sub, handle in self._streams:
            for msg, info in take_queued(sub):
                now = self._now()
                handle(msg, now if sim_time else min(receive_time_s(info, now), now))

    def _on_pose(self, body: str, msg: PoseStamped, t: Optional[float] = None) -> None:
        p = msg.pose.position
        pos = (p.x, p.y, p.z)
        if msg.header.frame_id != self.world or not all(math.isfinite(v) for v in pos):
            self._reject(f'{body}_pose', f'frame {msg.header.frame_id!r}, position {pos}')
            return
        with self._lock:
            self.core.on_mocap(self._now() if t is None else t, body, pos)
        self._meters[body].tick()

    def _on_attitude(self, msg: Imu, t: Optional[float] = None) -> None:
        q = msg.orientation
        quat = (q.x, q.y, q.z, q.w)
        if (msg.header.frame_id != self.base or not all(math.isfinite(v) for v in quat)
                or sum(v * v for v in quat) < 1e-6):
            self._reject('attitude', f'frame {msg.header.frame_id!r}, orientation {quat}')
            return
        with self._lock:
            self.core.on_attitude(self._now() if t is None else t)
        self._meters['attitude'].tick()

    def _on_estimate(self, msg: JointState, t: Optional[float] = None) -> None:
        names = list(msg.name)
        try:
            if len(msg.position) != len(names):
                raise IndexError
            xi = np.array([msg.position[names.index(n)] for n in STATE_NAMES], dtype=float)
        except (ValueError, IndexError):
            self._reject('estimate', f'names {names[:4]}... with {len(msg.position)} values')
            return
        if not np.all(np.isfinite(xi)):
            self._reject('estimate', 'state is not finite')
            return
        # An estimate that does not say what it is built on is taken as lost.
        code = msg.position[names.index('health')] if 'health' in names else math.nan
        snap = VehicleSnapshot.from_xi(stamp_ns(msg.header.stamp) * 1e-9, xi,
                                       health_from_code(code))
        with self._lock:
            self.core.on_estimate(self._now() if t is None else t, snap)
        self._meters['estimate'].tick()

    def _on_drone_status(self, msg: DiagnosticStatus) -> None:
        vals = {kv.key: kv.value for kv in msg.values}
        armed = _flag(vals, 'armed')
        link = _flag(vals, 'link', 'up', 'down')
        offboard = _flag(vals, 'offboard')
        signed = _flag(vals, 'signed')
        battery = self._reading(vals, 'battery_pct', lambda v: 0.0 <= v <= 100.0)
        volts = self._reading(vals, 'battery_v', lambda v: 0.0 < v <= 100.0)
        now = self._now()
        age = None
        if self.telemetry_source == 'status' and link:
            try:
                age = float(vals.get('attitude_age_s', 'inf'))
            except ValueError:
                self._reject('status', f"attitude_age_s {vals.get('attitude_age_s')!r}")
            if age is not None and not (math.isfinite(age) and age >= 0.0):
                age = None
        with self._lock:
            if age is not None:
                self.core.on_attitude(now - age)
            notices = self.core.on_drone_status(now, armed, link, offboard,
                                                vals.get('mode', ''), battery, volts, signed)
        if age is not None:
            self._meters['attitude'].tick()
        self._log_notices(notices)
        self._publish()

    def _reading(self, vals: Dict[str, str], key: str, valid) -> Optional[float]:
        """A number of drone/status: None if 'unknown' or absent; rejected if malformed."""
        raw = vals.get(key, 'unknown')
        if raw == 'unknown':
            return None
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and valid(value)):
            self._reject('status', f'{key} {raw!r}')
            return None
        return value

    def _on_goal(self, msg: PointStamped) -> None:
        pt = (msg.point.x, msg.point.y, msg.point.z)
        with self._lock:
            d = self.core.set_goal(self._now(), pt, msg.header.frame_id)
        if d.accepted:
            self.get_logger().info(f'mission/goal: {d.reason}')
        else:
            self.get_logger().warning(f'mission/goal {pt}: {d.reason}')
        self._publish()

    def _on_update(self) -> None:
        self._take_streams()
        now = self._now()
        with self._lock:
            notices = self.core.update(now)
            state = self.core.state.value
        if notices:
            self._publish()
        self._log_notices(notices)
        # The heartbeat proves that this update runs, not only that the process exists.
        if now >= self._next_heartbeat:
            self.pub_heartbeat.publish(String(data=state))
            self._next_heartbeat = now + self._heartbeat_period

    # ------------------------------------------------------------ diagnostics
    def _on_diagnostics(self) -> None:
        th = DiagnosticThresholds.from_params(
            {n: self.get_parameter(n).value for n in self.params if n.startswith('diag')})
        now = self._now()
        rate = {k: m.sample(now)[0] for k, m in self._meters.items()}
        with self._lock:
            c = self.core
            state, phase = c.state, c.phase
            ref = None if c.reference is None else c.reference.tolist()
            links_ok, why = c.links_ok(now)
            ages = {k: c.age(now, k) for k in ('quad', 'load', 'attitude', 'estimate')}
            cnt = c.counters
            counters = dict(vars(cnt))
            rejected = dict(self.rejected)
            dist = c.cable_distance()
        hw = self.get_fully_qualified_name()
        flying = state in FLYING
        lv_state = WARN if cnt.automatic_landings or cnt.offboard_losses else OK
        s_state = make_status(
            f'{hw}: state', hw, lv_state, f'{state.value} ({phase})',
            {'state': state.value, 'phase': phase,
             'reference': '' if ref is None else str([round(v, 3) for v in ref]),
             **counters})
        expected = {'quad': self.mocap_hz, 'load': self.mocap_hz,
                    'attitude': self.attitude_hz, 'estimate': self.control_hz}
        if self.telemetry_source == 'status':
            # Telemetry comes through drone/status (its own period), not at the stream rate.
            expected['attitude'] = 1.0 / float(self.params.get('status.period_s', 0.1))
        lv = worst(rate_level(rate[k], expected[k], th) for k in expected)
        if not links_ok:
            lv = ERROR if flying else worst([lv, WARN])
        msg = 'links nominal' if lv == OK else (why or 'stream rates below expected')
        vals = {}
        for k in expected:
            vals[f'{k}_hz'] = rate[k]
            vals[f'{k}_expected_hz'] = expected[k]
            vals[f'{k}_age_s'] = ages[k] if math.isfinite(ages[k]) else -1.0
        vals['cable_distance_m'] = -1.0 if dist is None else dist
        for k, n in sorted(rejected.items()):
            vals[f'rejected_{k}'] = n
        s_links = make_status(f'{hw}: links', hw, lv, msg, vals)
        self.pub_diag.publish(make_array(time_from_ns(int(now * 1e9)), [s_state, s_links]))


def _flag(values: dict, key: str, yes: str = 'true', no: str = 'false') -> Optional[bool]:
    """A drone/status flag: True, False, or None when absent or neither word."""
    return {yes: True, no: False}.get(values.get(key, '').lower())


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros mission``."""
    run_node('mission', MissionNode, lambda: GraphExecutor(num_threads=4), args)


if __name__ == '__main__':
    main()
