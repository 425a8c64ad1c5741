"""`slungload plot` on a synthetic bag of a short simulated flight (no ROS needed).

The flight is an offline closed loop (sim/offline.py, MPC-du: a step of 1.1 m that overshoots
a little and settles in about 6 s, as in Table 3-1) embedded in a mission
Off -> Idle -> Hover -> Auto -> Idle -> Off.
Every contract topic is written with known receive times and stamps, so the expected metrics
are computed here straight from the arrays that went into the bag, with formulas of their own
(projection on the leg, the cable angle from the vector between the bodies, numpy
percentiles), and compared with the numbers in report.md.
"""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from slungload_ros.core.params import VehicleParams, default_config_files, load_param_files
from slungload_ros.sim.offline import run_closed_loop, step_scenario
from slungload_ros.io.bag import BagWriter, QosSpec, jazzy_typestore, read_bag
from slungload_ros.tools.flight_report import flight_from_messages, flight_metrics

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T0 = 1_800_000_000_000_000_000          # epoch ns of the first message
START = np.array([0.0, 0.0, 1.0])
TARGET = np.array([1.0, 0.5, 1.0])
T_LEG = 2.01                             # reference step, relative to T0 [s]
T_AUTO, T_LAND, T_OFF, T_BAG_END = 2.0, 12.013, 13.0, 13.5
MOCAP_BIAS_X = 0.005                     # mocap vs ground truth, to tell the sources apart
FALLBACK_AT = (300, 301, 700)


def _ns(t):
    return T0 + int(round(t * 1e9))


@pytest.fixture(scope='module')
def flight():
    p = load_param_files(default_config_files())
    p.update({'evaluate.step.duration_s': 10.0, 'evaluate.step.step_m': list(TARGET - START),
              'evaluate.step.start_m': list(START), 'evaluate.step.theta_l0_rad': 0.0,
              'evaluate.step.phi_l0_rad': 0.0})
    v = VehicleParams.from_params(p)
    return run_closed_loop(p, step_scenario(p, v), kind='mpc_du', feedback='error')


def _trace_index(trace, t):
    """Row of the trace at bag time t (hover before the leg, last row after it)."""
    k = int(math.floor((t - T_LEG) / 0.01 + 1e-9))
    return min(max(k, 0), trace.t.size - 1)


class Synth:
    """The arrays written into the bag, by topic."""

    def __init__(self, trace):
        self.trace = trace
        self.mocap_t = np.round(np.arange(0.0, T_BAG_END, 0.02), 6)
        rows = [_trace_index(trace, t) for t in self.mocap_t]
        self.quad = trace.x[rows, :3]
        self.load = trace.load[rows]
        self.swing = trace.x[rows, 3:5]
        self.mocap_lat_ms = 3.0 + 0.2 * (np.arange(self.mocap_t.size) % 5)
        self.mocap_stamp = np.array([_ns(t) - int(round(d * 1e6))
                                     for t, d in zip(self.mocap_t, self.mocap_lat_ms)])
        self.cmd_t = np.round(0.005 + 0.01 * np.arange(int((T_BAG_END - 0.01) / 0.01)), 6)
        self.cmd_u = trace.u[[_trace_index(trace, t) for t in self.cmd_t]]
        stamps, traced = [], []
        for k, t in enumerate(self.cmd_t):
            i = int(np.searchsorted(self.mocap_t, t, side='right')) - 1
            if k % 2 == 0:
                stamps.append(int(self.mocap_stamp[i]))
                traced.append(True)
            else:
                stamps.append(_ns(t) - 1_000_000)
                traced.append(False)
        self.cmd_stamp = np.array(stamps)
        self.cmd_traced = np.array(traced)
        self.law = np.array([3 if T_AUTO <= t < T_LAND else (1 if 1.0 <= t < T_AUTO else 0)
                             for t in self.cmd_t])
        self.solve_ms = 0.1 + 0.01 * (np.arange(self.cmd_t.size) % 7)
        self.fallback = np.zeros(self.cmd_t.size)
        self.fallback[list(FALLBACK_AT)] = 1.0
        self.states = [(0.0, 'Off'), (0.5, 'Idle'), (1.0, 'Hover'), (T_AUTO, 'Auto'),
                       (T_LAND, 'Idle'), (T_OFF, 'Off')]
        self.refs = [(1.0, START), (T_LEG, TARGET)]


