"""Tier 3: a short mission through the real node graph, every node its own process.

`slungload fly --sim` runs as a subprocess (as a user would run it) with a short plan, its own
ROS domain and ports moved by a free offset, so it can run next to other tests. Selected with
``-m graph``; it also runs by default.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from slungload_ros.core.params import default_config_dir, load_param_files
from slungload_ros.io.scheduling import SchedulingRequest
from slungload_ros.tools.fly_cmd import EXPECTED_STATES, SUMMARY_KEYS
from slungload_ros.tools.graph import config_files, free_port_offset, group_alive, node_parameters

pytestmark = pytest.mark.graph

DOMAIN_ID = 73
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLAN = '''plan:
  waypoints_m: [0.0, 0.0, 1.0, 0.5, 0.0, 1.0]
  dwell_s: [1.0, 2.0]
'''


def fly(tmp_path, *extra, timeout=150.0, offset=None):
    plan = tmp_path / 'plan.yaml'
    plan.write_text(PLAN)
    log_dir = tmp_path / 'logs'
    offset = free_port_offset(100 + os.getpid() % 50) if offset is None else offset
    cmd = [sys.executable, '-m', 'slungload_ros.tools.cli', 'fly', '--sim', '--json',
           '--plan', str(plan), '--port-offset', str(offset), '--domain-id', str(DOMAIN_ID),
           '--log-dir', str(log_dir)] + list(extra)
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=ROOT)
    return proc, time.monotonic() - t0, log_dir


def groups_left(log_dir):
    pids = (log_dir / 'graph.pids').read_text().split('\n')
    groups = [int(line.split()[2]) for line in pids if line.strip()]
    assert len(groups) == 7  # the six nodes and the recorder
    return [g for g in groups if group_alive(g)]


def test_short_mission_through_the_graph(tmp_path):
    proc, elapsed, log_dir = fly(tmp_path, '--controller', 'mpc_du')
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    assert tuple(summary) == SUMMARY_KEYS
    assert summary['success'] is True
    assert summary['states_visited'] == EXPECTED_STATES
    # The plan settles within 0.1 m of each waypoint before moving on.
    assert summary['delivery_error_m'] < 0.15
    assert 0.0 <= summary['max_swing_transport_deg'] < 20.0
    assert summary['residual_swing_deg'] is None or summary['residual_swing_deg'] < 5.0
    assert summary['delivery_waypoint'] == 2
    # One entry per waypoint; the delivery leg's transport time is the arrival.
    legs = summary['legs']
    assert [leg['waypoint'] for leg in legs] == [1, 2]
    assert legs[1]['transport_time_s'] == pytest.approx(summary['arrival_s'], abs=1e-3)
    assert all(leg['transport_time_s'] is None or 0.0 <= leg['transport_time_s'] <=
               leg['length_s'] for leg in legs)
    assert 5.0 < summary['control_period_ms']['p50'] < 20.0
    sim = node_parameters('sim', config_files())
    assert summary['mocap_period_ms']['p50'] == pytest.approx(1e3 / sim['sim.natnet.rate_hz'],
                                                              abs=0.5)
    assert summary['latency_ms']['p50'] is not None and summary['latency_ms']['p50'] > 0.0
    assert summary['fallbacks'] is not None
    # A landing that ends on the floor: the last centimetres drop at well under 1 m/s.
    assert 0.1 < summary['touchdown_speed_mps'] < 1.0
    assert elapsed < 90.0
    assert groups_left(log_dir) == []
    check_scheduling(summary, log_dir)
    # Each node logged into its own file.
    for name in ('sim', 'mocap_bridge', 'drone_bridge', 'estimator', 'controller', 'mission',
                 'recorder'):
        assert (log_dir / f'{name}.log').stat().st_size > 0
    check_bag(summary, log_dir, tmp_path)


def test_the_composed_chain_flies_the_mission_on_the_same_graph(tmp_path):
    """``fly --compose``: one chain process for the mocap bridge, drone bridge, estimator and
    controller; the mission, the recorder and the probe see the same nodes and topics."""
    from rosbags.highlevel import AnyReader
    from pathlib import Path
    from slungload_ros.core.registry import CHAIN_NODES
    proc, _elapsed, log_dir = fly(tmp_path, '--controller', 'mpc_du', '--compose')
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    assert summary['success'] is True
    assert summary['states_visited'] == EXPECTED_STATES
    assert summary['delivery_error_m'] < 0.15
    assert summary['latency_ms']['p50'] is not None
    assert set(summary['scheduling']) == {'sim', 'chain', 'mission', 'recorder', 'fly'}
    pids = [line.split() for line in (log_dir / 'graph.pids').read_text().splitlines()
            if line.strip()]
    assert sorted(p[0] for p in pids) == ['chain', 'mission', 'recorder', 'sim']
    assert not [p for p in pids if group_alive(int(p[2]))]
    log = (log_dir / 'chain.log').read_text()
    for name in CHAIN_NODES:
        assert f'[{name}]' in log, name
    assert 'spinning with the EventsExecutor' in log
    assert 'outside the chain process' not in log and 'a callback in the process raised' \
        not in log
    # The link topics still reach the observers over DDS, at full rates.
    with AnyReader([Path(summary['bag'])]) as reader:
        counts = {}
        for conn, _t, _raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    dur = summary['duration_s']
    assert counts['/mocap/quad/pose'] == pytest.approx(counts['/mocap/load/pose'], rel=0.02)
    assert counts['/mocap/quad/pose'] > 30.0 * (dur - 15.0)
    assert counts['/drone/attitude'] > 5 * counts['/estimator/state'] * 0.8
    assert counts['/estimator/state'] > 1.6 * counts['/mocap/quad/pose']
    assert counts['/control/attitude_thrust'] > 0.8 * counts['/estimator/state']


def check_scheduling(summary, log_dir):
    """Each process runs with its config/scheduling.yaml policy, or its log says why not."""
    path = os.path.join(default_config_dir(), 'scheduling.yaml')
    permitted = subprocess.run(
        [sys.executable, '-c', 'import os; os.sched_setscheduler(0, os.SCHED_FIFO, '
         'os.sched_param(50))'], capture_output=True).returncode == 0
    assert set(summary['scheduling']) == {'sim', 'mocap_bridge', 'drone_bridge', 'estimator',
                                          'controller', 'mission', 'recorder', 'fly'}
    # The harness's probe: real time below every node, when permitted (fly_cmd.PROBE_SCHEDULING;
    # a thread it started afterwards may be time-shared, SCHED_RESET_ON_FORK).
    nodes = dict(summary['scheduling'])
    probe = nodes.pop('fly')
    assert probe.startswith('fifo 20' if permitted else 'other'), probe
    for name, got in nodes.items():
        want = SchedulingRequest.from_params(load_param_files([path], node=name))
        log = (log_dir / f'{name}.log').read_text()
        if want.policy == 'fifo' and not permitted:
            assert got.startswith('other'), (name, got)
            assert f'SCHED_FIFO {want.priority} refused' in log, name
        elif want.policy == 'fifo':
            assert got == f'fifo {want.priority}', (name, got)
            assert f'SCHED_FIFO priority {want.priority} on' in log, name
        else:
            assert got == f'other nice {want.nice}', (name, got)


EXPECTED_TYPES = {
    '/mocap/quad/pose': 'geometry_msgs/msg/PoseStamped',
    '/mocap/load/pose': 'geometry_msgs/msg/PoseStamped',
    '/drone/attitude': 'sensor_msgs/msg/Imu',
    '/drone/status': 'diagnostic_msgs/msg/DiagnosticStatus',
    '/control/attitude_thrust': 'sensor_msgs/msg/JointState',
    '/control/solver': 'sensor_msgs/msg/JointState',
    '/estimator/state': 'sensor_msgs/msg/JointState',
    '/estimator/odometry': 'nav_msgs/msg/Odometry',
    '/estimator/swing': 'sensor_msgs/msg/JointState',
    '/mission/state': 'std_msgs/msg/String',
    '/mission/phase': 'std_msgs/msg/String',
    '/mission/transitions': 'diagnostic_msgs/msg/DiagnosticArray',
    '/mission/reference': 'geometry_msgs/msg/PointStamped',
    '/sim/ground_truth': 'nav_msgs/msg/Odometry',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


def check_bag(summary, log_dir, tmp_path):
    """The flight's bag: every topic with its type, full rates, contents that round-trip."""
    from rosbags.highlevel import AnyReader
    from pathlib import Path
    bag = summary['bag']
    assert bag == str(log_dir / 'bag')
    with AnyReader([Path(bag)]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for topic, msgtype in EXPECTED_TYPES.items():
            assert types.get(topic) == msgtype, (topic, types.get(topic))
        counts = {}
        states = []
        commands = []
        for conn, t_ns, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == '/mission/transitions':
                values = {kv.key: kv.value
                          for kv in reader.deserialize(raw, conn.msgtype).status[0].values}
                states.append(values['state'])
            elif conn.topic == '/control/attitude_thrust':
                msg = reader.deserialize(raw, conn.msgtype)
                commands.append((list(msg.name), list(msg.position)))
    # The transitions topic holds every change, in order (the depth-1 latched mission/state
    # cannot repair a sample lost on the wire once the next one has replaced it).
    assert [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]] == EXPECTED_STATES
    # Full rates: mocap at 50 Hz, telemetry at 500 Hz, state and command at 100 Hz, over the
    # same stretch of time (the recorder ran from before take-off to after the kill).
    dur = summary['duration_s']
    assert counts['/drone/attitude'] > 5 * counts['/estimator/state'] * 0.8
    assert counts['/estimator/state'] > 1.6 * counts['/mocap/quad/pose']
    assert counts['/mocap/quad/pose'] > 30.0 * (dur - 15.0)
    # The harness's probe counted every command it received; the bag holds at least as many.
    recorder_log = (log_dir / 'recorder.log').read_text()
    assert 'bag closed' in recorder_log
    assert commands and commands[0][0] == ['thrust_n', 'phi_ref_rad', 'theta_ref_rad',
                                           'yaw_ref_rad']
    assert all(len(p) == 4 for _, p in commands)
    # `slungload plot` turns the bag into the report and the thesis-style figures.
    out = tmp_path / 'plots'
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'plot', bag, '-o',
                           str(out)], capture_output=True, text=True, timeout=120, env=env,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in ('position.png', 'swing.png', 'attitude.png', 'thrust.png', 'solver.png'):
        assert (out / name).stat().st_size > 10000, name
    report = (out / 'report.md').read_text()
    assert 'delivery error' in report and 'max swing during transport' in report
    # One definition of the delivery (core/transport_metrics.py): the bag gives the figure
    # the probe's ground truth gave, to the millimetre.
    metrics = json.loads((out / 'metrics.json').read_text())
    assert metrics['delivery_error_m'] is not None, \
        (summary['delivery_error_m'], str(metrics)[:800], recorder_log[-800:])
    assert abs(metrics['delivery_error_m'] - summary['delivery_error_m']) < 1e-3


