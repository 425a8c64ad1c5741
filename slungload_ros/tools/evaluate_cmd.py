"""`slungload evaluate` and `slungload table`: closed loop without ROS (Sec. 3-8)."""

import sys

from ..core.errors import ParameterError
from ..core.integral_hold import IntegralHoldParams
from ..core.params import VehicleParams
from ..core.reference_shaping import ShapingParams
from ..core.registry import controller_kinds
from ..core.transport_metrics import MetricsParams
from ..sim.offline import disturbance_scenario, run_closed_loop, step_scenario, summarise
from ..sim.robust import robust_cases, worst_of
from .common import add_config_args, emit_json, load_config
from .progress import Progress

__all__ = ['register', 'evaluate', 'evaluate_robust', 'TABLE_3_1']

#: Table 3-1 of the thesis: (controller, feedback) -> (rise s, settling s, overshoot %).
TABLE_3_1 = [
    ('lqi', 'error', 'LQI, error feedback', 2.0, 8.0, 74.0),
    ('lqi', 'position', 'LQI, position feedback', 9.0, 10.0, 0.0),
    ('mpc_i', 'error', 'MPC-I, error feedback', 4.0, 7.0, 30.0),
    ('mpc_i', 'position', 'MPC-I, position feedback', 9.0, 10.0, 0.0),
    ('mpc_du', 'error', 'MPC-du', 5.0, 6.0, 7.0),
]


def register(sub) -> None:
    p = sub.add_parser('evaluate', help='closed-loop run of one controller, faster than real '
                       'time, no ROS')
    p.add_argument('--controller', choices=controller_kinds(), default=None)
    p.add_argument('--feedback', choices=('error', 'position'), default=None)
    p.add_argument('--scenario', choices=('step', 'disturbance', 'transport'), default='step',
                   help='transport: one rest-to-rest leg (evaluate.transport.*), ltv_mpc on '
                   'its plan (docs/design.md, "Time-optimal transport")')
    p.add_argument('--distance', type=float, default=None, metavar='M',
                   help='transport: length of the leg [m] (default '
                   'evaluate.transport.distance_m)')
    p.add_argument('--mass-mismatch', type=float, default=None, metavar='F',
                   help='plant quadrotor mass = (1 + F) x model mass (default from YAML: 0.1)')
    p.add_argument('--shaping', action='store_true',
                   help='handle the set point as the controller node does: move it along '
                   'the minimum-jerk path (controller.shaping.*) instead of the thesis\'s '
                   'step, and hold the LQI/MPC-I integral over the move '
                   '(controller.integral_hold.*)')
    p.add_argument('--robust', action='store_true',
                   help='run the scenario also with each mismatch of evaluate.robust.* '
                   '(docs/design.md, "Robust evaluation") and report the nominal figures, '
                   'the worst of each over the cases, and each case')
    p.add_argument('--plot', default=None, metavar='DIR', help='write PNG figures here')
    p.add_argument('--json', action='store_true')
    add_config_args(p)
    p.set_defaults(func=run_evaluate)

    t = sub.add_parser('table', help='the five rows of Table 3-1 beside the thesis')
    t.add_argument('--markdown', action='store_true')
    t.add_argument('--json', action='store_true')
    t.add_argument('--mass-mismatch', type=float, default=None, metavar='F')
    t.add_argument('--robust', action='store_true',
                   help='add the worst case over the mismatches of evaluate.robust.* '
                   '(overshoot, swing after settling) to each row')
    add_config_args(t)
    t.set_defaults(func=run_table)


def evaluate(p, controller, feedback, scenario_name, mass_mismatch=None, progress=None,
             shaping=False, mismatch=None):
    """Run one scenario; returns (summary dict, trace, scenario).

    ``shaping`` True shapes the set point with ``controller.shaping.*`` (an error if both
    limits are 0) and holds the LQI/MPC-I integral over the move with
    ``controller.integral_hold.*`` (zone 0: no hold), as the controller node does; False
    steps the set point and integrates throughout, as the thesis does. ``mismatch``: a
    :class:`~slungload_ros.sim.robust.Mismatch` of the plant (None: nominal).
    """
    vehicle = VehicleParams.from_params(p)
    if scenario_name == 'step':
        scenario = step_scenario(p, vehicle)
    elif scenario_name == 'disturbance':
        scenario = disturbance_scenario(p, vehicle)
    else:
        raise ParameterError(f'--scenario: unknown {scenario_name!r}')
    shape = hold = None
    if shaping:
        hold = IntegralHoldParams.from_params(p)
        shape = ShapingParams.from_params(p)
        if not shape.enabled:
            raise ParameterError('--shaping: controller.shaping.max_speed_mps and '
                                 'max_accel_mps2 are both 0 (shaping off)')
    trace = run_closed_loop(p, scenario, controller, feedback, mass_mismatch, progress, shape,
                            hold, mismatch)
    return summarise(trace, scenario, MetricsParams.from_params(p)), trace, scenario


