"""`slungload bench host`: the timing floor of this machine, the graph's hops with no work.

``slungload fly`` reports two timing figures (docs/design.md, "Node graph timing"): the
latency from a mocap frame leaving the simulator to the first command computed from it
arriving back, and the controller's period. Both include whatever the machine does to the
processes, not only what the graph does. This benchmark measures that part alone:

* timer: the simulator's role, a process at the simulator's scheduling that wakes at
  ``--rate`` (100 Hz) on absolute deadlines and sends one datagram each time; its period
  is the floor of the control period (the controller runs on each estimate, the estimator
  on each frame);
* chain: the four processes of the flight's latency path (mocap bridge, estimator,
  controller, drone bridge) as relays that do nothing but pass each sample on, over the
  same transports with the same QoS and message types: UDP in, three DDS hops
  (PoseStamped, JointState, JointState, ``STREAM`` QoS), UDP out. The round trip of each
  datagram, from just before its send to the kernel's receive stamp on the way back (as the
  simulator measures a frame's latency), is the floor of the flight's latency.

Each relay applies the scheduling of its node (config/scheduling.yaml, SCHED_FIFO 50 for the
chain and 40 for the simulator), so what remains is the machine: its scheduler, its timer
and, on a virtual machine, the hypervisor's pauses of the guest. When this floor's p99 is
above a target, no implementation of the graph meets that target on this machine.

The relays run as separate processes under a unique topic prefix, so the benchmark can run
beside a flying graph (it then measures that load too) without crosstalk; they are stopped,
and waited for, before the command returns.
"""

from dataclasses import dataclass, field
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..core.errors import ParameterError, SlungLoadError
from ..core.metrics import percentiles
from ..links.deadlines import next_deadline
from ..links.rx_timestamps import enable_rx_timestamps, recv_stamped

__all__ = ['HostFloor', 'TimingSamples', 'summarize', 'measure_floor',
           'floor_from_config', 'plot_floor', 'run_host', 'relay_main', 'RELAY_ROLES']

#: The relays of the chain, in order, named after the node whose hop each one stands in for.
RELAY_ROLES = ('mocap_bridge', 'estimator', 'controller', 'drone_bridge')
_PACKET = struct.Struct('<Qd')      # sequence number, send time [s] (wall clock)
_PERCENTILES = (50, 99, 99.9)


def summarize(samples_s: Sequence[float], limit_ms: Optional[float] = None) -> Dict[str, float]:
    """Percentiles of ``samples_s`` [s] in milliseconds.

    Returns:
        ``{'n', 'p50', 'p99', 'p99.9', 'max'}`` [ms], and ``'over_limit'``, the fraction of
        samples above ``limit_ms`` (when given). An empty input gives ``n`` 0 and None
        figures, never zeros that would read as a perfect machine.
    """
    s = np.asarray(samples_s, dtype=float) * 1e3
    if s.ndim != 1:
        raise ParameterError(f'summarize: expected a 1-D sequence, got shape {s.shape}')
    out: Dict[str, Optional[float]] = {'n': int(s.size)}
    out.update((k, None if v is None else round(v, 3))
               for k, v in percentiles(s, _PERCENTILES).items())
    if limit_ms is not None:
        out['over_limit'] = round(float(np.mean(s > limit_ms)), 5) if s.size else None
    return out


@dataclass
class TimingSamples:
    """What the sender saw, on the wall clock (``time.time()``) as the simulator times [s].

    Attributes:
        sent: Send time of each datagram, by sequence number.
        received: First arrival time of each datagram that came back, by sequence number:
            the kernel's receive stamp, so the sender's own wake-up is not in the figure.
        duplicates: Datagrams that came back more than once (a relay fault: never expected).
        malformed: Datagrams of the wrong size on the return socket (ignored, counted).
    """

    sent: Dict[int, float] = field(default_factory=dict)
    received: Dict[int, float] = field(default_factory=dict)
    duplicates: int = 0
    malformed: int = 0

    def periods(self) -> List[float]:
        """Intervals between consecutive sends [s]."""
        times = [self.sent[k] for k in sorted(self.sent)]
        return list(np.diff(times)) if len(times) > 1 else []

    def latencies(self) -> List[float]:
        """Round trip of each datagram that came back [s]."""
        return [self.received[k] - self.sent[k] for k in sorted(self.received)
                if k in self.sent]

    def lost(self) -> int:
        """Datagrams sent that never came back."""
        return sum(1 for k in self.sent if k not in self.received)