def test_participants_joining_the_flight_never_land_it(tmp_path):
    """20 short-lived participants, a node and a service call each as a ros2 command has,
    join the graph and leave it while the vehicle flies: the mission flies on, the chain
    sees no link loss, and every participant got its answer."""
    proc, _, log_dir = fly(tmp_path, '--churn', '20', '--churn-interval', '0.5',
                           '--no-record', timeout=400.0)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout)
    assert summary['success'] is True and summary['states_visited'] == EXPECTED_STATES
    churn = summary['churn']
    assert churn['participants'] == 20 and churn['failed'] == 0, churn
    for name in ('mission', 'controller', 'drone_bridge'):
        log = (log_dir / f'{name}.log').read_text()
        for sign in ('link loss', 'measurement chain lost', 'stopped commanding',
                     'no control/attitude_thrust'):
            assert sign not in log, f'{name}: {sign}'


def test_a_bad_value_is_refused_before_anything_starts(tmp_path):
    proc, elapsed, log_dir = fly(tmp_path, '--sim-set', 'sim.rate_hz=-5.0', timeout=60.0)
    assert proc.returncode == 2 and proc.stdout == ''
    assert 'sim.rate_hz' in proc.stderr, proc.stderr
    assert not (log_dir / 'graph.pids').exists()


