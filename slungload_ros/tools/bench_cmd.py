"""`slungload bench solver`: ProxSuite beside OSQP and DAQP on the QPs of a real closed loop
(`bench host` is tools/host_floor.py, `bench graph` tools/bench_graph.py, `bench recorder`
tools/bench_recorder.py).

Each horizon runs the step scenario in closed loop with the configured MPC (MPC-du by default)
and keeps every QP it solved. The identical sequence is then replayed on each solver, warm
started the way each is meant to be: ProxSuite and DAQP from the shifted previous solution
(primal and duals; DAQP takes its active set from it), the active-set solver of
``controller.solver.qp: active_set`` (core/box_qp.py, bounds only) from the active set of the
shifted previous solution, OSQP with its own warm start of the previous solution after
``update``. Times are wall-clock around update + solve in this process, so they include the
Python call overhead a node pays too.
"""

import time

import numpy as np

from ..core.errors import ParameterError
from ..core.metrics import percentiles
from ..core.box_qp import BoxQP, box_rows
from ..core.mpc import CondensedQP
from ..core.params import SolverParams, VehicleParams
from ..core.registry import controller_kinds
from ..sim.offline import run_closed_loop, step_scenario
from .common import add_config_args, add_namespace_arg, emit_json, load_config
from .progress import Progress

__all__ = ['register', 'record_qps', 'time_solvers']

_BIG = 1e20


def register(sub) -> None:
    p = sub.add_parser('bench', help='benchmarks that print figures',
                       description='solver: ProxSuite, the active-set solver, OSQP and DAQP '
                       'on closed-loop QPs. '
                       'host: the timing floor of this machine (the graph\'s hops, no work). '
                       'graph: a simulated flight\'s latency and each node\'s CPU, wake-ups '
                       'and messages over Auto, between two host floors. '
                       'recorder: the recorder\'s CPU at the graph\'s full rates, and that '
                       'its bag kept every message.')
    p.add_argument('what', choices=('solver', 'host', 'graph', 'recorder'))
    p.add_argument('--horizons', default='10,20,40,80')
    p.add_argument('--controller', choices=controller_kinds(predictive=True), default=None)
    p.add_argument('--seconds', type=float, default=None,
                   help='solver: closed-loop run per horizon (10); host: measurement (30); '
                   'graph: each host floor (10); recorder: measurement (20)')
    p.add_argument('--rate', type=float, default=100.0, help='host: send rate [Hz]')
    p.add_argument('--plot', default=None, metavar='PNG', help='host: plot the distributions')
    p.add_argument('--solvers', default='proxsuite,active_set,osqp,daqp')
    p.add_argument('--json', action='store_true')
    p.add_argument('--domain-id', type=int, default=None, metavar='ID',
                   help='graph, recorder: ROS_DOMAIN_ID of the processes (default: '
                   '$ROS_DOMAIN_ID or 0)')
    p.add_argument('--port-offset', type=int, default=0, metavar='N',
                   help='graph: move the flight\'s MAVLink and NatNet ports by N')
    p.add_argument('--profile', metavar='DIR', default=None,
                   help='graph: also sample every process with py-spy over Auto; raw stacks '
                   'in DIR')
    p.add_argument('--plan', metavar='FILE', default=None,
                   help='graph: fly this plan instead of config/mission.yaml\'s (as fly --plan)')
    p.add_argument('--compose', action='store_true',
                   help='graph: fly the composed chain (as fly --compose): one process in '
                   'place of the mocap bridge, drone bridge, estimator and controller')
    add_namespace_arg(p)
    add_config_args(p)
    p.set_defaults(func=run)


def record_qps(p, kind, horizon, seconds, progress=None):
    """Closed-loop run at horizon N; returns (H, C, [(g, l, u, x_guess), ...])."""
    q = dict(p)
    q['controller.horizon'] = horizon
    q['evaluate.step.duration_s'] = seconds
    vehicle = VehicleParams.from_params(q)
    holder = {}
    originals = {cls: cls.__init__ for cls in (CondensedQP, BoxQP)}

    def recording(original):
        def init(self, *a, **kw):
            original(self, *a, **kw)
            self.record = []
            holder['qp'] = self
        return init
    for cls, original in originals.items():
        cls.__init__ = recording(original)
    try:
        run_closed_loop(q, step_scenario(q, vehicle), kind, None, None, progress)
    finally:
        for cls, original in originals.items():
            cls.__init__ = original
    qp = holder['qp']
    return qp.H, qp.C, qp.record


def _replay(qp, seq):
    # The recorded (g, l, u, guess) sequence through one of the project's QP classes.
    times, xs = [], []
    for g, l, u, xg in seq:
        x, ok, _, ms, _ = qp.solve(g, l, u, xg)
        times.append(ms)
        xs.append(x)
    return times, xs


def _proxsuite(H, C, seq, solver):
    return _replay(CondensedQP(H, C, np.full(C.shape[0], -_BIG), np.full(C.shape[0], _BIG),
                               solver), seq)


def _active_set(H, C, seq, solver):
    if box_rows(C) is None:
        raise _NotApplicable('bounds only; this QP has general rows (du_max)')
    return _replay(BoxQP(H, C, np.full(C.shape[0], -_BIG), np.full(C.shape[0], _BIG), solver),
                   seq)


class _NotApplicable(Exception):
    """A solver that cannot take this QP (the reason is the message)."""