def _msgs(store):
    T = store.types

    def header(ns, frame='map'):
        return T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id=frame)

    def point(p):
        return T['geometry_msgs/msg/Point'](x=float(p[0]), y=float(p[1]), z=float(p[2]))

    def quat(roll, pitch):
        cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), \
            math.sin(pitch / 2)
        return T['geometry_msgs/msg/Quaternion'](x=sr * cp, y=cr * sp, z=-sr * sp, w=cr * cp)

    def pose(ns, p):
        return T['geometry_msgs/msg/PoseStamped'](header=header(ns), pose=T[
            'geometry_msgs/msg/Pose'](position=point(p), orientation=quat(0.0, 0.0)))

    def odom(ns, p, child):
        cov = np.zeros(36)
        v3 = T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
        return T['nav_msgs/msg/Odometry'](
            header=header(ns), child_frame_id=child,
            pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=T['geometry_msgs/msg/Pose'](
                position=point(p), orientation=quat(0.0, 0.0)), covariance=cov),
            twist=T['geometry_msgs/msg/TwistWithCovariance'](
                twist=T['geometry_msgs/msg/Twist'](linear=v3, angular=v3), covariance=cov))

    def joint(ns, names, values, velocity=()):
        return T['sensor_msgs/msg/JointState'](
            header=header(ns, ''), name=list(names),
            position=np.asarray(values, dtype=float),
            velocity=np.asarray(velocity, dtype=float), effort=np.zeros(0))

    def imu(ns, roll, pitch):
        v3 = T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
        cov = np.zeros(9)
        return T['sensor_msgs/msg/Imu'](
            header=header(ns, 'base_link'), orientation=quat(roll, pitch),
            orientation_covariance=cov, angular_velocity=v3, angular_velocity_covariance=cov,
            linear_acceleration=v3, linear_acceleration_covariance=np.full(9, -1.0))
    return header, point, pose, odom, joint, imu


