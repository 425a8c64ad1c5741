"""Estimator node in-process (tier 2): a probe node feeds poses, attitude and commands."""

import math
import os
import time

import numpy as np
import pytest

ENV = {'ROS_DOMAIN_ID': '171', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}
CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')


def params_args(*extra):
    args = ['--ros-args']
    for f in ('vehicle.yaml', 'estimator.yaml', 'mission.yaml'):
        args += ['--params-file', os.path.join(CONFIG, f)]
    return args + list(extra)


class Rig:
    """The node under test and a probe, in a namespace of their own (names are relative, so
    each rig is a separate vehicle and rigs never hear each other)."""

    count = 0

    def __init__(self, ctx, *extra_args, events=False, prepare=None):
        Rig.count += 1
        self.ns = f'/vehicle{Rig.count}'
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.node import Node
        from sensor_msgs.msg import Imu, JointState
        from diagnostic_msgs.msg import DiagnosticArray
        from slungload_ros.nodes.estimator_node import EstimatorNode
        from slungload_ros.nodes.executors import BoundedEventsExecutor, GraphExecutor
        from slungload_ros.nodes.qos import EVENTS, STREAM
        self.node = EstimatorNode(context=ctx, namespace=self.ns,
                                  cli_args=params_args(*extra_args))
        if prepare is not None:
            prepare(self.node)
        self.probe = Node('probe', context=ctx, namespace=self.ns)
        self.ex = (BoundedEventsExecutor(context=ctx) if events
                   else GraphExecutor(num_threads=2, context=ctx))
        self.ex.add_node(self.node)
        self.ex.add_node(self.probe)
        pr = self.probe
        self.pub_quad = pr.create_publisher(PoseStamped, 'mocap/quad/pose', STREAM)
        self.pub_load = pr.create_publisher(PoseStamped, 'mocap/load/pose', STREAM)
        self.pub_att = pr.create_publisher(Imu, 'drone/attitude', STREAM)
        self.pub_cmd = pr.create_publisher(JointState, 'control/attitude_thrust', STREAM)
        self.states, self.odom, self.swing, self.diag = [], [], [], []
        pr.create_subscription(JointState, 'estimator/state', self.states.append, STREAM)
        pr.create_subscription(Odometry, 'estimator/odometry', self.odom.append, STREAM)
        pr.create_subscription(JointState, 'estimator/swing', self.swing.append, STREAM)
        pr.create_subscription(DiagnosticArray, '/diagnostics', self.diag.append, EVENTS)
        self.PoseStamped, self.Imu, self.JointState = PoseStamped, Imu, JointState

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()

    def now_ns(self):
        return self.probe.get_clock().now().nanoseconds

    def pose(self, ns, p, frame='map', q=(0.0, 0.0, 0.0, 1.0)):
        from builtin_interfaces.msg import Time
        m = self.PoseStamped()
        m.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        m.header.frame_id = frame
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in p)
        o = m.pose.orientation
        o.x, o.y, o.z, o.w = q
        return m

    def imu(self, ns, phi, theta, frame='base_link', q=None):
        from builtin_interfaces.msg import Time
        m = self.Imu()
        m.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        m.header.frame_id = frame
        if q is None:
            # Rz(0) Ry(theta) Rx(phi) as a quaternion.
            cr, sr = math.cos(phi / 2), math.sin(phi / 2)
            cp, sp = math.cos(theta / 2), math.sin(theta / 2)
            q = (sr * cp, cr * sp, -sr * sp, cr * cp)
        o = m.orientation
        o.x, o.y, o.z, o.w = q
        return m

    def spin_until(self, pred, timeout=3.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)
            if pred():
                return True
        return pred()

    def command(self, u):
        cmd = self.JointState()
        ns = self.now_ns()
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = ns // 10**9, ns % 10**9
        cmd.name = ['thrust_n', 'phi_ref_rad', 'theta_ref_rad', 'yaw_ref_rad']
        cmd.position = [float(v) for v in u] + [0.0]
        self.pub_cmd.publish(cmd)

    def stream(self, seconds, quad, load, phi=0.01, theta=-0.02, mocap_hz=50.0, latency=0.004,
               u=None):
        """Publish synchronised mocap pairs and attitude (and the command ``u`` with each
        attitude sample) for ``seconds``; returns mocap stamps."""
        stamps = []
        end = time.monotonic() + seconds
        next_m = next_a = time.monotonic()
        while time.monotonic() < end:
            t = time.monotonic()
            if t >= next_m:
                ns = self.now_ns() - int(latency * 1e9)
                self.pub_quad.publish(self.pose(ns, quad))
                self.pub_load.publish(self.pose(ns, load))
                stamps.append(ns)
                next_m += 1.0 / mocap_hz
            if t >= next_a:
                self.pub_att.publish(self.imu(self.now_ns(), phi, theta))
                if u is not None:
                    self.command(u)
                next_a += 0.01
            self.ex.spin_once(timeout_sec=0.002)
        return stamps

    def diag_values(self, name_part):
        for arr in reversed(self.diag):
            for st in arr.status:
                if st.name.startswith(self.ns + '/') and name_part in st.name:
                    return st, {kv.key: kv.value for kv in st.values}
        return None, {}


