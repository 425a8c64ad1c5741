"""`slungload fuzz`: fuzz the three wire parsers through their real sockets, exact accounting.

The datagrams are split across the NatNet client (handshaken with the simulated Motive over
loopback UDP), the ground station's :class:`MavlinkEndpoint` and the simulator's
:class:`MavlinkVehicle`. Bad input (random bytes, truncated, oversized, bit-flipped, wrong
lengths and ids) is interleaved with valid traffic; the generators and the independent
references that say where each datagram must land are in
:mod:`slungload_ros.links.fuzz_corpus`.

- NatNet: valid frames and the bad datagrams derived from them leave from the server's own data
  (or command) socket, the only sources the client parses; around them come a late duplicate,
  a frame from another host (127.0.0.2), one from another local port, and a renumbered or
  replayed frame (the frame-number rule holds it back). Every datagram has a known counter.
- MAVLink: each end receives everything from one fixed socket (a link that locks onto its
  peer's address keeps accepting it); a fresh pymavlink parser per datagram is the reference
  for parse errors, unknown ids and well-formed frames from the peer or from other ids.

Sends are paced against the receiver's progress so that the kernel never drops a datagram:
every datagram sent must show up in the counters. The command fails (exit 1) if one is
unaccounted for, a valid message was lost, a counter differs from the reference, a handler
raised, or a receive thread died.
"""

import random
import socket
import sys
import threading
import time
from dataclasses import fields
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from ..core.thrust_map import ThrustMap
from ..links import natnet_frames as nf
from ..links.fuzz_corpus import (MavlinkTraffic, NatNetBadPackets, mavlink_expected_counts,
                                 valid_natnet_frame)
from ..links.mavlink_endpoint import MavlinkConfig, MavlinkEndpoint
from ..links.natnet_client import NatNetClient, NatNetConfig
from ..sim.mavlink_vehicle import MavlinkVehicle, MavlinkVehicleConfig
from ..sim.natnet_server import NatNetServer, NatNetServerConfig
from .common import emit_json
from .progress import Progress

__all__ = ['register', 'run', 'fuzz_natnet', 'fuzz_mavlink_endpoint', 'fuzz_mavlink_vehicle']

# Datagrams per valid NatNet frame (the frame included).
_NATNET_GROUP = 10
# Share of MAVLink datagrams that are valid frames.
_MAVLINK_VALID_SHARE = 0.25
# Bytes allowed in flight before waiting for the receiver (the default 208 KiB receive buffer
# is charged payload plus ~1-2 KiB overhead per datagram).
_IN_FLIGHT_BYTES = 96 * 1024
_SETTLE_TIMEOUT_S = 10.0
_TM = ThrustMap(f_range_n=(0.4, 8.0))
_NATNET_DROPS = ('dropped_malformed', 'dropped_unknown_message', 'dropped_foreign',
                 'dropped_wrong_port', 'dropped_stale', 'dropped_unconfirmed',
                 'dropped_not_ready', 'dropped_unsolicited')
# MAVLink counters that are not drop reasons (totals, accepted traffic).
_MAVLINK_NOT_DROPS = ('rx_datagrams', 'rx_bytes', 'rx_messages', 'rx_accepted',
                      'rx_handler_errors', 'rx_truncated')


def register(sub) -> None:
    p = sub.add_parser('fuzz', help='fuzz the NatNet and MAVLink parsers over loopback UDP '
                       '(exact accounting of every datagram)')
    p.add_argument('--count', type=int, default=100000,
                   help='datagrams in all, split across the three parsers (default 100000)')
    p.add_argument('--seed', type=int, default=1, help='random seed (default 1)')
    p.add_argument('--json', action='store_true', help='print the results as one JSON object')
    p.set_defaults(func=run)


class _Pacer:
    """Waits for the receiver whenever ~96 KiB are in flight."""

    def __init__(self, received: Callable[[], int], settle: Optional[Callable[[], None]] = None):
        self._received = received
        self._settle = settle
        self._in_flight = 0
        self.sent = 0

    def account(self, size: int) -> None:
        cost = size + 2048
        if self._in_flight + cost > _IN_FLIGHT_BYTES:
            self.wait()
        self._in_flight += cost
        self.sent += 1

    def wait(self) -> bool:
        """Until the receiver has handled everything sent; False on timeout."""
        deadline = time.monotonic() + _SETTLE_TIMEOUT_S
        while self._received() < self.sent:
            if time.monotonic() > deadline:
                return False
            if self._settle is not None:
                self._settle()
            else:
                time.sleep(0.0002)
        self._in_flight = 0
        return True


