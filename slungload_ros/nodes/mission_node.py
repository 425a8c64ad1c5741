"""Mission node: the state machine of core/mission.py behind six std_srvs/Trigger services.

Services mission/init, takeoff, manual, automatic, land, kill answer success=false with the
reason for a refused event and change nothing. init calls drone/arm and changes Off -> Idle
only if the drone bridge says yes within mission.drone_timeout_s; kill goes to Off at once
(the controller stops commanding) and then calls drone/kill, whose answer decides success.
The services and the drone calls wait on the bridge, so they live on a companion node,
``<name>_services`` (:attr:`MissionNode.service_node`), in a reentrant callback group on a
multi-threaded executor of its own: waiting for the bridge never blocks the freshness checks
or the other services. The supervisor itself (its update and diagnostics timers, the latched
inputs, the publishers, the parameters) never waits, and is spun by rclpy's C++
EventsExecutor (``scheduling.executor: events``), which does not rebuild a wait set in Python
at each wake-up; its polled streams are hidden from executors (``PollingNode``).

Publishes its flight plan on mission/plan (nav_msgs/Path, latched, once), mission/state,
mission/phase and mission/reference (latched) on every change, and
each change of the (state, phase) pair, stamped, on mission/transitions (io/transition_msg.py);
subscribes mission/goal (Manual set points, refused outside the geofence), the mocap poses,
drone/attitude and estimator/state (freshness for the link-loss landing, take-off completion
and waypoint arrival) and drone/status (a disarm reported by the vehicle, or the vehicle
leaving offboard control for a pilot or its failsafe, means Off).
The streams (mocap, attitude, estimate) are polled at mission.update_hz (nodes/polled.py)
with their middleware receive times: the supervisor then wakes 25 times a second, not at
every frame, when the estimator and controller need the CPU.

mission/heartbeat (String, the state) is published from the same update at
mission.heartbeat_hz: the controller stops commanding when it goes silent, so a dead or hung
mission never leaves the vehicle flying unsupervised. When the measurement chain is lost in
the air the core hands the vehicle to the autopilot: this node then calls drone/land (from a
thread of its own, so the update and the heartbeat go on) and logs its answer.
"""

import threading
from typing import Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ..core.flight_laws import LandingParams
from ..core.flight_plan import FlightPlan, Geofence
from ..core.mission import Mission, MissionConfig
from ..core.mission_services import MissionServices, OutputLatch, drone_answer
from ..core.mission_states import AUTOPILOT_LAND, Event
from ..core.params import rates
from ..io.mission_inputs import (attitude_problem, pose_problem, read_drone_status,
                                 snapshot_from_state)
from ..io.load_msg import load_from_fields
from ..io.mission_monitor import MissionMonitor
from ..io.stamps import stamp_ns, time_from_ns
from ..io.transition_msg import STATUS_NAME, transition_values
from .executors import GraphExecutor, run_node
from .graph_diagnostics import ERROR, OK, WARN, make_array, make_status, rate_level, worst
from .node_hooks import ServiceNodeMixin
from .params import SchemaNode
from .polled import POLLED, PolledGroup, PollingNode, receive_time_s, take_queued
from .qos import EVENTS, LATCHED, STREAM, TRANSITIONS

__all__ = ['MissionNode', 'main']


