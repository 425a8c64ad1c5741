"""Mission node in-process (tier 2): services, drone calls, goals, link-loss landing."""

import os
import re
import threading
import time

import numpy as np
import pytest

ENV = {'ROS_DOMAIN_ID': '173', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}
CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
OVERRIDES = '''/**/mission:
  ros__parameters:
    mission:
      drone_timeout_s: 0.5
      free_hold_s: 0.3
      telemetry_source: stream
    plan:
      dwell_s: [0.3]
'''


@pytest.fixture(scope='module')
def ros(ros, tmp_path_factory):
    """The module's rclpy context (conftest.py) and the mission overrides file."""
    over = tmp_path_factory.mktemp('mission') / 'over.yaml'
    over.write_text(OVERRIDES)
    return ros, str(over)


class Rig:
    """Mission node plus a probe that plays drone_bridge, mocap_bridge and the estimator,
    in a namespace of its own."""

    count = 0

    def __init__(self, ros):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped, PoseStamped
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.node import Node
        from sensor_msgs.msg import Imu, JointState
        from std_msgs.msg import String
        from std_srvs.srv import Trigger
        from slungload_ros.nodes.executors import BoundedEventsExecutor, GraphExecutor, SideSpinner
        from slungload_ros.nodes.mission_node import MissionNode
        from slungload_ros.nodes.qos import EVENTS, LATCHED, STREAM
        ctx, over = ros
        Rig.count += 1
        self.ns = f'/vehicle{Rig.count}'
        args = ['--ros-args']
        for f in (os.path.join(CONFIG, 'vehicle.yaml'), os.path.join(CONFIG, 'mission.yaml'),
                  over):
            args += ['--params-file', f]
        self.node = MissionNode(context=ctx, namespace=self.ns, cli_args=args)
        self.probe = Node('probe', context=ctx, namespace=self.ns)
        # The mission on the executors of its main(): the EventsExecutor in a thread, its
        # services' node on a multi-threaded one; the probe spun from the test's thread.
        self.node_ex = BoundedEventsExecutor(context=ctx)
        self.node_ex.add_node(self.node)
        self.side = SideSpinner(self.node.side_nodes)
        self.node_thread = threading.Thread(target=self.node_ex.spin, name='mission-spin')
        self.node_thread.start()
        self.ex = GraphExecutor(num_threads=6, context=ctx)
        self.ex.add_node(self.probe)
        pr = self.probe
        self.pub_quad = pr.create_publisher(PoseStamped, 'mocap/quad/pose', STREAM)
        self.pub_load = pr.create_publisher(PoseStamped, 'mocap/load/pose', STREAM)
        self.pub_att = pr.create_publisher(Imu, 'drone/attitude', STREAM)
        self.pub_est = pr.create_publisher(JointState, 'estimator/state', STREAM)
        self.pub_goal = pr.create_publisher(PointStamped, 'mission/goal', EVENTS)
        self.states, self.phases, self.refs, self.diag = [], [], [], []
        pr.create_subscription(String, 'mission/state', lambda m: self.states.append(m.data),
                               LATCHED)
        pr.create_subscription(String, 'mission/phase', lambda m: self.phases.append(m.data),
                               LATCHED)
        pr.create_subscription(PointStamped, 'mission/reference', self.refs.append, LATCHED)
        pr.create_subscription(DiagnosticArray, '/diagnostics', self.diag.append, EVENTS)
        from nav_msgs.msg import Path
        from slungload_ros.nodes.qos import TRANSITIONS
        self.plans, self.transitions = [], []
        pr.create_subscription(Path, 'mission/plan', self.plans.append, LATCHED)
        pr.create_subscription(DiagnosticArray, 'mission/transitions', self.transitions.append,
                               TRANSITIONS)
        # The drone bridge's services: answers are configurable, calls are recorded.
        self.drone = {'arm': (True, 'armed, OFFBOARD'), 'disarm': (True, 'disarmed'),
                      'kill': (True, 'motors stopped'),
                      'land': (True, 'autopilot landing (AUTO.LAND), confirmed by HEARTBEAT')}
        self.delay = {'arm': 0.0, 'disarm': 0.0, 'kill': 0.0, 'land': 0.0}
        # Set by close(): a hanging answer must not outlive the rig (its response would meet a
        # destroyed service and leave an unretrieved InvalidHandle behind).
        self._closing = threading.Event()
        self.calls = []
        group = ReentrantCallbackGroup()
        self.drone_services = {}
        for name in self.drone:
            self.drone_services[name] = pr.create_service(
                Trigger, f'drone/{name}', self._drone_cb(name), callback_group=group)
        self.clients = {}
        for ev in ('init', 'takeoff', 'manual', 'automatic', 'land', 'kill'):
            self.clients[ev] = pr.create_client(Trigger, f'mission/{ev}', callback_group=group)
        self.Trigger, self.PoseStamped, self.Imu = Trigger, PoseStamped, Imu
        self.JointState, self.PointStamped, self.String = JointState, PointStamped, String
        # On the floor, where flight.ground_z_m says the quadrotor stands.
        self.ground_z = self.node.core.landing.ground_z_m
        self.pos = np.array([0.0, 0.0, self.ground_z])
        self.cable = 1.12
        self.live = {'mocap', 'attitude', 'estimate'}

    def _drone_cb(self, name):
        def cb(request, response):
            self.calls.append(name)
            if self.delay[name]:
                # A bridge that hangs (e.g. an autopilot that never ACKs).
                self._closing.wait(self.delay[name])
            response.success, response.message = self.drone[name]
            return response
        return cb

    def close(self):
        self._closing.set()
        self.side.stop(5.0)
        self.node_ex.shutdown()
        self.node_thread.join()
        self.ex.shutdown(timeout_sec=5.0)
        self.node.destroy_node()
        self.probe.destroy_node()

    def spin_until(self, pred, timeout=3.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)
            if pred():
                return True
        return pred()

    def publish_links(self):
        from slungload_ros.nodes.estimator_node import STATE_FIELDS
        now = self.probe.get_clock().now().to_msg()
        if 'mocap' in self.live:
            for pub, p in ((self.pub_quad, self.pos), (self.pub_load,
                                                       self.pos - [0.0, 0.0, self.cable])):
                m = self.PoseStamped()
                m.header.stamp = now
                m.header.frame_id = 'map'
                m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in p)
                m.pose.orientation.w = 1.0
                pub.publish(m)
        if 'attitude' in self.live:
            m = self.Imu()
            m.header.stamp = now
            m.header.frame_id = 'base_link'
            m.orientation.w = 1.0
            self.pub_att.publish(m)
        if 'estimate' in self.live:
            m = self.JointState()
            m.header.stamp = now
            m.name = list(STATE_FIELDS)
            xi = np.zeros(len(STATE_FIELDS))
            xi[0:3] = self.pos
            m.position = [float(v) for v in xi]
            self.pub_est.publish(m)

    def run(self, seconds, until=None, hz=50.0):
        """Publish links at ``hz`` and spin, for ``seconds`` or until ``until()``."""
        end = time.monotonic() + seconds
        nxt = time.monotonic()
        while time.monotonic() < end:
            if time.monotonic() >= nxt:
                self.publish_links()
                nxt += 1.0 / hz
            self.ex.spin_once(timeout_sec=0.005)
            if until is not None and until():
                return True
        return until() if until is not None else True

    def call(self, event, timeout=3.0):
        """Call mission/<event> while the links keep streaming; returns (response, seconds)."""
        cl = self.clients[event]
        assert self.spin_until(cl.service_is_ready, 2.0)
        t0 = time.monotonic()
        fut = cl.call_async(self.Trigger.Request())
        assert self.run(timeout, fut.done), f'mission/{event} did not answer'
        return fut.result(), time.monotonic() - t0

    def state(self):
        return self.node.core.state.value, self.node.core.phase

    def goal(self, x, y, z, frame='map'):
        m = self.PointStamped()
        m.header.frame_id = frame
        m.point.x, m.point.y, m.point.z = float(x), float(y), float(z)
        self.pub_goal.publish(m)

    def hover(self):
        """Off -> Idle -> Hover, and take-off complete."""
        self.run(0.3)
        assert self.call('init')[0].success
        assert self.call('takeoff')[0].success
        self.pos = np.array([0.0, 0.0, 1.0])
        assert self.run(3.0, lambda: self.state() == ('Hover', 'hovering'))

    def drone_status(self, **values):
        """Publish drone/status as the drone bridge would: link up, armed, OFFBOARD, plus
        ``values``."""
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        from slungload_ros.nodes.qos import LATCHED
        if not hasattr(self, '_pub_status'):
            self._pub_status = self.probe.create_publisher(DiagnosticStatus, 'drone/status',
                                                           LATCHED)
        vals = {'link': 'up', 'armed': 'true', 'mode': 'OFFBOARD', 'offboard': 'true',
                **values}
        m = DiagnosticStatus(name='drone', message='ok')
        m.values = [KeyValue(key=k, value=v) for k, v in vals.items()]
        self._pub_status.publish(m)

    def diag_values(self, part):
        for arr in reversed(self.diag):
            for st in arr.status:
                if st.name.startswith(self.ns + '/') and part in st.name:
                    return st, {kv.key: kv.value for kv in st.values}
        return None, {}


