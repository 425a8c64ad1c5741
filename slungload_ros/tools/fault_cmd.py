"""``slungload fault``: fly the simulated graph and put one fault into it, as a user would.

A lab rehearses its failure modes before it trusts a vehicle to them. This command flies the
same graph as ``slungload fly --sim`` and, ``--after`` seconds into Auto, does one thing:

- ``--kill NODE``: SIGKILL to one node of the chain (mocap_bridge, estimator, controller,
  mission, drone_bridge). The flight is then judged on how the vehicle ends: on the floor and
  disarmed within ``--settle-timeout``, never descending faster than
  ``--max-touchdown-speed`` on the way (the simulator's ground truth), and with the reason in
  the logs of the nodes that are left. How each fault is handled: msg_docs/topics.md
  ("Who watches whom").
- ``--inject natnet``: three kinds of stray NatNet datagrams into the mocap bridge's socket:
  one genuine-looking frame from long ago (numbered more than the stale window back, with the
  take-off pose), one frame renumbered 900 ahead, and 100 frames from another local port.
- ``--inject heartbeat``: ``--count`` forged HEARTBEATs (system id of the vehicle, disarmed)
  from another local port into the drone bridge's port.

Injected flights must still succeed as ``fly`` does; the summary adds the largest dip of the
true altitude below where it was before the injection. Every figure is from the simulator's
ground truth; the summary is ``fly``'s plus a ``fault`` object.
"""

from dataclasses import dataclass
import math
import os
import signal
import socket
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..core.errors import SlungLoadError
from ..core.registry import CHAIN_NODES
from .flight_probe import FlightRecord

__all__ = ['register', 'KILLABLE', 'INJECTIONS', 'FaultPlan', 'kill_outcome',
           'altitude_dip', 'natnet_strays', 'forged_heartbeats', 'log_reasons']

#: The nodes of the chain whose death the graph must survive without dropping the vehicle;
#: ``chain`` is the process of the composed chain (``--compose``: the four nodes at once).
KILLABLE = ('mocap_bridge', 'estimator', 'controller', 'mission', 'drone_bridge', 'chain')
INJECTIONS = ('natnet', 'heartbeat')


def register(subparsers) -> None:
    """Add the ``fault`` subcommand (fly's options, plus the fault)."""
    from . import fly_cmd
    p = subparsers.add_parser(
        'fault', help='fly the simulated graph and kill a node or inject stray datagrams',
        description=__doc__.split('\n\n')[1])
    fly_cmd.add_flight_arguments(p)
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument('--kill', choices=KILLABLE, metavar='NODE',
                      help=f'SIGKILL this node in Auto ({", ".join(KILLABLE)})')
    what.add_argument('--inject', choices=INJECTIONS,
                      help='natnet: a replayed, a renumbered and 100 foreign frames; '
                      'heartbeat: forged disarmed HEARTBEATs from another port')
    p.add_argument('--after', type=float, default=1.0, metavar='S',
                   help='seconds into Auto (default 1.0: on the first leg)')
    p.add_argument('--count', type=int, default=10, metavar='N',
                   help='--inject heartbeat: how many forged HEARTBEATs (default 10)')
    p.add_argument('--settle-timeout', type=float, default=40.0, metavar='S',
                   help='--kill: the vehicle must be disarmed on the floor within this [s]')
    p.add_argument('--max-dip', type=float, default=0.02, metavar='M',
                   help='--inject: fail when the true altitude dips more than this below '
                   'where it was before the injection [m]')
    p.set_defaults(func=lambda args: fly_cmd.run(args, FaultPlan.from_args(args)))