def stamp_of(msg):
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


@pytest.fixture
def rig(ros):
    r = Rig(ros, '-p', 'controller.type:=mpc_du')
    yield r
    r.close()


def test_parameters_come_from_the_yaml_files(ros, tmp_path):
    import yaml
    with open(os.path.join(CONFIG, 'estimator.yaml')) as fh:
        est_yaml = yaml.safe_load(fh)['estimator']['ros__parameters']['estimator']
    over = tmp_path / 'over.yaml'
    # An integer for a double (p0) must be accepted as the double it means.
    over.write_text('/**/estimator:\n  ros__parameters:\n    estimator:\n      p0: 2\n'
                    '    controller:\n      type: lqi\n')
    r = Rig(ros, '--params-file', str(over))
    try:
        p = r.node.params
        assert p['estimator.p0'] == 2.0 and isinstance(p['estimator.p0'], float)
        assert p['estimator.gain'] == est_yaml['gain']
        assert p['estimator.max_age_s'] == est_yaml['max_age_s']
        assert p['vehicle.mass_quad_kg'] == 0.451
        assert p['estimator_node.phase_lock_ratio'] == 0.75
        assert p['controller.type'] == 'lqi' and not r.node.kf.with_disturbance
        desc = r.node.describe_parameter('estimator.max_age_s')
        assert desc.description and desc.floating_point_range[0].to_value == 10.0
        assert 'lqi' in r.node.describe_parameter('controller.type').additional_constraints
        from rclpy.parameter import Parameter
        res = r.node.set_parameters([Parameter('estimator.p0', value=3.0)])[0]
        assert not res.successful and 'restart' in res.reason
    finally:
        r.close()


def test_publishes_stamped_state_from_fed_poses(rig):
    from slungload_ros.core.kinematics import swing_angles
    from slungload_ros.nodes.estimator_node import STATE_FIELDS
    quad = np.array([0.3, -0.2, 1.0])
    load = quad + np.array([0.1, 0.05, -1.1])
    stamps = rig.stream(1.2, quad, load)
    assert rig.spin_until(lambda: len(rig.states) > 60, 1.0)
    st = rig.states[-1]
    assert list(st.name) == list(STATE_FIELDS) and st.header.frame_id == 'map'
    x = np.array(st.position)
    np.testing.assert_allclose(x[0:3], quad, atol=0.02)
    th, ph = swing_angles(quad, load)
    np.testing.assert_allclose(x[3:5], [th, ph], atol=0.01)
    assert np.all(np.isfinite(x[14:17]))  # mpc_du: u_hat is estimated
    # A mocap frame's stamp is the stamp of the estimate of the step that used it; the other
    # steps carry their step time, which increases. (Best-effort delivery to the probe, and a
    # second frame before the next step replacing the first, may lose a few.)
    s = [stamp_of(m) for m in rig.states]
    assert len(set(stamps) & set(s)) >= 0.8 * len(stamps)
    timer = [v for v in s if v not in set(stamps)]
    assert timer and all(b > a for a, b in zip(timer, timer[1:]))
    # About 100 Hz.
    span = (max(s) - min(s)) * 1e-9
    assert 70 <= (len(s) - 1) / span <= 115
    od = rig.odom[-1]
    assert od.header.frame_id == 'map' and od.child_frame_id == 'quad'
    assert od.pose.pose.position.x == pytest.approx(quad[0], abs=0.02)
    assert od.pose.pose.orientation.w == pytest.approx(math.cos(0.01 / 2) * math.cos(0.01), 1e-3)
    sw = rig.swing[-1]
    assert list(sw.name) == ['theta_l', 'phi_l'] and len(sw.velocity) == 2
    assert sw.position[0] == pytest.approx(th, abs=0.01)