def write_bag(path, synth, ground_truth=True, prefix=''):
    """Write the synthetic flight; returns {topic: count}."""
    store = jazzy_typestore()
    T = store.types
    header, point, pose, odom, joint, imu = _msgs(store)
    out = []   # (t_ns, topic, type, msg)

    def add(t_ns, topic, msgtype, msg):
        out.append((int(t_ns), prefix + topic, msgtype, msg))
    s = synth
    for i, t in enumerate(s.mocap_t):
        bias = np.array([MOCAP_BIAS_X, 0.0, 0.0])
        add(_ns(t), '/mocap/quad/pose', 'geometry_msgs/msg/PoseStamped',
            pose(int(s.mocap_stamp[i]), s.quad[i] + bias))
        add(_ns(t), '/mocap/load/pose', 'geometry_msgs/msg/PoseStamped',
            pose(int(s.mocap_stamp[i]), s.load[i] + bias))
        if ground_truth:
            add(_ns(t), '/sim/ground_truth', 'nav_msgs/msg/Odometry',
                odom(_ns(t), s.quad[i], 'quad'))
            add(_ns(t), '/sim/ground_truth/load', 'nav_msgs/msg/Odometry',
                odom(_ns(t), s.load[i], 'load'))
            add(_ns(t), '/sim/ground_truth/swing', 'sensor_msgs/msg/JointState',
                joint(_ns(t), ('theta_l', 'phi_l'), s.swing[i]))
    for k, t in enumerate(s.cmd_t):
        u = s.cmd_u[k]
        add(_ns(t), '/control/attitude_thrust', 'sensor_msgs/msg/JointState',
            joint(int(s.cmd_stamp[k]), ('thrust_n', 'phi_ref_rad', 'theta_ref_rad',
                                        'yaw_ref_rad'), [u[0], u[1], u[2], 0.0]))
        total = float(np.sum(s.fallback[:k + 1]))
        add(_ns(t), '/control/solver', 'sensor_msgs/msg/JointState',
            joint(int(s.cmd_stamp[k]), ('solve_time_ms', 'iterations', 'fallbacks_total',
                                        'fallback', 'law'),
                  [s.solve_ms[k], 5.0, total, s.fallback[k], float(s.law[k])]))
        row = _trace_index(s.trace, t)
        add(_ns(t) - 500_000, '/drone/attitude', 'sensor_msgs/msg/Imu',
            imu(_ns(t) - 500_000, *s.trace.attitude[row]))
        add(_ns(t), '/estimator/state', 'sensor_msgs/msg/JointState',
            joint(int(s.cmd_stamp[k]), ('x_q', 'y_q', 'z_q'), s.trace.xi_hat[row, :3]))
        add(_ns(t), '/estimator/swing', 'sensor_msgs/msg/JointState',
            joint(int(s.cmd_stamp[k]), ('theta_l', 'phi_l'), s.trace.xi_hat[row, 3:5]))
    for t, state in s.states:
        add(_ns(t), '/mission/state', 'std_msgs/msg/String', T['std_msgs/msg/String'](data=state))
        add(_ns(t), '/mission/phase', 'std_msgs/msg/String',
            T['std_msgs/msg/String'](data=state.lower()))
    for t, p in s.refs:
        add(_ns(t), '/mission/reference', 'geometry_msgs/msg/PointStamped',
            T['geometry_msgs/msg/PointStamped'](header=header(_ns(t)), point=point(p)))
    status = T['diagnostic_msgs/msg/DiagnosticStatus'](
        level=0, name='drone', message='ok', hardware_id='', values=[])
    add(_ns(1.0), '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray',
        T['diagnostic_msgs/msg/DiagnosticArray'](header=header(_ns(1.0)), status=[status]))
    out.sort(key=lambda item: item[0])
    counts = {}
    with BagWriter(path, 'mcap') as w:
        for t_ns, topic, msgtype, msg in out:
            if not w.has_topic(topic):
                latched = topic.endswith(('state', 'reference', 'phase')) and \
                    'mission' in topic
                w.add_topic(topic, msgtype, [QosSpec.named('latched' if latched else 'stream')])
            w.write(topic, t_ns, bytes(store.serialize_cdr(msg, msgtype)))
            counts[topic] = counts.get(topic, 0) + 1
    return counts


def expected(synth, truth: bool, tail_s=1.0, residual_s=2.0, band=0.02):
    """The report's numbers, from the arrays that went into the bag."""
    s = synth
    bias = np.zeros(3) if truth else np.array([MOCAP_BIAS_X, 0.0, 0.0])
    quad = s.quad + bias
    load = s.load + bias
    t = s.mocap_t
    leg = (t >= T_LEG - 1e-9) & (t <= T_LAND + 1e-9)
    d = TARGET - START
    length = np.linalg.norm(d)
    proj = (quad[leg] - START) @ d / length
    overshoot = max(0.0, proj.max() / length - 1.0) * 100.0
    outside = np.nonzero(np.abs(proj - length) > band * length)[0]
    settling = t[leg][outside[-1] + 1] - T_LEG
    tail = (t >= T_LAND - tail_s - 1e-9) & (t < T_LAND)
    load_err = np.linalg.norm(load[tail, :2].mean(axis=0) - TARGET[:2])
    quad_err = np.linalg.norm(quad[tail].mean(axis=0) - TARGET)
    if truth:
        cable = np.degrees(np.arccos(np.cos(s.swing[:, 0]) * np.cos(s.swing[:, 1])))
    else:
        rel = load - quad
        cable = np.degrees(np.arccos(-rel[:, 2] / np.linalg.norm(rel, axis=1)))
    # Arrival: within 5 cm and below 1 deg, then within 5 cm to the end of the leg.
    in_leg = np.nonzero(leg)[0]
    away = [i for i in in_leg if np.linalg.norm(quad[i] - TARGET) > 0.05]
    arrived = next(i for i in range(away[-1] + 1, in_leg[-1] + 1) if cable[i] < 1.0)
    # The transport's maximum: from the first rise of the swing to arrival.
    rise = next(i for i in in_leg if cable[i + 1] > cable[i])
    res = (t >= t[arrived] - 1e-9) & (t <= t[arrived] + residual_s + 1e-9)
    lat = (_ns(0) + np.round(s.cmd_t * 1e9).astype(np.int64) - s.cmd_stamp)[s.cmd_traced] / 1e6
    auto = s.law == 3
    return {
        'delivery error': quad_err, 'load delivery error (horizontal)': load_err,
        'initial swing': cable[in_leg[0]], 'arrival after leg start': t[arrived] - T_LEG,
        'max swing during transport': cable[rise:arrived + 1].max(),
        'residual swing': cable[res].max(),
        'max overshoot': overshoot, 'max settling time': settling,
        'command latency p50': np.percentile(lat, 50),
        'command latency p99': np.percentile(lat, 99), 'command latency max': lat.max(),
        'mocap latency p50': np.percentile(s.mocap_lat_ms, 50),
        'solve time p50': np.percentile(s.solve_ms[auto], 50),
        'solve time p99': np.percentile(s.solve_ms[auto], 99),
        'solve time max': s.solve_ms[auto].max(),
        'fallback samples': len(FALLBACK_AT), 'fallbacks total (controller)': len(FALLBACK_AT),
        'transport legs': 1,
    }


