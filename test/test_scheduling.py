"""Scheduling of node processes (io/scheduling.py): every thread, inherited, refusals reported.

Each case runs in a child process, since a niceness or policy once given to the pytest
process could not always be taken back.
"""

import json
import os
import subprocess
import sys
import textwrap

import pytest

from slungload_ros.core.errors import ParameterError, SlungLoadError
from slungload_ros.core.params import default_config_dir, load_param_files
from slungload_ros.io.scheduling import SchedulingRequest, apply_scheduling

pytestmark = pytest.mark.skipif(not sys.platform.startswith('linux'),
                                reason='per-thread scheduling via /proc is Linux only')

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# A process with three threads waiting before the request and one started after it; it
# prints the result and the policy of every thread as the kernel reports it.
_CHILD = textwrap.dedent('''
    import json, os, sys, threading
    from slungload_ros.io.scheduling import (SchedulingRequest, apply_scheduling,
                                                describe_thread, thread_ids)
    {prelude}
    stop = threading.Event()
    early = [threading.Thread(target=stop.wait) for _ in range(3)]
    for t in early:
        t.start()
    result = apply_scheduling(SchedulingRequest(*json.loads(sys.argv[1])))
    late_tid = []
    started = threading.Event()
    late = threading.Thread(target=lambda: (late_tid.append(threading.get_native_id()),
                                            started.set(), stop.wait()))
    late.start()
    started.wait()
    threads = {{str(t): describe_thread(t) for t in thread_ids()}}
    stop.set()
    for t in early + [late]:
        t.join()
    print(json.dumps({{'policy': result.policy, 'priority': result.priority,
                      'nice': result.nice, 'threads_set': result.threads,
                      'error': result.error, 'threads': threads,
                      'late': threads[str(late_tid[0])], 'summary': result.summary()}}))
''')