@dataclass(frozen=True)
class HostFloor:
    """The parameters of one measurement.

    Attributes:
        rate_hz: Send rate (the mocap frame rate) [Hz], 1..1000.
        seconds: Measured duration [s] after the warm-up, > 0.
        warmup_s: Sends before the measurement starts [s] (DDS discovery, page faults), >= 0.
        chain_policy / chain_priority: Scheduling of the relays (the chain nodes').
        sim_policy / sim_priority: Scheduling of the sender (the simulator's).
    """

    rate_hz: float = 100.0
    seconds: float = 30.0
    warmup_s: float = 2.0
    chain_policy: str = 'fifo'
    chain_priority: int = 50
    sim_policy: str = 'fifo'
    sim_priority: int = 40

    def __post_init__(self):
        if not 1.0 <= self.rate_hz <= 1000.0:
            raise ParameterError(f'--rate: {self.rate_hz} Hz is outside 1..1000')
        if not self.seconds > 0.0:
            raise ParameterError(f'--seconds: {self.seconds} s must be > 0')
        if not self.warmup_s >= 0.0:
            raise ParameterError(f'warm-up: {self.warmup_s} s must be >= 0')
        from ..io.scheduling import SchedulingRequest
        SchedulingRequest(policy=self.chain_policy, priority=self.chain_priority)
        SchedulingRequest(policy=self.sim_policy, priority=self.sim_priority)


def _schedule(policy: str, priority: int) -> str:
    """Apply a scheduling request to this process; return the line the nodes log."""
    from ..io.scheduling import SchedulingRequest, apply_scheduling
    return apply_scheduling(SchedulingRequest(policy=policy, priority=priority)).summary()


