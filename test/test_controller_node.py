"""Controller node in-process (tier 2): flight law per mission state, stamps, fallbacks."""

import math
import os
import time

import numpy as np
import pytest

ENV = {'ROS_DOMAIN_ID': '172', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}
CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')


def params_args(*extra):
    args = ['--ros-args']
    for f in ('vehicle.yaml', 'controller.yaml', 'mission.yaml'):
        args += ['--params-file', os.path.join(CONFIG, f)]
    return args + list(extra)


class Rig:
    """The node under test and a probe, in a namespace of their own (names are relative, so
    each rig is a separate vehicle and rigs never hear each other)."""

    count = 0

    def __init__(self, ctx, *extra_args):
        Rig.count += 1
        self.ns = f'/vehicle{Rig.count}'
        from geometry_msgs.msg import PointStamped
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from diagnostic_msgs.msg import DiagnosticArray
        from slungload_ros.nodes.controller_node import ControllerNode
        from slungload_ros.nodes.executors import GraphExecutor
        from slungload_ros.nodes.qos import EVENTS, LATCHED, STREAM
        self.node = ControllerNode(context=ctx, namespace=self.ns,
                                   cli_args=params_args(*extra_args))
        self.probe = Node('probe', context=ctx, namespace=self.ns)
        self.ex = GraphExecutor(num_threads=2, context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.probe)
        pr = self.probe
        self.pub_state = pr.create_publisher(String, 'mission/state', LATCHED)
        self.pub_phase = pr.create_publisher(String, 'mission/phase', LATCHED)
        self.pub_ref = pr.create_publisher(PointStamped, 'mission/reference', LATCHED)
        self.pub_est = pr.create_publisher(JointState, 'estimator/state', STREAM)
        # The mission's heartbeat: beats while spinning unless a test silences it.
        self.pub_hb = pr.create_publisher(String, 'mission/heartbeat', STREAM)
        self.beating = True
        self.hb_state = 'Off'
        self._next_beat = 0.0
        self.cmds, self.solver, self.diag = [], [], []
        pr.create_subscription(JointState, 'control/attitude_thrust',
                               lambda m: self.cmds.append((time.monotonic(), m)), STREAM)
        pr.create_subscription(JointState, 'control/solver', self.solver.append, STREAM)
        pr.create_subscription(DiagnosticArray, '/diagnostics', self.diag.append, EVENTS)
        self.String, self.PointStamped, self.JointState = String, PointStamped, JointState
        self.vehicle = self.node.vehicle

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()

    def beat(self):
        now = time.monotonic()
        if self.beating and now >= self._next_beat:
            self.pub_hb.publish(self.String(data=self.hb_state))
            self._next_beat = now + 0.05

    def mission(self, state, phase, ref=None):
        self.hb_state = state
        self.pub_state.publish(self.String(data=state))
        self.pub_phase.publish(self.String(data=phase))
        if ref is not None:
            m = self.PointStamped()
            m.header.frame_id = 'map'
            m.point.x, m.point.y, m.point.z = (float(v) for v in ref)
            self.pub_ref.publish(m)
        node = self.node
        self.spin_until(lambda: node.mission_state == state and node.mission_phase == phase
                        and (ref is None or node.reference is not None
                             and np.allclose(node.reference, ref)), 2.0)

    def estimate(self, xi, u_hat=(math.nan,) * 3, ns=None, health=0.0, mocap_age_s=0.01):
        from builtin_interfaces.msg import Time
        from slungload_ros.nodes.estimator_node import STATE_FIELDS
        ns = self.probe.get_clock().now().nanoseconds if ns is None else ns
        m = self.JointState()
        m.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        m.header.frame_id = 'map'
        m.name = list(STATE_FIELDS)
        m.position = [float(v) for v in list(xi) + list(u_hat) + [0.0, 0.0, 0.0]
                      + [mocap_age_s, health]]
        self.pub_est.publish(m)
        return ns

    def spin_until(self, pred, timeout=3.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.beat()
            self.ex.spin_once(timeout_sec=0.01)
            if pred():
                return True
        return pred()

    def feed(self, seconds, xi, u_hat=(math.nan,) * 3, hz=100.0, **kw):
        """Publish estimates at ``hz`` for ``seconds``; returns their stamps."""
        stamps = []
        end = time.monotonic() + seconds
        nxt = time.monotonic()
        while time.monotonic() < end:
            if time.monotonic() >= nxt:
                stamps.append(self.estimate(xi, u_hat, **kw))
                nxt += 1.0 / hz
            self.beat()
            self.ex.spin_once(timeout_sec=0.002)
        return stamps

    def diag_values(self, part):
        for arr in reversed(self.diag):
            for st in arr.status:
                if st.name.startswith(self.ns + '/') and part in st.name:
                    return st, {kv.key: kv.value for kv in st.values}
        return None, {}


def stamp_of(msg):
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def hover_xi(z=1.0):
    xi = np.zeros(14)
    xi[2] = z
    return xi


def kind_file(folder, kind):
    """A parameter file that selects the formulation, for a controller in any namespace.

    A `-p controller.type:=...` can lose against the `controller:` section of a file: rcl
    merges overrides per node-name entry in the order the entries first appear, and `-p`
    goes to the `/**` entry.
    """
    path = os.path.join(str(folder), f'{kind}.yaml')
    with open(path, 'w') as fh:
        fh.write(f'/**/controller:\n  ros__parameters:\n    controller:\n      type: {kind}\n')
    return path


def ltv_mpc_file(folder):
    """kind_file for ltv_mpc, with 30 s for the planner and the worker: a busy host (the
    graph tests of another checkout) can starve the planning process, and the tests are of
    the hand-over, not of the host's speed."""
    path = kind_file(folder, 'ltv_mpc')
    with open(path, 'a') as fh:
        fh.write('      plan_worker:\n        timeout_s: 30.0\n'
                 '      planner:\n        time_limit_s: 30.0\n')
    return path


@pytest.fixture(scope='module')
def rig(ros, tmp_path_factory):
    r = Rig(ros, '--params-file', kind_file(tmp_path_factory.mktemp('lqi'), 'lqi'))
    yield r
    r.close()


def law_of(rig):
    return int(rig.solver[-1].position[4])


def test_parameters_from_yaml(rig):
    p = rig.node.params
    assert p['controller.type'] == 'lqi' and rig.node.tracker.kind == 'lqi'
    assert p['controller.horizon'] == 20 and isinstance(p['controller.horizon'], int)
    assert p['hover_law.kp_z'] == 4.0 and p['flight.landing_rate_mps'] == 0.2
    assert p['controller.slack_weight'] == 1.0e4  # '1.0e4' is a string to PyYAML, not to rcl
    assert rig.node.describe_parameter('controller.horizon').integer_range[0].to_value == 200


def test_off_publishes_nothing(rig):
    rig.mission('Off', 'off')
    rig.cmds.clear()
    rig.feed(0.4, hover_xi(0.0))
    assert rig.cmds == []


def test_idle_streams_idle_thrust_with_the_estimate_stamp(rig):
    rig.mission('Idle', 'idle')
    rig.cmds.clear()
    stamps = rig.feed(0.4, hover_xi(0.0))
    assert len(rig.cmds) >= 0.8 * len(stamps)
    for _, m in rig.cmds:
        assert list(m.name) == ['thrust_n', 'phi_ref_rad', 'theta_ref_rad', 'yaw_ref_rad']
        assert list(m.position) == [rig.vehicle.f_min, 0.0, 0.0, 0.0]
    assert {stamp_of(m) for _, m in rig.cmds} <= set(stamps)
    assert law_of(rig) == 0
    assert list(rig.solver[-1].name) == ['solve_time_ms', 'iterations', 'fallbacks_total',
                                         'fallback', 'law', 'set_point_x', 'set_point_y',
                                         'set_point_z']
    # No tracking law, no set point.
    assert all(math.isnan(v) for v in rig.solver[-1].position[5:])


def test_hover_runs_the_hover_law_toward_the_reference(rig):
    rig.mission('Hover', 'taking_off', (0.0, 0.0, 1.0))
    rig.cmds.clear()
    rig.feed(0.3, hover_xi(0.0))
    assert law_of(rig) == 1
    f = [m.position[0] for _, m in rig.cmds]
    # On the ground below the reference: above-hover thrust, rising as the set point climbs.
    assert f[-1] > rig.vehicle.f_eq and f[-1] >= f[0]
    assert all(rig.vehicle.f_min <= v <= rig.vehicle.f_max for v in f)


def test_auto_runs_the_configured_controller(rig):
    rig.mission('Auto', 'waypoint 1/3', (0.5, 0.0, 1.0))
    rig.cmds.clear()
    rig.feed(0.3, hover_xi(1.0))
    assert law_of(rig) == 3
    # 0.5 m short in x: LQI pitches forward (positive theta accelerates +x), within bounds.
    theta = [m.position[2] for _, m in rig.cmds]
    assert theta[-1] > 0 and max(abs(t) for t in theta) <= rig.vehicle.angle_max + 1e-12


def test_auto_moves_the_set_point_along_the_shaped_path(rig):
    # Hover at the origin, then a target 0.5 m away: the set point starts where the vehicle
    # is and follows the minimum-jerk path from config/controller.yaml (controller.shaping).
    rig.mission('Hover', 'hovering', (0.0, 0.0, 1.0))
    rig.feed(0.1, hover_xi(1.0))
    rig.mission('Auto', 'waypoint 1/3', (0.5, 0.0, 1.0))
    rig.solver.clear()
    stamps = rig.feed(0.6, hover_xi(1.0))
    track = [m for m in rig.solver if m.position[4] == 3]
    sp = np.array([[m.position[5], m.position[6], m.position[7]] for m in track])
    t = np.array([stamp_of(m) * 1e-9 for m in track])
    assert len(sp) >= 0.5 * len(stamps)
    shaping = rig.node.shaper.params
    T = shaping.duration(0.5)
    assert T == pytest.approx(max(15 / 8 * 0.5 / rig.node.params['controller.shaping.'
                                                                 'max_speed_mps'],
                                  math.sqrt(10 / math.sqrt(3) * 0.5 / rig.node.params[
                                      'controller.shaping.max_accel_mps2'])))
    x = sp[:, 0]
    assert x[0] < 0.01 and np.all(np.diff(x) >= -1e-12) and x[-1] < 0.5
    # Never faster than the peak speed on the estimates' clock; y and z stay on the line.
    assert np.all(np.diff(x) <= shaping.max_speed_mps * np.diff(t) + 1e-9)
    assert np.allclose(sp[:, 1], 0.0) and np.allclose(sp[:, 2], 1.0)
    # On the path 0.5 * (10 s^3 - 15 s^4 + 6 s^5), s = (t - t0) / T, from the first estimate.
    s = (t - t[0]) / T
    assert np.allclose(x, 0.5 * (10 * s**3 - 15 * s**4 + 6 * s**5), atol=1e-6)


def test_lqi_holds_the_integral_of_the_moving_axis_only(rig):
    # config/controller.yaml holds the integral of an axis whose set point moves
    # (controller.integral_hold): over a 0.5 m move in x, v_x stays where the bumpless start
    # put it, while v_z keeps integrating a 2 cm altitude error. (The set point starts where
    # the vehicle is, so the vehicle is at z 1.0 when the move begins.)
    assert rig.node.integral_hold.params.enabled
    rig.mission('Hover', 'hovering', (0.0, 0.0, 1.0))
    rig.feed(0.1, hover_xi(1.0))
    rig.mission('Auto', 'waypoint 1/3', (0.5, 0.0, 1.0))
    rig.feed(0.15, hover_xi(1.0))
    v0 = rig.node.tracker.integral.v.copy()
    rig.feed(0.5, hover_xi(0.98))
    v1 = rig.node.tracker.integral.v.copy()
    assert rig.node.shaper.moving
    assert v1[0] == v0[0] and v1[1] == v0[1]
    assert v1[2] < v0[2] - 0.02 * 20  # at least 20 steps of -2 cm
    # The set point comes to rest 1.55 s after the start, the vehicle is still 0.5 m short:
    # x holds on (until controller.integral_hold.max_hold_s), as /diagnostics says.
    rig.diag.clear()
    rig.feed(1.2, hover_xi(0.98))
    _, svals = rig.diag_values('solver')
    assert svals['integral_held'] == 'x' and svals['integral_hold_timeouts'] == '0'


def test_landing_then_landed(rig):
    rig.mission('Idle', 'landing')
    rig.cmds.clear()
    rig.feed(0.3, hover_xi(1.0))
    assert law_of(rig) == 2
    assert abs(rig.cmds[-1][1].position[0] - rig.vehicle.f_eq) < 1.5
    ground = rig.node.landing_params.ground_z_m
    n = len(rig.cmds)
    rig.feed(0.2, hover_xi(ground))  # at ground height: touchdown, the spool-down begins
    f_land = [m.position[0] for _, m in rig.cmds[n:]]
    assert f_land[-1] < f_land[0] and np.all(np.diff(f_land) <= 1e-9)
    assert f_land[-1] > rig.vehicle.f_min
    rig.mission('Idle', 'landed')
    n = len(rig.cmds)
    rig.feed(0.6, hover_xi(ground))
    assert law_of(rig) == 0
    # The idle law takes the ramp over where the landing law left it, and ends at idle thrust.
    f_idle = [m.position[0] for _, m in rig.cmds[n:]]
    assert f_idle[0] <= f_land[-1] + 1e-9 and np.all(np.diff(f_idle) <= 1e-9)
    assert f_idle[-1] == rig.vehicle.f_min


def test_stale_estimate_in_flight_stops_commanding(rig):
    rig.mission('Hover', 'hovering', (0.0, 0.0, 1.0))
    rig.feed(0.3, hover_xi(1.0))
    # Let the command of the last estimate arrive, so that what follows is the watchdog's.
    rig.spin_until(lambda: False, 0.05)
    last_rx_ns = rig.node._last_rx_ns
    timeout = rig.node.params['freshness.estimate_timeout_s']
    assert rig.spin_until(lambda: rig.node.mode == 'stopped', timeout + 1.0)
    # On the controller's clock: not before the timeout since the last estimate it received.
    assert rig.node.get_clock().now().nanoseconds - last_rx_ns >= timeout * 1e9
    rig.cmds.clear()
    # Stopped means silent, so that the drone bridge hands over to the autopilot's landing.
    assert not rig.spin_until(lambda: rig.cmds, 0.3)
    assert rig.spin_until(lambda: rig.diag_values('loop')[0] is not None
                          and 'stopped commanding' in rig.diag_values('loop')[0].message, 2.5)
    assert rig.diag_values('loop')[0].level == b'\x02'
    # Estimates back before the bridge's command-loss time: closed loop again.
    rig.feed(0.2, hover_xi(1.0))
    assert law_of(rig) == 1 and rig.node.mode == 'hover' and rig.node.stop_reason == ''


def test_a_lost_estimate_stops_commanding_at_once(rig):
    rig.mission('Auto', 'holding', (0.0, 0.0, 1.0))
    rig.feed(0.3, hover_xi(1.0))
    rig.spin_until(lambda: False, 0.05)
    n = len(rig.cmds)
    # Fresh messages, but the estimator says they are predictions past max_prediction_s.
    t0 = time.monotonic()
    rig.feed(0.2, hover_xi(1.0), health=2.0, mocap_age_s=0.6)
    assert rig.node.mode == 'stopped' and 'estimate lost' in rig.node.stop_reason
    # Not a single command was computed from a lost estimate.
    late = [m for t, m in rig.cmds[n:] if t > t0 + 0.02]
    assert late == []
    rig.feed(0.1, hover_xi(1.0))
    assert rig.node.mode == 'track'


def test_open_loop_loss_action_descends_and_never_cuts(ros, tmp_path):
    path = tmp_path / 'open_loop.yaml'
    path.write_text('/**:\n  ros__parameters:\n    landing:\n      on_estimate_loss: open_loop\n'
                    '      open_loop_max_s: 0.5\n')
    r = Rig(ros, '--params-file', kind_file(tmp_path, 'lqi'), '--params-file', str(path))
    try:
        r.mission('Hover', 'hovering', (0.0, 0.0, 1.0))
        r.feed(0.3, hover_xi(1.0))
        r.spin_until(lambda: False, 0.05)
        r.cmds.clear()
        timeout = r.node.params['freshness.estimate_timeout_s']
        # Past the open-loop time (0.5 s) the thrust stays: no estimate proves a touchdown.
        assert r.spin_until(lambda: len(r.cmds) > 100, timeout + 3.0)
        ratio = r.node.params['landing.open_loop_thrust_ratio']
        for _, m in r.cmds:
            assert m.position[0] == pytest.approx(ratio * r.vehicle.f_eq)
            assert m.position[1] == 0.0 and m.position[2] == 0.0
        assert law_of(r) == 2 and r.node.mode == 'open_loop'
        # Estimates back: closed loop again.
        r.feed(0.2, hover_xi(1.0))
        assert law_of(r) == 1 and r.node.mode == 'hover'
    finally:
        r.close()


def test_a_silent_mission_stops_the_controller(rig):
    rig.mission('Auto', 'holding', (0.0, 0.0, 1.0))
    rig.feed(0.3, hover_xi(1.0))
    assert rig.node.mode == 'track'
    rig.beating = False
    timeout = rig.node.params['freshness.mission_timeout_s']
    t0 = time.monotonic()
    rig.feed(timeout + 0.3, hover_xi(1.0))
    assert rig.node.mode == 'stopped' and 'mission silent' in rig.node.stop_reason
    stop_at = max(t for t, _ in rig.cmds)
    assert timeout - 0.05 <= stop_at - t0 <= timeout + 0.2
    # A mission that was stalled, not dead, takes the controller back.
    rig.beating = True
    rig.cmds.clear()
    rig.feed(0.2, hover_xi(1.0))
    assert rig.cmds and rig.node.mode == 'track'


def test_a_station_stall_is_not_taken_for_a_stale_estimate(rig):
    # The whole station pauses 0.35 s (longer than the 0.3 s estimate timeout): on resume
    # the watchdog must not start the open-loop descent before the estimator had a chance.
    rig.mission('Hover', 'hovering', (0.0, 0.0, 1.0))
    rig.feed(0.3, hover_xi(1.0))
    real = rig.node._now_ns
    jump = [0]
    rig.node._now_ns = lambda: real() + jump[0]
    try:
        jump[0] = int(0.35e9)
        # The watchdog is the first to run after the resume, before any estimate arrives.
        rig.node._on_watchdog()
        assert rig.node.mode == 'hover'
        n = len(rig.solver)
        rig.feed(0.2, hover_xi(1.0))
        laws = [int(m.position[4]) for m in rig.solver[n:]]
        assert laws and 2 not in laws, laws
        assert rig.node.mode == 'hover'
        # Without estimates after the stall, the controller stops one timeout after it.
        timeout = rig.node.params['freshness.estimate_timeout_s']
        assert rig.spin_until(lambda: rig.node.mode == 'stopped', timeout + 1.0)
    finally:
        rig.node._now_ns = real


def test_idle_without_estimates_keeps_idle_thrust_streaming(rig):
    rig.mission('Idle', 'idle')
    rig.feed(0.1, hover_xi(0.0))
    # The test before left the law descending open loop: its spool-down ends first.
    rig.spin_until(lambda: False, rig.node.landing_params.spool_down_s)
    rig.cmds.clear()
    assert rig.spin_until(lambda: len(rig.cmds) > 10, 2.0)
    assert all(m.position[0] == rig.vehicle.f_min for _, m in rig.cmds)


def test_bad_estimates_are_rejected_and_counted(rig):
    rig.mission('Idle', 'idle')
    rig.feed(0.1, hover_xi(0.0))
    n0 = len(rig.cmds)
    bad = hover_xi(0.0)
    bad[4] = math.nan
    rig.estimate(bad)
    short = rig.JointState()
    short.name = ['x_q']
    short.position = [0.0]
    rig.pub_est.publish(short)
    ns = rig.estimate(hover_xi(0.0))
    rig.estimate(hover_xi(0.0), ns=ns)  # the same estimate again
    rig.spin_until(lambda: len(rig.cmds) >= n0 + 1, 1.0)
    rig.feed(1.2, hover_xi(0.0), hz=50.0)
    _, vals = rig.diag_values('loop')
    assert int(vals['rejected_not_finite']) >= 1 and int(vals['rejected_names']) >= 1
    assert int(vals['rejected_out_of_order']) >= 1
    st, svals = rig.diag_values('solver')
    assert svals['type'] == 'lqi'


def test_mpc_du_without_u_hat_holds_on_the_hover_law(ros, tmp_path):
    r = Rig(ros, '--params-file', kind_file(tmp_path, 'mpc_du'))
    try:
        r.mission('Auto', 'waypoint 1/3', (0.0, 0.0, 1.0))
        r.feed(0.3, hover_xi(1.0))  # u_hat NaN: an estimator without disturbance states
        assert law_of(r) == 1 and r.solver[-1].position[3] == 1.0
        assert r.solver[-1].position[2] >= 10  # fallbacks_total
        r.mission('Manual', 'manual', (0.0, 0.0, 1.0))
        r.mission('Auto', 'waypoint 1/3', (0.0, 0.0, 1.0))
        r.mission('Hover', 'hovering', (0.0, 0.0, 1.0))
        r.feed(0.1, hover_xi(1.0))
        r.mission('Auto', 'waypoint 1/3', (0.0, 0.0, 1.0))
        u_hat = tuple(r.vehicle.u_eq)
        r.solver.clear()
        r.feed(0.3, hover_xi(1.0), u_hat)
        assert law_of(r) == 3 and r.solver[-1].position[3] == 0.0
        assert r.solver[-1].position[0] > 0.0  # a real QP solve time
    finally:
        r.close()


def test_mode_table_and_lagging_phase():
    from slungload_ros.nodes.controller_node import PENDING, mode_for
    assert mode_for(None, None) is None and mode_for('Off', 'waypoint 2/3') is None
    assert mode_for('Idle', 'idle') == 'idle' and mode_for('Idle', 'landed') == 'idle'
    assert mode_for('Idle', 'landing') == 'land'
    assert mode_for('Hover', 'taking_off') == 'hover' == mode_for('Hover', 'hovering')
    assert mode_for('Auto', 'waypoint 2/3') == 'track' == mode_for('Manual', 'manual')
    assert mode_for('Auto', 'holding') == 'track'
    # The state topic ahead of the phase topic (or the other way round).
    assert mode_for('Idle', 'waypoint 3/3') == PENDING
    assert mode_for('Auto', 'landing') == PENDING
    assert mode_for('Hover', 'idle') == PENDING


def test_land_from_auto_never_commands_idle_thrust_in_the_air(rig):
    """mission/state 'Idle' can arrive before mission/phase 'landing': the controller keeps
    the tracking law until the pair is consistent, and never sends idle thrust meanwhile."""
    rig.mission('Auto', 'waypoint 3/3', (0.0, 0.0, 1.0))
    rig.feed(0.2, hover_xi(1.0))
    rig.solver.clear()
    rig.pub_state.publish(rig.String(data='Idle'))
    assert rig.spin_until(lambda: rig.node.mission_state == 'Idle', 1.0)
    rig.feed(0.2, hover_xi(1.0))
    assert rig.solver and all(int(m.position[4]) == 3 for m in rig.solver)
    rig.pub_phase.publish(rig.String(data='landing'))
    rig.feed(0.2, hover_xi(1.0))
    assert law_of(rig) == 2
    assert all(int(m.position[4]) != 0 for m in rig.solver)


def test_ltv_mpc_flies_a_plan_from_its_planning_process(ros, tmp_path):
    # A target in Auto: the set point holds while the planning process plans, the plan comes
    # as a nav_msgs/Path on control/plan, and the commands are the plan's inputs while the
    # estimates follow it.
    from nav_msgs.msg import Path
    from slungload_ros.nodes.qos import LATCHED
    r = Rig(ros, '--params-file', ltv_mpc_file(tmp_path))
    try:
        assert r.node.sup.leg_params.timeout_s == 30.0
        assert r.node.tracker.params.planner.time_limit_s == 30.0
        paths = []
        r.probe.create_subscription(Path, 'control/plan', paths.append, LATCHED)
        worker = r.node.plan_worker
        assert worker is not None and worker.wait_ready(60.0), worker.death_reason
        u_eq = tuple(r.vehicle.u_eq)
        start, goal = (0.0, 0.0, 1.0), (0.8, 0.0, 1.0)
        r.mission('Hover', 'hovering', start)
        r.feed(0.1, hover_xi(1.0), u_eq)
        r.mission('Auto', 'waypoint 1/1', goal)
        r.solver.clear()
        r.cmds.clear()
        legs = r.node.sup.legs
        # One 100 Hz stream: at rest at the start until the plan is taken, then on the plan
        # (the estimates' clock is the probe's, as the node's t_start is).
        flown = None
        end = time.monotonic() + 20.0
        nxt = time.monotonic()
        while time.monotonic() < end and (flown is None or time.monotonic() < flown):
            if time.monotonic() >= nxt:
                nxt += 0.01
                ns = r.probe.get_clock().now().nanoseconds
                if legs.tables is None:
                    r.estimate(hover_xi(1.0), u_eq, ns=ns)
                else:
                    if flown is None:
                        flown = time.monotonic() + 0.8
                    plan, t0 = legs.tables.plan, legs.t_start
                    k = plan.index(ns * 1e-9 - t0)
                    r.estimate(plan.x[k], tuple(plan.u[k - 1] if k else u_eq), ns=ns)
            r.beat()
            r.ex.spin_once(timeout_sec=0.002)
        assert legs.tables is not None, legs.last_failure
        plan, t0 = legs.tables.plan, legs.t_start
        r.spin_until(lambda: False, 0.05)
        held = [m for m in r.solver if m.position[4] == 3 and stamp_of(m) * 1e-9 < t0]
        assert len(held) > 20 and all(np.allclose(m.position[5:8], start) for m in held)
        cmds = [m for _, m in r.cmds]
        assert all(abs(m.position[2]) < 1e-3 for m in cmds if stamp_of(m) * 1e-9 < t0)
        on = [m for m in cmds if stamp_of(m) * 1e-9 >= t0 + 0.02]
        assert len(on) > 40
        err = [np.abs(np.array(m.position[0:3])
                      - plan.u[plan.index(stamp_of(m) * 1e-9 - t0)]).max() for m in on]
        assert max(err) < 0.02, max(err)
        assert max(m.position[2] for m in on) > 0.05  # pitched as the plan is
        sp = np.array([m.position[5:8] for m in r.solver if stamp_of(m) * 1e-9 >= t0])
        assert sp[-1, 0] > sp[0, 0] + 0.1  # the reported set point moves along the plan
        assert r.spin_until(lambda: paths, 2.0)
        path = paths[-1]
        assert path.header.frame_id == 'map' and len(path.poses) >= 10
        xyz = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                        for p in path.poses])
        np.testing.assert_allclose(xyz[0], start, atol=1e-3)
        np.testing.assert_allclose(xyz[-1], goal, atol=1e-9)
        # The plan's own positions (the quadrotor overshoots to bring the load to rest).
        idx = [plan.index(round((i * 0.05) / plan.ts) * plan.ts) for i in range(len(xyz) - 1)]
        np.testing.assert_allclose(xyz[:-1], plan.x[idx, 0:3], atol=1e-9)
        r.spin_until(lambda: r.diag_values('solver')[1].get('plans_flown') == '1', 3.0)
        vals = r.diag_values('solver')[1]
        assert vals['plan_worker'] == 'ready' and vals['plans_flown'] == '1'
        assert float(vals['plan_take_ms_max']) < 20.0
    finally:
        r.close()
    assert worker.state == 'stopped'


