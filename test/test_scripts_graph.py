"""Tier 3: the shell path a user types, start_graph.sh, mission.sh, stop_graph.sh, end to end.

The graph runs in its own ROS domain and on ports moved by a free offset; mission.sh uses the
pip-only `slungload call` / `slungload echo` (no ros2 CLI here). Selected with ``-m graph``.
"""

import os
import re
import subprocess
import sys

import pytest

from slungload_ros.tools.graph import free_port_offset, group_alive

pytestmark = pytest.mark.graph

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOMAIN_ID = 76
# What the mission logs when it lands because it did not run (slungload_ros.core.mission).
STATION_STALL = 'ground station stalled'
# This test is about the scripts, not the link timeouts (test_mission_core, test_mission_node
# and test_controller_node cover those). The CI VM stops single processes for up to ~0.35 s
# (one vCPU not run by its host: the mission, on the other, saw the estimator silent for
# 0.32 s and landed as it must at the 0.3 s default), so the graph here gets 1 s timeouts.
LENIENT_LINKS = ['--set', 'freshness.mocap_timeout_s=1.0', '--set',
                 'freshness.attitude_timeout_s=1.0', '--set', 'freshness.estimate_timeout_s=1.0',
                 '--set', 'freshness.station_stall_s=1.0']


def _env():
    bin_dir = os.path.dirname(sys.executable)
    return dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), PYTHON=sys.executable,
                PATH=bin_dir + os.pathsep + os.environ.get('PATH', ''),
                PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))


def _kill_group(proc):
    """SIGTERM, then SIGKILL, to a script's whole session: a script killed alone would
    leave its `slungload echo` watchers running."""
    import signal
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=3.0)
            return
        except subprocess.TimeoutExpired:
            pass