def parse_report(path):
    values = {}
    for line in open(path).read().splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if len(cells) == 3 and cells[0] not in ('metric', '---'):
            values[cells[0]] = cells[1]
    return values


def _check(report, want):
    for name, value in want.items():
        text = report[name]
        digits = len(text.split('.')[1]) if '.' in text else 0
        assert abs(float(text) - value) <= 0.5 * 10 ** -digits + 1e-9, (name, text, value)


@pytest.fixture(scope='module')
def synth(flight):
    return Synth(flight)


def test_plot_cli_writes_figures_and_report_with_ground_truth(synth, tmp_path):
    bag = str(tmp_path / 'flight')
    counts = write_bag(bag, synth, ground_truth=True)
    out = tmp_path / 'plots'
    env = dict(os.environ, PYTHONPATH=ROOT)
    res = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'plot', bag,
                          '-o', str(out)], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    for name in ('position', 'swing', 'attitude', 'thrust', 'solver', 'xy', 'latency'):
        png = out / f'{name}.png'
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
        assert png.stat().st_size > 10_000
    report = parse_report(out / 'report.md')
    _check(report, expected(synth, truth=True))
    text = (out / 'report.md').read_text()
    assert 'Mission states: Off -> Idle -> Hover -> Auto -> Idle -> Off' in text
    assert 'quad `/sim/ground_truth`' in text
    assert f'| /drone/attitude | {counts["/drone/attitude"]} |' in text
    traced = int(synth.cmd_traced.sum())
    assert report['commands traced to a mocap frame'] == f'{traced} / {synth.cmd_t.size}'
    assert (out / 'metrics.json').exists()


def test_report_uses_mocap_when_the_bag_has_no_ground_truth(synth, tmp_path):
    bag = str(tmp_path / 'flight')
    write_bag(bag, synth, ground_truth=False)
    out = tmp_path / 'plots'
    env = dict(os.environ, PYTHONPATH=ROOT)
    res = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'plot', bag,
                          '-o', str(out)], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    report = parse_report(out / 'report.md')
    want = expected(synth, truth=False)
    _check(report, want)
    # The mocap bias shows: the load's error differs from the ground-truth one.
    assert abs(want['load delivery error (horizontal)']
               - expected(synth, truth=True)['load delivery error (horizontal)']) > 1e-3
    assert 'quad `/mocap/quad/pose`' in (out / 'report.md').read_text()


