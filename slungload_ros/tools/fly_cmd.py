"""`slungload fly --sim`: fly one mission through the real node graph against the simulator.

Every node and the simulator run as separate processes (:mod:`slungload_ros.tools.graph`). An
rclpy probe node inside this process waits until the graph is ready, calls the mission
services in order (init, takeoff, automatic, land once the plan has finished and the residual
swing has been sampled, kill), watches ``mission/state``, ``mission/phase``, the commands and
the simulator's ground truth (this harness is its only reader), then stops every process and
prints a summary (``--json``: one object with exactly the keys of :data:`SUMMARY_KEYS`).

Definitions (msg_docs/bridges.md):

* transport figures: the legs are the ``waypoint i/n`` phases in Auto, each to waypoint i;
  the delivery leg (by default the one whose waypoint lies farthest from where the
  quadrotor was when the first leg began; ``--delivery-index``, 0-based, chooses the
  waypoint), arrival, delivery error (the QUADROTOR's, as the plan commands it), initial
  swing, max swing in transport, residual swing (the largest over
  ``metrics.residual_window_s`` after arrival), altitude deviation and recovery, and the
  share of commands at a bound are :mod:`slungload_ros.core.transport_metrics`'s, on the
  ground truth: the definitions ``slungload plot`` uses on the bag. The land call waits for
  the residual window to pass.
* swing: the ground-truth cable angle from vertical, acos(cos theta_L cos phi_L).
* latency: the simulator's own samples (``sim/latency``, msg_docs/sim.md): a NatNet frame
  leaving the simulator to the first SET_ATTITUDE_TARGET computed from it reaching the
  vehicle's socket (mocap bridge, estimator, controller, drone bridge, two UDP and three DDS
  hops), for the frames sent between the takeoff call and the land call. Without them (a
  simulator that does not publish them), the probe's own: a frame's stamp to the arrival
  of the first ``control/attitude_thrust`` carrying it.
* control period: the interval between consecutive ``control/attitude_thrust`` messages as the
  controller published them (the middleware's source timestamps, taken in the controller's
  process), from the takeoff call to the land call. The probe runs time-shared, so its own
  receive times would add its scheduling to the figure; the delivery is in the latency.
* mocap period: the interval between consecutive NatNet frames as the simulator sent them
  (the send times of ``sim/latency``), over the same window; nominally 1 /
  ``sim.natnet.rate_hz`` (20 ms at 50 Hz). The simulator's frame timer runs real time and does
  little else, so a frame late by more than a millisecond or two is a pause of the machine
  during this flight, not the graph's doing. (Its p99 is not a bound of the control
  period's: the two run at different rates.) ``slungload bench host`` measures such pauses
  without a flight.
* fallbacks: ``fallbacks_total`` of ``control/solver`` at the end.
* load: the estimator's identification of the load at the end (core/load_id.py: status,
  cable, load and vehicle mass, windows; tools/flight_load.py), None if none was reported.
* touchdown speed: the quadrotor's fastest descent (ground-truth velocity) from the land
  call to the end of the record: the descent rate until touchdown, then the drop of the last
  ``landing.touchdown_height_m`` once the motors idle. Over ``--max-touchdown-speed`` the
  flight fails (a hard landing: e.g. a ``flight.ground_z_m`` that is not the floor).
* scheduling: per process, the policy its threads run with once the graph is ready
  (``'fifo 50'``, ``'other nice 10'``; config/scheduling.yaml). A chain process at ``other``
  means the machine refused real time (see its log), and the latency figures depend on the
  machine's load. ``fly`` is this harness: its probe runs real time below every node of the
  graph (:data:`PROBE_SCHEDULING`) so that a busy station does not leave holes in its record,
  and the processes it starts afterwards (``--churn``) begin time-shared.
"""

import math
import os
import signal
import sys
import tempfile
import time
from typing import Dict, List, Optional, Sequence

import numpy as np

from ..core.errors import ParameterError, SlungLoadError
from ..core.registry import controller_kinds
from .common import add_namespace_arg, emit_json, parse_set
from ..io.scheduling import SchedulingRequest, apply_scheduling, process_scheduling
from .graph import (Graph, GraphError, config_files, graph_specs, node_parameters,
                    port_offset_overrides)