@pytest.fixture
def rig(ros):
    r = Rig(ros)
    yield r
    r.close()


def test_parameters_from_yaml_and_override_file(rig):
    p = rig.node.params
    assert p['plan.waypoints_m'] == [0.0, 0.0, 1.0, 1.5, 1.0, 1.0, 0.0, 0.0, 1.0]
    assert p['mission.hover_height_m'] == 1.45 and p['flight.ground_z_m'] == -0.45
    assert p['mission.drone_timeout_s'] == 0.5 and p['plan.dwell_s'] == [0.3]
    assert p['geofence.min_m'] == [-2.5, -2.5, 0.7]
    assert rig.node.describe_parameter('plan.waypoints_m').type == 8  # DOUBLE_ARRAY
    assert len(rig.node.core.plan) == 3


def test_refused_event_answers_false_and_changes_nothing(rig):
    rig.run(0.3)
    assert rig.spin_until(lambda: rig.states == ['Off'] and rig.phases == ['off'], 2.0)
    for ev in ('takeoff', 'manual', 'automatic', 'land'):
        res, _ = rig.call(ev)
        assert not res.success and f'{ev} refused' in res.message
    rig.run(0.2)
    assert rig.state() == ('Off', 'off') and rig.states == ['Off'] and rig.refs == []
    assert rig.calls == []
    assert rig.node.core.counters.refused_events == 4