def evaluate_robust(p, controller, feedback, scenario_name, mass_mismatch=None,
                    shaping=False, label='', stream=None) -> dict:
    """The scenario nominal and with each mismatch of ``evaluate.robust.*``.

    Returns:
        ``{'nominal': METRICS, 'worst': METRICS, 'cases': [{'name', **METRICS}]}``, METRICS
        the keys of :func:`evaluate`'s summary and ``worst`` each key's worst value over the
        nominal run and the cases (:func:`~slungload_ros.sim.robust.worst_of`). One progress
        line per run goes to ``stream`` (stderr) when it is a terminal.
    """
    cases = robust_cases(p)
    runs = []
    for i, case in enumerate([None] + cases):
        name = 'nominal' if case is None else case.name
        bar = Progress(f'{label}[{i + 1}/{len(cases) + 1}] {name}', stream=stream)
        s, _, _ = evaluate(p, controller, feedback, scenario_name, mass_mismatch, bar,
                           shaping, case)
        runs.append((name, s))
    summaries = [s for _, s in runs]
    return {'nominal': runs[0][1], 'worst': worst_of(summaries),
            'cases': [{'name': name, **s} for name, s in runs[1:]]}


def run_evaluate(args) -> int:
    p = load_config(args)
    kind = args.controller or p.get('controller.type', 'mpc_du')
    fb = args.feedback or p.get('controller.feedback', 'error')
    if args.scenario == 'transport':
        return _run_transport(args, p, kind, fb)
    if args.distance is not None:
        raise ParameterError('--distance: only with --scenario transport')
    if args.robust:
        if args.plot:
            raise ParameterError('--robust: no --plot (it runs the scenario many times)')
        out = evaluate_robust(p, kind, fb, args.scenario, args.mass_mismatch, args.shaping,
                              f'evaluate {kind}/{fb} {args.scenario} ')
        if args.json:
            emit_json(out)
            return 0
        _print_robust(out)
        return 0
    bar = Progress(f'evaluate {kind}/{fb} {args.scenario}', enabled=not args.json)
    summary, trace, _ = evaluate(p, kind, fb, args.scenario, args.mass_mismatch, bar,
                                 args.shaping)
    if args.plot:
        from .plots import plot_trace
        paths = plot_trace(trace, args.plot, f'{kind} ({fb} feedback), {args.scenario}')
        summary['plots'] = paths
    if args.json:
        emit_json(summary)
        return 0
    for key, value in summary.items():
        print(f'{key:28s} {value}')
    print(f'real-time factor             {summary["sim_time_s"] / summary["wall_time_s"]:.1f}x')
    return 0


def _run_transport(args, p, kind, fb) -> int:
    """``evaluate --scenario transport``: one run, its figures (and plots)."""
    from ..sim.transport import run_transport
    if args.robust:
        raise ParameterError('--robust: not with --scenario transport (its plant already '
                             'carries the mass mismatch and the pivot offset)')
    shape = None
    if args.shaping:
        shape = ShapingParams.from_params(p)
        if not shape.enabled:
            raise ParameterError('--shaping: controller.shaping.max_speed_mps and '
                                 'max_accel_mps2 are both 0 (shaping off)')
    bar = Progress(f'evaluate {kind} transport', enabled=not args.json)
    run = run_transport(p, kind, fb, args.distance, args.mass_mismatch, bar, shape)
    summary = dict(run.summary)
    if args.plot:
        from .transport_plots import plot_transport
        summary['plots'] = plot_transport(run, args.plot, f'{kind}, transport '
                                          f'{summary["distance_m"]:g} m')
    if args.json:
        emit_json(summary)
        return 0
    for key, value in summary.items():
        print(f'{key:28s} {value}')
    return 0


