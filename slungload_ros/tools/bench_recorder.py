"""`slungload bench recorder`: the recorder's cost at the graph's full rates, and what it kept.

A publisher process sends the recorder's default topics at the rates of a simulated flight
(:data:`STREAMS`: the counts of a ``slungload fly`` bag, messages of a flight's layout and
size), over UDP as the graph's processes do. The recorder runs as in a flight: its parameters
and scheduling from the config files, its bag in a temporary folder. The publisher starts
once every topic is matched, and over ``--seconds`` the recorder's process is sampled from
/proc:

* ``cpu_pct``: user + system time over wall time, in % of one core; split into the threads
  of the interpreter (its executor and writer thread) and the middleware's (``dds.*``);
* ``wakeups_per_s``: voluntary context switches of all its threads;
* ``us_per_msg``: its CPU time per message received.

Then the publisher stops and the recorder closes its bag: every message published must be in
it (``lost`` 0), or the command exits 1. Without the flight's other processes it shows the
recorder's own cost; ``bench graph`` shows it in a flight, beside the rest of the graph.
"""

import json
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Tuple

__all__ = ['STREAMS', 'run_recorder_bench', 'run', 'publish_main']

#: Topic -> (message kind, rate [Hz]) of the publisher: the default topics of
#: config/recorder.yaml with the rates of a simulated flight (about 1,520 msg/s).
STREAMS: Dict[str, Tuple[str, int]] = {
    'drone/attitude': ('imu', 500),
    'mocap/quad/pose': ('pose', 50),
    'mocap/load/pose': ('pose', 50),
    'estimator/state': ('state', 100),
    'estimator/odometry': ('odometry', 100),
    'estimator/swing': ('swing', 100),
    'control/attitude_thrust': ('command', 100),
    'control/solver': ('solver', 100),
    'sim/ground_truth': ('odometry', 100),
    'sim/ground_truth/load': ('odometry', 100),
    'sim/ground_truth/swing': ('swing', 100),
    'sim/ground_truth/status': ('solver', 100),
    'mission/heartbeat': ('text', 10),
    'drone/status': ('status', 10),
}
#: The publisher's tick [Hz] (the fastest stream).
_TICK_HZ = 500
#: After the match, before the first counted message [s]: the recorder's side of each match.
_SETTLE_S = 1.0