def test_a_frame_whose_partner_is_queued_steps_in_one_callback(rig):
    # The bridge publishes a frame's two poses back to back: the first callback takes the
    # queued partner itself, so the pair (and the step with the frame's stamp) needs one
    # executor wake, not two.
    quad, load = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -0.12])
    rig.stream(1.0, quad, load)
    rig.spin_until(lambda: False, 0.05)
    calls = []
    handler = rig.node._on_pose
    rig.node._on_pose = lambda body, msg: (calls.append(body), handler(body, msg))
    kf = rig.node.kf.stats
    stepped = 0
    for attempt in range(6):
        # Load first this time: the order of the two topics is not a contract.
        ns = rig.now_ns() - 4_000_000
        rejected = kf.rejected_out_of_order + kf.rejected_stale
        rig.pub_load.publish(rig.pose(ns, load))
        rig.pub_quad.publish(rig.pose(ns, quad))
        time.sleep(0.05)  # both samples are queued at the estimator before it wakes
        calls.clear()
        if not rig.spin_until(lambda: any(stamp_of(m) == ns for m in rig.states), 1.0):
            # Only a host stall may explain a missing estimate: the filter's clock stepped
            # past the frame meanwhile and refused it as old (logged, counted). Send another.
            assert kf.rejected_out_of_order + kf.rejected_stale > rejected, calls
            continue
        assert len(calls) == 1, calls
        rig.spin_until(lambda: False, 0.05)
        assert len(calls) == 1, calls
        stepped += 1
        if stepped == 2:
            break
    assert stepped == 2


def test_estimates_carry_the_frame_stamps_at_the_control_rate(rig):
    """The phase-locked clock: at 50 Hz mocap, half the estimates carry a frame's stamp."""
    quad, load = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -0.12])
    sent = set(rig.stream(1.5, quad, load))
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
              for m in rig.states[-60:]]
    assert len(stamps) >= 40
    on_frames = sum(1 for s in stamps if s in sent)
    # Every frame makes its own estimate and one timer step falls between two frames.
    assert 0.35 * len(stamps) <= on_frames <= 0.65 * len(stamps)


def test_unpaired_poses_give_no_estimate(rig):
    end = time.monotonic() + 0.6
    while time.monotonic() < end:
        rig.pub_quad.publish(rig.pose(rig.now_ns(), (0.0, 0.0, 1.0)))
        rig.spin_until(lambda: False, 0.02)
    assert rig.states == []
    assert rig.spin_until(lambda: rig.diag_values('filter')[0] is not None, 1.5)
    st, vals = rig.diag_values('filter')
    assert 'waiting' in st.message and st.level == b'\x01'
    assert int(rig.diag_values('inputs')[1]['unpaired_poses']) > 10


def test_bad_input_is_rejected_counted_and_survived(rig):
    quad, load = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -0.12])
    rig.stream(0.3, quad, load)
    now = rig.now_ns()
    rig.pub_quad.publish(rig.pose(now, (math.nan, 0.0, 1.0)))
    rig.pub_load.publish(rig.pose(now, load, frame='world'))
    rig.pub_quad.publish(rig.pose(now - 10**9, quad))  # older than the last one
    rig.pub_att.publish(rig.imu(now, 0, 0, q=(0.0, 0.0, 0.0, 0.0)))
    rig.pub_att.publish(rig.imu(now, 0, 0, frame='imu'))
    bad = rig.JointState()
    bad.name = ['thrust']
    bad.position = [1.0]
    rig.pub_cmd.publish(bad)
    nan_cmd = rig.JointState()
    nan_cmd.header.stamp.sec = now // 10**9
    nan_cmd.name = ['thrust_n', 'phi_ref_rad', 'theta_ref_rad', 'yaw_ref_rad']
    nan_cmd.position = [math.nan, 0.0, 0.0, 0.0]
    rig.pub_cmd.publish(nan_cmd)
    n0 = len(rig.states)
    rig.stream(1.3, quad, load)
    assert len(rig.states) > n0 + 50  # still estimating
    _, vals = rig.diag_values('inputs')
    for key in ('quad_pose_rejected_not_finite', 'load_pose_rejected_frame_id',
                'quad_pose_rejected_out_of_order', 'attitude_rejected_quaternion',
                'attitude_rejected_frame_id', 'command_rejected_names',
                'command_rejected_not_finite'):
        assert int(vals.get(key, 0)) == 1, (key, vals)
    st, fvals = rig.diag_values('filter')
    assert float(fvals['steps_hz']) > 50
    assert 'innovation_rms_x' in fvals and 'nis_per_value_mocap' in fvals