def _script(name, *args, timeout):
    proc = subprocess.Popen(['bash', os.path.join(ROOT, 'scripts', name)] + list(args),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(), cwd=ROOT, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except BaseException:
        _kill_group(proc)
        raise
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _mission_on_a_graph(log_dir, port_base, *sets, timeout=90):
    """start_graph.sh with ``sets``, then mission.sh, then stop_graph.sh; mission.sh's result.

    Asserts the graph started as six processes and that stopping it left none.
    """
    offset = free_port_offset(port_base + os.getpid() % 50)
    started = _script('start_graph.sh', '--log-dir', str(log_dir), '--port-offset',
                      str(offset), *sets, *LENIENT_LINKS, timeout=60)
    assert started.returncode == 0, started.stderr
    pids = [line.split() for line in (log_dir / 'graph.pids').read_text().splitlines()]
    assert [p[0] for p in pids] == ['sim', 'mocap_bridge', 'drone_bridge', 'estimator',
                                    'controller', 'mission']
    try:
        flown = _script('mission.sh', '--timeout', str(timeout), timeout=timeout + 150)
    finally:
        stopped = _script('stop_graph.sh', '--log-dir', str(log_dir), timeout=60)
    assert stopped.returncode == 0, stopped.stderr
    assert [int(p[2]) for p in pids if group_alive(int(p[2]))] == []
    return flown


def _fly_once(log_dir):
    return _mission_on_a_graph(log_dir, 300, '--set',
                               'plan.waypoints_m=[0.0, 0.0, 1.0, 0.4, 0.0, 1.0]',
                               '--set', 'plan.dwell_s=[1.0, 2.0]')


def test_start_graph_then_mission_sh_flies_and_stop_graph_leaves_nothing(tmp_path):
    log_dir = tmp_path / 'graph'
    flown = _fly_once(log_dir)
    mission_log = (log_dir / 'mission.log').read_text()
    if flown.returncode != 0 and STATION_STALL in mission_log:
        # The host did not run the mission for even 1 s, so it landed, as it must. That
        # says nothing of the scripts: fly again.
        log_dir = tmp_path / 'graph_again'
        flown = _fly_once(log_dir)
        mission_log = (log_dir / 'mission.log').read_text()
    assert flown.returncode == 0, (flown.stdout[-2000:] + flown.stderr[-2000:]
                                   + '\nmission.log:\n' + mission_log[-3000:])
    out = flown.stdout
    # Each call, then the state it led to, in the order of the issue.
    order = ['mission/state: Off', 'mission/init', 'mission/state: Idle', 'mission/takeoff',
             'mission/state: Hover, mission/phase: hovering', 'mission/automatic',
             'mission/state: Auto, mission/phase: holding', 'mission/land',
             'mission/state: Idle, mission/phase: landed', 'mission/kill',
             'mission/state: Off', 'mission complete']
    pos = 0
    for line in order:
        pos = out.index(line, pos) + len(line)
    for name in ('mission', 'controller'):
        params = (log_dir / 'params' / f'{name}.yaml').read_text()
        assert "'freshness.estimate_timeout_s': 1.0" in params, name
    # The nodes applied their scheduling plan, or said why not.
    for name in ('mocap_bridge', 'estimator', 'controller', 'drone_bridge', 'mission', 'sim'):
        assert 'scheduling: SCHED_' in (log_dir / f'{name}.log').read_text(), name


def test_mission_sh_refuses_on_a_graph_that_is_not_there(tmp_path):
    # No graph in this domain: mission.sh must give up with a reason, not hang or pass.
    flown = _script('mission.sh', '--timeout', '3', timeout=60)
    assert flown.returncode != 0
    assert 'mission.sh:' in flown.stderr


def test_mission_sh_stops_with_the_reason_when_the_mission_lands_on_its_own(tmp_path):
    # A take-off that cannot complete in 0.5 s: the mission lands on its own during
    # mission.sh's wait for 'hovering', and mission.sh must say why, from /diagnostics.
    flown = _mission_on_a_graph(tmp_path / 'graph', 400, '--set', 'mission.takeoff_timeout_s=0.5',
                                timeout=60)
    assert flown.returncode == 1, flown.stdout + flown.stderr
    assert 'mission/takeoff' in flown.stdout and 'mission/automatic' not in flown.stdout
    assert re.search(r'mission.sh: the mission is land(ing|ed) on its own: take-off not '
                     r'complete after', flown.stderr), flown.stderr


def _crash_the_controller_in_auto(log_dir, out_path):
    """start_graph.sh, mission.sh, SIGKILL to the controller 1 s into Auto, stop_graph.sh.

    Returns (mission.sh exit status, its output, the mission log, graph.pids rows, the
    stop_graph.sh result).
    """
    import signal
    import time
    offset = free_port_offset(500 + os.getpid() % 50)
    started = _script('start_graph.sh', '--log-dir', str(log_dir), '--port-offset',
                      str(offset), *LENIENT_LINKS, timeout=60)
    assert started.returncode == 0, started.stderr
    pids = {p[0]: p for p in (line.split() for line in
                              (log_dir / 'graph.pids').read_text().splitlines())}
    rc = None
    try:
        with open(out_path, 'w') as out:
            sh = subprocess.Popen(['bash', os.path.join(ROOT, 'scripts', 'mission.sh'),
                                   '--timeout', '90'], stdout=out, stderr=subprocess.STDOUT,
                                  text=True, env=_env(), cwd=ROOT, start_new_session=True)
            try:
                deadline = time.monotonic() + 90
                while 'Hover -> Auto' not in (log_dir / 'mission.log').read_text():
                    assert sh.poll() is None, out_path.read_text()
                    assert time.monotonic() < deadline, out_path.read_text()
                    time.sleep(0.2)
                time.sleep(1.0)  # into the first leg
                os.killpg(int(pids['controller'][2]), signal.SIGKILL)
                rc = sh.wait(timeout=60)
            finally:
                if sh.poll() is None:
                    _kill_group(sh)
    finally:
        stopped = _script('stop_graph.sh', '--log-dir', str(log_dir), timeout=60)
    return (rc, out_path.read_text(), (log_dir / 'mission.log').read_text(), pids, stopped)


def test_a_crashed_controller_hands_the_vehicle_to_its_failsafe_and_the_mission_says_so(
        tmp_path):
    # The controller dies in Auto. The drone bridge's command-loss watchdog
    # (bridge.command_loss_s) stops the stream and asks the autopilot for AUTO.LAND, and the
    # mission, seeing the vehicle leave offboard control, goes Off with the reason; mission.sh
    # stops and prints it.
    for attempt in range(2):
        log_dir = tmp_path / f'graph{attempt}'
        rc, text, mission_log, pids, stopped = _crash_the_controller_in_auto(
            log_dir, tmp_path / f'mission_sh{attempt}.out')
        assert stopped.returncode == 0, stopped.stderr
        assert [p[0] for p in pids.values() if group_alive(int(p[2]))] == []
        # A pause of the whole station (1.3 s, seen once in CI) lands the mission before
        # the controller is killed, as it must; that says nothing of this path: again.
        if STATION_STALL not in mission_log:
            break
    assert rc == 1, text + mission_log[-2000:]
    # mission.sh may or may not have seen Auto before the mission went Off.
    assert re.search(r'mission.sh: mission/state (left Auto on its own: now Off|is Off on its '
                     r'own, expected Auto): vehicle left offboard control \(now AUTO.LAND\)',
                     text), text + mission_log[-2000:]
    assert 'Auto -> Off, nothing is commanded until mission/init' in mission_log
    bridge_log = (log_dir / 'drone_bridge.log').read_text()
    assert 'no control/attitude_thrust for' in bridge_log, bridge_log[-2000:]
    assert 'asking the autopilot to land' in bridge_log
    assert 'mission/kill' not in text  # the autopilot lands it: no kill in the air
