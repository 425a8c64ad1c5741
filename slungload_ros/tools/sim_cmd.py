"""`slungload sim`: run the simulated world, or check that it keeps real time.

With no arguments the default world starts (``config/vehicle.yaml`` + ``config/sim.yaml``: the
thesis vehicle and load resting on the ground, 50 Hz mocap, profile px4, MAVLink on
127.0.0.1:14580 -> 14540, NatNet on 127.0.0.1:1510) and runs until SIGINT or SIGTERM; it then
stops the loop, closes every socket and exits 0.

``--realtime-check`` runs the world for ``--seconds`` with a client (the project's
:class:`~slungload_ros.links.mavlink_endpoint.MavlinkEndpoint`) that asks for ATTITUDE at
500 Hz over loopback, on ephemeral ports, and reports the lateness of the integration steps and
of the telemetry; the exit status is 1 if a p99 reaches 1 ms.
"""

import json
import logging
import signal
import sys
import threading
import time
from typing import Any, Dict, List

import yaml

from ..core.errors import ParameterError
from ..core.params import default_config_files
from ..links.mavlink_endpoint import MavlinkConfig, MavlinkEndpoint
from ..sim.world import SimWorld, load_sim_params

__all__ = ['register', 'run', 'parse_sets', 'realtime_check']

_log = logging.getLogger(__name__)

#: A p99 lateness at or above this fails ``--realtime-check`` [ms].
P99_LIMIT_MS = 1.0
_ATTITUDE_RATE_HZ = 500.0


def register(subparsers) -> None:
    """Add the ``sim`` subcommand."""
    p = subparsers.add_parser(
        'sim', help='run the simulated world (MAVLink vehicle, NatNet server, plant)',
        description='Run the simulated world in real time until SIGINT/SIGTERM (or for '
        '--duration), or check its real-time behaviour with --realtime-check.')
    p.add_argument('--config', action='append', default=[], metavar='FILE',
                   help='parameter file read after vehicle.yaml and sim.yaml (repeatable; '
                   'later files win)')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='override one flat key, VALUE in YAML (e.g. sim.natnet.rate_hz=100, '
                   'sim.start_xy_m=[1.0,0.5]); repeatable')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='stop after S seconds instead of waiting for a signal')
    p.add_argument('--realtime-check', action='store_true',
                   help='measure step and telemetry lateness with a 500 Hz ATTITUDE client')
    p.add_argument('--seconds', type=float, default=None, metavar='S',
                   help='length of --realtime-check (default 10)')
    p.add_argument('--json', action='store_true',
                   help='with --realtime-check: print one JSON object on stdout')
    p.set_defaults(func=run)


def parse_sets(items: List[str]) -> Dict[str, Any]:
    """``['KEY=VALUE', ...]`` to a dict, each VALUE parsed as YAML.

    Raises:
        ParameterError: For an item without '=' or with a VALUE that is not YAML.
    """
    out: Dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition('=')
        key = key.strip()
        if not sep or not key:
            raise ParameterError(f'--set {item!r}: expected KEY=VALUE')
        try:
            out[key] = yaml.safe_load(raw) if raw.strip() else ''
        except yaml.YAMLError as exc:
            raise ParameterError(f'--set {key}: value {raw!r} is not YAML: {exc}') from None
    return out


def run(args) -> int:
    """Entry point of ``slungload sim``; returns the exit status."""
    if args.seconds is not None and not args.realtime_check:
        print('slungload sim: --seconds needs --realtime-check (use --duration to run for a '
              'fixed time)', file=sys.stderr)
        return 2
    if args.json and not args.realtime_check:
        print('slungload sim: --json needs --realtime-check', file=sys.stderr)
        return 2
    files = default_config_files(('vehicle.yaml', 'sim.yaml')) + list(args.config)
    params = load_sim_params(files, parse_sets(args.set))
    if args.realtime_check:
        seconds = 10.0 if args.seconds is None else float(args.seconds)
        if not seconds > 0.0:
            print('slungload sim: --seconds must be > 0', file=sys.stderr)
            return 2
        return realtime_check(params, seconds, args.json)
    return _serve(params, args.duration)


