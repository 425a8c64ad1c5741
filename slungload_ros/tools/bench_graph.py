"""`slungload bench graph`: what the flying graph costs, beside the host's floor of the same run.

It measures the host floor (``bench host``) for ``--seconds``, flies the default mission as
``slungload fly --sim`` does (take-off, hover, the plan's legs), then measures the floor
again. Over the Auto phase (from the ``mission/automatic`` call until the plan has finished,
before the land call) it samples, per process of the graph:

* ``cpu_pct``: user + system CPU time over wall time, in % of one core, the process and its
  children together (``/proc/<pid>/stat``);
* ``wakeups_per_s``: voluntary context switches of all its threads (a thread that waited and
  was woken), per second (``/proc/<pid>/task/*/status``);
* ``msgs_out_per_s`` / ``msgs_in_per_s``: the DDS messages of the topics it publishes / it
  subscribes to (the graph's own introspection), counted in the flight's bag (the recorder's
  topics, config/recorder.yaml), plus the UDP datagrams of the two bridges (their
  /diagnostics counters: NatNet frames in; MAVLink datagrams in, setpoints out). A topic with
  several publishers (``/diagnostics``) is shared among them equally. ``bag_kept_pct``
  says how many of the estimates that the harness's probe saw the bag holds: a recorder that
  fell behind makes every rate short by as much. Both read best effort: above 100 % the
  probe missed estimates the bag holds.

The latency (the simulator's samples, frame sent to setpoint received) and the control period
(the controller's publish times) are taken over the same window. The ratios compare them with
the floors: latency p99 minus the floors' p99 (the larger of the two runs), latency p50 over the
floors' p50, and each node's CPU per message handled.

``--profile DIR`` also samples every process with py-spy (``pip install py-spy``, the
``bench`` extra) over the same window: ``py-spy record --nonblocking --format raw`` at 100 Hz,
idle threads left out, so that a function's share of the samples is its share of the
process's CPU. The samplers are time-shared, ahead of other time-shared work
(:data:`PROFILER_NICE`). Real time, under or over the mission, seven of them took the CPU
that the graph needed on two cores: the mission landed (link loss, station stall). On a
station that the graph already keeps busy they take fewer samples than 100 a second; the
figures give each process's count.
The raw stacks stay in DIR (one ``NAME.txt`` per process, for a flame graph or speedscope),
and the figures give each process's functions with the most samples of their own
(``profile``).

A benchmark, not a test: its figures depend on the machine; CI runs it short and checks only
that it reports.
"""

import argparse
import contextlib
import io
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

from ..core.metrics import percentiles
from ..core.registry import CHAIN_NODES

__all__ = ['ProcessSample', 'sample_process', 'read_stat', 'node_usage', 'run_graph_bench',
           'run']

#: Niceness of the py-spy samplers: time-shared, ahead of the station's other work.
PROFILER_NICE = -5
_TICKS = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100


@dataclass(frozen=True)
class ProcessSample:
    """CPU time [s] and voluntary context switches of a process tree at one instant.

    Attributes:
        t: Wall time of the sample [s] (``time.monotonic()``).
        cpu_s: User + system time of the process and its descendants [s].
        wakeups: Voluntary context switches summed over all their threads.
    """

    t: float
    cpu_s: float
    wakeups: int