def _rate(n: int, seconds: float) -> float:
    return n / seconds if seconds > 0 else 0.0


def fuzz_natnet(count: int, seed: int, progress: Callable[[float], None]) -> dict:
    """Fuzz the NatNet client with ``count`` datagrams; see the module docstring."""
    version = '4.1'
    server = NatNetServer(NatNetServerConfig(command_port=0, natnet_version=version))
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            server.poll(time.monotonic())
            stop.wait(0.001)

    serving = threading.Thread(target=serve, name='fuzz-natnet-server', daemon=True)
    serving.start()
    # The data port is pinned, so every datagram from the server's data socket is parsed.
    client = NatNetClient(NatNetConfig(command_port=server.command_address[1],
                                       server_data_port=server.data_source_address[1],
                                       keepalive_period_s=3600.0, modeldef_refresh_s=3600.0))
    rng = random.Random(seed)
    values = np.random.default_rng(seed)
    bad = NatNetBadPackets(rng, version)
    expected = dict.fromkeys(_NATNET_DROPS, 0)
    valid_sent = 0
    try:
        client.start()
        stop.set()
        serving.join()
        base = client.stats()
        target = client.command_socket_address
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as local, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as foreign:
            local.bind(('127.0.0.1', 0))
            foreign.bind(('127.0.0.2', 0))  # all of 127/8 is loopback: a second host
            pacer = _Pacer(lambda: client.stats().packets - base.packets)

            def send(datagram: bytes, channel: str, counter: Optional[str]):
                if channel == 'local':
                    local.sendto(datagram, target)
                elif channel == 'foreign':
                    foreign.sendto(datagram, target)
                elif not server.raw_send(datagram, target, channel):
                    raise OSError(f'NatNet fuzz: the server could not send to {target}')
                if counter is not None:
                    expected[counter] += 1
                pacer.account(len(datagram))

            t0 = time.monotonic()
            number = 100000  # room below for replayed numbers (ticks are unsigned)
            last_packet = None
            while pacer.sent < count:
                frame = valid_natnet_frame(values, number)
                packet = nf.pack_frame(frame, version)
                send(packet, 'data', None)
                valid_sent += 1
                extra = rng.randrange(4)
                for k in range(_NATNET_GROUP - 1):
                    if pacer.sent >= count:
                        break
                    if k == 0 and extra == 0 and last_packet is not None:
                        send(last_packet, 'data', 'dropped_stale')
                    elif k == 0 and extra == 1:
                        # The next frame's number, from a process on this host or another.
                        sender = rng.choice(['local', 'foreign'])
                        send(nf.pack_frame(valid_natnet_frame(values, number + 1), version),
                             sender,
                             'dropped_wrong_port' if sender == 'local' else 'dropped_foreign')
                    elif k == 0 and extra == 2:
                        jump = rng.choice([900, 5000, -1500, -90000])
                        send(nf.pack_frame(valid_natnet_frame(values, number + jump), version),
                             'data', 'dropped_unconfirmed')
                    else:
                        datagram, counter, channel = bad.draw(packet, every_kind=True)
                        send(datagram, channel, counter)
                last_packet = packet
                number += 1 + (rng.random() < 0.05)  # now and then a lost frame: a gap
                if valid_sent % 200 == 0:
                    progress(pacer.sent / count)
            settled = pacer.wait()
            elapsed = time.monotonic() - t0
        stats = client.stats()
        alive = client.receive_thread_alive
    finally:
        stop.set()
        client.close()
        server.close()
    return _natnet_report(stats, base, expected, valid_sent, pacer.sent, settled, alive,
                          elapsed)