def test_applied_command_drives_the_prediction(rig):
    """With thrust below hover the prediction sinks; u_eq once commands stop."""
    n = rig.node
    rig.stream(0.2, np.zeros(3) + [0, 0, 1.0], np.array([0.0, 0.0, -0.12]))
    cmd = rig.JointState()
    cmd.header.stamp.sec = rig.now_ns() // 10**9
    cmd.header.stamp.nanosec = rig.now_ns() % 10**9
    cmd.name = ['thrust_n', 'phi_ref_rad', 'theta_ref_rad', 'yaw_ref_rad']
    cmd.position = [3.0, 0.01, -0.01, 0.0]
    rig.pub_cmd.publish(cmd)
    assert rig.spin_until(lambda: n.feed.u[0] == 3.0, 1.0)
    np.testing.assert_allclose(n.feed.applied_input(rig.now_ns()), [3.0, 0.01, -0.01])
    later = rig.now_ns() + int(n.params['estimator_node.command_timeout_s'] * 1e9) + 1
    np.testing.assert_allclose(n.feed.applied_input(later), n.vehicle.u_eq)


def test_a_vehicle_standing_at_idle_thrust_is_estimated_at_rest(rig):
    """On the floor (flight.ground_z_m) the floor carries what idle thrust does not: no
    phantom free fall in the velocity estimate (it sat near -0.9 m/s before)."""
    n = rig.node
    ground = n.params['flight.ground_z_m']
    assert n.params['estimator_node.ground_contact_m'] == 0.03
    quad = np.array([0.3, -0.2, ground])
    load = quad - [0.0, 0.0, 0.04]  # lying on the floor under it
    idle = [n.vehicle.f_min, 0.0, 0.0]
    rig.stream(0.3, quad, load, phi=0.0, theta=0.0, u=idle)
    k = len(rig.states)
    rig.stream(1.2, quad, load, phi=0.0, theta=0.0, u=idle)
    assert n.feed.u[0] == n.vehicle.f_min
    names = list(rig.states[-1].name)
    vz = [m.position[names.index('vz_q')] for m in rig.states[k:]]
    z = [m.position[names.index('z_q')] for m in rig.states[k:]]
    assert len(vz) > 50
    assert max(abs(v) for v in vz) < 0.1 and max(abs(v - ground) for v in z) < 0.01


def test_parameter_helpers_convert_values_and_describe_every_key(ros):
    from array import array
    from rclpy.parameter import Parameter
    from slungload_ros.nodes.params import parameter_value_to_python, to_python
    from slungload_ros.params import load_schema
    cases = [1.5, 3, True, 'map', [1.0, 2.5], [1, 2], [True, False], ['a', 'b']]
    for v in cases:
        pv = Parameter('x', value=v).get_parameter_value()
        out = parameter_value_to_python(pv)
        assert out == v and type(out) is type(v)
        if isinstance(v, list):
            assert all(type(a) is type(b) for a, b in zip(out, v))
    assert to_python(array('d', [1.0, 2.0])) == [1.0, 2.0]
    assert to_python(np.array([1.0, 2.0])) == [1.0, 2.0]
    schema = load_schema()
    for node in ('estimator', 'controller', 'mission'):
        keys = schema.node(node).keys
        assert not [k for k in keys if not schema.defs[k].description], node


def test_diagnostic_thresholds_change_at_run_time_the_rest_does_not(rig):
    from rclpy.parameter import Parameter
    ok = rig.node.set_parameters([Parameter('diagnostics.nis_warn', value=5.0)])[0]
    assert ok.successful and rig.node.get_parameter('diagnostics.nis_warn').value == 5.0
    for name, value in (('diagnostics.period_s', 2.0), ('rates.control_hz', 50.0)):
        res = rig.node.set_parameters([Parameter(name, value=value)])[0]
        assert not res.successful and 'restart' in res.reason
    res = rig.node.set_parameters([Parameter('diagnostics.nis_warn', value=-1.0)])[0]
    assert not res.successful  # outside the declared range