def test_ltv_mpc_plans_the_next_leg_of_mission_plan_during_the_hover(ros, tmp_path):
    """mission/plan gives the route: the leg after the hover point is planned while the
    vehicle hovers, and its target is flown on that plan at once. A plan in another frame is
    refused with the reason."""
    from nav_msgs.msg import Path
    from geometry_msgs.msg import PoseStamped
    from slungload_ros.nodes.qos import LATCHED
    r = Rig(ros, '--params-file', ltv_mpc_file(tmp_path))
    try:
        worker = r.node.plan_worker
        assert worker is not None and worker.wait_ready(60.0), worker.death_reason
        pub = r.probe.create_publisher(Path, 'mission/plan', LATCHED)
        start, goal = (0.0, 0.0, 1.0), (0.8, 0.0, 1.0)

        def route(frame):
            m = Path()
            m.header.frame_id = frame
            for p in (start, goal):
                ps = PoseStamped()
                ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = p
                m.poses.append(ps)
            return m
        pub.publish(route('odom'))
        assert r.spin_until(lambda: r.node.rejected.get('plan'), 3.0)
        assert r.node.sup.route == []
        pub.publish(route('map'))
        assert r.spin_until(lambda: len(r.node.sup.route) == 2, 3.0)
        u_eq = tuple(r.vehicle.u_eq)
        r.mission('Hover', 'hovering', start)
        legs = r.node.sup.legs
        end = time.monotonic() + 40.0
        while time.monotonic() < end and not legs._ready:
            r.feed(0.1, hover_xi(1.0), u_eq)
        assert legs._ready, legs.ahead_failed
        r.mission('Auto', 'waypoint 1/2', start)
        r.feed(0.1, hover_xi(1.0), u_eq)
        r.mission('Auto', 'waypoint 2/2', goal)
        r.feed(0.05, hover_xi(1.0), u_eq)
        assert legs.mode == 'planned' and legs.ahead_flown == 1
        np.testing.assert_allclose(legs.tables.plan.x[-1, 0:3], goal, atol=1e-9)
        r.spin_until(lambda: r.diag_values('solver')[1].get('plans_ahead_flown') == '1', 3.0)
        assert r.diag_values('solver')[1]['plans_ahead_flown'] == '1'
    finally:
        r.close()