@dataclass
class FaultPlan:
    """One fault of a flight and what happened when it was applied.

    Attributes:
        kind: 'kill' or 'inject'.
        target: The node killed, or 'natnet' / 'heartbeat'.
        after_s: Seconds into Auto [s].
        count: Forged HEARTBEATs to send.
        settle_timeout_s: Time the vehicle has to end on the floor after a kill [s].
        applied_at: Wall time it was applied (None: never, e.g. the flight failed before).
        detail: What was sent or done, for the summary.
    """

    kind: str
    target: str
    after_s: float = 1.0
    count: int = 10
    settle_timeout_s: float = 40.0
    applied_at: Optional[float] = None
    detail: str = ''
    compose: bool = False

    @classmethod
    def from_args(cls, args) -> 'FaultPlan':
        compose = bool(getattr(args, 'compose', False))
        if args.kill:
            return cls('kill', args.kill, args.after, settle_timeout_s=args.settle_timeout,
                       compose=compose)
        return cls('inject', args.inject, args.after, count=args.count, compose=compose)

    def check(self) -> str:
        """Why the plan cannot run ('' if it can)."""
        if self.kind == 'kill' and self.compose and self.target in CHAIN_NODES:
            return (f'--kill {self.target}: with --compose it runs in the chain process with '
                    f'{", ".join(n for n in CHAIN_NODES if n != self.target)}; '
                    '--kill chain kills them all')
        if self.kind == 'kill' and not self.compose and self.target == 'chain':
            return '--kill chain: there is a chain process only with --compose'

        if not (math.isfinite(self.after_s) and self.after_s >= 0.0):
            return f'--after must be >= 0 s, got {self.after_s:g}'
        if not 1 <= self.count <= 100000:
            return f'--count must be in 1..100000, got {self.count}'
        if not (math.isfinite(self.settle_timeout_s) and self.settle_timeout_s > 0.0):
            return f'--settle-timeout must be > 0 s, got {self.settle_timeout_s:g}'
        return ''


# --------------------------------------------------------------------------------------------
# Judging the outcome (ROS-free, on a FlightRecord)
# --------------------------------------------------------------------------------------------

def kill_outcome(rec: FlightRecord, t_kill: float, floor_hold_s: float = 0.5) -> Dict[str, object]:
    """How the vehicle ended after a kill at ``t_kill`` (wall time [s]).

    Returns:
        ``on_floor_disarmed`` (bool), ``time_to_floor_s`` (kill to the first sample that is
        disarmed and on the ground, None if never), ``max_descent_mps`` (fastest true
        descent from the kill until ``floor_hold_s`` after that sample, or to the end of the
        record), ``drift_m`` (horizontal distance from the kill to the last position).
    """
    done = next((t for t, armed, ground in rec.vehicle
                 if t >= t_kill and ground and not armed), None)
    end = (done + floor_hold_s) if done is not None else math.inf
    down = [-vz for t, vz in rec.vertical_speed if t_kill <= t <= end]
    after = [p for t, p, _ in rec.truth if t >= t_kill]
    drift = None
    if after:
        drift = round(float(np.hypot(after[-1][0] - after[0][0], after[-1][1] - after[0][1])), 3)
    return {'on_floor_disarmed': done is not None,
            'time_to_floor_s': None if done is None else round(done - t_kill, 2),
            'max_descent_mps': round(max(0.0, max(down)), 3) if down else None,
            'drift_m': drift}


def altitude_dip(rec: FlightRecord, t0: float, window_s: float = 3.0,
                 before_s: float = 1.0) -> Optional[float]:
    """Largest drop of the true altitude in ``window_s`` after ``t0`` below its lowest value
    in the ``before_s`` before ``t0`` [m] (0 if it never went lower; None without samples)."""
    ref = [p[2] for t, p, _ in rec.truth if t0 - before_s <= t < t0]
    win = [p[2] for t, p, _ in rec.truth if t0 <= t <= t0 + window_s]
    if not ref or not win:
        return None
    return round(max(0.0, min(ref) - min(win)), 4)


def log_reasons(log_dir: str, nodes: Sequence[str], since_wall_s: float,
                limit: int = 12) -> List[str]:
    """The WARN, ERROR and FATAL lines that nodes logged at or after ``since_wall_s``.

    rclpy's console lines start with ``[LEVEL] [epoch seconds] [node]: text``.
    """
    out = []
    for name in nodes:
        path = os.path.join(log_dir, f'{name}.log')
        try:
            with open(path, errors='replace') as fh:
                lines = fh.readlines()
        except OSError:
            continue
        for line in lines:
            if not line.startswith(('[WARN]', '[ERROR]', '[FATAL]')):
                continue
            try:
                stamp = float(line.split('[', 2)[2].split(']', 1)[0])
            except (IndexError, ValueError):
                continue
            if stamp >= since_wall_s:
                out.append(line.strip())
    return out[:limit]