def _osqp(H, C, seq, solver):
    import osqp
    from scipy import sparse
    m = osqp.OSQP()
    g0, l0, u0 = seq[0][0], seq[0][1], seq[0][2]
    m.setup(P=sparse.triu(sparse.csc_matrix(H), format='csc'), q=g0,
            A=sparse.csc_matrix(C), l=np.maximum(l0, -np.inf), u=u0,
            eps_abs=solver.eps_abs, eps_rel=0.0, warm_starting=True, verbose=False,
            polishing=False, max_iter=4000)
    times, xs = [], []
    for g, l, u, _ in seq:
        t0 = time.perf_counter()
        m.update(q=g, l=l, u=u)
        r = m.solve()
        times.append((time.perf_counter() - t0) * 1e3)
        xs.append(np.asarray(r.x))
    return times, xs


def _daqp(H, C, seq, solver):
    import daqp
    times, xs = [], []
    prev = None
    for g, l, u, _ in seq:
        lo = np.where(l <= -_BIG, -1e30, l)
        hi = np.where(u >= _BIG, 1e30, u)
        t0 = time.perf_counter()
        kw = {} if prev is None else {'primal_start': prev}
        x, _, flag, _ = daqp.solve(H, g, C, hi, lo, np.zeros(C.shape[0], dtype=np.intc),
                                   primal_tol=solver.eps_abs, **kw)
        times.append((time.perf_counter() - t0) * 1e3)
        x = np.asarray(x)
        prev = x if flag == 1 else None
        xs.append(x)
    return times, xs


_SOLVERS = {'proxsuite': _proxsuite, 'active_set': _active_set, 'osqp': _osqp,
            'daqp': _daqp}


def time_solvers(H, C, seq, names, solver: SolverParams):
    """Replay seq on each solver; returns {name: (times_ms, solutions)} and skipped names."""
    out, skipped = {}, {}
    for name in names:
        try:
            out[name] = _SOLVERS[name](H, C, seq, solver)
        except ImportError as exc:
            skipped[name] = f'not installed ({exc.name}); pip install .[bench]'
        except _NotApplicable as exc:
            skipped[name] = str(exc)
    return out, skipped


def run(args) -> int:
    if args.what == 'host':
        from .host_floor import run_host
        return run_host(args)
    if args.what == 'graph':
        from .bench_graph import run as run_graph
        return run_graph(args)
    if args.what == 'recorder':
        from .bench_recorder import run as run_recorder
        return run_recorder(args)
    if args.seconds is None:
        args.seconds = 10.0
    p = load_config(args)
    kind = args.controller or p.get('controller.type', 'mpc_du')
    if kind not in controller_kinds(predictive=True):
        raise ParameterError(f'controller.type: bench needs an MPC, got {kind!r}')
    try:
        horizons = [int(h) for h in args.horizons.split(',')]
    except ValueError as exc:
        raise ParameterError(f'--horizons: expected integers, got {args.horizons!r}') from exc
    names = [s.strip() for s in args.solvers.split(',') if s.strip()]
    for n in names:
        if n not in _SOLVERS:
            raise ParameterError(f'--solvers: unknown solver {n!r} ({", ".join(_SOLVERS)})')
    solver = SolverParams.from_params(p)
    result = {name: {} for name in names}
    agreement = {}
    skipped = {}
    sizes = {}
    for i, N in enumerate(horizons):
        bar = Progress(f'[{i + 1}/{len(horizons)}] N={N} closed loop', enabled=not args.json)
        H, C, seq = record_qps(p, kind, N, args.seconds, bar)
        sizes[str(N)] = {'variables': int(H.shape[0]), 'constraints': int(C.shape[0]),
                         'qps': len(seq)}
        timed, skip = time_solvers(H, C, seq, names, solver)
        skipped.update(skip)
        ref = timed.get('proxsuite', next(iter(timed.values()), None))
        for name, (times, xs) in timed.items():
            result[name][str(N)] = {k + '_ms': v for k, v in percentiles(times).items()}
            if ref is not None and name != 'proxsuite' and 'proxsuite' in timed:
                err = max(float(np.max(np.abs(a[:3] - b[:3]))) for a, b in zip(xs, ref[1]))
                agreement.setdefault(name, {})[str(N)] = err
    for name in list(result):
        if not result[name]:
            del result[name]
    ratios = {}
    if 'proxsuite' in result:
        for name in result:
            if name == 'proxsuite':
                continue
            ratios[f'{name}/proxsuite_p99'] = {
                N: result[name][N]['p99_ms'] / max(result['proxsuite'][N]['p99_ms'], 1e-9)
                for N in result[name]}
    out = dict(result)
    out['ratios'] = ratios
    out['first_input_max_abs_diff_vs_proxsuite'] = agreement
    out['problem_sizes'] = sizes
    out['controller'] = kind
    if skipped:
        out['skipped'] = skipped
    if args.json:
        emit_json(out)
        return 0
    print(f'QP solve times on the closed-loop sequence of {kind} (ms, p50 / p99 / max):')
    for name in result:
        for N, r in result[name].items():
            print(f'  {name:10s} N={N:>3s}  {r["p50_ms"]:7.3f} / {r["p99_ms"]:7.3f} / '
                  f'{r["max_ms"]:7.3f}   ({sizes[N]["variables"]} vars, '
                  f'{sizes[N]["constraints"]} rows, {sizes[N]["qps"]} QPs)')
    for key, val in ratios.items():
        print(f'  {key}: ' + ', '.join(f'N={n}: {v:.2f}' for n, v in val.items()))
    for name, why in skipped.items():
        print(f'  {name}: skipped, {why}')
    return 0