def _children() -> Dict[int, List[int]]:
    out: Dict[int, List[int]] = {}
    for name in os.listdir('/proc'):
        if not name.isdigit():
            continue
        try:
            with open(f'/proc/{name}/stat') as f:
                ppid = int(f.read().rsplit(')', 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        out.setdefault(ppid, []).append(int(name))
    return out


def _tree(pid: int) -> List[int]:
    kids, todo, seen = _children(), [pid], []
    while todo:
        p = todo.pop()
        seen.append(p)
        todo.extend(kids.get(p, []))
    return seen


def read_stat(path: str) -> Tuple[str, float]:
    """(command name, user + system CPU time [s]) of a ``/proc`` stat file (a process's or
    a thread's, ``/proc/<pid>/task/<tid>/stat``)."""
    with open(path) as f:
        text = f.read()
    head, tail = text.rsplit(')', 1)
    fields = tail.split()
    # utime and stime are fields 14 and 15 of stat(5), 12 and 13 after the command name.
    return head.split('(', 1)[1], (int(fields[11]) + int(fields[12])) / _TICKS


def _cpu_s(pid: int) -> float:
    return read_stat(f'/proc/{pid}/stat')[1]


def _wakeups(pid: int) -> int:
    total = 0
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{tid}/status') as f:
                for line in f:
                    if line.startswith('voluntary_ctxt_switches:'):
                        total += int(line.split()[1])
        except OSError:
            continue            # the thread ended since the listing
    return total


def sample_process(pid: int) -> Optional[ProcessSample]:
    """A :class:`ProcessSample` of ``pid`` and its descendants (None once it has exited)."""
    cpu, wake, alive = 0.0, 0, False
    for p in _tree(pid):
        try:
            cpu += _cpu_s(p)
            wake += _wakeups(p)
            alive = True
        except (OSError, IndexError, ValueError):
            continue
    return ProcessSample(time.monotonic(), cpu, wake) if alive else None


def node_usage(before: ProcessSample, after: ProcessSample) -> Dict[str, float]:
    """``{"cpu_pct", "wakeups_per_s"}`` between two samples of one process."""
    dt = max(after.t - before.t, 1e-9)
    return {'cpu_pct': round(100.0 * (after.cpu_s - before.cpu_s) / dt, 2),
            'wakeups_per_s': round((after.wakeups - before.wakeups) / dt, 1)}


def _counter(values: Dict[str, Dict[str, str]], key: str) -> Optional[int]:
    for kv in values.values():
        if key in kv:
            try:
                return int(float(kv[key]))
            except ValueError:
                return None
    return None


class _Watch:
    """fly's watch: samples the processes, the topics and the bridges' counters over Auto."""

    UDP_COUNTERS = {'mocap_bridge': (('frames_total',), ()),
                    'drone_bridge': (('rx_datagrams',), ('tx_setpoints',)),
                    'chain': (('frames_total', 'rx_datagrams'), ('tx_setpoints',))}

    def __init__(self, namespace: str, profile_dir: Optional[str] = None):
        self.profile_dir = profile_dir
        self.profilers: Dict[str, subprocess.Popen] = {}
        self.ns = '/' + namespace.strip('/') if namespace.strip('/') else '/'
        self.start: Dict[str, ProcessSample] = {}
        self.end: Dict[str, ProcessSample] = {}
        self.topics: Dict[str, Dict[str, List[str]]] = {}
        self.counters: List[Dict[str, Dict[str, str]]] = []
        self.window: List[float] = []           # wall times (time.time()) of auto, done
        self.record = None
        self.summary: Optional[dict] = None

    def auto(self, graph, probe) -> None:
        self.window = [time.time()]
        self.counters = [dict(probe.snapshot().diagnostic_values)]
        for p in graph.procs:
            s = sample_process(p.popen.pid)
            if s is not None:
                self.start[p.name] = s
        if self.profile_dir:
            self.profilers = start_profilers(graph.procs, self.profile_dir)
        node = probe.node
        for p in graph.procs:
            # The composed chain's process holds four nodes; what they pass to each other
            # in the process is no DDS traffic (nodes/intra.py) and is not counted.
            names = CHAIN_NODES if p.name == 'chain' else (p.name,)
            pubs, subs = set(), set()
            for name in names:
                try:
                    pubs.update(t for t, _ in
                                node.get_publisher_names_and_types_by_node(name, self.ns))
                    subs.update(t for t, _ in
                                node.get_subscriber_names_and_types_by_node(name, self.ns))
                except Exception:  # noqa: BLE001 - a node not (yet) in the graph: no topics
                    pass
            self.topics[p.name] = {'out': sorted(pubs), 'in': sorted(subs)}

    def done(self, graph, probe) -> None:
        stop_profilers(self.profilers)
        for p in graph.procs:
            s = sample_process(p.popen.pid)
            if s is not None:
                self.end[p.name] = s
        self.window.append(time.time())
        self.record = probe.snapshot()
        self.counters.append(dict(self.record.diagnostic_values))

    def flight_summary(self, summary: dict) -> None:
        self.summary = summary

    def udp(self, name: str) -> Dict[str, float]:
        """Datagrams per second in and out of a bridge over the window (0 for the others)."""
        keys_in, keys_out = self.UDP_COUNTERS.get(name, ((), ()))
        dt = max(self.window[1] - self.window[0], 1e-9) if len(self.window) == 2 else None
        out = {'in': 0.0, 'out': 0.0}
        if dt is None or len(self.counters) != 2:
            return out
        for side, keys in (('in', keys_in), ('out', keys_out)):
            for k in keys:
                a, b = _counter(self.counters[0], k), _counter(self.counters[1], k)
                if a is not None and b is not None:
                    out[side] += (b - a) / dt
        return out


def py_spy() -> Optional[str]:
    """The py-spy executable beside this interpreter or on PATH (None without one)."""
    here = os.path.join(os.path.dirname(sys.executable), 'py-spy')
    return here if os.access(here, os.X_OK) else shutil.which('py-spy')


def start_profilers(procs, out_dir: str) -> Dict[str, subprocess.Popen]:
    """One ``py-spy record`` per process, writing ``out_dir/NAME.txt`` (raw stacks)."""
    exe = py_spy()
    os.makedirs(out_dir, exist_ok=True)
    out = {}
    for p in procs:
        cmd = [exe, 'record', '--pid', str(p.popen.pid), '--rate', '100', '--format', 'raw',
               '--nonblocking', '--output', os.path.join(out_dir, f'{p.name}.txt')]
        out[p.name] = subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                       stderr=open(os.path.join(out_dir, f'{p.name}.err'), 'w'),
                                       preexec_fn=_above_time_sharing)
    return out


def _above_time_sharing() -> None:
    # Without permission the sampler keeps nice 0, and its figures say less: its .err file
    # (stderr, in the child before py-spy starts) says so.
    try:
        os.setpriority(os.PRIO_PROCESS, 0, PROFILER_NICE)
    except OSError as exc:
        sys.stderr.write(f'bench graph: sampler at nice 0, nice {PROFILER_NICE} refused: '
                         f'{exc.strerror or exc}\n')


def stop_profilers(profilers: Dict[str, subprocess.Popen], timeout_s: float = 30.0) -> None:
    """Ctrl-C each py-spy (it then writes its file) and wait for it."""
    for pr in profilers.values():
        if pr.poll() is None:
            pr.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout_s
    for pr in profilers.values():
        try:
            pr.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pr.kill()
            pr.wait()


def top_functions(raw_path: str, n: int = 8) -> Dict[str, object]:
    """The functions with the most samples of their own in a py-spy raw file.

    Each line of the file is a stack, outermost frame first, ``;``-separated, then its
    sample count; a frame is ``function (file:line)``, which is aggregated per function and
    file.

    Returns:
        ``{"samples": total, "top_self": [[function, % of samples], ...]}``.
    """
    counts: Dict[str, int] = {}
    total = 0
    with open(raw_path) as f:
        for line in f:
            stack, _, count = line.rstrip('\n').rpartition(' ')
            if not stack or not count.isdigit():
                continue
            frame = stack.split(';')[-1]
            name, _, where = frame.partition(' (')
            where = where.rstrip(')').rsplit(':', 1)[0]
            where = '/'.join(where.split('/')[-2:])
            key = f'{name} ({where})' if where else name
            counts[key] = counts.get(key, 0) + int(count)
            total += int(count)
    top = sorted(counts.items(), key=lambda kv: -kv[1])[:n]
    return {'samples': total,
            'top_self': [[k, round(100.0 * v / total, 1)] for k, v in top] if total else []}


def _topic_rates(times: Dict[str, List[int]], lo: float, hi: float) -> Dict[str, float]:
    dt = max(hi - lo, 1e-9)
    lo_ns, hi_ns = int(lo * 1e9), int(hi * 1e9)
    return {t: sum(1 for x in ts if lo_ns <= x <= hi_ns) / dt for t, ts in times.items()}


def node_rates(topics: Dict[str, Dict[str, List[str]]],
               rates: Dict[str, float]) -> Dict[str, Dict[str, float]]:
    """DDS messages per second in and out of each node, from its topics and their rates.

    Args:
        topics: node -> {"out": topics it publishes, "in": topics it subscribes to}.
        rates: topic -> messages per second (topics absent here count 0).

    Returns:
        node -> {"in", "out"} [1/s]. A topic's rate is shared equally among its publishers.
    """
    writers: Dict[str, int] = {}
    for t in topics.values():
        for name in t['out']:
            writers[name] = writers.get(name, 0) + 1
    out = {}
    for node, t in topics.items():
        sent = sum(rates.get(name, 0.0) / writers[name] for name in t['out'])
        got = sum(rates.get(name, 0.0) for name in t['in'])
        out[node] = {'in': got, 'out': sent}
    return out


def _floor(rate_hz: float, seconds: float, label: str) -> dict:
    """``bench host --json`` in a process of its own.

    Its sender takes the simulator's real-time policy for the process that runs it; the
    graph started after it from this process would inherit that policy from birth.
    """
    import json
    import subprocess
    from ..core.errors import SlungLoadError
    print(f'bench graph: host floor {label} ({seconds:g} s)', file=sys.stderr, flush=True)
    cmd = [sys.executable, '-m', 'slungload_ros.tools.cli', 'bench', 'host', '--json',
           '--seconds', f'{seconds:g}', '--rate', f'{rate_hz:g}']
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 120.0)
    if proc.returncode != 0:
        raise SlungLoadError(f'bench graph: bench host {label} failed: '
                             f'{proc.stderr.strip()[-500:]}')
    return json.loads(proc.stdout)