def relay_main(argv: Optional[Sequence[str]] = None) -> int:
    """One relay process: ``python -m slungload_ros.tools.host_floor INDEX PREFIX IN OUT ...``.

    Relay 0 reads UDP datagrams from port IN (0: any; the port is reported) and publishes
    PoseStamped; relays 1 and 2 republish as JointState; relay 3 sends each sample as a UDP
    datagram to port OUT. Prints ``ready <port>`` once its endpoints exist.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    index, prefix, port_in, port_out = int(args[0]), args[1], int(args[2]), int(args[3])
    policy, priority = args[4], int(args[5])
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from ..nodes.qos import STREAM

    from ..io.dds_transport import apply_graph_dds_environment
    apply_graph_dds_environment()        # the transport the graph's chain uses
    rclpy.init()
    node = rclpy.create_node(f'host_floor_{RELAY_ROLES[index]}', namespace=prefix)
    line = _schedule(policy, priority)
    topic = [f'hop{i}' for i in range(1, 4)]
    udp = None
    port = 0

    def as_joint_state(seq: float, sent: float):
        msg = JointState()
        # 17 states + the send time, the size of estimator/state.
        msg.position = [seq, sent] + [0.0] * 16
        return msg

    if index == 0:
        pub = node.create_publisher(PoseStamped, topic[0], STREAM)
        udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        udp.bind(('127.0.0.1', port_in))
        udp.settimeout(0.2)     # so that a shutdown is seen without a datagram
        port = udp.getsockname()[1]
    elif index in (1, 2):
        pub = node.create_publisher(JointState, topic[index], STREAM)
        if index == 1:
            def on_pose(msg):
                pub.publish(as_joint_state(msg.pose.position.x, msg.pose.position.y))
            node.create_subscription(PoseStamped, topic[0], on_pose, STREAM)
        else:
            def on_state(msg):
                pub.publish(as_joint_state(msg.position[0], msg.position[1]))
            node.create_subscription(JointState, topic[1], on_state, STREAM)
    else:
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

        def on_command(msg):
            out.sendto(_PACKET.pack(int(msg.position[0]), msg.position[1]),
                       ('127.0.0.1', port_out))
        node.create_subscription(JointState, topic[2], on_command, STREAM)
    print(f'ready {port} {line}', flush=True)
    try:
        if udp is not None:
            # The mocap bridge's reader thread: a blocking read, publish on arrival.
            while rclpy.ok():
                try:
                    data = udp.recv(64)
                except socket.timeout:
                    continue
                if len(data) == _PACKET.size:
                    seq, sent = _PACKET.unpack(data)
                    msg = PoseStamped()
                    msg.pose.position.x, msg.pose.position.y = float(seq), sent
                    pub.publish(msg)
        else:
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _start_relays(prefix: str, port_back: int, floor: HostFloor) -> List[subprocess.Popen]:
    procs: List[subprocess.Popen] = []
    for index in reversed(range(len(RELAY_ROLES))):
        # stderr to a file: a pipe nobody reads would block a relay that logs a lot.
        log = tempfile.TemporaryFile(mode='w+')
        proc = subprocess.Popen(
            [sys.executable, '-m', 'slungload_ros.tools.host_floor', str(index), prefix, '0',
             str(port_back), floor.chain_policy, str(floor.chain_priority)],
            stdout=subprocess.PIPE, stderr=log, text=True, start_new_session=True)
        proc.log_file = log
        procs.insert(0, proc)
    return procs


def _stop_relays(procs: Sequence[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        p.stdout.close()
        p.log_file.close()


def _stderr_tail(p: subprocess.Popen, chars: int = 800) -> str:
    p.log_file.seek(0)
    return p.log_file.read()[-chars:]


def _read_ready(procs: Sequence[subprocess.Popen], timeout_s: float) -> List[str]:
    lines = []
    deadline = time.monotonic() + timeout_s
    for role, p in zip(RELAY_ROLES, procs):
        holder: List[str] = []
        reader = threading.Thread(target=lambda: holder.append(p.stdout.readline()),
                                  daemon=True)
        reader.start()
        reader.join(max(deadline - time.monotonic(), 0.0))
        if not holder or not holder[0].startswith('ready'):
            err = '' if p.poll() is None else _stderr_tail(p)
            raise SlungLoadError(f'host floor: the {role} relay did not start within '
                                 f'{timeout_s:.0f} s{": " + err if err else ""}')
        lines.append(holder[0].strip())
    return lines


def measure_floor(floor: HostFloor, progress=None) -> Tuple[Dict[str, object], TimingSamples]:
    """Run the timer and the chain; returns the figures (module docstring) and the samples.

    Raises:
        SlungLoadError: A relay did not start, or no datagram came back through the chain
            within 20 s (DDS discovery failed, e.g. a firewalled loopback).
    """
    back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    back.bind(('127.0.0.1', 0))
    back.settimeout(0.2)
    stamped = enable_rx_timestamps(back)
    prefix = f'host_floor_{os.getpid()}_{int(time.time() * 1e3) % 100000}'
    procs = _start_relays(prefix, back.getsockname()[1], floor)
    samples = TimingSamples()
    stop = threading.Event()

    def receive():
        while not stop.is_set():
            try:
                data, _addr, now = recv_stamped(back, 64, stamped)
            except socket.timeout:
                continue
            if len(data) != _PACKET.size:
                samples.malformed += 1
                continue
            seq = _PACKET.unpack(data)[0]
            if seq in samples.received:
                samples.duplicates += 1
            else:
                samples.received[seq] = now

    try:
        ready = _read_ready(procs, 30.0)
        port_in = int(ready[0].split()[1])
        sched = {'sender': _schedule(floor.sim_policy, floor.sim_priority)}
        sched.update({role: line.split(' ', 2)[2] for role, line in zip(RELAY_ROLES, ready)})
        receiver = threading.Thread(target=receive, daemon=True)
        receiver.start()
        out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        target = ('127.0.0.1', port_in)
        # Discovery: probe (sequence numbers from 2**40, kept out of the figures) until one
        # comes back through all three DDS hops.
        probe, deadline = 2 ** 40, time.monotonic() + 20.0
        while not samples.received:
            if time.monotonic() > deadline:
                raise SlungLoadError('host floor: nothing came back through the relay chain '
                                     'in 20 s (DDS discovery on loopback failed?)')
            dead = [r for r, p in zip(RELAY_ROLES, procs) if p.poll() is not None]
            if dead:
                raise SlungLoadError(f'host floor: the {dead[0]} relay exited')
            out.sendto(_PACKET.pack(probe, time.time()), target)
            probe += 1
            time.sleep(0.05)
        period = 1.0 / floor.rate_hz
        n_warm = int(round(floor.warmup_s * floor.rate_hz))
        n = n_warm + int(round(floor.seconds * floor.rate_hz))
        nxt = None
        for seq in range(n):
            nxt = next_deadline(nxt, period, time.monotonic())
            while True:
                delay = nxt - time.monotonic()
                if delay <= 0.0:
                    break
                time.sleep(delay)
            # Stamped just before the send, as the simulator stamps a frame.
            now = time.time()
            out.sendto(_PACKET.pack(seq, now), target)
            if seq >= n_warm:
                samples.sent[seq] = now
            if progress is not None and seq % 50 == 0:
                progress(seq / n)
        if progress is not None:
            progress(1.0)
        # The last datagrams' round trip: wait until the echoes stop (a paused relay may
        # still hold some), 3 s at most.
        settle = time.monotonic() + 3.0
        count, quiet_since = len(samples.received), time.monotonic()
        while time.monotonic() < settle and time.monotonic() - quiet_since < 0.5:
            time.sleep(0.05)
            if len(samples.received) != count:
                count, quiet_since = len(samples.received), time.monotonic()
    finally:
        stop.set()
        _stop_relays(procs)
        back.close()
    # The probes and the warm-up sends are not in samples.sent: drop their echoes too.
    samples.received = {k: v for k, v in samples.received.items() if k in samples.sent}
    period_ms = 1e3 / floor.rate_hz
    return ({
        'rate_hz': floor.rate_hz,
        'seconds': floor.seconds,
        'timer_period_ms': summarize(samples.periods(), period_ms + 2.0),
        'chain_latency_ms': summarize(samples.latencies(), 5.0),
        'sent': len(samples.sent),
        'lost': samples.lost(),
        'duplicates': samples.duplicates,
        'malformed': samples.malformed,
        'scheduling': sched,
        'hops': 'UDP, DDS PoseStamped, DDS JointState, DDS JointState, UDP (STREAM QoS)',
    }, samples)


def floor_from_config(files: Sequence[str], rate_hz: float, seconds: float) -> HostFloor:
    """A measurement at the scheduling config/scheduling.yaml gives the controller and sim."""
    from ..io.scheduling import SchedulingRequest
    from .graph import node_parameters
    chain = SchedulingRequest.from_params(node_parameters('controller', files))
    sim = SchedulingRequest.from_params(node_parameters('sim', files))
    return HostFloor(rate_hz=rate_hz, seconds=seconds,
                     chain_policy=chain.policy, chain_priority=chain.priority,
                     sim_policy=sim.policy, sim_priority=sim.priority)


#: The graph's link timeouts (mission freshness.*) that this host's pauses must stay under.
FRESHNESS_KEYS = ('freshness.estimate_timeout_s', 'freshness.mocap_timeout_s',
                  'freshness.attitude_timeout_s', 'freshness.mission_timeout_s',
                  'freshness.station_stall_s')


def freshness_headroom(files: Sequence[str], figures: Dict[str, object]) -> Dict[str, object]:
    """Each link timeout of the mission against the largest pause this host showed.

    A timeout is what the station promises to keep: no healthy stream may pause for that
    long. Its headroom is the timeout over the longest pause of the measurement (the
    larger of the timer period's and the chain round trip's maximum); under 1 the host
    itself would trip the timeout with no fault.

    Returns:
        ``{key: {"timeout_s", "headroom"}}`` (headroom None without samples).
    """
    from .graph import node_parameters
    params = node_parameters('mission', files)
    worst = [figures[k]['max'] for k in ('timer_period_ms', 'chain_latency_ms')
             if figures[k].get('max') is not None]
    pause_ms = max(worst) if worst else None
    out: Dict[str, object] = {}
    for key in FRESHNESS_KEYS:
        timeout = float(params[key])
        out[key] = {'timeout_s': timeout,
                    'headroom': None if not pause_ms else round(1e3 * timeout / pause_ms, 2)}
    return out


def plot_floor(samples: TimingSamples, figures: Dict[str, object], path: str) -> str:
    """Two cumulative distributions (timer period, chain latency) with the fly targets."""
    from .plots import _mpl
    plt = _mpl()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    period_ms = 1e3 / float(figures['rate_hz'])
    for ax, data, target, title in (
            (axes[0], samples.periods(), period_ms + 2.0, 'timer period (sender)'),
            (axes[1], samples.latencies(), 5.0, 'chain round trip (4 relays)')):
        ms = np.sort(np.asarray(data, dtype=float) * 1e3)
        if ms.size:
            # 1 - F on a log axis: the tail, where the targets are, is what matters.
            tail = 1.0 - np.arange(ms.size) / ms.size
            ax.step(ms, tail, where='post')
        ax.axvline(target, color='r', ls='--', label=f'fly target p99 <= {target:g} ms')
        ax.axhline(0.01, color='0.5', ls=':', label='1 % of samples')
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel('ms')
        ax.set_ylabel('fraction of samples above')
        ax.set_title(title)
        ax.legend(fontsize=8)
        ax.grid(True, which='both', alpha=0.3)
    fig.suptitle(f'Timing floor of this machine: {figures["sent"]} sends at '
                 f'{figures["rate_hz"]:g} Hz, no work in the relays')
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_host(args) -> int:
    """``slungload bench host``: print the floor (``--json``: as JSON), optionally plot it."""
    from .common import emit_json
    from .graph import config_files
    from .progress import Progress
    files = args.config or config_files()
    for f in files:
        if not os.path.isfile(f):
            raise ParameterError(f'--config {f}: no such file')
    seconds = 30.0 if args.seconds is None else args.seconds
    floor = floor_from_config(files, args.rate, seconds)
    bar = Progress(f'host floor, {seconds:g} s at {args.rate:g} Hz', enabled=not args.json)
    figures, samples = measure_floor(floor, bar)
    figures['freshness'] = freshness_headroom(files, figures)
    if args.plot:
        figures['plot'] = plot_floor(samples, figures, args.plot)
    if args.json:
        emit_json(figures)
        return 0
    t, c = figures['timer_period_ms'], figures['chain_latency_ms']

    def row(name, d, target):
        return (f'  {name:28s} {d["p50"]:7.2f} {d["p99"]:7.2f} {d["p99.9"]:7.2f} '
                f'{d["max"]:7.1f}   {target:>6s}  {100 * d["over_limit"]:5.2f} %')
    print(f'Timing floor of this machine ({figures["sent"]} sends at {args.rate:g} Hz, '
          f'relays doing no work):')
    print(f'  {"ms":28s} {"p50":>7s} {"p99":>7s} {"p99.9":>7s} {"max":>7s}   '
          f'{"target":>6s}  over target')
    print(row('timer period', t, f'{1e3 / args.rate + 2.0:g}'))
    print(row('chain round trip', c, '5'))
    print(f'  lost {figures["lost"]}, duplicated {figures["duplicates"]}, '
          f'malformed {figures["malformed"]}')
    for role, line in figures['scheduling'].items():
        print(f'  {role}: {line}')
    print('  the link timeouts (config/mission.yaml) over the largest pause here:')
    for key, f in figures['freshness'].items():
        head = '-' if f['headroom'] is None else f'{f["headroom"]:g} x'
        print(f'    {key:30s} {f["timeout_s"]:5.2f} s  {head}')
    if 'plot' in figures:
        print(f'  plot: {figures["plot"]}')
    return 0


if __name__ == '__main__':
    sys.exit(relay_main())