class _Signals:
    """SIGINT/SIGTERM set an event while installed; the old handlers come back on exit."""

    def __init__(self):
        self.event = threading.Event()
        self.received = None
        self._old = {}

    def _handler(self, signum, _frame):
        self.received = signal.Signals(signum).name
        self.event.set()

    def __enter__(self) -> '_Signals':
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _serve(params: Dict[str, Any], duration) -> int:
    with _Signals() as sigs:
        world = SimWorld(params)
        try:
            world.start()
            _log.info('sim serving: %s', world.describe_ports())
            deadline = None if duration is None else time.monotonic() + float(duration)
            while world.running:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0.0:
                    break
                if sigs.event.wait(0.2 if left is None else min(left, 0.2)):
                    _log.info('sim: %s received, stopping', sigs.received)
                    break
        finally:
            world.stop()
        error = world.loop_error
    rep = world.realtime_report()
    _log.info('sim stopped after %d steps (p99 step lateness %.3f ms, %d overruns); ports '
              'closed', rep.steps, rep.integration.p99_ms, rep.integration.overruns)
    if error is not None:
        print(f'slungload sim: the world loop failed: {error}', file=sys.stderr)
        return 1
    return 0


def realtime_check(params: Dict[str, Any], seconds: float, as_json: bool = False) -> int:
    """Run the world with a 500 Hz ATTITUDE client and report lateness; 0 = pass, 1 = fail.

    The world and the client use ephemeral loopback ports, so the check never collides with a
    running simulator.
    """
    from ..core.params import VehicleParams
    mav = {k: v for k, v in params.items() if k.startswith('sim.mavlink.')}
    key_file = str(mav.get('sim.mavlink.signing_key_file', ''))
    profile = str(mav.get('sim.mavlink.profile', 'px4'))
    thrust_map = VehicleParams.from_params(params).thrust_map
    endpoint = MavlinkEndpoint(MavlinkConfig(url='udpin:127.0.0.1:0', profile=profile,
                                             attitude_rate_hz=_ATTITUDE_RATE_HZ,
                                             signing_key_file=key_file), thrust_map)
    world = None
    try:
        local = dict(params)
        local.update({'sim.mavlink.bind': '127.0.0.1:0',
                      'sim.mavlink.remote': f'127.0.0.1:{endpoint.local_address[1]}',
                      'sim.natnet.command_port': 0})
        world = SimWorld(local)
        endpoint.start()
        world.start()
        deadline = time.monotonic() + 3.0
        while not endpoint.vehicle_status().connected:
            if time.monotonic() > deadline or not world.running:
                print('slungload sim: realtime check: no HEARTBEAT from the simulated vehicle',
                      file=sys.stderr)
                return 1
            time.sleep(0.01)
        result = endpoint.request_attitude_stream()
        if not result.ok:
            print(f'slungload sim: realtime check: ATTITUDE request failed: {result.detail}',
                  file=sys.stderr)
            return 1
        time.sleep(0.2)
        world.reset_realtime_stats()
        rx0 = endpoint.stats().attitude_received
        time.sleep(seconds)
        report = world.realtime_report()
        received = endpoint.stats().attitude_received - rx0
    finally:
        if world is not None:
            world.stop()
        endpoint.close()
    integ, tel = report.integration, report.telemetry
    reasons = []
    if integ.p99_ms >= P99_LIMIT_MS:
        reasons.append(f'integration p99 {integ.p99_ms:.3f} ms >= {P99_LIMIT_MS:g} ms')
    if tel.count == 0:
        reasons.append('no ATTITUDE was sent')
    elif tel.p99_ms >= P99_LIMIT_MS:
        reasons.append(f'telemetry p99 {tel.p99_ms:.3f} ms >= {P99_LIMIT_MS:g} ms')
    if as_json:
        out = report.to_dict()
        out['seconds'] = round(report.seconds, 6)
        out['attitude_received'] = received
        out['pass'] = not reasons
        print(json.dumps(out))
    else:
        rate = world.scenario.rate_hz
        print(f'realtime check: {report.seconds:.2f} s, {report.steps} steps at {rate:g} Hz, '
              f'{report.resyncs} resyncs')
        print(f'  integration: p50 {integ.p50_ms:.3f} ms  p99 {integ.p99_ms:.3f} ms  '
              f'max {integ.max_ms:.3f} ms  overruns {integ.overruns}')
        print(f'  telemetry (ATTITUDE at {_ATTITUDE_RATE_HZ:g} Hz, {tel.count} sent): '
              f'p50 {tel.p50_ms:.3f} ms  p99 {tel.p99_ms:.3f} ms  max {tel.max_ms:.3f} ms  '
              f'gaps {tel.overruns}')
        print(f'  client received {received} ATTITUDE '
              f'({received / max(report.seconds, 1e-9):.1f} Hz)')
        print('PASS' if not reasons else 'FAIL')
    for why in reasons:
        print(f'slungload sim: realtime check failed: {why}', file=sys.stderr)
    return 1 if reasons else 0