def test_namespaced_bag_gives_the_same_metrics(synth, tmp_path):
    plain = str(tmp_path / 'plain')
    spaced = str(tmp_path / 'spaced')
    write_bag(plain, synth, ground_truth=False)
    write_bag(spaced, synth, ground_truth=False, prefix='/uav1')
    a = flight_metrics(flight_from_messages(read_bag(plain)))
    b = flight_metrics(flight_from_messages(read_bag(spaced), ns='uav1'))
    c = flight_metrics(flight_from_messages(read_bag(spaced)))
    for m in (b, c):
        assert m.delivery_error_m == a.delivery_error_m
        assert m.max_overshoot_pct == a.max_overshoot_pct
        assert m.command_latency_ms == a.command_latency_ms
    assert a.states_visited == ['Off', 'Idle', 'Hover', 'Auto', 'Idle', 'Off']


def test_plot_of_a_folder_without_positions_fails_with_a_message(tmp_path):
    bag = str(tmp_path / 'empty')
    store = jazzy_typestore()
    with BagWriter(bag) as w:
        w.add_topic('/mission/state', 'std_msgs/msg/String', [QosSpec.named('latched')])
        w.write('/mission/state', T0, bytes(store.serialize_cdr(
            store.types['std_msgs/msg/String'](data='Off'), 'std_msgs/msg/String')))
    env = dict(os.environ, PYTHONPATH=ROOT)
    res = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'plot', bag,
                          '-o', str(tmp_path / 'p')], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2
    assert 'no sim/ground_truth and no mocap/quad/pose' in res.stderr