# --------------------------------------------------------------------------------------------
# Stray datagrams
# --------------------------------------------------------------------------------------------

def natnet_strays(version: str, frame_number: int, stale_window: int, pose_now,
                  pose_old, foreign: int = 100) -> List[Tuple[str, bytes]]:
    """The NatNet datagrams of ``--inject natnet``, as (label, packet).

    Args:
        version: The server's NatNet version ('4.1').
        frame_number: The newest genuine frame number seen.
        stale_window: The client's stale window: the replay is numbered further back.
        pose_now: (quad, load) ENU positions now [m]; the renumbered and foreign frames carry
            them 0.5 m lower, so a frame that got through would show in the altitude.
        pose_old: (quad, load) ENU positions of the take-off, the replay's content [m].
        foreign: How many frames come from another port.
    """
    from ..links import natnet_protocol as nn
    from ..links import natnet_frames as nf

    def frame(number, quad, load):
        def body(i, p):
            # ENU -> Motive's Y-up: (x, y, z) -> (x, z, -y).
            y_up = (float(p[0]), float(p[2]), -float(p[1]))
            return nf.RigidBodySample(i, '', y_up, (0.0, 0.0, 0.0, 1.0), True, 0.0)
        mocap = nf.MocapFrame(frame_number=int(number), timestamp_s=number / 50.0,
                              bodies=(body(1, quad), body(2, load)))
        return nf.pack_frame(mocap, nn.NatNetVersion.parse(version))

    def lower(p):
        return (p[0], p[1], p[2] - 0.5)

    quad_now, load_now = pose_now
    out = [('replayed', frame(frame_number - stale_window - 500, *pose_old)),
           ('renumbered', frame(frame_number + 900, lower(quad_now), lower(load_now)))]
    out += [('foreign', frame(frame_number + 1 + i, lower(quad_now), lower(load_now)))
            for i in range(foreign)]
    return out


def forged_heartbeats(count: int, system_id: int = 1, component_id: int = 1) -> List[bytes]:
    """``count`` MAVLink 2 HEARTBEATs of a disarmed PX4 in MANUAL, unsigned (pymavlink)."""
    from pymavlink.dialects.v20 import common as mavlink2

    class _Sink:
        frame = b''

        def write(self, buf):
            self.frame = bytes(buf)
    sink = _Sink()
    mav = mavlink2.MAVLink(sink, srcSystem=system_id, srcComponent=component_id)
    out = []
    for _ in range(count):
        mav.heartbeat_send(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4,
                           mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1 << 16,
                           mavlink2.MAV_STATE_STANDBY)
        out.append(sink.frame)
    return out