from .flight_load import describe_summary_load, identified_load, load_accepted
from .flight_probe import FlightProbe as _Probe
from .flight_probe import FlightRecord
from .churn_cmd import end_churn, start_churn
from .flight_summary import (arrival_time, diagnostics_seen, mocap_periods, summarise_flight,
                             touchdown_speed, transport_of, unmeasured_figure)
from .progress import Progress

# The summary's figures are defined in flight_summary.py; re-exported for existing callers.
__all__ = ['register', 'run', 'SUMMARY_KEYS', 'FlightRecord', 'summarise_flight',
           'load_plan_file', 'delivery_index', 'diagnostics_seen', 'mocap_periods',
           'touchdown_speed', 'arrival_time']

SUMMARY_KEYS = ('success', 'states_visited', 'delivery_waypoint', 'delivery_error_m',
                'initial_swing_deg', 'max_swing_transport_deg', 'arrival_s',
                'residual_swing_deg', 'altitude_max_deviation_m', 'altitude_recovery_s',
                'legs', 'input_at_bound_pct', 'latency_ms', 'control_period_ms',
                'estimate_period_ms', 'mocap_period_ms', 'fallbacks', 'touchdown_speed_mps',
                'duration_s', 'diagnostics', 'bag', 'scheduling', 'churn', 'load')
#: The state sequence of a complete flight (graph contract).
EXPECTED_STATES = ['Off', 'Idle', 'Hover', 'Auto', 'Idle', 'Off']


def register(subparsers) -> None:
    """Add the ``fly`` subcommand."""
    p = subparsers.add_parser(
        'fly', help='fly one mission through the node graph against the simulator',
        description='Start the simulator and every node as separate processes, fly init, '
        'takeoff, automatic (the plan), land and kill, stop everything and print a summary.')
    add_flight_arguments(p)
    p.set_defaults(func=run)


def add_flight_arguments(p) -> None:
    """The options of a simulated flight (``fly``, and ``fault`` on top of them)."""
    p.add_argument('--sim', action='store_true', required=True,
                   help='fly against the simulator (required: real flights use '
                   'scripts/start_graph.sh --no-sim and scripts/mission.sh)')
    p.add_argument('--controller', choices=controller_kinds(), default=None,
                   help='controller.type (default: config/controller.yaml)')
    p.add_argument('--feedback', choices=('error', 'position'), default=None,
                   help='controller.feedback (default: config/controller.yaml)')
    p.add_argument('--plan', metavar='FILE', default=None,
                   help='YAML with plan.* keys (waypoints_m, dwell_s, ...), either bare or '
                   'as a ROS 2 parameter file')
    add_namespace_arg(p, 'ROS namespace of the vehicle')
    p.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                   help='parameter for every node but the simulator (YAML value); repeatable')
    p.add_argument('--sim-set', action='append', default=[], metavar='KEY=VALUE',
                   help='parameter of the simulator (e.g. sim.natnet.rate_hz=100); repeatable')
    p.add_argument('--port-offset', type=int, default=0, metavar='N',
                   help='move every MAVLink and NatNet port of this vehicle by N (a second '
                   'vehicle on the same host)')
    p.add_argument('--no-realtime', action='store_true',
                   help='run every process time-shared (scheduling.policy other, keeping '
                   'the niceness) instead of the SCHED_FIFO of config/scheduling.yaml')
    p.add_argument('--domain-id', type=int, default=None, metavar='ID',
                   help='ROS_DOMAIN_ID of the graph and the probe (default: $ROS_DOMAIN_ID '
                   'or 0)')
    p.add_argument('--log-dir', metavar='DIR', default=None,
                   help='per-process logs, generated parameter files and graph.pids '
                   '(default: a new directory under the temp dir, kept)')
    p.add_argument('--launcher', choices=('python', 'ros2', 'auto'), default='python',
                   help="python: this interpreter runs each node module; ros2: 'ros2 run'")
    p.add_argument('--compose', action='store_true',
                   help='run the mocap bridge, drone bridge, estimator and controller as one '
                   'process (the chain executable: the same nodes and topics, passed in '
                   'the process; one fault domain) instead of four')
    p.add_argument('--delivery-index', type=int, default=None, metavar='I',
                   help='0-based delivery waypoint (default: the one farthest from where '
                   'the transport began)')
    p.add_argument('--max-touchdown-speed', type=float, default=1.0, metavar='M/S',
                   help='fail the flight when the quadrotor descends faster than this after '
                   'the land call (ground truth) [m/s]')
    p.add_argument('--ready-timeout', type=float, default=60.0, metavar='S',
                   help='wait this long for the graph to come up [s]')
    p.add_argument('--timeout', type=float, default=300.0, metavar='S',
                   help='give up (land, kill) when the flight takes longer [s]')
    p.add_argument('--bag', default=None, metavar='DIR',
                   help='record the flight into this rosbag2 folder (must not exist; '
                   'default: <log-dir>/bag)')
    p.add_argument('--no-record', action='store_true',
                   help='do not record the flight (every flight is recorded by default)')
    p.add_argument('--churn', type=int, default=0, metavar='N',
                   help='while flying, N short-lived ROS participants join the graph and '
                   'leave it, as ros2 commands do (slungload churn); default 0')
    p.add_argument('--churn-interval', type=float, default=2.0, metavar='S',
                   help='seconds between two --churn participants (default 2)')
    p.add_argument('--json', action='store_true',
                   help='print one JSON object on stdout and no progress lines')