def _natnet_report(stats, base, expected, valid_sent, sent, settled, alive, elapsed) -> dict:
    delta = {f.name: getattr(stats, f.name) - getattr(base, f.name)
             for f in fields(stats) if isinstance(getattr(stats, f.name), int)
             and f.name not in ('last_frame_number', 'data_source_port')}
    drops = {k: delta[k] for k in _NATNET_DROPS}
    accounted = delta['frames'] + delta['control_messages'] + sum(drops.values())
    problems = []
    if not settled:
        problems.append('the client did not handle every datagram in time')
    if delta['packets'] != sent or accounted != sent:
        problems.append(f'{sent} datagrams sent, {delta["packets"]} received, '
                        f'{accounted} accounted for')
    if delta['frames'] != valid_sent:
        problems.append(f'{valid_sent} valid frames sent, {delta["frames"]} delivered')
    for k, n in expected.items():
        if drops[k] != n:
            problems.append(f'{k}: {drops[k]}, reference {n}')
    if delta['callback_errors']:
        problems.append(f'{delta["callback_errors"]} handler errors')
    if not alive:
        problems.append('the receive thread died')
    return {'sent': sent, 'valid_sent': valid_sent, 'valid_delivered': delta['frames'],
            'drops_unit': 'datagrams', 'drops': drops, 'expected_drops': dict(expected),
            'control_messages': delta['control_messages'],
            'handler_errors': delta['callback_errors'], 'resyncs': delta['resyncs'],
            'gaps': delta['gaps'], 'thread_alive': alive, 'accounted': accounted,
            'accounted_ok': accounted == sent == delta['packets'], 'seconds': elapsed,
            'datagrams_per_s': _rate(sent, elapsed), 'problems': problems}


def _mavlink_drops(stats, base) -> Dict[str, int]:
    # Every rx_ counter that is a reason, whatever a newer endpoint adds (a peer lock, ...).
    return {f.name: getattr(stats, f.name) - getattr(base, f.name) for f in fields(stats)
            if f.name.startswith('rx_') and f.name not in _MAVLINK_NOT_DROPS}


def _mavlink_run(schedule, sock: socket.socket, address: Tuple[str, int], stats, settle,
                 progress: Callable[[float], None]):
    base = stats()
    pacer = _Pacer(lambda: stats().rx_datagrams - base.rx_datagrams, settle)
    t0 = time.monotonic()
    for k, (_, (_, data)) in enumerate(schedule):
        pacer.account(len(data))
        sock.sendto(data, address)
        if k % 500 == 0:
            progress(k / len(schedule))
    settled = pacer.wait()
    return base, stats(), settled, pacer.sent, time.monotonic() - t0


def _mavlink_report(schedule, peer, base, stats, settled, sent, elapsed, alive) -> dict:
    exp = mavlink_expected_counts(schedule, peer, signing=False)
    drops = _mavlink_drops(stats, base)
    received = stats.rx_datagrams - base.rx_datagrams
    accepted = stats.rx_accepted - base.rx_accepted
    handler_errors = stats.rx_handler_errors - base.rx_handler_errors
    reference = {'rx_bad': exp.bad, 'rx_unknown': exp.unknown, 'rx_foreign': exp.foreign}
    problems = []
    if not settled:
        problems.append('the receiver did not handle every datagram in time')
    if received != sent:
        problems.append(f'{sent} datagrams sent, {received} accounted for')
    if accepted != exp.accepted:
        problems.append(f'{exp.accepted} well-formed frames from the peer sent, {accepted} '
                        'accepted')
    for k, n in reference.items():
        if drops[k] != n:
            problems.append(f'{k}: {drops[k]}, reference {n}')
    if exp.bad_without_error:
        problems.append(f'{exp.bad_without_error} bad datagrams without an error event')
    if handler_errors:
        problems.append(f'{handler_errors} handler errors')
    if not alive:
        problems.append('the receive thread died')
    return {'sent': sent, 'valid_sent': exp.n_valid, 'valid_expected': exp.accepted,
            'valid_delivered': accepted, 'drops_unit': 'parser events',
            'drops': dict(drops),
            'reference': reference, 'handler_errors': handler_errors, 'thread_alive': alive,
            'accounted': received, 'accounted_ok': received == sent, 'seconds': elapsed,
            'datagrams_per_s': _rate(sent, elapsed), 'problems': problems}


