"""nodes/node_main.py: StopSignals and the main of the self-stopping nodes (tier 2).

run_stoppable runs in a child process (it owns rclpy.init and the signal handlers) on a
domain of its own.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

from slungload_ros.nodes.node_main import ERROR_EXIT_STATUS, StopSignals

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOMAIN_ID = 134

CHILD = textwrap.dedent('''
    import sys, time
    import rclpy
    from slungload_ros.core.errors import ParameterError
    from slungload_ros.nodes.node_main import run_stoppable

    def make():
        if sys.argv[1] == 'fail':
            raise ParameterError('topics: bad')
        return rclpy.create_node('stoppable')

    def spin(node, executor, stop):
        try:
            print('spinning', flush=True)
            while not stop.requested:
                executor.spin_once(timeout_sec=0.05)
            print(f'stopped by {stop.requested}', flush=True)
        finally:
            print('spin finally', flush=True)

    run_stoppable(make, spin, [], name=None if sys.argv[1] == 'plain' else 'recorder')
    print(f'context ok after: {rclpy.ok()}', flush=True)
''')


def _child(mode):
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), PYTHONPATH=ROOT)
    return subprocess.Popen([sys.executable, '-c', CHILD, mode], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_stop_signals_set_a_flag_and_restore_the_handlers():
    before = signal.getsignal(signal.SIGTERM)
    stop = StopSignals()
    try:
        assert stop.requested is None
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
        assert stop.requested == 'SIGTERM'
    finally:
        stop.restore()
    assert signal.getsignal(signal.SIGTERM) is before


def test_sigterm_ends_the_spin_and_everything_is_shut_down():
    proc = _child('plain')
    assert proc.stdout.readline().strip() == 'spinning'
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert out.splitlines() == ['stopped by SIGTERM', 'spin finally', 'context ok after: False']


def test_a_node_that_cannot_be_built_is_one_line_and_exit_status_2():
    proc = _child('fail')
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == ERROR_EXIT_STATUS == 2
    assert err.strip().splitlines()[-1] == 'recorder: error: topics: bad'
    assert 'Traceback' not in err and out == ''