# --------------------------------------------------------------------------------------------
# Plan and metrics (ROS-free)
# --------------------------------------------------------------------------------------------

def load_plan_file(path: str) -> Dict[str, object]:
    """``plan.*`` overrides from a YAML file: ``plan: {...}``, bare keys, or a ROS 2
    parameter file (any section).

    Raises:
        ParameterError: If the file cannot be read or holds no plan keys.
    """
    from ..params.schema import flatten, read_yaml_mapping
    doc = read_yaml_mapping(path, where=f'--plan {path}', what='plan file',
                            keys='plan keys or node names')
    if any(isinstance(v, dict) and 'ros__parameters' in v for v in doc.values()):
        flat = {}
        for v in doc.values():
            if isinstance(v, dict):
                flat.update(flatten(v.get('ros__parameters') or {}))
    else:
        flat = flatten(doc)
    out = {}
    for key, value in flat.items():
        key = key if key.startswith('plan.') else 'plan.' + key
        out[key] = value
    if 'plan.waypoints_m' not in out:
        raise ParameterError(f'--plan {path}: no waypoints_m (x, y, z triples)')
    return out


def delivery_index(waypoints: np.ndarray, index: int) -> int:
    """``--delivery-index``, checked against the plan, as a 0-based waypoint (negative counts
    from the end). Without it the delivery leg is the farthest
    (:func:`~slungload_ros.core.transport_metrics.delivery_leg`).

    Raises:
        ParameterError: ``index`` outside the plan.
    """
    n = len(waypoints)
    if not -n <= index < n:
        raise ParameterError(f'--delivery-index {index}: the plan has {n} waypoints')
    return index % n


#: The harness's probe: real time, so that time-shared work on a busy station (four busy
#: loops, twenty ``ros2`` processes starting) does not starve the thread that records the
#: flight, and below the mission (30 in config/scheduling.yaml) and the rest of the graph so
#: that the record never delays what it measures.
PROBE_SCHEDULING = SchedulingRequest('fifo', 20, 0, reset_on_fork=True)


class _FlightFailed(SlungLoadError):
    """The mission did not complete; the message says why."""


def _last_warning(graph: Graph, name: str = 'mission') -> str:
    """The last WARN/ERROR line of a node's log ('' if none), to say why a flight failed."""
    path = os.path.join(graph.log_dir, f'{name}.log')
    try:
        with open(path, errors='replace') as fh:
            lines = [ln.strip() for ln in fh if '[WARN]' in ln or '[ERROR]' in ln]
    except OSError:
        return ''
    return lines[-1] if lines else ''