def test_init_arms_through_drone_arm(rig):
    rig.live = set()
    res, _ = rig.call('init')
    assert not res.success and 'never received' in res.message  # no links yet
    assert rig.calls == []
    rig.live = {'mocap', 'attitude', 'estimate'}
    rig.run(0.3)
    res, _ = rig.call('init')
    assert res.success and 'Off -> Idle' in res.message and 'armed, OFFBOARD' in res.message
    assert rig.calls == ['arm']
    assert rig.spin_until(lambda: rig.states[-1:] == ['Idle'], 1.0)
    # A late joiner sees the latched state.
    from slungload_ros.nodes.qos import LATCHED
    got = []
    rig.probe.create_subscription(rig.String, 'mission/state', lambda m: got.append(m.data),
                                  LATCHED)
    assert rig.spin_until(lambda: got == ['Idle'], 2.0)


def test_init_refused_by_the_drone_changes_nothing(rig):
    rig.drone['arm'] = (False, 'preflight checks failed')
    rig.run(0.3)
    res, _ = rig.call('init')
    assert not res.success and 'drone/arm refused: preflight checks failed' in res.message
    assert rig.state() == ('Off', 'off') and rig.calls == ['arm']


def test_init_refused_when_the_quadrotor_is_not_where_ground_z_says(rig):
    # Mocap puts the standing quadrotor 0.45 m above flight.ground_z_m (the floor at the
    # mocap origin, a config for a floor below it): touchdown would be looked for 0.45 m
    # below the floor.
    rig.pos = np.array([0.0, 0.0, rig.ground_z + 0.45])
    rig.run(0.3)
    res, _ = rig.call('init')
    assert not res.success
    assert res.message.startswith(f'init refused: the quadrotor stands at z '
                                  f'{rig.ground_z + 0.45:.3f} m but flight.ground_z_m is')
    assert 'touchdown would be expected 0.45 m below the floor' in res.message
    assert rig.state() == ('Off', 'off') and rig.calls == []
    # Standing where the config says: accepted.
    rig.pos = np.array([0.0, 0.0, rig.ground_z + 0.03])
    rig.run(0.3)
    assert rig.call('init')[0].success


