"""Tier 3: single faults in flight, on the real graph, judged by the simulator's ground truth.

`slungload fault` runs as a subprocess (as a user rehearses a fault campaign): it flies the
simulated graph, kills one node with SIGKILL or sends stray datagrams in Auto, and reports how
the vehicle ended. No test allows a touchdown faster than 1 m/s. Selected with ``-m graph``.
"""

import json
import os
import subprocess
import sys

import pytest

from slungload_ros.tools.fault_cmd import KILLABLE
from slungload_ros.tools.graph import free_port_offset, group_alive

pytestmark = pytest.mark.graph

DOMAIN_ID = 74
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# A 1.5 m leg after a short hold: 2.5 s into Auto the vehicle is moving with the load below.
PLAN = '''plan:
  waypoints_m: [0.0, 0.0, 1.0, 1.5, 0.0, 1.0]
  dwell_s: [1.0, 2.0]
'''
STALL = 'ground station stalled'


def fault(tmp_path, *extra, timeout=200.0):
    plan = tmp_path / 'plan.yaml'
    plan.write_text(PLAN)
    log_dir = tmp_path / 'logs'
    offset = free_port_offset(150 + os.getpid() % 50)
    cmd = [sys.executable, '-m', 'slungload_ros.tools.cli', 'fault', '--sim', '--json',
           '--plan', str(plan), '--port-offset', str(offset), '--domain-id', str(DOMAIN_ID),
           '--log-dir', str(log_dir), '--no-record', '--max-touchdown-speed', '1.0'] + list(extra)
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=ROOT)
    return proc, log_dir


def no_process_left(log_dir):
    rows = [line.split() for line in (log_dir / 'graph.pids').read_text().splitlines()]
    return [r[0] for r in rows if group_alive(int(r[2]))] == []


#: What must be in the logs of the nodes that are left, per node killed.
REASONS = {
    'mocap_bridge': ('measurement chain lost: motion capture', 'autopilot landing'),
    'estimator': ('measurement chain lost: state estimate', 'autopilot landing'),
    'controller': ('no control/attitude_thrust for', 'left offboard control (now AUTO.LAND)'),
    'mission': ('mission silent for', 'no control/attitude_thrust for'),
    'drone_bridge': ('link loss: attitude telemetry',),
    # The composed chain (--compose): the four nodes at once, the drone bridge among them, so
    # the autopilot's offboard-loss failsafe lands the vehicle.
    'chain': ('measurement chain lost: state estimate', "offboard-loss failsafe lands it"),
}


@pytest.mark.parametrize('node', KILLABLE)
def test_a_node_killed_in_auto_ends_on_the_floor_disarmed_and_slowly(tmp_path, node):
    for attempt in range(2):
        run_dir = tmp_path / f'attempt{attempt}'
        run_dir.mkdir()
        compose = ('--compose',) if node == 'chain' else ()
        proc, log_dir = fault(run_dir, '--kill', node, '--after', '2.5', *compose)
        # A pause of the whole station before the kill lands the mission on its own, as it
        # must; that says nothing about this fault: fly again (seen in CI at 1.1-1.3 s).
        if STALL not in (log_dir / 'mission.log').read_text():
            break
    summary = json.loads(proc.stdout)
    f = summary['fault']
    assert proc.returncode == 0, proc.stderr[-3000:] + json.dumps(f, indent=1)
    assert f['applied'] and f['on_floor_disarmed'], f
    assert f['max_descent_mps'] is not None and f['max_descent_mps'] <= 1.0, f
    logged = '\n'.join(f['reasons'])
    for text in REASONS[node]:
        assert text in logged, (text, f['reasons'])
    # Nothing cut the thrust in the air on the way down.
    assert 'landed (assumed)' not in logged
    assert no_process_left(log_dir)


def test_a_kill_the_mode_has_no_process_for_is_refused_before_anything_starts(tmp_path):
    (tmp_path / 'a').mkdir()
    (tmp_path / 'b').mkdir()
    proc, log_dir = fault(tmp_path / 'a', '--compose', '--kill', 'estimator')
    assert proc.returncode == 2
    assert '--kill estimator: with --compose it runs in the chain process' in proc.stderr
    assert not (log_dir / 'graph.pids').exists()
    proc, _ = fault(tmp_path / 'b', '--kill', 'chain')
    assert proc.returncode == 2 and 'only with --compose' in proc.stderr


def test_stray_natnet_datagrams_in_auto_never_reach_the_filter(tmp_path):
    proc, log_dir = fault(tmp_path, '--inject', 'natnet', '--after', '2.5')
    summary = json.loads(proc.stdout)
    f = summary['fault']
    assert proc.returncode == 0, proc.stderr[-3000:] + json.dumps(f, indent=1)
    assert summary['success'] is True
    # The plan's objective (the default plan's 5 deg is checked by test_graph_flight.py).
    assert summary['delivery_error_m'] < 0.05 and summary['max_swing_transport_deg'] <= 10.0
    assert f['altitude_dip_m'] is not None and f['altitude_dip_m'] <= 0.02, f
    c = {k: int(v) for k, v in f['counted'].items()}
    # The 100 frames from another port, and the replayed and the renumbered frame forged
    # from the server's own address: each dropped by the client and counted.
    assert c['natnet_dropped_wrong_port'] == 100, c
    assert c['natnet_dropped_unconfirmed'] == 2, c
    assert c['estimator_rejected_gate'] == 0, c
    assert no_process_left(log_dir)


@pytest.mark.parametrize('signed', [False, True], ids=['unsigned', 'signed'])
def test_forged_heartbeats_from_another_port_are_ignored_and_counted(tmp_path, signed):
    extra = []
    if signed:
        key = tmp_path / 'mavlink.key'
        made = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.cli', 'mavlink-key',
                               '-o', str(key)], capture_output=True, text=True, cwd=ROOT)
        assert made.returncode == 0, made.stderr
        extra = ['--set', f'mavlink.signing_key_file={key}',
                 '--sim-set', f'sim.mavlink.signing_key_file={key}']
    proc, log_dir = fault(tmp_path, '--inject', 'heartbeat', '--after', '2.5', '--count', '10',
                          *extra)
    summary = json.loads(proc.stdout)
    f = summary['fault']
    assert proc.returncode == 0, proc.stderr[-3000:] + json.dumps(f, indent=1)
    assert summary['success'] is True
    assert summary['states_visited'] == ['Off', 'Idle', 'Hover', 'Auto', 'Idle', 'Off']
    c = {k: int(v) for k, v in f['counted'].items()}
    if signed:
        assert c['mavlink_rx_unsigned_rejected'] == 10, c
    else:
        assert c['mavlink_rx_wrong_endpoint'] == 10, c
    bridge_log = (log_dir / 'drone_bridge.log').read_text()
    assert ('MAVLink signing is off' in bridge_log) is not signed
    assert no_process_left(log_dir)