def _wait(graph: Graph, probe: _Probe, pred, timeout_s: float, what: str,
          allowed_states: Optional[Sequence[str]] = None) -> None:
    """Wait for pred() while every process lives and the mission stays in ``allowed_states``.

    Raises:
        _FlightFailed: On timeout, or at once when the mission moved to another state on its
            own (an automatic landing after link loss, geofence, take-off timeout).
        GraphError: A process died.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        graph.check()
        if pred():
            return
        if allowed_states is not None and probe.state not in allowed_states:
            why = _last_warning(graph)
            raise _FlightFailed(f'mission went to {probe.state!r} (phase {probe.phase!r}) '
                                f'while waiting for {what}' + (f': {why}' if why else ''))
        if time.monotonic() > deadline:
            raise _FlightFailed(f'timed out after {timeout_s:g} s waiting for {what} (state '
                                f'{probe.state!r}, phase {probe.phase!r})')
        time.sleep(0.05)


#: How long an init refused for a link that blinked is asked again [s].
BLINK_RETRY_S = 5.0


def _step(graph, probe, progress, event, want_state, timeout_s, want_phase=None,
          retry_s: float = 0.0) -> None:
    """Call mission/<event> and wait for the state (and phase) it leads to.

    ``retry_s`` > 0: a refusal because the mission has not yet received some link at all
    ('never received': it is still discovering the graph, which takes seconds on a loaded
    machine), or an init refused for a link that went stale while the vehicle armed on the
    floor, is retried for that long. Any other refusal fails the flight at once.
    """
    progress.phase(f'mission/{event}')
    before = probe.state
    start = time.monotonic()
    deadline = start + retry_s
    while True:
        ok, message = probe.call(event, timeout_s=15.0)
        # A link that is still coming up ('never received') is retried for retry_s. One that
        # blinked while the vehicle armed on the floor ('none for 0.52 s': init then disarms
        # again) gets BLINK_RETRY_S: a link that stays quiet that long is a real fault, and
        # the flight fails with the mission's reason. Any other refusal is the answer.
        blink = event == 'init' and 'none for' in message
        transient = 'never received' in message or blink
        limit = min(deadline, start + BLINK_RETRY_S) if blink else deadline
        if ok or not transient or time.monotonic() >= limit:
            break
        progress.phase(f'mission/{event} refused ({message}); retrying')
        graph.check()
        time.sleep(0.5)
    if not ok and 'no answer within' in message:
        # The answer can be lost or late while the harness, which runs time-shared, is
        # starved (other processes joining the graph); the mission's latched state says
        # whether the call was taken.
        taken = probe.wait_state_published_after(want_state, start, 5.0)
        if taken is not None:
            progress.phase(f'{message}, but mission/state is {want_state}: taken')
            probe.note_event(event, taken)
            ok = True
    if not ok:
        raise _FlightFailed(f'mission/{event} refused: {message}')
    _wait(graph, probe, lambda: probe.state == want_state, timeout_s,
          f'mission/state {want_state} after {event}', (before, want_state))
    if want_phase is not None:
        _wait(graph, probe, lambda: probe.phase == want_phase, timeout_s,
              f'mission/phase {want_phase} after {event}', (want_state,))


def _fly(graph: Graph, probe: _Probe, progress: Progress, plan: dict, args,
         in_auto=None, watch=None) -> None:
    """The flight sequence; ``in_auto()`` runs once Auto began, and returns False to end the
    flight there (a rehearsed fault that the graph, not the harness, must end).

    ``watch``: an object whose ``auto(graph, probe)`` runs once Auto began and ``done(graph,
    probe)`` once the plan has finished, before the land call (``slungload bench graph``
    samples the processes over that window); :func:`run` gives it the summary as well
    (``flight_summary(summary)``)."""
    waypoints, metrics, delivery = plan['waypoints'], plan['metrics'], plan['delivery']
    t_end = time.monotonic() + args.timeout
    _step(graph, probe, progress, 'init', 'Idle', 15.0, retry_s=args.ready_timeout)
    _step(graph, probe, progress, 'takeoff', 'Hover', plan['takeoff_timeout'] + 15.0,
          'hovering')
    # Auto is refused until the estimator has identified the load (estimator/load): a
    # hanging load may need a few more seconds of hover than the take-off.
    progress.phase('waiting for the load identification (estimator/load)')
    _wait(graph, probe, lambda: load_accepted(probe.rec.load), plan['takeoff_timeout'],
          'estimator/load converged', ('Hover',))
    _step(graph, probe, progress, 'automatic', 'Auto', 15.0)
    if watch is not None:
        watch.auto(graph, probe)
    if in_auto is not None and not in_auto():
        return
    where = 'the farthest from the start' if delivery is None else f'{delivery + 1}'
    progress.phase(f'flying the plan ({len(waypoints)} waypoints, delivery at waypoint '
                   f'{where})')
    last_phase = None

    def plan_done():
        nonlocal last_phase
        if probe.phase != last_phase:
            last_phase = probe.phase
            progress.phase(f'mission/phase {last_phase}')
        if probe.phase != 'holding':
            return False
        # The residual swing needs its window after arrival (after the plan ended, if the
        # quadrotor never arrived: the figure is then null).
        rec = probe.snapshot()
        arrived = arrival_time(rec, waypoints, metrics, delivery)
        if arrived is None:
            legs, _ = transport_of(rec, waypoints, metrics, delivery)
            arrived = legs[-1][1].t_start if legs else time.time()
        return time.time() >= arrived + metrics.residual_window_s + 0.5

    _wait(graph, probe, plan_done, max(t_end - time.monotonic(), 1.0),
          'the plan to finish (phase holding)', ('Auto',))
    if watch is not None:
        watch.done(graph, probe)
    _step(graph, probe, progress, 'land', 'Idle', 15.0)
    _wait(graph, probe, lambda: probe.phase == 'landed', max(t_end - time.monotonic(), 30.0),
          'mission/phase landed', ('Idle',))
    _step(graph, probe, progress, 'kill', 'Off', 15.0)
    # The simulator publishes its latency samples every 0.5 s: take the last batch.
    time.sleep(0.7)


class _Terminated(Exception):
    """SIGTERM or SIGHUP reached the harness (``timeout``, ``kill``, a closed terminal)."""


class _TerminationSignals:
    """While installed, SIGTERM and SIGHUP raise :class:`_Terminated` in the main thread, so
    the harness kills the motors and stops its graph as it does on Ctrl-C; without this their
    default action ended the harness at once and left every process of the graph running.
    Later signals are ignored until the cleanup is over. Old handlers return on exit."""

    SIGNALS = (signal.SIGTERM, signal.SIGHUP)

    def __enter__(self):
        self._old = {s: signal.signal(s, self._raise) for s in self.SIGNALS}
        return self

    def _raise(self, signum, _frame):
        for s in self.SIGNALS:
            signal.signal(s, signal.SIG_IGN)
        raise _Terminated(signal.Signals(signum).name)

    def __exit__(self, *exc):
        for s, old in self._old.items():
            signal.signal(s, old)
        return False


def _plan_info(params: dict, args, files, node_ov: dict) -> dict:
    """The plan's waypoints, the delivery waypoint, the ``metrics.*`` thresholds and the
    command bounds of the flight."""
    from ..core.flight_plan import FlightPlan
    from ..core.params import VehicleParams
    from ..core.transport_metrics import MetricsParams
    from ..params import resolve
    plan = FlightPlan.from_params(params)
    waypoints = np.array([wp.position for wp in plan.waypoints], dtype=float)
    vehicle = VehicleParams.from_params(node_parameters('controller', files, node_ov))
    metrics = MetricsParams.from_params(resolve(
        'evaluate', files, {k: v for k, v in node_ov.items() if k.startswith('metrics.')},
        origin='--set'))
    return {'waypoints': waypoints, 'metrics': metrics,
            'tolerance': plan.position_tolerance_m,
            'delivery': None if args.delivery_index is None
            else delivery_index(waypoints, args.delivery_index),
            'bounds': (vehicle.u_min, vehicle.u_max),
            'takeoff_timeout': float(params.get('mission.takeoff_timeout_s', 30.0))}


def run(args, fault=None, watch=None) -> int:
    """Fly; returns 0 when the mission completed, 1 when it failed (reason on stderr).

    ``fault``: a :class:`~slungload_ros.tools.fault_cmd.FaultPlan` to apply in Auto (the
    ``slungload fault`` command); the flight is then judged by how the graph handles it.
    ``watch``: see :func:`_fly`.
    """
    t0 = time.monotonic()
    name = 'fly' if fault is None else 'fault'
    why = fault.check() if fault is not None else ''
    if why:
        print(f'slungload fault: {why}', file=sys.stderr)
        return 2
    if not (math.isfinite(args.max_touchdown_speed) and args.max_touchdown_speed > 0.0):
        print(f'slungload {name}: --max-touchdown-speed must be > 0 m/s, got '
              f'{args.max_touchdown_speed:g}', file=sys.stderr)
        return 2
    progress = Progress(name, enabled=not args.json)
    files = config_files()
    node_ov, sim_ov = port_offset_overrides(args.port_offset, files)
    if args.controller:
        node_ov['controller.type'] = args.controller
    if args.feedback:
        node_ov['controller.feedback'] = args.feedback
    if args.plan:
        node_ov.update(load_plan_file(args.plan))
    node_ov.update(parse_set(args.set))
    sim_ov.update(parse_set(args.sim_set))
    rec_ov = {}
    if args.no_realtime:
        for ov in (node_ov, sim_ov, rec_ov):
            ov.update({'scheduling.policy': 'other', 'scheduling.priority': 0})
    plan = _plan_info(node_parameters('mission', files, node_ov), args, files, node_ov)
    domain = args.domain_id if args.domain_id is not None else int(
        os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    log_dir = args.log_dir or tempfile.mkdtemp(prefix='slungload_fly_')
    bag = None
    if not args.no_record:
        bag = os.path.abspath(args.bag or os.path.join(log_dir, 'bag'))
        if os.path.exists(bag):
            print(f'slungload fly: --bag {bag} already exists; choose a new folder',
                  file=sys.stderr)
            return 2
    specs = graph_specs(log_dir, args.ns, node_ov, sim_ov, files=files,
                        compose=getattr(args, 'compose', False))
    if bag is not None:
        # The recorder starts first so that it holds every message of the flight.
        rec = graph_specs(log_dir, args.ns, {'output': bag, **rec_ov}, None,
                          nodes=('recorder',), files=files)
        specs = rec + specs
    # The simulated flight runs every participant on this machine: discovery stays on the
    # loopback unless the caller chose otherwise (the probe, in this process, reads it too).
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    graph = Graph(specs, log_dir, env={'ROS_DOMAIN_ID': str(domain)}, launcher=args.launcher)
    with _TerminationSignals():
        return _run_graph(args, t0, progress, plan, domain, log_dir, bag, graph, fault, watch)


def _run_graph(args, t0, progress, plan, domain, log_dir, bag, graph, fault=None,
               watch=None) -> int:
    failure = None
    probe = None
    churn = None
    scheduling: Dict[str, str] = {}
    try:
        progress.phase(f'starting {len(graph.specs)} processes (logs in {log_dir})')
        graph.start()
        if bag is not None:
            rec_log = os.path.join(log_dir, 'recorder.log')
            graph.wait_for(lambda: _log_has(rec_log, 'recording to'), args.ready_timeout,
                           'the recorder')
        probe = _Probe(domain, args.ns)
        if not args.no_realtime:
            # The probe's threads exist now; what they receive is the whole record.
            harness = apply_scheduling(PROBE_SCHEDULING)
            if not harness.ok:
                progress.phase(f'the probe runs time-shared: {harness.error}')
        progress.phase('waiting for the graph')
        graph.wait_for(lambda: not probe.missing(), args.ready_timeout,
                       'the graph (still missing: see below)')
        if bag is not None:
            # The bag must hold the whole state sequence from Off: wait until discovery has
            # matched the recorder with the mission (a latched sample then arrives at once).
            prefix = '/' + args.ns.strip('/') if args.ns.strip('/') else ''
            first = [f'first sample on {prefix}/mission/{t}' for t in ('state', 'phase')]
            graph.wait_for(lambda: all(_log_has(rec_log, f) for f in first),
                           args.ready_timeout, 'the recorder to receive mission/state and '
                           'mission/phase')
        # Each node sets its own policy once built (config/scheduling.yaml); by now all are.
        scheduling = {p.name: process_scheduling(p.popen.pid) for p in graph.procs}
        scheduling['fly'] = process_scheduling(os.getpid())
        if args.churn > 0:
            churn = start_churn(args.churn, args.churn_interval, args.ns, domain)
        in_auto = None
        if fault is not None:
            from .fault_cmd import apply_fault
            in_auto = lambda: apply_fault(fault, graph, probe, progress, args)  # noqa: E731
        _fly(graph, probe, progress, plan, args, in_auto, watch)
    except GraphError as exc:
        missing = probe.missing() if probe is not None else []
        failure = str(exc) + (f'; still missing: {", ".join(missing)}' if missing else '')
    except _FlightFailed as exc:
        failure = str(exc)
    except KeyboardInterrupt:
        failure = 'interrupted'
    except _Terminated as exc:
        failure = f'terminated by {exc}'
    finally:
        # Nothing interrupts the cleanup: the motors must stop and the graph go.
        for sig in _TerminationSignals.SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        if probe is not None and failure is not None and probe.state not in (None, 'Off'):
            # Whatever went wrong, stop the motors before the graph goes away.
            probe.call('kill', timeout_s=5.0)
        if churn is not None:
            progress.phase('waiting for the --churn participants')
            churn = end_churn(churn)
        progress.phase('stopping the graph')
        record = probe.snapshot() if probe is not None else FlightRecord()
        try:
            if probe is not None:
                probe.close()
        finally:
            try:
                graph.stop()
            except GraphError as exc:
                failure = failure or str(exc)
    summary = summarise_flight(record, plan['waypoints'], plan['metrics'], plan['delivery'],
                               failure is None, time.monotonic() - t0, plan['bounds'])
    summary['bag'] = None
    summary['scheduling'] = scheduling
    summary['churn'] = churn
    summary['load'] = identified_load(record)
    if fault is not None:
        from .fault_cmd import judge_fault
        summary['fault'], why = judge_fault(fault, record, log_dir, args)
        if why:
            failure = failure or why
            summary['success'] = False
    if bag is not None:
        summary['bag'] = bag if os.path.isfile(os.path.join(bag, 'metadata.yaml')) else None
        if summary['bag'] is None:
            failure = failure or f'the recorder did not close {bag}'
            summary['success'] = False
    killed = fault is not None and fault.kind == 'kill'
    if failure is None and summary['states_visited'] != EXPECTED_STATES and not killed:
        failure = f'states visited {summary["states_visited"]}, expected {EXPECTED_STATES}'
        summary['success'] = False
    if failure is None and fault is None:
        failure = unmeasured_figure(summary, plan['tolerance'])
        if failure is not None:
            summary['success'] = False
    speed = summary['touchdown_speed_mps']
    if failure is None and speed is not None and speed > args.max_touchdown_speed:
        failure = (f'hard landing: the quadrotor descended at {speed:.2f} m/s after the land '
                   f'call (limit --max-touchdown-speed {args.max_touchdown_speed:g} m/s); is '
                   'flight.ground_z_m the floor?')
        summary['success'] = False
    if watch is not None:
        watch.flight_summary(summary)
    if args.json:
        emit_json(summary)
    else:
        _print_summary(summary, log_dir)
    if failure is not None:
        name = 'fly' if fault is None else 'fault'
        print(f'slungload {name}: mission failed: {failure}', file=sys.stderr)
        return 1
    return 0


def _log_has(path: str, text: str) -> bool:
    try:
        with open(path, errors='replace') as fh:
            return text in fh.read()
    except OSError:
        return False


def _print_summary(s: dict, log_dir: str) -> None:
    def fmt(v, unit=''):
        return 'n/a' if v is None else f'{v:g}{unit}'
    lines = [
        f"result:                  {'success' if s['success'] else 'FAILED'}",
        f"states visited:          {' -> '.join(s['states_visited']) or 'none'}",
        f"delivery error:          {fmt(s['delivery_error_m'], ' m')}",
        f"initial swing:           {fmt(s['initial_swing_deg'], ' deg')}",
        f"max swing in transport:  {fmt(s['max_swing_transport_deg'], ' deg')}",
        f"arrival after leg start: {fmt(s['arrival_s'], ' s')}",
        f"residual swing:          {fmt(s['residual_swing_deg'], ' deg')}",
        f"altitude max deviation:  {fmt(s['altitude_max_deviation_m'], ' m')} (staying within "
        f"the band after {fmt(s['altitude_recovery_s'], ' s')})",
        'transport time per leg:  ' + (', '.join(
            f"{leg['waypoint']}: {fmt(leg['transport_time_s'], ' s')}" for leg in s['legs'])
            or 'none'),
        'altitude dip per leg:    ' + (', '.join(
            f"{leg['waypoint']}: {fmt(leg['altitude_max_deviation_m'], ' m')} "
            f"({fmt(leg['altitude_recovery_s'], ' s')})" for leg in s['legs']) or 'none'),
        'commands at a bound:     ' + ', '.join(
            f"{k} {fmt(v, ' %')}" for k, v in s['input_at_bound_pct'].items()),
        f"latency p50 / p99:       {fmt(s['latency_ms']['p50'])} / "
        f"{fmt(s['latency_ms']['p99'], ' ms')}",
        f"control period p50/p99:  {fmt(s['control_period_ms']['p50'])} / "
        f"{fmt(s['control_period_ms']['p99'], ' ms')}",
        f"estimate period p99/max: {fmt(s['estimate_period_ms']['p99'])} / "
        f"{fmt(s['estimate_period_ms']['max'], ' ms')}",
        f"mocap period p50/p99:    {fmt(s['mocap_period_ms']['p50'])} / "
        f"{fmt(s['mocap_period_ms']['p99'], ' ms')}  (the simulator's frames, nominal 1/rate)",
        f"solver fallbacks:        {fmt(s['fallbacks'])}",
        f"touchdown speed:         {fmt(s['touchdown_speed_mps'], ' m/s')}",
        f"duration:                {fmt(s['duration_s'], ' s')}",
        f"identified load:         {describe_summary_load(s.get('load'))}",
        f'logs:                    {log_dir}',
    ]
    for name, how in (s.get('scheduling') or {}).items():
        lines.append(f'scheduling {name + ":":13s} {how}')
    diags = s.get('diagnostics') or []
    lines.append(f"diagnostics:             {len(diags) or 'no'} WARN/ERROR report(s)")
    for d in diags:
        lines.append(f"  {d['level']:5s} {d['name']}: {d['message']} (x{d['count']})")
    if s.get('bag'):
        lines.append(f"bag:                     {s['bag']}  (slungload plot {s['bag']} -o DIR)")
    churn = s.get('churn')
    if churn and 'participants' in churn:
        wall = churn['wall_s']
        lines.append(f"churn:                   {churn['ok']} of {churn['participants']} "
                     f"participants answered, {fmt(wall['p50'])} / {fmt(wall['max'], ' s')} "
                     'each (p50 / max)')
        lines.extend(f'  failed: {e}' for e in churn['errors'])
    elif churn:
        lines.append(f"churn:                   error: {churn.get('error')}")
    if s.get('fault'):
        lines.append('fault:')
        lines.extend(f'  {k}: {v}' for k, v in s['fault'].items() if k != 'reasons')
        lines.extend(f'  logged: {r}' for r in s['fault'].get('reasons', []))
    lines.extend(timing_notes(s))
    print('\n'.join(lines))


#: The timing targets of a flight [ms]: latency p99, and the control period's p99 over its
#: p50 (10 ms at 100 Hz: within 2 ms).
LATENCY_P99_TARGET_MS = 5.0
PERIOD_P99_MARGIN_MS = 2.0


def timing_notes(s: dict) -> List[str]:
    """Lines that say which timing target a summary missed, and whether the machine paused.

    The simulator's frame timer does almost nothing, so frames late by more than the period
    margin mean the machine itself paused during the flight (docs/design.md, "Node graph
    timing"); ``slungload bench host`` then measures how often, without a flight.
    """
    lat, per, moc = s['latency_ms'], s['control_period_ms'], s['mocap_period_ms']
    missed = []
    if lat['p99'] is not None and lat['p99'] > LATENCY_P99_TARGET_MS:
        missed.append(f"latency p99 {lat['p99']:g} ms > {LATENCY_P99_TARGET_MS:g} ms")
    if per['p99'] is not None and per['p50'] is not None \
            and per['p99'] > per['p50'] + PERIOD_P99_MARGIN_MS:
        missed.append(f"control period p99 {per['p99']:g} ms > p50 + "
                      f"{PERIOD_P99_MARGIN_MS:g} ms")
    if not missed:
        return []
    out = [f"timing:                  missed {'; '.join(missed)}"]
    if moc['p99'] is not None and moc['p50'] is not None \
            and moc['p99'] > moc['p50'] + PERIOD_P99_MARGIN_MS:
        out.append(f"                         the simulator's own frames were late too (p99 "
                   f"{moc['p99']:g} ms for {moc['p50']:g}): the machine paused; "
                   f"`slungload bench host` measures its floor")
    return out