def _fly_args(args, log_dir: str) -> argparse.Namespace:
    from . import fly_cmd
    parser = argparse.ArgumentParser(prog='slungload')
    fly_cmd.register(parser.add_subparsers())
    argv = ['fly', '--sim', '--log-dir', log_dir, '--ns', args.ns]
    if args.domain_id is not None:
        argv += ['--domain-id', str(args.domain_id)]
    if args.port_offset:
        argv += ['--port-offset', str(args.port_offset)]
    if args.controller:
        argv += ['--controller', args.controller]
    if args.plan:
        argv += ['--plan', args.plan]
    if getattr(args, 'compose', False):
        argv += ['--compose']
    return parser.parse_args(argv)


def run_graph_bench(args) -> dict:
    """Floor, flight, floor; returns the figures of ``bench graph --json`` (module docstring).

    Raises:
        SlungLoadError: The flight failed (its reason).
    """
    import tempfile
    from ..core.errors import SlungLoadError
    from ..io.bag import message_times
    from . import fly_cmd
    seconds = 10.0 if args.seconds is None else args.seconds
    before = _floor(args.rate, seconds, 'before the flight')
    log_dir = tempfile.mkdtemp(prefix='slungload_bench_graph_')
    profile = getattr(args, 'profile', None)
    if profile and py_spy() is None:
        raise SlungLoadError('bench graph --profile: py-spy is not installed (pip install '
                             'py-spy, or the bench extra: pip install .[bench])')
    watch = _Watch(args.ns, profile)
    fargs = _fly_args(args, log_dir)
    print(f'bench graph: flying (logs in {log_dir})', file=sys.stderr, flush=True)
    with contextlib.redirect_stdout(io.StringIO()):
        rc = fly_cmd.run(fargs, watch=watch)
    if rc != 0 or watch.summary is None or len(watch.window) != 2:
        raise SlungLoadError(f'bench graph: the flight failed (slungload fly exit {rc}); see '
                             f'the logs in {log_dir}')
    after = _floor(args.rate, seconds, 'after the flight')
    lo, hi = watch.window
    rec = watch.record
    lat = [x for t, x in rec.sim_latency_s if lo <= t <= hi]
    periods = [b - a for a, b in zip(rec.command_times, rec.command_times[1:])
               if lo <= a and b <= hi]
    bag = watch.summary.get('bag') or os.path.join(log_dir, 'bag')
    times = message_times(bag)
    rates = _topic_rates(times, lo, hi)
    # The bag is the message count: what the recorder missed (a starved recorder on a busy
    # station) is missing from the rates too. The probe's own record of the estimates says
    # how much of it the bag kept.
    prefix = '/' + args.ns.strip('/') if args.ns.strip('/') else ''
    seen = sum(1 for t in rec.estimate_times if lo <= t <= hi)
    kept = sum(1 for t in times.get(f'{prefix}/estimator/state', [])
               if lo * 1e9 <= t <= hi * 1e9)
    dds = node_rates(watch.topics, rates)
    nodes = {}
    for name, s0 in watch.start.items():
        s1 = watch.end.get(name)
        if s1 is None:
            continue
        use = node_usage(s0, s1)
        udp = watch.udp(name)
        d = dds.get(name, {'in': 0.0, 'out': 0.0})
        use['msgs_in_per_s'] = round(d['in'] + udp['in'], 1)
        use['msgs_out_per_s'] = round(d['out'] + udp['out'], 1)
        handled = use['msgs_in_per_s'] + use['msgs_out_per_s']
        # CPU time per message handled [us]: 1 % of a core is 10 ms per second.
        use['cpu_us_per_msg'] = round(1e4 * use['cpu_pct'] / handled, 1) if handled else None
        nodes[name] = use
    latency = {k.replace('.', '_'): None if v is None else round(v * 1e3, 3)
               for k, v in percentiles(lat, (50, 99, 99.9)).items()}
    period = {k: None if v is None else round(v * 1e3, 3)
              for k, v in percentiles(periods, (50, 99)).items()}
    floor_p99 = max(f['chain_latency_ms']['p99'] for f in (before, after)
                    if f['chain_latency_ms']['p99'] is not None)
    floor_p50 = max(f['chain_latency_ms']['p50'] for f in (before, after)
                    if f['chain_latency_ms']['p50'] is not None)
    chain = [n for n in nodes if n not in ('sim', 'recorder')]
    return {
        'latency_ms': {'p50': latency['p50'], 'p99': latency['p99'],
                       'p99_9': latency['p99_9'], 'max': latency['max'], 'n': len(lat)},
        'control_period_ms': {'p50': period['p50'], 'p99': period['p99'],
                              'max': period['max']},
        'floor': {'before': before, 'after': after},
        'nodes': nodes,
        'chain_cpu_pct': round(sum(nodes[n]['cpu_pct'] for n in chain), 2),
        'ratios': {
            'latency_p99_minus_floor_p99_ms': None if latency['p99'] is None else round(
                latency['p99'] - floor_p99, 3),
            'latency_p50_over_floor_p50': None if latency['p50'] is None else round(
                latency['p50'] / floor_p50, 2),
        },
        'window_s': round(hi - lo, 2),
        'profile': {name: top_functions(os.path.join(profile, f'{name}.txt'))
                    for name in watch.profilers
                    if os.path.isfile(os.path.join(profile, f'{name}.txt'))} if profile else None,
        'bag_kept_pct': round(100.0 * kept / seen, 1) if seen else None,
        'flight': {k: watch.summary.get(k) for k in ('success', 'delivery_error_m',
                                                     'max_swing_transport_deg')},
        'log_dir': log_dir,
    }