def _mavlink_schedule(count: int, seed: int, system: int, component: int, kinds):
    n_huge = max(1, count // 5000)
    n_valid = int(round((count - n_huge) * _MAVLINK_VALID_SHARE))
    traffic = MavlinkTraffic(seed, system, component, None, kinds)
    return traffic.schedule(True, count - n_huge - n_valid, n_valid, n_huge)


def fuzz_mavlink_endpoint(count: int, seed: int, progress: Callable[[float], None]) -> dict:
    """Fuzz the ground station's MavlinkEndpoint (reader thread) with ``count`` datagrams."""
    schedule = _mavlink_schedule(count, seed, 1, 1, ('HEARTBEAT', 'ATTITUDE'))
    endpoint = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0'), _TM)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.bind(('127.0.0.1', 0))  # one fixed peer address for everything
        try:
            endpoint.start()
            base, stats, settled, sent, elapsed = _mavlink_run(
                schedule, tx, endpoint.local_address, endpoint.stats, None, progress)
            alive = endpoint.threads_alive()
        finally:
            endpoint.close()
    return _mavlink_report(schedule, (1, 1), base, stats, settled, sent, elapsed, alive)


def fuzz_mavlink_vehicle(count: int, seed: int, progress: Callable[[float], None]) -> dict:
    """Fuzz the simulator's MavlinkVehicle (polled) with ``count`` datagrams."""
    schedule = _mavlink_schedule(count, seed, 255, 191,
                                 ('HEARTBEAT', 'ATTITUDE', 'SET_ATTITUDE_TARGET'))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.bind(('127.0.0.1', 0))
        # The vehicle's telemetry goes to the fuzzing socket's own address: the same peer.
        vehicle = MavlinkVehicle(MavlinkVehicleConfig(
            bind='127.0.0.1:0', remote=f'127.0.0.1:{tx.getsockname()[1]}'), _TM)
        try:
            base, stats, settled, sent, elapsed = _mavlink_run(
                schedule, tx, vehicle.address, vehicle.stats,
                lambda: vehicle.poll(time.monotonic()), progress)
            # Polled, no thread: alive means it still parses a valid frame after the fuzz.
            before = vehicle.stats().rx_accepted
            tx.sendto(MavlinkTraffic(seed, 255, 191, None, ('HEARTBEAT',)).valid()[1],
                      vehicle.address)
            deadline = time.monotonic() + _SETTLE_TIMEOUT_S
            while vehicle.stats().rx_accepted == before and time.monotonic() < deadline:
                vehicle.poll(time.monotonic())
            alive = vehicle.stats().rx_accepted == before + 1
        finally:
            vehicle.close()
    return _mavlink_report(schedule, (255, 191), base, stats, settled, sent, elapsed, alive)


_PARSERS = (('natnet_client', fuzz_natnet), ('mavlink_endpoint', fuzz_mavlink_endpoint),
            ('mavlink_vehicle', fuzz_mavlink_vehicle))


def _split(count: int) -> List[int]:
    share = count // len(_PARSERS)
    return [count - share * (len(_PARSERS) - 1)] + [share] * (len(_PARSERS) - 1)


def _print_text(out: dict) -> None:
    print(f"slungload fuzz: {out['count']} datagrams, seed {out['seed']}, "
          f"{out['seconds']:.1f} s")
    for name, r in out['parsers'].items():
        drops = ', '.join(f'{k}={v}' for k, v in r['drops'].items() if v) or 'none'
        print(f'{name}:')
        print(f"  sent {r['sent']}, valid delivered {r['valid_delivered']} / "
              f"{r.get('valid_expected', r['valid_sent'])}"
              + (f" (valid datagrams {r['valid_sent']})" if 'valid_expected' in r else ''))
        print(f"  drops ({r['drops_unit']}): {drops}")
        print(f"  handler errors {r['handler_errors']}, receive thread "
              f"{'alive' if r['thread_alive'] else 'DEAD'}, "
              f"{r['datagrams_per_s']:.0f} datagrams/s")
        print(f"  accounted {r['accounted']} of {r['sent']}: "
              f"{'ok' if r['accounted_ok'] else 'MISMATCH'}")
        for problem in r['problems']:
            print(f'  PROBLEM: {problem}')
    print('ok' if out['ok'] else 'FAILED')


def run(args) -> int:
    if args.count < len(_PARSERS) * _NATNET_GROUP:
        print(f'slungload fuzz: error: --count must be >= {len(_PARSERS) * _NATNET_GROUP}',
              file=sys.stderr)
        return 2
    bar = Progress('fuzz', enabled=not args.json)
    t0 = time.monotonic()
    parsers = {}
    for (name, fuzz), n in zip(_PARSERS, _split(args.count)):
        bar.phase(f'{name}: {n} datagrams')
        print(f'slungload fuzz: {name}: {n} datagrams', file=sys.stderr, flush=True)
        parsers[name] = fuzz(n, args.seed, bar)
        bar(1.0)
    out = {'count': args.count, 'seed': args.seed, 'seconds': time.monotonic() - t0,
           'parsers': parsers,
           'ok': all(not r['problems'] for r in parsers.values())}
    if args.json:
        emit_json(out)
    else:
        _print_text(out)
    if not out['ok']:
        for name, r in parsers.items():
            for problem in r['problems']:
                print(f'slungload fuzz: {name}: {problem}', file=sys.stderr)
        return 1
    return 0