def test_polled_inputs_are_taken_before_the_first_mocap_frame(rig):
    """Attitude and commands are polled: with no frame (no step) the clock thread takes them."""
    n = rig.node
    before = n.received['attitude'], n.received['command']
    rig.pub_att.publish(rig.imu(rig.now_ns(), 0, 0, frame='imu'))
    cmd = rig.JointState()
    cmd.name = ['thrust_n', 'phi_ref_rad', 'theta_ref_rad', 'yaw_ref_rad']
    cmd.position = [4.0, 0.0, 0.0, 0.0]
    rig.pub_cmd.publish(cmd)
    assert rig.spin_until(lambda: (n.received['attitude'], n.received['command'])
                          == (before[0] + 1, before[1] + 1), 1.0)
    assert n.rejected['attitude'].get('frame_id', 0) >= 1
    assert n.feed.u[0] == 4.0 and n.feed.u_ns <= rig.now_ns()
    assert not n.kf.initialised  # no frame yet: no step took them


def _stream_attitude_only(rig, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rig.pub_att.publish(rig.imu(rig.now_ns(), 0.0, 0.0))
        rig.ex.spin_once(timeout_sec=0.005)


def test_estimate_says_what_it_is_built_on_when_mocap_stops(rig):
    from slungload_ros.nodes.estimator_node import STATE_FIELDS
    quad = np.array([0.0, 0.0, 1.0])
    rig.stream(1.0, quad, quad + np.array([0.0, 0.0, -1.12]))
    i_age, i_health = STATE_FIELDS.index('mocap_age_s'), STATE_FIELDS.index('health')
    last = rig.states[-1].position
    assert last[i_health] == 0.0 and 0.0 <= last[i_age] <= 0.05
    var_measured = rig.odom[-1].pose.covariance[14]
    n = len(rig.states)
    # The mocap bridge dies: attitude goes on, the filter predicts, then gives up.
    _stream_attitude_only(rig, 0.9)
    after = rig.states[n:]
    healths = [m.position[i_health] for m in after]
    ages = [m.position[i_age] for m in after]
    assert 1.0 in healths and healths[-1] == 2.0
    assert ages[-1] > 0.5 and all(b >= a for a, b in zip(ages, ages[1:]))
    # Odometry's covariance grows while it predicts.
    assert rig.odom[-1].pose.covariance[14] > 10.0 * var_measured
    assert rig.spin_until(lambda: rig.diag_values('filter')[1].get('health') == 'lost', 2.5)
    st, vals = rig.diag_values('filter')
    assert st.level == b'\x02' and 'lost' in st.message


def test_a_pose_the_filter_cannot_explain_is_gated_and_counted(rig):
    quad = np.array([0.0, 0.0, 1.0])
    load = quad + np.array([0.0, 0.0, -1.12])
    rig.stream(1.0, quad, load)
    # One replayed frame from the floor, stamped now like a genuine one.
    ns = rig.now_ns()
    floor = np.array([0.0, 0.0, -0.45])
    rig.pub_quad.publish(rig.pose(ns, floor))
    rig.pub_load.publish(rig.pose(ns, floor + np.array([0.3, 0.0, -0.05])))
    rig.stream(0.5, quad, load)
    z = [m.position[2] for m in rig.states[-60:]]
    assert max(abs(v - 1.0) for v in z) < 0.01
    assert rig.node.kf.stats.rejected_gate == 1
    assert rig.spin_until(lambda: rig.diag_values('filter')[1].get('rejected_gate') == '1', 2.5)


def test_the_events_executor_steps_the_filter_and_leaves_polled_inputs_to_the_poller(ros):
    """scheduling.executor events: the C++ executor ignores callback groups, so the polled
    subscriptions must be hidden from it (PollingNode), or it would run their callbacks."""
    dispatched = []

    def spy(node):
        # What an executor that dispatched the polled subscriptions would call.
        node._att_sub.callback = dispatched.append
        node._cmd_sub.callback = dispatched.append
    r = Rig(ros, '-p', 'controller.type:=mpc_du', events=True, prepare=spy)
    try:
        quad = np.array([0.3, -0.2, 1.0])
        before = r.node.received['attitude'], r.node.received['command']
        r.stream(1.2, quad, quad + np.array([0.1, 0.05, -1.1]), u=(4.0, 0.0, 0.0))
        assert r.spin_until(lambda: len(r.states) > 60, 1.0)
        np.testing.assert_allclose(np.array(r.states[-1].position)[0:3], quad, atol=0.02)
        assert dispatched == []
        # 100 Hz attitude and commands for 1.2 s, taken by the filter steps / clock thread.
        assert r.node.received['attitude'] - before[0] >= 80
        assert r.node.received['command'] - before[1] >= 80
    finally:
        r.close()