class MissionNode(PollingNode, ServiceNodeMixin, SchemaNode):
    """Mission state-machine node. Keyword arguments go to :class:`rclpy.node.Node`."""

    def __init__(self, **kwargs):
        super().__init__('mission', **kwargs)
        p = self.params
        self.world = str(p['frames.world'])
        self.base = str(p['frames.base'])
        self.core = Mission(MissionConfig.from_params(p), FlightPlan.from_params(p),
                            Geofence.from_params(p), LandingParams.from_params(p), self.world)
        self.control_hz, self.mocap_hz, self.attitude_hz = rates(p)
        self.drone_timeout = float(p['mission.drone_timeout_s'])
        self._lock = threading.RLock()
        self._latch = OutputLatch()
        self.telemetry_source = str(p['mission.telemetry_source'])
        expected = {'quad': self.mocap_hz, 'load': self.mocap_hz,
                    'attitude': self.attitude_hz, 'estimate': self.control_hz}
        if self.telemetry_source == 'status':
            # Telemetry comes through drone/status (its own period), not at the stream rate.
            expected['attitude'] = 1.0 / float(p.get('status.period_s', 0.1))
        self.monitor = MissionMonitor(self._now(), expected)

        self._service_group = ReentrantCallbackGroup()
        self._client_group = ReentrantCallbackGroup()
        self._input_group = MutuallyExclusiveCallbackGroup()
        self._diag_group = MutuallyExclusiveCallbackGroup()
        # The services and the drone clients wait: on the companion node, spun apart.
        services = self.add_service_node()
        for event in Event:
            services.create_service(Trigger, f'mission/{event.value}', self._handler(event),
                                    callback_group=self._service_group)
        self._drone = {name: services.create_client(Trigger, name,
                                                    callback_group=self._client_group)
                       for name in ('drone/arm', 'drone/disarm', 'drone/kill', 'drone/land')}
        self.service_events = MissionServices(self.core, self._lock, self._call_drone,
                                              self._now, self._publish)
        self.pub_state = self.create_publisher(String, 'mission/state', LATCHED)
        self.pub_phase = self.create_publisher(String, 'mission/phase', LATCHED)
        self.pub_ref = self.create_publisher(PointStamped, 'mission/reference', LATCHED)
        self.pub_transitions = self.create_publisher(DiagnosticArray, 'mission/transitions',
                                                     TRANSITIONS)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        # The whole plan, once (it is fixed at start-up): the controller plans the next leg
        # ahead from it, and RViz draws it.
        self.pub_plan = self.create_publisher(Path, 'mission/plan', LATCHED)
        self.pub_plan.publish(self._plan_path())
        self.pub_heartbeat = self.create_publisher(String, 'mission/heartbeat', STREAM)
        self._heartbeat_period = 1.0 / float(p['mission.heartbeat_hz'])
        self._next_heartbeat = 0.0
        self.handover_answers = []
        g = self._input_group
        polled = PolledGroup()
        streams = [(PoseStamped, 'mocap/quad/pose', lambda m, t=None: self._on_pose('quad', m, t)),
                   (PoseStamped, 'mocap/load/pose', lambda m, t=None: self._on_pose('load', m, t))]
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
        self.create_subscription(JointState, 'estimator/load', self._on_load, LATCHED,
                                 callback_group=g)
        self.create_timer(1.0 / float(p['mission.update_hz']), self._on_update,
                          callback_group=g)
        self.create_timer(self.diagnostic_thresholds().period_s, self._on_diagnostics,
                          callback_group=self._diag_group)
        self.refuse_static_changes()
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
            state, phase, ref = self._latch.changes(c.state.value, c.phase, ref)
            transition = None
            if state is not None or phase is not None:
                # Stamped under the lock: two threads that publish may reach the middleware
                # in either order, and readers order the transitions by their stamps.
                transition = self._transition(c.state.value, c.phase)
        # Phase first: a subscriber that acts on the state then finds the phase that goes
        # with it (the controller also waits for a consistent pair).
        if phase is not None:
            self.pub_phase.publish(String(data=phase))
        if state is not None:
            self.pub_state.publish(String(data=state))
        if ref is not None:
            m = PointStamped()
            m.header.stamp = self.get_clock().now().to_msg()
            m.header.frame_id = self.world
            m.point.x, m.point.y, m.point.z = ref
            self.pub_ref.publish(m)
        if transition is not None:
            self.pub_transitions.publish(transition)

    def _plan_path(self) -> Path:
        msg = Path()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.world
        for wp in self.core.plan.waypoints:
            ps = PoseStamped()
            ps.header = msg.header
            ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (
                float(c) for c in wp.position)
            ps.pose.orientation.w = 1.0
            msg.poses.append(ps)
        return msg

    def _transition(self, state: str, phase: str) -> DiagnosticArray:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=STATUS_NAME,
                                  message=f'{state}: {phase}')
        status.values = [KeyValue(key=k, value=v) for k, v in transition_values(state, phase)]
        msg.status = [status]
        return msg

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
        ok, text = self._call_drone('drone/land')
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
            ok, text = self.service_events.handle(event)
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

    def _call_drone(self, name: str) -> Tuple[bool, str]:
        """Call a drone_bridge Trigger, waiting at most mission.drone_timeout_s.

        Returns (success, text), text starting with ``name`` ('drone/arm: armed',
        'drone/arm refused: ...', 'drone/arm did not answer within 5.0 s').
        """
        client = self._drone[name]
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
        return drone_answer(name, bool(res.success), res.message)

    # ------------------------------------------------------------ inputs
    rejected = property(lambda self: self.monitor.rejected)

    def _reject(self, what: str, detail: str) -> None:
        self.monitor.reject(what)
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
        problem = pose_problem(msg.header.frame_id, self.world, pos)
        if problem is not None:
            self._reject(f'{body}_pose', problem)
            return
        with self._lock:
            self.core.on_mocap(self._now() if t is None else t, body, pos)
        self.monitor.tick(body)

    def _on_attitude(self, msg: Imu, t: Optional[float] = None) -> None:
        q = msg.orientation
        problem = attitude_problem(msg.header.frame_id, self.base, (q.x, q.y, q.z, q.w))
        if problem is not None:
            self._reject('attitude', problem)
            return
        with self._lock:
            self.core.on_attitude(self._now() if t is None else t)
        self.monitor.tick('attitude')

    def _on_estimate(self, msg: JointState, t: Optional[float] = None) -> None:
        snap, problem = snapshot_from_state(msg.name, msg.position,
                                            stamp_ns(msg.header.stamp) * 1e-9)
        if snap is None:
            self._reject('estimate', problem)
            return
        with self._lock:
            self.core.on_estimate(self._now() if t is None else t, snap)
        self.monitor.tick('estimate')

    def _on_load(self, msg: JointState) -> None:
        est, problem = load_from_fields(msg.name, msg.position)
        if est is None:
            self._reject('load', problem)
            return
        with self._lock:
            self.core.on_load(self._now(), est)

    def _on_drone_status(self, msg: DiagnosticStatus) -> None:
        st = read_drone_status({kv.key: kv.value for kv in msg.values},
                               self.telemetry_source == 'status')
        for problem in st.rejected:
            self._reject('status', problem)
        now = self._now()
        with self._lock:
            if st.attitude_age_s is not None:
                self.core.on_attitude(now - st.attitude_age_s)
            notices = self.core.on_drone_status(now, st.armed, st.link, st.offboard, st.mode,
                                                st.battery_pct, st.battery_v, st.signed)
        if st.attitude_age_s is not None:
            self.monitor.tick('attitude')
        self._log_notices(notices)
        self._publish()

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
        th = self.diagnostic_thresholds()
        now = self._now()
        w = self.monitor.window(now, self.core, self._lock)
        hw = self.get_fully_qualified_name()
        s_state = make_status(f'{hw}: state', hw, WARN if w.incidents else OK,
                              f'{w.state} ({w.phase})', w.state_values)
        lv = worst(rate_level(w.rates[k], w.expected[k], th) for k in w.expected)
        if not w.links_ok:
            lv = ERROR if w.flying else worst([lv, WARN])
        msg = 'links nominal' if lv == OK else (w.why or 'stream rates below expected')
        s_links = make_status(f'{hw}: links', hw, lv, msg, w.link_values)
        self.pub_diag.publish(make_array(time_from_ns(int(now * 1e9)), [s_state, s_links]))


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros mission``."""
    # Its services wait on the drone bridge's (up to mission.drone_timeout_s): they are on
    # service_node, which run_node spins on a multi-threaded executor of its own.
    run_node('mission', MissionNode, lambda: GraphExecutor(num_threads=4), args)


if __name__ == '__main__':
    main()