def test_hanging_drone_bridge_times_out_without_blocking_the_mission(rig):
    rig.delay['arm'] = 1.5
    rig.run(0.3)
    cl = rig.clients['init']
    fut = cl.call_async(rig.Trigger.Request())
    assert rig.run(1.0, lambda: 'arm' in rig.calls)
    # While init waits for drone/arm, other services and the freshness checks go on.
    res, took = rig.call('land')
    assert not res.success and took < 0.4
    t0 = time.monotonic()
    assert rig.run(2.0, fut.done)
    res = fut.result()
    assert not res.success and 'init refused: drone/arm did not answer within 0.5 s' in \
        res.message
    assert time.monotonic() - t0 < 1.0
    assert rig.state() == ('Off', 'off')


def test_flight_with_manual_goals_and_geofence(rig):
    rig.hover()
    ref = rig.refs[-1].point
    assert (ref.x, ref.y, ref.z) == (0.0, 0.0, 1.0)
    assert rig.call('manual')[0].success
    n = len(rig.refs)
    rig.goal(0.5, 9.0, 1.0)  # outside the fence
    rig.run(0.4)
    assert len(rig.refs) == n and rig.node.core.counters.refused_goals == 1
    rig.goal(0.5, 0.5, 1.2)
    assert rig.run(1.0, lambda: len(rig.refs) > n)
    p = rig.refs[-1].point
    assert (p.x, p.y, p.z) == (0.5, 0.5, 1.2) and rig.refs[-1].header.frame_id == 'map'
    rig.goal(0.5, 0.5, 1.2, frame='odom')
    rig.run(0.3)
    assert rig.node.core.counters.refused_goals == 2
    # Land, descend, landed, kill: Off.
    assert rig.call('land')[0].success
    while rig.pos[2] > rig.ground_z and rig.state()[1] == 'landing':
        rig.pos = rig.pos - [0.0, 0.0, 0.05]
        rig.run(0.05)
    assert rig.run(1.0, lambda: rig.state() == ('Idle', 'landed'))
    res, _ = rig.call('kill')
    assert res.success and 'motors stopped' in res.message and rig.calls[-1] == 'kill'
    assert rig.spin_until(lambda: rig.states[-1] == 'Off', 1.0)
    assert rig.states == ['Off', 'Idle', 'Hover', 'Manual', 'Idle', 'Off']
    assert 'taking_off' in rig.phases and 'landing' in rig.phases and 'landed' in rig.phases


def publish_load(rig, status, cable, mass):
    from sensor_msgs.msg import JointState
    from slungload_ros.core.load_id import LoadEstimate
    from slungload_ros.io.load_msg import LOAD_NAMES, load_positions
    from slungload_ros.nodes.qos import LATCHED
    if not hasattr(rig, 'pub_load_id'):
        rig.pub_load_id = rig.probe.create_publisher(JointState, 'estimator/load', LATCHED)
    m = JointState()
    m.header.frame_id = 'map'
    m.name = list(LOAD_NAMES)
    m.position = load_positions(LoadEstimate(status, cable, mass, 0.586, 0.001, 0.002, 3))
    rig.pub_load_id.publish(m)
    return m