def test_plotting_modules_do_not_import_rclpy():
    code = ('import sys\n'
            'import slungload_ros.io.bag, slungload_ros.tools.flight_report\n'
            'import slungload_ros.tools.plot_cmd\n'
            'print(sorted(m for m in sys.modules if m.split(".")[0] == "rclpy"))\n')
    res = subprocess.run([sys.executable, '-c', code], cwd=ROOT,
                         env=dict(os.environ, PYTHONPATH=ROOT), capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == '[]'


def _two_leg_flight():
    """Out to a far set point, then part of the way back: the first leg delivers."""
    from slungload_ros.tools.flight_report import FlightData, Series
    t = np.round(np.arange(0.0, 20.0, 0.02), 6)
    refs = [(0.0, np.array([0.0, 0.0, 1.0])), (2.0, np.array([2.0, 0.0, 1.0])),
            (10.0, np.array([0.5, 0.0, 1.0]))]
    quad = np.zeros((t.size, 3))
    quad[:, 2] = 1.0
    for t0, (t1, p) in zip((2.0, 10.0), refs[1:]):
        prev = refs[1][1] if t1 == 10.0 else refs[0][1]
        m = t >= t0
        quad[m] = p + (prev - p) * np.exp(-(t[m] - t0) / 0.8)[:, None]
    swing_x = 0.08 * np.exp(-np.abs(t - 2.0) / 3.0) * np.sin(3.1 * t)
    load = quad + np.column_stack([swing_x + 0.004, np.zeros(t.size),
                                   -np.sqrt(1.12 ** 2 - swing_x ** 2)])
    rel = load - quad
    swing = np.column_stack([np.arctan2(rel[:, 1], np.hypot(rel[:, 0], rel[:, 2])),
                             np.arctan2(rel[:, 0], -rel[:, 2])])
    empty2, empty4 = Series.empty(2), Series.empty(4)
    data = FlightData(
        t0_ns=T0, t_end=float(t[-1]), quad=Series(t, quad), load=Series(t, load),
        swing=Series(t, swing), swing_est=empty2,
        reference=Series(np.array([r[0] for r in refs]), np.array([r[1] for r in refs])),
        states=[('Hover', 0.0, 1.0), ('Auto', 1.0, 19.0), ('Idle', 19.0, float(t[-1]))],
        phases=[], attitude=empty2, command=empty4, command_stamp_ns=np.zeros(0, np.int64),
        solver=Series.empty(5), thrust_true=Series.empty(1), mocap_lat_ms=np.zeros(0),
        est_lat_ms=np.zeros(0), command_lat_ms=np.zeros(0),
        command_traced=np.zeros(0, bool), counts={}, sources={})
    return t, quad, load, data


def test_delivery_leg_is_the_farthest_set_point_and_can_be_chosen():
    t, quad, load, data = _two_leg_flight()
    m = flight_metrics(data)
    assert len(m.legs) == 2 and m.delivery_leg == 1
    tail = (t >= 9.0) & (t < 10.0)
    assert m.delivery_error_m == pytest.approx(
        np.linalg.norm(quad[tail].mean(axis=0) - [2.0, 0.0, 1.0]), abs=1e-12)
    assert m.load_delivery_error_m == pytest.approx(
        np.linalg.norm(load[tail, :2].mean(axis=0) - [2.0, 0.0]), abs=1e-12)
    rel = load - quad
    angle = np.degrees(np.arccos(-rel[:, 2] / np.linalg.norm(rel, axis=1)))
    # Arrival: the first sample within 5 cm (and staying) with the swing below 1 deg; the
    # residual swing is the largest over the 2 s after it, the whole window.
    near = np.linalg.norm(quad - [2.0, 0.0, 1.0], axis=1) <= 0.05
    leg = (t >= 2.0) & (t <= 10.0)
    first = np.nonzero(leg & ~near)[0][-1] + 1
    arrived = next(i for i in range(first, t.size) if angle[i] < 1.0)
    assert m.arrival_s == pytest.approx(t[arrived] - 2.0)
    res = (t >= t[arrived]) & (t <= t[arrived] + 2.0)
    assert m.residual_swing_deg == pytest.approx(angle[res].max(), abs=1e-9)
    assert m.residual_swing_deg > angle[arrived]
    second = flight_metrics(data, delivery_leg=2)
    last = (t >= 18.0) & (t < 19.0)
    assert second.delivery_leg == 2
    assert second.delivery_error_m == pytest.approx(
        np.linalg.norm(quad[last].mean(axis=0) - [0.5, 0.0, 1.0]), abs=1e-12)
    with pytest.raises(Exception, match='the flight has 2 legs'):
        flight_metrics(data, delivery_leg=3)


def test_waypoint_phases_make_the_legs_when_the_bag_has_them():
    """A plan whose first waypoint is the hover point: the phases give that leg too, as
    ``slungload fly`` counts it, and the delivery is still the farthest target."""
    from dataclasses import replace
    t, quad, load, data = _two_leg_flight()
    phases = [(1.0, 'waypoint 1/3'), (2.0, 'waypoint 2/3'), (10.0, 'waypoint 3/3'),
              (15.0, 'holding')]
    m = flight_metrics(replace(data, phases=phases))
    assert [(leg.t_start, leg.t_end) for leg in m.legs] == [(1.0, 2.0), (2.0, 10.0),
                                                            (10.0, 19.0)]
    assert m.legs[0].target == (0.0, 0.0, 1.0) and math.isnan(m.legs[0].overshoot_pct)
    assert m.delivery_leg == 2
    assert m.delivery_error_m == flight_metrics(data).delivery_error_m


def _messages_of(t, quad, load, changes, lost_phases=()):
    """The bag of :func:`_two_leg_flight` as read_bag gives it: ground truth, set points, the
    latched state and phase topics (less ``lost_phases``) and mission/transitions, whose
    ``changes`` are (t [s from T0], state, phase)."""
    from slungload_ros.io.transition_msg import STATUS_NAME, transition_values
    store = jazzy_typestore()
    T = store.types
    header, point, _pose, odom, _joint, _imu = _msgs(store)
    at = [T0 + _ns(ti) - _ns(0) for ti in t]
    msgs = {'/sim/ground_truth': [(a, odom(a, q, 'quad')) for a, q in zip(at, quad)],
            '/sim/ground_truth/load': [(a, odom(a, q, 'load')) for a, q in zip(at, load)]}
    msgs['/mission/reference'] = [
        (T0 + _ns(tr) - _ns(0), T['geometry_msgs/msg/PointStamped'](
            header=header(T0 + _ns(tr) - _ns(0)), point=point(p)))
        for tr, p in ((0.0, (0.0, 0.0, 1.0)), (2.0, (2.0, 0.0, 1.0)), (10.0, (0.5, 0.0, 1.0)))]
    msgs['/mission/state'], msgs['/mission/phase'], msgs['/mission/transitions'] = [], [], []
    last = (None, None)
    for tc, state, phase in changes:
        # The recorder receives a replayed transition when it joins (at T0 at the earliest).
        t_rx = T0 + max(_ns(tc) - _ns(0), 0) + 3_000_000
        if state != last[0]:
            msgs['/mission/state'].append((t_rx, T['std_msgs/msg/String'](data=state)))
        if phase != last[1] and phase not in lost_phases:
            msgs['/mission/phase'].append((t_rx, T['std_msgs/msg/String'](data=phase)))
        last = (state, phase)
        status = T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=0, name=STATUS_NAME, message=f'{state}: {phase}', hardware_id='',
            values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=v)
                    for k, v in transition_values(state, phase)])
        msgs['/mission/transitions'].append((t_rx, T['diagnostic_msgs/msg/DiagnosticArray'](
            header=header(T0 + _ns(tc) - _ns(0), ''), status=[status])))
    return msgs