def send_from_new_port(packets: Sequence[bytes], address: Tuple[str, int],
                       gap_s: float = 0.0) -> Tuple[str, int]:
    """Send ``packets`` to ``address`` from a fresh UDP socket; returns its local address."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(('127.0.0.1', 0))
        for data in packets:
            sock.sendto(data, address)
            if gap_s:
                time.sleep(gap_s)
        return sock.getsockname()


class FaultError(SlungLoadError, RuntimeError):
    """The fault could not be applied (a node or address to target was not found)."""


def kill_node(graph, name: str) -> None:
    """SIGKILL the process group of node ``name`` and tell the graph it is meant to die."""
    proc = next((p for p in graph.procs if p.name == name), None)
    if proc is None:
        raise FaultError(f'--kill {name}: no such process in the graph')
    graph.expect_exit(name)
    os.killpg(proc.pgid, signal.SIGKILL)


# --------------------------------------------------------------------------------------------
# Applying and judging (called by fly_cmd.run)
# --------------------------------------------------------------------------------------------

def _settled(rec: FlightRecord, since: float) -> bool:
    return any(t >= since and ground and not armed for t, armed, ground in rec.vehicle)


def apply_fault(fault: FaultPlan, graph, probe, progress, args) -> bool:
    """Wait ``after_s`` into Auto, apply the fault; False ends the flight sequence there."""
    deadline = time.monotonic() + fault.after_s
    while time.monotonic() < deadline:
        graph.check()
        time.sleep(0.05)
    fault.applied_at = time.time()
    if fault.kind == 'kill':
        progress.phase(f'SIGKILL to {fault.target} in Auto')
        kill_node(graph, fault.target)
        fault.detail = f'SIGKILL to {fault.target}'
        progress.phase('waiting for the vehicle to end on the floor, disarmed')
        t = fault.applied_at
        graph.wait_for(lambda: _settled(probe.snapshot(), t), fault.settle_timeout_s,
                       f'the vehicle to be disarmed on the floor after the {fault.target} '
                       'was killed')
        # The samples of the moments after the touchdown complete the descent's record.
        time.sleep(1.0)
        return False
    if fault.target == 'heartbeat':
        _inject_heartbeats(fault, args)
    else:
        _inject_natnet(fault, probe, args)
    progress.phase(f'injected: {fault.detail}')
    return True


def _inject_heartbeats(fault: FaultPlan, args) -> None:
    from .graph import config_files, node_parameters, port_offset_overrides
    from ..links.mavlink_endpoint import parse_udp_url
    files = config_files()
    node_ov, _ = port_offset_overrides(args.port_offset, files)
    p = node_parameters('drone_bridge', files, node_ov)
    _, host, port = parse_udp_url(str(p['mavlink.url']))
    system = int(p['mavlink.target_system'])
    frames = forged_heartbeats(fault.count, system, int(p['mavlink.target_component']) or 1)
    src = send_from_new_port(frames, (host, port), gap_s=0.05)
    fault.detail = (f'{fault.count} forged disarmed HEARTBEATs (system {system}) from '
                    f'{src[0]}:{src[1]} to {host}:{port}')


def send_spoofed(packets: Sequence[bytes], source: Tuple[str, int],
                 target: Tuple[str, int]) -> None:
    """Send UDP datagrams that carry ``source`` as their sender (a raw IPv4 socket).

    This is what a stranger on the network can do to a NatNet client: on loopback no other
    process can bind the server's port, so only a forged source address reaches the
    client's frame-number rules at all. Needs CAP_NET_RAW (root).

    Raises:
        FaultError: Without the privilege.
    """
    import struct
    try:
        sock = socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW)
    except PermissionError as exc:
        raise FaultError(f'--inject natnet forges the server\'s address with a raw socket, '
                         f'which needs CAP_NET_RAW (root): {exc}') from None
    src_ip, dst_ip = socket.inet_aton(source[0]), socket.inet_aton(target[0])
    with sock:
        for data in packets:
            udp = struct.pack('!HHHH', source[1], target[1], 8 + len(data), 0) + data
            # IPv4 header: the kernel fills in the checksum and the id; UDP's checksum 0 is
            # "none" on IPv4.
            ip = struct.pack('!BBHHHBBH4s4s', 0x45, 0, 20 + len(udp), 0, 0, 64,
                             socket.IPPROTO_UDP, 0, src_ip, dst_ip)
            sock.sendto(ip + udp, (target[0], 0))


def _diag(rec: FlightRecord, suffix: str) -> Dict[str, str]:
    return next((v for name, v in rec.diagnostic_values.items() if name.endswith(suffix)), {})


def _inject_natnet(fault: FaultPlan, probe, args) -> None:
    from ..links.natnet_client import _STALE_WINDOW
    rec = probe.snapshot()
    sim, bridge = _diag(rec, ': sim'), _diag(rec, ': mocap')
    clients = [a for a in sim.get('natnet_client_addresses', '').split(',') if a]
    if not clients or not sim.get('natnet_frame_number'):
        raise FaultError('--inject natnet: the simulator reports no unicast NatNet client '
                         'yet (its /diagnostics natnet_client_addresses)')
    host, port = clients[0].rsplit(':', 1)
    target = (host, int(port))
    src_port = bridge.get('natnet_data_source_port', '')
    if not src_port.isdigit():
        raise FaultError('--inject natnet: the mocap bridge reports no data source port '
                         'yet (its /diagnostics natnet_data_source_port)')
    if not rec.truth:
        raise FaultError('--inject natnet: no ground truth received yet')
    quad_now = rec.truth[-1][1]
    cable = 1.12
    load_now = (quad_now[0], quad_now[1], quad_now[2] - cable)
    quad_old = rec.truth[0][1]
    load_old = (quad_old[0] + 0.3, quad_old[1], quad_old[2] - 0.05)
    packets = natnet_strays(sim['natnet_version'], int(sim['natnet_frame_number']),
                            _STALE_WINDOW, (quad_now, load_now), (quad_old, load_old))
    spoofed = [p for label, p in packets if label != 'foreign']
    foreign = [p for label, p in packets if label == 'foreign']
    server = (host, int(src_port))
    send_spoofed(spoofed, server, target)
    src = send_from_new_port(foreign, target, gap_s=0.002)
    fault.detail = (f'to {host}:{port}: a replayed frame ({_STALE_WINDOW + 500} frames old, '
                    f'the take-off pose) and a frame renumbered +900, both forged from the '
                    f'server\'s {host}:{src_port}; {len(foreign)} frames from {src[0]}:{src[1]}')


def judge_fault(fault: FaultPlan, rec: FlightRecord, log_dir: str,
                args) -> Tuple[Dict[str, object], str]:
    """The summary's ``fault`` object, and why the rehearsal failed ('' if it passed)."""
    out: Dict[str, object] = {'kind': fault.kind, 'target': fault.target,
                              'after_s': fault.after_s, 'detail': fault.detail}
    if fault.applied_at is None:
        out['applied'] = False
        return out, 'the fault was never applied (the flight failed before Auto)'
    out['applied'] = True
    survivors = [n for n in ('mission', 'controller', 'estimator', 'drone_bridge',
                             'mocap_bridge', 'sim') if n != fault.target]
    reasons = log_reasons(log_dir, survivors, fault.applied_at)
    if fault.kind == 'kill':
        out.update(kill_outcome(rec, fault.applied_at))
        out['reasons'] = reasons
        limit = args.max_touchdown_speed
        if not out['on_floor_disarmed']:
            return out, 'the vehicle did not end disarmed on the floor after the kill'
        if out['max_descent_mps'] is not None and out['max_descent_mps'] > limit:
            return out, (f'the vehicle descended at {out["max_descent_mps"]:.2f} m/s after '
                         f'the {fault.target} was killed (limit --max-touchdown-speed '
                         f'{limit:g} m/s)')
        if not reasons:
            return out, f'no node logged a reason after the {fault.target} was killed'
        return out, ''
    out['altitude_dip_m'] = altitude_dip(rec, fault.applied_at)
    out['reasons'] = reasons
    # What each defence counted: the NatNet client's drops, the estimator's gate, the
    # MAVLink endpoint's foreign and unconfirmed HEARTBEATs.
    bridge, est, mav = _diag(rec, ': mocap'), _diag(rec, ': filter'), _diag(rec, ': mavlink')
    out['counted'] = {k: v for k, v in {
        'natnet_dropped_wrong_port': bridge.get('natnet_dropped_wrong_port'),
        'natnet_dropped_unconfirmed': bridge.get('natnet_dropped_unconfirmed'),
        'natnet_dropped_stale': bridge.get('natnet_dropped_stale'),
        'natnet_dropped_foreign': bridge.get('natnet_dropped_foreign'),
        'natnet_dropped_malformed': bridge.get('natnet_dropped_malformed'),
        'estimator_rejected_gate': est.get('rejected_gate'),
        'mavlink_rx_wrong_endpoint': mav.get('rx_wrong_endpoint'),
        'mavlink_rx_unsigned_rejected': mav.get('rx_unsigned_rejected'),
        'mavlink_heartbeat_unconfirmed': mav.get('heartbeat_unconfirmed'),
    }.items() if v is not None}
    dip = out['altitude_dip_m']
    if dip is not None and dip > args.max_dip:
        return out, (f'the true altitude dipped {dip * 100:.1f} cm after the injection '
                     f'(limit --max-dip {args.max_dip:g} m)')
    return out, ''