def test_automatic_plan_progresses(rig):
    rig.hover()
    # Not before the load is identified: refused with the reason, then accepted.
    res, _ = rig.call('automatic')
    assert not res.success and 'no estimator/load received' in res.message
    publish_load(rig, 'load_hanging', 0.8, 0.15)
    assert rig.run(1.0, lambda: rig.node.core.load is not None)
    res, _ = rig.call('automatic')
    assert not res.success and 'has not converged (cable 0.800 m' in res.message
    bad = publish_load(rig, 'converged', 0.8, 0.15)
    bad.position[1] = float('nan')
    rig.pub_load_id.publish(bad)
    assert rig.run(1.0, lambda: rig.node.monitor.rejected.get('load', 0) == 1)
    assert rig.node.core.load.status == 'load_hanging'
    publish_load(rig, 'converged', 0.8, 0.15)
    assert rig.run(1.0, lambda: rig.node.core.load.accepted)
    assert rig.call('automatic')[0].success
    for wp in rig.node.core.plan.waypoints:
        rig.pos = wp.position.copy()
        assert rig.run(2.0, lambda: rig.node.core.progress.target is not wp.position
                       or rig.node.core.progress.done)
    assert rig.spin_until(lambda: rig.phases[-1] == 'holding', 1.0)
    assert [p for p in rig.phases if p.startswith('waypoint')] == \
        ['waypoint 1/3', 'waypoint 2/3', 'waypoint 3/3']
    # Every change on mission/transitions too, stamped in order, the pair at each one.
    assert rig.spin_until(lambda: rig.transitions[-1].status[0].message == 'Auto: holding', 1.0)
    pairs = [{kv.key: kv.value for kv in m.status[0].values} for m in rig.transitions]
    tail = [(v['state'], v['phase']) for v in pairs if v['state'] == 'Auto']
    assert tail == [('Auto', 'waypoint 1/3'), ('Auto', 'waypoint 2/3'), ('Auto', 'waypoint 3/3'),
                    ('Auto', 'holding')]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in rig.transitions]
    assert stamps == sorted(stamps) and rig.transitions[-1].status[0].message == 'Auto: holding'
    # The plan, latched: the waypoints in order, in the world frame.
    assert rig.plans and rig.plans[-1].header.frame_id == 'map'
    got = [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in rig.plans[-1].poses]
    np.testing.assert_allclose(got, [wp.position for wp in rig.node.core.plan.waypoints])


def test_mocap_loss_hands_the_vehicle_to_the_autopilot(rig):
    rig.hover()
    rig.calls.clear()
    rig.live.discard('mocap')
    t0 = time.monotonic()
    assert rig.run(2.0, lambda: rig.state() == ('Off', 'off'))
    took = time.monotonic() - t0
    timeout = rig.node.params['freshness.mocap_timeout_s']
    # Not before the timeout on the mission's own clock (the age it gives in the reason);
    # the harness's t0 may come after its last pose, which only shortens 'took'.
    reason = rig.node.core.counters.last_off_reason
    assert 'measurement chain lost' in reason and 'motion capture' in reason
    age = float(re.search(r'none for ([0-9.]+) s', reason).group(1))
    # At most an update period late, or a pause under the station-stall limit (0.15 s: a
    # longer one restarts the ages).
    assert timeout <= age <= timeout + 0.2, reason
    assert took <= timeout + 0.5
    # The autopilot is asked to land, once, and its answer is logged; no kill.
    assert rig.run(1.0, lambda: rig.node.handover_answers)
    assert rig.calls.count('land') == 1 and 'kill' not in rig.calls
    assert rig.node.handover_answers[0][0] is True
    assert rig.run(1.5, lambda: rig.diag_values('state')[1].get('autopilot_handovers') == '1')
    links, lvals = rig.diag_values('links')
    assert float(lvals['quad_hz']) == 0.0 and float(lvals['attitude_hz']) > 0.0


def test_the_mission_heartbeat_carries_its_state(rig):
    beats = []
    from slungload_ros.nodes.qos import STREAM
    sub = rig.probe.create_subscription(rig.String, 'mission/heartbeat',
                                        lambda m: beats.append((time.monotonic(), m.data)),
                                        STREAM)
    try:
        rig.run(1.0)
        hz = rig.node.params['mission.heartbeat_hz']
        assert len(beats) >= 0.7 * hz
        gaps = np.diff([t for t, _ in beats])
        assert np.median(gaps) == pytest.approx(1.0 / hz, rel=0.3)
        assert beats[-1][1] == rig.state()[0]
    finally:
        rig.probe.destroy_subscription(sub)