def test_the_legs_come_from_the_transitions_when_a_latched_phase_was_lost():
    """A CI bag lost the 'waypoint 2/2' sample of the depth-1 mission/phase (the writer had
    replaced it before the repair): its report measured the delivery 0.42 m off. The stamped
    transitions (a deep writer) keep every change; replayed ones from before the recording
    count as its first state."""
    t, quad, load, _data = _two_leg_flight()
    changes = [(-80.0, 'Hover', 'hovering'), (-70.0, 'Idle', 'landed'),
               (-60.0, 'Off', 'off'), (0.0, 'Hover', 'hovering'),
               (1.0, 'Auto', 'waypoint 1/3'), (2.0, 'Auto', 'waypoint 2/3'),
               (10.0, 'Auto', 'waypoint 3/3'), (15.0, 'Auto', 'holding'),
               (19.0, 'Idle', 'landed')]
    msgs = _messages_of(t, quad, load, changes, lost_phases=('waypoint 3/3',))
    got = flight_from_messages(msgs)
    assert got.sources['states'] == '/mission/transitions'
    assert [s for s, _, _ in got.states] == ['Off', 'Hover', 'Auto', 'Idle']
    assert got.states[0][1] == 0.0 and got.states[2][1:] == pytest.approx((1.0, 19.0))
    assert [p for _, p in got.phases] == ['off', 'hovering', 'waypoint 1/3', 'waypoint 2/3',
                                          'waypoint 3/3', 'holding', 'landed']
    m = flight_metrics(got)
    assert [(round(leg.t_start, 6), round(leg.t_end, 6)) for leg in m.legs] == [
        (1.0, 2.0), (2.0, 10.0), (10.0, 19.0)]
    assert m.delivery_leg == 2
    tail = (t >= 9.0) & (t < 10.0)
    assert m.delivery_error_m == pytest.approx(
        np.linalg.norm(quad[tail].mean(axis=0) - [2.0, 0.0, 1.0]), abs=1e-9)
    # The latched topics alone (a bag without the transitions) give the lossy legs.
    del msgs['/mission/transitions']
    lossy = flight_from_messages(msgs)
    assert lossy.sources['states'] == '/mission/state'
    assert 'waypoint 3/3' not in [p for _, p in lossy.phases]


def test_a_malformed_transition_is_left_out_with_a_warning():
    t, quad, load, _data = _two_leg_flight()
    changes = [(0.0, 'Hover', 'hovering'), (1.0, 'Auto', 'waypoint 1/1'), (19.0, 'Idle', 'landed')]
    msgs = _messages_of(t, quad, load, changes)
    bad = msgs['/mission/transitions'][1][1]
    bad.status[0].values = bad.status[0].values[:1]
    with pytest.warns(UserWarning, match=r"mission/transitions: message at 1\.003 s left out: "
                                         r".*missing \['phase'\]"):
        got = flight_from_messages(msgs)
    assert [s for s, _, _ in got.states] == ['Hover', 'Idle']
