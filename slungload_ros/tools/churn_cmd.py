"""`slungload churn`: short-lived ROS participants that join a running graph and leave it.

Each participant is a new Python process, as each ``ros2`` command is (``ros2 param get``,
``ros2 service call``, ``ros2 topic echo --once``): it starts rclpy, creates a node with the
usual parameter services, waits until it discovers the target node's ``get_parameters``
service, calls it, lists the graph's topics, and exits. ``--participants`` of them start
``--interval`` seconds apart, so several overlap; they run time-shared at niceness 0, as a
user's shell does. What each costs the graph is what `slungload fly --churn` measures; this
command alone reports what the participants saw.

Output (``--json``): ``participants``, ``ok``, ``failed``, ``errors`` (the first five
reasons), ``spans`` (each participant's [start, exit] on the wall clock, to set beside a
flight's record), and the percentiles (p50, p99, max) in seconds of ``startup_s`` (process start to
node created), ``discovery_s`` (node created to service found), ``call_s`` (the call) and
``total_s`` (in the participant), and ``wall_s`` (process start to exit, as a shell sees
it). Exit status 0 when every participant got its answer, 1 otherwise, 2 for bad
options.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Callable, Dict, List, Optional

# Nothing of the package at the top: a participant imports this module and should cost what
# a ros2 command costs, not numpy's import.

__all__ = ['run_churn', 'register', 'child_main', 'start_churn', 'end_churn']

_MODULE = 'slungload_ros.tools.churn_cmd'
#: The parameter a participant asks for: every graph node declares it.
_PROBE_PARAM = 'scheduling.policy'


def child_main(argv: List[str]) -> int:
    """One participant: ``--child NODE TIMEOUT_S``; prints one JSON line."""
    t0 = time.monotonic()
    node_name, timeout_s = argv[0], float(argv[1])
    # A user's shell: time-shared, never the real-time class of a parent in the graph.
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    out: Dict[str, object] = {'ok': False}
    import rclpy
    from rclpy.parameter_client import AsyncParameterClient
    rclpy.init(args=[])
    node = None
    try:
        node = rclpy.create_node(f'churn_{os.getpid()}')
        t1 = time.monotonic()
        out['startup_s'] = t1 - t0
        client = AsyncParameterClient(node, node_name)
        if not client.wait_for_services(timeout_sec=timeout_s):
            out['error'] = f'{node_name}/get_parameters not found in {timeout_s:g} s'
            return 1
        t2 = time.monotonic()
        out['discovery_s'] = t2 - t1
        future = client.get_parameters([_PROBE_PARAM])
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
        if not future.done() or future.result() is None:
            out['error'] = f'{node_name}/get_parameters: no answer in {timeout_s:g} s'
            return 1
        node.get_topic_names_and_types()
        t3 = time.monotonic()
        out.update(call_s=t3 - t2, total_s=t3 - t0, ok=True)
        return 0
    finally:
        print(json.dumps(out), flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def run_churn(participants: int, interval_s: float, node_name: str = 'mission',
              timeout_s: float = 20.0, env: Optional[Dict[str, str]] = None,
              progress: Optional[Callable[[int, int], None]] = None,
              stop: Optional[threading.Event] = None) -> Dict[str, object]:
    """Start the participants and wait for all of them; returns the summary (module doc).

    Args:
        participants: How many, >= 1.
        interval_s: Between two starts [s], >= 0.
        node_name: Node whose parameters each asks for (absolute, ``/uav1/mission``, for a
            vehicle in a namespace; the participants' own nodes have none).
        timeout_s: Each participant's limit for discovery and for the call [s], > 0.
        env: Environment of the participants (ROS_DOMAIN_ID, ...); None: this process's.
        progress: Called with (started, participants) after each start.
        stop: Set: start no more participants.

    Raises:
        ParameterError: A count, interval or timeout out of range.
    """
    from ..core.errors import ParameterError
    from ..core.metrics import percentiles
    if participants < 1:
        raise ParameterError(f'--participants must be >= 1, got {participants}')
    if not interval_s >= 0.0:
        raise ParameterError(f'--interval must be >= 0, got {interval_s}')
    if not timeout_s > 0.0:
        raise ParameterError(f'--timeout must be > 0, got {timeout_s}')
    child_env = dict(os.environ if env is None else env)
    child_env['PYTHONPATH'] = os.pathsep.join(
        [os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))]
        + [p for p in child_env.get('PYTHONPATH', '').split(os.pathsep) if p])
    results: List[Dict[str, object]] = []
    lock = threading.Lock()

    def run_one():
        t0, wall0 = time.monotonic(), time.time()
        p = subprocess.Popen(
            [sys.executable, '-m', _MODULE, '--child', node_name, str(timeout_s)],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=child_env)
        try:
            stdout, _ = p.communicate(timeout=2.0 * timeout_s + 60.0)
        except subprocess.TimeoutExpired:
            p.kill()
            stdout, _ = p.communicate()
        line = (stdout or '').strip().splitlines()[-1:] or ['{}']
        try:
            res = json.loads(line[0])
        except ValueError:
            res = {'ok': False, 'error': f'unreadable output: {line[0][:80]!r}'}
        if not res.get('ok') and 'error' not in res:
            res['error'] = f'exit status {p.returncode}'
        # Process start to exit, as a shell sees a ros2 command take.
        res['wall_s'] = time.monotonic() - t0
        res['span'] = [round(wall0, 3), round(time.time(), 3)]
        with lock:
            results.append(res)

    threads = []
    for i in range(participants):
        if stop is not None and stop.is_set():
            break
        threads.append(threading.Thread(target=run_one, daemon=True))
        threads[-1].start()
        if progress is not None:
            progress(i + 1, participants)
        if i + 1 < participants:
            if stop is not None:
                stop.wait(interval_s)
            else:
                time.sleep(interval_s)
    for t in threads:
        t.join()
    ok = [r for r in results if r.get('ok')]
    out: Dict[str, object] = {'participants': len(results), 'ok': len(ok),
                              'failed': len(results) - len(ok),
                              'errors': [r['error'] for r in results if not r.get('ok')][:5],
                              'spans': sorted(r['span'] for r in results)}
    for key in ('startup_s', 'discovery_s', 'call_s', 'total_s', 'wall_s'):
        out[key] = percentiles([r[key] for r in results if key in r], (50, 99))
    return out


def _cmd(args) -> int:
    from ..core.errors import ParameterError

    def progress(i, n):
        if not args.json:
            print(f'churn: participant {i}/{n} started', file=sys.stderr, flush=True)
    import signal
    stop = threading.Event()
    # SIGINT (Ctrl-C, or `slungload fly` at the end of a flight) starts no more
    # participants; those started finish and the summary is printed.
    old = signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        out = run_churn(args.participants, args.interval, args.node, args.timeout,
                        progress=progress, stop=stop)
    except ParameterError as exc:
        print(f'slungload churn: error: {exc}', file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGINT, old)
    if args.json:
        print(json.dumps(out))
    else:
        def fmt(d):
            return ' / '.join('-' if d[k] is None else f'{d[k]:.2f}'
                              for k in ('p50', 'p99', 'max'))
        print(f'participants {out["participants"]}: {out["ok"]} answered, {out["failed"]} '
              'failed')
        for key in ('startup_s', 'discovery_s', 'call_s', 'total_s', 'wall_s'):
            print(f'  {key:12s} p50 / p99 / max  {fmt(out[key])} s')
        for err in out['errors']:
            print(f'  failed: {err}')
    return 0 if out['failed'] == 0 else 1


def register(sub) -> None:
    p = sub.add_parser('churn', help='short-lived ROS participants joining a running graph '
                       '(what ros2 CLI commands do to it)')
    p.add_argument('--participants', type=int, default=20, metavar='N')
    p.add_argument('--interval', type=float, default=0.5, metavar='S',
                   help='seconds between two starts (default 0.5)')
    p.add_argument('--node', default='mission',
                   help='node whose get_parameters service each calls (default mission)')
    p.add_argument('--timeout', type=float, default=20.0, metavar='S',
                   help='limit for discovery and for the call, each (default 20 s)')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=_cmd)


if __name__ == '__main__':
    if sys.argv[1:2] == ['--child']:
        sys.exit(child_main(sys.argv[2:]))


def start_churn(participants: int, interval_s: float, namespace: str, domain: int) -> dict:
    """Start participants from now on (``fly --churn``); returns the handle
    :func:`end_churn` takes.

    They come from a ``slungload churn`` process of their own, as a user's shell would start
    ``ros2`` commands: none is a child of the harness, whose probe is in the graph too.
    """
    ns = namespace.strip('/')
    cmd = [sys.executable, '-m', 'slungload_ros.tools.cli', 'churn', '--participants',
           str(participants), '--interval', str(interval_s), '--node',
           f'/{ns}/mission' if ns else '/mission', '--json']
    return {'proc': subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=dict(os.environ, ROS_DOMAIN_ID=str(domain)),
                                     start_new_session=True)}


def end_churn(handle: dict) -> dict:
    """Stop starting participants, wait for those started; their summary (or the error)."""
    proc = handle['proc']
    # SIGINT ends the start loop; the participants already started finish on their own.
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=120.0)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
    try:
        return json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return {'error': f'slungload churn exited {proc.returncode}: {err.strip()[-300:]}'}