def test_a_pilot_taking_over_ends_the_mission_without_a_kill(rig):
    rig.hover()
    rig.drone_status(mode='OFFBOARD', offboard='true')
    rig.run(0.3)
    assert rig.state() == ('Hover', 'hovering')
    # The safety pilot flips the RC switch to position control.
    rig.drone_status(mode='POSCTL', offboard='false')
    assert rig.run(1.0, lambda: rig.state() == ('Off', 'off'))
    assert rig.run(1.0, lambda: rig.states[-1] == 'Off')
    # The motors are the pilot's now: no kill was sent, and the reason is on /diagnostics.
    assert 'kill' not in rig.calls
    assert rig.run(1.5, lambda: rig.diag_values('state')[1].get('last_off_reason'))
    st, vals = rig.diag_values('state')
    assert 'left offboard control (now POSCTL)' in vals['last_off_reason']
    assert vals['offboard_losses'] == '1' and st.level == b'\x01'
    # Taking off again needs a new init; the refusal says so and changes nothing.
    res, _ = rig.call('takeoff')
    assert not res.success and rig.state() == ('Off', 'off')


def test_an_empty_pack_lands_with_the_reason(rig):
    p = rig.node.params
    assert p['mission.battery.land_pct'] > 0.0 and p['mission.battery.min_start_pct'] > 0.0
    rig.hover()
    rig.drone_status(battery_pct='not a number')
    assert rig.run(0.5, lambda: rig.node.rejected.get('status', 0) >= 1)
    assert rig.state() == ('Hover', 'hovering')
    rig.drone_status(battery_pct=str(int(p['mission.battery.land_pct']) - 5))
    t0 = time.monotonic()
    assert rig.run(p['mission.battery.low_for_s'] + 2.0,
                   lambda: rig.state() == ('Idle', 'landing'))
    assert time.monotonic() - t0 >= p['mission.battery.low_for_s'] - 0.1
    assert 'battery low' in rig.node.core.counters.last_landing_reason
    # Down again, a new init on the same pack is refused with the reason.
    rig.pos = np.array([0.0, 0.0, rig.ground_z])
    assert rig.run(3.0, lambda: rig.state() == ('Idle', 'landed'))
    assert rig.call('kill')[0].success
    res, _ = rig.call('init')
    assert not res.success and 'below mission.battery.min_start_pct' in res.message


def test_a_low_cell_voltage_lands_without_a_charge_estimate(rig):
    p = rig.node.params
    cells, land_v = p['mission.battery.cells'], p['mission.battery.land_cell_v']
    assert cells > 0 and land_v > 0.0
    rig.hover()
    before = rig.node.rejected.get('status', 0)
    rig.drone_status(battery_v='-3.0')
    assert rig.run(0.5, lambda: rig.node.rejected.get('status', 0) > before)
    assert rig.state() == ('Hover', 'hovering')
    # battery_pct unknown (a voltage-only monitor), the cells below the landing limit.
    volts = cells * (land_v - 0.1)
    rig.drone_status(battery_v=f'{volts:.2f}', battery_pct='unknown')
    assert rig.run(p['mission.battery.low_for_s'] + 2.0,
                   lambda: rig.state() == ('Idle', 'landing'))
    reason = rig.node.core.counters.last_landing_reason
    assert f'{volts:.2f} V ({land_v - 0.1:.2f} V per cell of {cells})' in reason
    assert 'mission.battery.land_cell_v' in reason
    # Down again, a new init on the same pack is refused with the voltage.
    rig.pos = np.array([0.0, 0.0, rig.ground_z])
    assert rig.run(3.0, lambda: rig.state() == ('Idle', 'landed'))
    assert rig.call('kill')[0].success
    res, _ = rig.call('init')
    assert not res.success and 'below mission.battery.min_start_cell_v' in res.message


def test_kill_goes_off_even_when_drone_kill_fails(rig):
    rig.hover()
    rig.drone['kill'] = (False, 'link down')
    res, _ = rig.call('kill')
    assert not res.success and 'drone/kill refused: link down' in res.message
    assert rig.state() == ('Off', 'off')
    # And with no drone bridge at all (the vehicle is back on the floor).
    rig.pos = np.array([0.0, 0.0, rig.ground_z])
    rig.probe.destroy_service(rig.drone_services['arm'])
    rig.run(0.2)
    res, _ = rig.call('init')
    assert not res.success and 'drone/arm is not available' in res.message