def _messages():
    """kind -> (message type, a message of a flight's layout)."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import String
    from ..io.msg_layout import COMMAND_NAMES, SOLVER_NAMES, STATE_FIELDS

    def joints(names):
        return JointState(name=list(names), position=[0.1] * len(names))
    swing = joints(['theta_l', 'phi_l'])
    swing.velocity = [0.0, 0.0]
    status = DiagnosticStatus(name='drone', hardware_id='udpin:127.0.0.1:14540',
                              message='armed, offboard',
                              values=[KeyValue(key=f'key_{i}', value='0.0') for i in range(8)])
    imu = Imu()
    imu.header.frame_id = 'base_link'
    return {'imu': (Imu, imu), 'pose': (PoseStamped, PoseStamped()),
            'state': (JointState, joints(STATE_FIELDS)), 'odometry': (Odometry, Odometry()),
            'swing': (JointState, swing), 'command': (JointState, joints(COMMAND_NAMES)),
            'solver': (JointState, joints(SOLVER_NAMES)), 'text': (String, String(data='Auto')),
            'status': (DiagnosticStatus, status)}


def publish_main(argv: Optional[List[str]] = None) -> int:
    """The publisher process: ``python -c ... publish_main() SECONDS``.

    Prints ``ready`` once every topic is matched, publishes for SECONDS and prints the JSON
    counts per topic.
    """
    import rclpy
    from rclpy.node import Node
    from ..io.dds_transport import apply_graph_dds_environment
    from ..nodes.qos import LATCHED, STREAM
    argv = sys.argv[1:] if argv is None else argv
    seconds = float(argv[0])
    apply_graph_dds_environment()
    rclpy.init(args=[])
    node = Node('bench_recorder_publisher')
    kinds = _messages()
    pubs = {}
    for topic, (kind, hz) in STREAMS.items():
        msg_type, msg = kinds[kind]
        qos = LATCHED if topic == 'drone/status' else STREAM
        pubs[topic] = (node.create_publisher(msg_type, topic, qos), msg, _TICK_HZ // hz)
    deadline = time.monotonic() + 60.0
    while any(p.get_subscription_count() == 0 for p, _m, _e in pubs.values()):
        if time.monotonic() > deadline:
            sys.stderr.write('bench recorder: the recorder did not subscribe within 60 s\n')
            return 1
        time.sleep(0.05)
    time.sleep(_SETTLE_S)
    print('ready', flush=True)
    counts = {t: 0 for t in pubs}
    period = 1.0 / _TICK_HZ
    start = time.monotonic()
    ticks = int(round(seconds * _TICK_HZ))
    for k in range(ticks):
        stamp = node.get_clock().now().to_msg()
        for topic, (pub, msg, every) in pubs.items():
            if k % every == 0:
                if hasattr(msg, 'header'):
                    msg.header.stamp = stamp
                pub.publish(msg)
                counts[topic] += 1
        delay = start + (k + 1) * period - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)
    print(json.dumps(counts), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _thread_cpu_s(pid: int) -> Tuple[float, float]:
    """(interpreter threads, middleware threads) CPU time of a process [s]."""
    from .bench_graph import read_stat
    py = dds = 0.0
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            name, cpu = read_stat(f'/proc/{pid}/task/{tid}/stat')
        except OSError:
            continue            # the thread ended since the listing
        if name.startswith('dds.'):
            dds += cpu
        else:
            py += cpu
    return py, dds


def _read_line(stream, timeout_s: float) -> str:
    ready, _, _ = select.select([stream], [], [], timeout_s)
    return stream.readline().strip() if ready else ''


def run_recorder_bench(seconds: float, domain_id: int, overrides: Optional[dict] = None,
                       files: Optional[List[str]] = None, log=None) -> dict:
    """Publisher and recorder, ``seconds`` of measurement; the figures (module docstring).

    Args:
        seconds: Measurement [s].
        domain_id: ROS_DOMAIN_ID of both processes.
        overrides: Recorder parameters over the config files (``--set``).
        files: Parameter files (default: the config folder's).
        log: Called with each progress line.

    Raises:
        SlungLoadError: A process failed or the publisher never got its subscriber.
    """
    from ..core.errors import SlungLoadError
    from ..io.bag import bag_info
    from .bench_graph import node_usage, sample_process
    from .graph import Graph, graph_specs
    say = log or (lambda text: None)
    work = tempfile.mkdtemp(prefix='slungload_bench_recorder_')
    bag = os.path.join(work, 'bag')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    specs = graph_specs(work, nodes=['recorder'], overrides={**(overrides or {}), 'output': bag},
                        files=files)
    graph = Graph(specs, work, env={'ROS_DOMAIN_ID': str(domain_id)})
    env = graph.environment()
    code = ('import sys; from slungload_ros.tools.bench_recorder import publish_main; '
            'sys.exit(publish_main())')
    pub = None
    try:
        graph.start()
        recorder = graph.procs[0].popen.pid
        pub = subprocess.Popen([sys.executable, '-c', code, f'{seconds:g}'], env=env,
                               stdout=subprocess.PIPE, text=True)
        say(f'bench recorder: waiting for the recorder to subscribe (logs in {work})')
        if _read_line(pub.stdout, 70.0) != 'ready':
            graph.check()
            raise SlungLoadError(f'bench recorder: the publisher did not start; see {work}')
        say(f'bench recorder: {sum(hz for _k, hz in STREAMS.values())} msg/s for '
            f'{seconds:g} s')
        t0, before, split0 = time.monotonic(), sample_process(recorder), _thread_cpu_s(recorder)
        counts_line = _read_line(pub.stdout, seconds + 30.0)
        after, split1 = sample_process(recorder), _thread_cpu_s(recorder)
        dt = time.monotonic() - t0
        if pub.wait(timeout=30.0) != 0 or not counts_line:
            raise SlungLoadError('bench recorder: the publisher failed')
        published = {'/' + t: n for t, n in json.loads(counts_line).items()}
        if before is None or after is None:
            raise SlungLoadError(f'bench recorder: the recorder exited; see {work}')
        time.sleep(0.5)                   # the last samples into the recorder's histories
        codes = graph.stop()
        if codes.get('recorder') not in (0, None):
            raise SlungLoadError(f'bench recorder: the recorder exited {codes["recorder"]}; '
                                 f'see {work}')
        written = {t.name: t.count for t in bag_info(bag).topics}
    finally:
        if pub is not None and pub.poll() is None:
            pub.send_signal(signal.SIGINT)
            pub.wait(timeout=10.0)
        graph.stop()
    usage = node_usage(before, after)
    total = sum(published.values())
    cpu_s = after.cpu_s - before.cpu_s
    lost = {t: n - written.get(t, 0) for t, n in published.items() if written.get(t, 0) < n}
    shutil.rmtree(work, ignore_errors=True)
    return {'seconds': round(dt, 2), 'msgs_per_s': round(total / dt, 1),
            'cpu_pct': usage['cpu_pct'],
            'interpreter_cpu_pct': round(100.0 * (split1[0] - split0[0]) / dt, 2),
            'middleware_cpu_pct': round(100.0 * (split1[1] - split0[1]) / dt, 2),
            'wakeups_per_s': usage['wakeups_per_s'],
            'us_per_msg': round(1e6 * cpu_s / total, 1) if total else None,
            'published': total, 'written': sum(min(written.get(t, 0), n)
                                               for t, n in published.items()),
            'lost': sum(lost.values()), 'lost_by_topic': lost}


def run(args) -> int:
    """``slungload bench recorder [--seconds S] [--json] [--domain-id ID] [--set K=V]``."""
    from ..core.errors import SlungLoadError
    from .common import parse_set
    seconds = 20.0 if args.seconds is None else float(args.seconds)
    domain = args.domain_id if args.domain_id is not None else int(
        os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    try:
        r = run_recorder_bench(seconds, domain, parse_set(getattr(args, 'set', None)),
                               getattr(args, 'config', None),
                               lambda text: print(text, file=sys.stderr, flush=True))
    except SlungLoadError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(r, indent=2))
    else:
        print(f'Recorder at the graph\'s full rates ({r["msgs_per_s"]:.0f} msg/s) over '
              f'{r["seconds"]:.1f} s:\n'
              f'  cpu {r["cpu_pct"]:.1f} % of one core (interpreter threads '
              f'{r["interpreter_cpu_pct"]:.1f} %, middleware threads '
              f'{r["middleware_cpu_pct"]:.1f} %), {r["wakeups_per_s"]:.0f} wake-ups/s, '
              f'{r["us_per_msg"]} us per message\n'
              f'  bag: {r["written"]} of {r["published"]} messages, {r["lost"]} lost')
    if r['lost']:
        print(f'error: the bag lacks {r["lost"]} published messages: {r["lost_by_topic"]}',
              file=sys.stderr)
        return 1
    return 0