def _print(r: dict) -> None:
    def pc(d, keys):
        return ' / '.join('-' if d.get(k) is None else f'{d[k]:.2f}' for k in keys)
    print(f'Graph over Auto ({r["window_s"]:g} s), beside the host floor of this run:')
    lat = pc(r['latency_ms'], ('p50', 'p99', 'p99_9', 'max'))
    print(f'  latency p50 / p99 / p99.9 / max   {lat} ms  ({r["latency_ms"]["n"]} frames)')
    print(f'  control period p50 / p99 / max    '
          f'{pc(r["control_period_ms"], ("p50", "p99", "max"))} ms')
    for side in ('before', 'after'):
        f = r['floor'][side]
        chain = pc(f['chain_latency_ms'], ('p50', 'p99', 'p99.9'))
        print(f'  floor {side:6s} chain p50 / p99 / p99.9 {chain} ms, timer p99 '
              f'{pc(f["timer_period_ms"], ("p99",))} ms')
    ra = r['ratios']
    print(f'  latency p99 - floor p99           {ra["latency_p99_minus_floor_p99_ms"]} ms')
    print(f'  latency p50 / floor p50           {ra["latency_p50_over_floor_p50"]}')
    print(f'  {"node":14s} {"cpu %":>7s} {"wake/s":>8s} {"in/s":>8s} {"out/s":>8s} '
          f'{"us/msg":>8s}')
    for name, n in sorted(r['nodes'].items(), key=lambda kv: -kv[1]['cpu_pct']):
        per = '-' if n['cpu_us_per_msg'] is None else f'{n["cpu_us_per_msg"]:.1f}'
        print(f'  {name:14s} {n["cpu_pct"]:7.1f} {n["wakeups_per_s"]:8.0f} '
              f'{n["msgs_in_per_s"]:8.1f} {n["msgs_out_per_s"]:8.1f} {per:>8s}')
    print(f'  chain (all but sim and recorder): {r["chain_cpu_pct"]:.1f} % of one core')
    kept = r['bag_kept_pct']
    if kept is not None and kept < 99.0:
        print(f'  the bag kept {kept:g} % of the estimates the probe saw: the message rates '
              'above are short by as much (the recorder fell behind)')
    for name, prof in sorted((r.get('profile') or {}).items()):
        print(f'  profile {name} ({prof["samples"]} samples at 100 Hz):')
        for func, pct in prof['top_self'][:5]:
            print(f'    {pct:5.1f} %  {func}')
    print(f'  flight: {r["flight"]}; logs in {r["log_dir"]}')


def run(args) -> int:
    """``slungload bench graph``: print the figures (``--json``: as JSON)."""
    from ..core.errors import SlungLoadError
    from .common import emit_json
    try:
        r = run_graph_bench(args)
    except SlungLoadError as exc:
        print(str(exc), file=sys.stderr)
        return 1
    if args.json:
        emit_json(r)
    else:
        _print(r)
    return 0