def _run(request, prelude=''):
    env = dict(os.environ, PYTHONPATH=_ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    out = subprocess.run([sys.executable, '-c', _CHILD.format(prelude=prelude),
                          json.dumps(request)], capture_output=True, text=True, env=env,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def _realtime_permitted(priority: int) -> bool:
    """Whether this machine lets a process of this user take SCHED_FIFO (asked directly)."""
    probe = ('import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(%d))'
             % priority)
    return subprocess.run([sys.executable, '-c', probe], capture_output=True).returncode == 0


@pytest.mark.parametrize('kwargs, words', [
    ({'policy': 'deadline'}, ['scheduling.policy', 'deadline']),
    ({'policy': 'fifo', 'priority': 0}, ['scheduling.priority', '1..99']),
    ({'policy': 'rr', 'priority': 100}, ['scheduling.priority', '100']),
    ({'policy': 'other', 'priority': 5}, ['scheduling.priority', 'fifo']),
    ({'nice': 20}, ['scheduling.nice', '-20..19']),
    ({'nice': -21}, ['scheduling.nice']),
])
def test_invalid_requests_are_refused_naming_the_parameter(kwargs, words):
    with pytest.raises(ParameterError) as err:
        SchedulingRequest(**kwargs)
    assert isinstance(err.value, SlungLoadError)
    for w in words:
        assert w in str(err.value)


def test_the_default_request_changes_nothing():
    before = (os.sched_getscheduler(0), os.getpriority(os.PRIO_PROCESS, 0))
    result = apply_scheduling(SchedulingRequest())
    assert result.ok and result.threads == 0 and result.policy == 'other'
    assert (os.sched_getscheduler(0), os.getpriority(os.PRIO_PROCESS, 0)) == before


def test_niceness_reaches_every_thread_and_is_inherited():
    got = _run(['other', 0, 7])
    assert got['error'] is None
    assert got['policy'] == 'other' and got['nice'] == 7
    assert got['threads_set'] >= 4          # main + three waiting threads
    assert set(got['threads'].values()) == {'other nice 7'}
    assert got['late'] == 'other nice 7'
    assert 'SCHED_OTHER nice 7' in got['summary']


def test_fifo_reaches_every_thread_or_is_reported_refused():
    got = _run(['fifo', 12, 0])
    if _realtime_permitted(12):
        assert got['error'] is None
        assert (got['policy'], got['priority']) == ('fifo', 12)
        assert set(got['threads'].values()) == {'fifo 12'}
        assert got['late'] == 'fifo 12'
        assert 'SCHED_FIFO priority 12' in got['summary']
    else:
        assert 'not permitted' in got['error']
        assert got['policy'] == 'other'
        assert all(v.startswith('other') for v in got['threads'].values())


@pytest.mark.skipif(os.geteuid() != 0, reason='needs root to drop to a user without rtprio')
def test_refused_realtime_falls_back_to_the_niceness_and_says_why():
    # An unprivileged user with no rtprio limit: what a lab PC gives a normal account.
    prelude = ('import resource; resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0)); '
               'os.setgroups([]); os.setresgid(65534, 65534, 65534); '
               'os.setresuid(65534, 65534, 65534)')
    got = _run(['fifo', 50, 4], prelude=prelude)
    assert got['policy'] == 'other' and got['priority'] == 0
    assert 'SCHED_FIFO 50 refused: not permitted' in got['error']
    assert 'CAP_SYS_NICE' in got['error']
    assert got['nice'] == 4
    assert set(got['threads'].values()) == {'other nice 4'}
    assert got['late'] == 'other nice 4'


def test_refused_negative_niceness_is_reported():
    if os.geteuid() == 0:
        prelude = ('os.setgroups([]); os.setresgid(65534, 65534, 65534); '
                   'os.setresuid(65534, 65534, 65534)')
    else:
        prelude = ''
    got = _run(['other', 0, -5], prelude=prelude)
    if got['error'] is None:
        pytest.skip('this user may lower its niceness (a nice limit is set)')
    assert 'nice -5 refused: not permitted' in got['error']
    assert got['nice'] == 0
    assert set(got['threads'].values()) == {'other nice 0'}


def test_the_shipped_plan_ranks_the_chain_above_the_sim_above_the_mission_above_the_rest():
    path = os.path.join(default_config_dir(), 'scheduling.yaml')
    req = {n: SchedulingRequest.from_params(load_param_files([path], node=n))
           for n in ('mocap_bridge', 'estimator', 'controller', 'drone_bridge', 'sim',
                     'mission', 'recorder')}
    chain = [req[n] for n in ('mocap_bridge', 'estimator', 'controller', 'drone_bridge')]
    assert all(r.policy == 'fifo' for r in chain)
    assert req['sim'].policy == 'fifo'
    assert min(r.priority for r in chain) > req['sim'].priority > req['mission'].priority > 0
    assert req['mission'].policy == 'fifo'
    assert req['recorder'].policy == 'other' and req['recorder'].nice > 0


_SPAWNER = textwrap.dedent('''
    import json, subprocess, sys
    from slungload_ros.io.scheduling import (SchedulingRequest, apply_scheduling,
                                                describe_thread)
    result = apply_scheduling(SchedulingRequest('fifo', 11, 0, reset_on_fork=True))
    child = subprocess.run([sys.executable, '-c', 'import os; from slungload_ros.io.'
                            'scheduling import describe_thread; print(describe_thread(0))'],
                           capture_output=True, text=True, check=True)
    print(json.dumps({'error': result.error, 'self': describe_thread(0),
                      'child': child.stdout.strip()}))
''')


def test_reset_on_fork_keeps_real_time_from_the_processes_started_afterwards():
    # fly's probe runs real time; the --churn participants it starts must not inherit it.
    env = dict(os.environ, PYTHONPATH=_ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    out = subprocess.run([sys.executable, '-c', _SPAWNER], capture_output=True, text=True,
                         env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got['child'] == 'other nice 0'
    if _realtime_permitted(11):
        assert got['error'] is None
        assert got['self'] == 'fifo 11'
    else:
        assert 'not permitted' in got['error']