def test_failure_is_reported_and_nothing_is_left_running(tmp_path):
    # A simulator that cannot start (its MAVLink port is taken) must fail the flight quickly.
    import socket
    from slungload_ros.tools.graph import port_offset_overrides
    offset = free_port_offset(100 + os.getpid() % 50)
    _, sim_ov = port_offset_overrides(offset, config_files())
    host, port = str(sim_ov['sim.mavlink.bind']).rsplit(':', 1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind((host, int(port)))
        proc, elapsed, log_dir = fly(tmp_path, '--ready-timeout', '30', '--no-realtime',
                                     timeout=60.0, offset=offset)
    assert proc.returncode == 1
    assert 'mission failed' in proc.stderr and 'sim exited' in proc.stderr, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary['success'] is False
    assert summary['states_visited'] == [] or summary['states_visited'][-1] == 'Off'
    assert elapsed < 45.0
    assert groups_left(log_dir) == []
    # --no-realtime reached every process, the simulator and the recorder included, and
    # kept the niceness of config/scheduling.yaml.
    import yaml
    for name in ('sim', 'mocap_bridge', 'drone_bridge', 'estimator', 'controller', 'mission',
                 'recorder'):
        doc = yaml.safe_load((log_dir / 'params' / f'{name}.yaml').read_text())
        flat = doc['/**']['ros__parameters']
        assert (flat['scheduling.policy'], flat['scheduling.priority']) == ('other', 0), name
    recorder = yaml.safe_load((log_dir / 'params' / 'recorder.yaml').read_text())
    assert recorder['/**']['ros__parameters']['scheduling.nice'] == 10


@pytest.mark.parametrize('sim_set, reason', [
    # The simulated autopilot reports 33 % (init and take-off need
    # mission.battery.min_start_pct, 30 %, and the idle motors drain it in between)
    # and drains 2 %/s with the motors running: below mission.battery.land_pct (20 %) for
    # low_for_s (3 s) the mission lands.
    (['sim.battery.start_pct=33', 'sim.battery.drain_pct_per_s=2.0'],
     'mission.battery.land_pct 20 %'),
    # A voltage-only monitor (no charge in SYS_STATUS): 3 cells at 3.77 V (30 %) draining
    # 3 %/s; below mission.battery.land_cell_v (3.5 V, about 3 %) for 3 s it lands.
    (['sim.battery.start_pct=30', 'sim.battery.drain_pct_per_s=3.0',
      'sim.battery.report_pct=false'], 'mission.battery.land_cell_v 3.50 V'),
], ids=['charge', 'cell_voltage'])
def test_a_draining_pack_lands_the_mission_with_the_reason(tmp_path, sim_set, reason):
    # On the real graph, from the SYS_STATUS the drone bridge parsed; the flight fails and
    # says why.
    args = [arg for kv in sim_set for arg in ('--sim-set', kv)]
    for attempt in range(2):
        run_dir = tmp_path / f'attempt{attempt}'
        run_dir.mkdir()
        proc, _, log_dir = fly(run_dir, *args, timeout=120.0)
        # A host pause of the whole station lands the mission first, as it must (seen once
        # in CI: 1.1 s); that says nothing about the battery: fly again.
        if 'ground station stalled' not in proc.stderr:
            break
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert 'battery low' in proc.stderr and reason in proc.stderr, proc.stderr[-2000:]
    summary = json.loads(proc.stdout)
    assert summary['success'] is False
    visited = summary['states_visited']
    assert visited[:3] == ['Off', 'Idle', 'Hover'] and visited[-2:] == ['Idle', 'Off']
    assert groups_left(log_dir) == []


def test_timing_notes_name_the_missed_target_and_a_paused_machine():
    from slungload_ros.tools.fly_cmd import timing_notes
    ok = {'latency_ms': {'p50': 2.0, 'p99': 4.0}, 'control_period_ms': {'p50': 10.0, 'p99': 11.5},
          'mocap_period_ms': {'p50': 20.0, 'p99': 40.0}}
    assert timing_notes(ok) == []
    late = dict(ok, latency_ms={'p50': 3.0, 'p99': 9.5})
    notes = timing_notes(late)
    assert 'missed latency p99 9.5 ms > 5 ms' in notes[0]
    assert 'the machine paused' in notes[1] and 'p99 40 ms for 20' in notes[1]
    jitter = dict(ok, control_period_ms={'p50': 10.0, 'p99': 12.5},
                  mocap_period_ms={'p50': 20.0, 'p99': 20.5})
    notes = timing_notes(jitter)
    assert notes == ['timing:                  missed control period p99 12.5 ms > p50 + 2 ms']
    unknown = {k: {'p50': None, 'p99': None} for k in ok}
    assert timing_notes(unknown) == []


class _FakeGraph:
    def check(self):
        pass


class _FakeProbe:
    """Answers mission/<event> from a script; the state follows a successful call."""

    def __init__(self, answers, then_state):
        self.answers, self.then_state = list(answers), then_state
        self.state, self.phase, self.calls = 'Off', None, 0

    def call(self, event, timeout_s):
        self.calls += 1
        ok, msg = self.answers.pop(0)
        if ok:
            self.state = self.then_state
        return ok, msg


def test_init_is_retried_while_a_link_comes_up_or_blinked():
    from slungload_ros.tools.fly_cmd import _FlightFailed, _step
    from slungload_ros.tools.progress import Progress
    quiet = Progress('fly', enabled=False)
    never = (False, 'init refused: attitude telemetry: never received (timeout 0.50 s)')
    # Discovery still running: refused twice, then accepted.
    probe = _FakeProbe([never, never, (True, 'Idle')], 'Idle')
    _step(_FakeGraph(), probe, quiet, 'init', 'Idle', 5.0, retry_s=10.0)
    assert probe.calls == 3 and probe.state == 'Idle'
    # A link that blinked while the vehicle armed: asked again, and it goes through.
    lost = (False, 'init refused: attitude telemetry: none for 0.62 s (timeout 0.50 s)')
    probe = _FakeProbe([lost, (True, 'Idle')], 'Idle')
    _step(_FakeGraph(), probe, quiet, 'init', 'Idle', 5.0, retry_s=10.0)
    assert probe.calls == 2 and probe.state == 'Idle'
    # One that stays quiet is a real fault: it fails after BLINK_RETRY_S, not retry_s.
    import slungload_ros.tools.fly_cmd as fly_cmd
    saved, fly_cmd.BLINK_RETRY_S = fly_cmd.BLINK_RETRY_S, 0.6
    try:
        probe = _FakeProbe([lost] * 20, 'Idle')
        with pytest.raises(_FlightFailed, match='none for 0.62 s'):
            _step(_FakeGraph(), probe, quiet, 'init', 'Idle', 5.0, retry_s=10.0)
        assert 2 <= probe.calls <= 3
    finally:
        fly_cmd.BLINK_RETRY_S = saved
    # Any other refusal is the answer at once.
    low = (False, 'init refused: battery at 23 %, below mission.battery.min_start_pct 30 %')
    probe = _FakeProbe([low, (True, 'Idle')], 'Idle')
    with pytest.raises(_FlightFailed, match='battery'):
        _step(_FakeGraph(), probe, quiet, 'init', 'Idle', 5.0, retry_s=10.0)
    assert probe.calls == 1
    # Never received for longer than the retry time: fails with the mission's reason.
    probe = _FakeProbe([never] * 10, 'Idle')
    with pytest.raises(_FlightFailed, match='never received'):
        _step(_FakeGraph(), probe, quiet, 'init', 'Idle', 5.0, retry_s=0.6)
    assert 2 <= probe.calls <= 3


def test_sigterm_stops_the_motors_and_the_graph(tmp_path):
    """`timeout`, `kill` or a closed terminal end the harness with SIGTERM / SIGHUP: it must
    clean up as on Ctrl-C (before, the graph's seven processes were left running)."""
    plan = tmp_path / 'plan.yaml'
    plan.write_text(PLAN)
    log_dir = tmp_path / 'logs'
    offset = free_port_offset(200 + os.getpid() % 50)
    cmd = [sys.executable, '-m', 'slungload_ros.tools.cli', 'fly', '--sim', '--plan',
           str(plan), '--port-offset', str(offset), '--domain-id', '79',
           '--log-dir', str(log_dir)]
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=ROOT)
    try:
        mission_log = log_dir / 'mission.log'
        deadline = time.monotonic() + 90.0
        # Terminate in flight: once the take-off has been accepted.
        while time.monotonic() < deadline and proc.poll() is None:
            text = mission_log.read_text() if mission_log.exists() else ''
            if 'mission/takeoff: Idle -> Hover' in text:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err[-2000:]
    assert 'mission failed: terminated by SIGTERM' in err
    log = mission_log.read_text()
    assert 'mission/kill' in log and 'motors stopped' in log
    assert groups_left(log_dir) == []