def _fmt(v, digits=1):
    return '-' if v is None else f'{v:.{digits}f}'


#: The figures of the robust report's text table: (key, heading, decimals).
ROBUST_COLUMNS = (('overshoot_pct', 'overshoot %', 1), ('settling_time_s', 'settling s', 2),
                  ('swing_after_settling_deg', 'swing after settling deg', 2),
                  ('max_swing_deg', 'max swing deg', 2),
                  ('residual_swing_deg', 'residual swing deg', 2),
                  ('max_deviation_m', 'max deviation m', 3),
                  ('altitude_max_deviation_m', 'altitude dev m', 3),
                  ('steady_state_error_m', 'ss error m', 4))


def _print_robust(out: dict) -> None:
    rows = [('nominal', out['nominal'])] + [(c['name'], c) for c in out['cases']] + \
        [('worst', out['worst'])]
    cols = [c for c in ROBUST_COLUMNS if any(r.get(c[0]) is not None for _, r in rows)]
    head = ['case'] + [h for _, h, _ in cols]
    lines = [[name] + [_fmt(r.get(k), d) for k, _, d in cols] for name, r in rows]
    _print_rows(head, lines, markdown=False)


def _print_rows(head, lines, markdown: bool) -> None:
    if markdown:
        print('| ' + ' | '.join(head) + ' |')
        print('|' + '---|' * len(head))
        for line in lines:
            print('| ' + ' | '.join(line) + ' |')
    else:
        widths = [max(len(str(x)) for x in col) for col in zip(head, *lines)]
        for line in [head] + lines:
            print('  '.join(str(x).ljust(w) for x, w in zip(line, widths)))
    sys.stdout.flush()


def run_table(args) -> int:
    p = load_config(args)
    rows = []
    for i, (kind, fb, label, rise, settle, over) in enumerate(TABLE_3_1):
        if args.robust:
            r = evaluate_robust(p, kind, fb, 'step', args.mass_mismatch,
                                label=f'[{i + 1}/5] {label} ')
            s = r['nominal']
        else:
            bar = Progress(f'[{i + 1}/5] {label}', enabled=not args.json)
            s, _, _ = evaluate(p, kind, fb, 'step', args.mass_mismatch, bar)
        row = {'method': label, 'controller': kind, 'feedback': fb,
               'rise_time_s': s['rise_time_s'], 'settling_time_s': s['settling_time_s'],
               'overshoot_pct': s['overshoot_pct'],
               'steady_state_error_m': s['steady_state_error_m'],
               'solve_time_p99_ms': s['solve_time_ms']['p99'],
               'thesis': {'rise_time_s': rise, 'settling_time_s': settle,
                          'overshoot_pct': over}}
        if args.robust:
            w = r['worst']
            row['robust_worst'] = {k: w[k] for k in (
                'overshoot_pct', 'settling_time_s', 'swing_after_settling_deg',
                'residual_swing_deg', 'max_swing_deg')}
        rows.append(row)
    if args.json:
        emit_json(rows)
        return 0
    head = ['method', 'rise s (thesis)', 'settling s (thesis)', 'overshoot % (thesis)',
            'ss error mm', 'solve p99 ms']
    if args.robust:
        head += ['worst overshoot %', 'worst settling s', 'worst swing after settling deg']
    lines = []
    for r in rows:
        line = [r['method'],
                f"{_fmt(r['rise_time_s'])} ({r['thesis']['rise_time_s']:.0f})",
                f"{_fmt(r['settling_time_s'])} ({r['thesis']['settling_time_s']:.0f})",
                f"{_fmt(r['overshoot_pct'])} ({r['thesis']['overshoot_pct']:.0f})",
                _fmt(r['steady_state_error_m'] * 1e3), _fmt(r['solve_time_p99_ms'], 3)]
        if args.robust:
            w = r['robust_worst']
            line += [_fmt(w['overshoot_pct']), _fmt(w['settling_time_s']),
                     _fmt(w['swing_after_settling_deg'], 2)]
        lines.append(line)
    _print_rows(head, lines, args.markdown)
    return 0
