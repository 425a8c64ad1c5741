"""`slungload evaluate` and `slungload table`: closed loop without ROS (Sec. 3-8)."""

import sys

from ..core.errors import ParameterError
from ..core.integral_hold import IntegralHoldParams
from ..core.params import VehicleParams
from ..core.reference_shaping import ShapingParams
from ..core.registry import controller_kinds
from ..sim.offline import disturbance_scenario, run_closed_loop, step_scenario, summarise
from .common import add_config_args, emit_json, load_config
from .progress import Progress

__all__ = ['register', 'evaluate', 'TABLE_3_1']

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
    p.add_argument('--scenario', choices=('step', 'disturbance'), default='step')
    p.add_argument('--mass-mismatch', type=float, default=None, metavar='F',
                   help='plant quadrotor mass = (1 + F) x model mass (default from YAML: 0.1)')
    p.add_argument('--shaping', action='store_true',
                   help='handle the set point as the controller node does: move it along '
                   'the minimum-jerk path (controller.shaping.*) instead of the thesis\'s '
                   'step, and hold the LQI/MPC-I integral over the move '
                   '(controller.integral_hold.*)')
    p.add_argument('--plot', default=None, metavar='DIR', help='write PNG figures here')
    p.add_argument('--json', action='store_true')
    add_config_args(p)
    p.set_defaults(func=run_evaluate)

    t = sub.add_parser('table', help='the five rows of Table 3-1 beside the thesis')
    t.add_argument('--markdown', action='store_true')
    t.add_argument('--json', action='store_true')
    t.add_argument('--mass-mismatch', type=float, default=None, metavar='F')
    add_config_args(t)
    t.set_defaults(func=run_table)


def evaluate(p, controller, feedback, scenario_name, mass_mismatch=None, progress=None,
             shaping=False):
    """Run one scenario; returns (summary dict, trace, scenario).

    ``shaping`` True shapes the set point with ``controller.shaping.*`` (an error if both
    limits are 0) and holds the LQI/MPC-I integral over the move with
    ``controller.integral_hold.*`` (zone 0: no hold), as the controller node does; False
    steps the set point and integrates throughout, as the thesis does.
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
                            hold)
    return summarise(trace, scenario), trace, scenario


def run_evaluate(args) -> int:
    p = load_config(args)
    kind = args.controller or p.get('controller.type', 'mpc_du')
    fb = args.feedback or p.get('controller.feedback', 'error')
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


def _fmt(v, digits=1):
    return '-' if v is None else f'{v:.{digits}f}'


def run_table(args) -> int:
    p = load_config(args)
    rows = []
    for i, (kind, fb, label, rise, settle, over) in enumerate(TABLE_3_1):
        bar = Progress(f'[{i + 1}/5] {label}', enabled=not args.json)
        s, _, _ = evaluate(p, kind, fb, 'step', args.mass_mismatch, bar)
        rows.append({'method': label, 'controller': kind, 'feedback': fb,
                     'rise_time_s': s['rise_time_s'], 'settling_time_s': s['settling_time_s'],
                     'overshoot_pct': s['overshoot_pct'],
                     'steady_state_error_m': s['steady_state_error_m'],
                     'solve_time_p99_ms': s['solve_time_ms']['p99'],
                     'thesis': {'rise_time_s': rise, 'settling_time_s': settle,
                                'overshoot_pct': over}})
    if args.json:
        emit_json(rows)
        return 0
    head = ('method', 'rise s (thesis)', 'settling s (thesis)', 'overshoot % (thesis)',
            'ss error mm', 'solve p99 ms')
    lines = [[r['method'],
              f"{_fmt(r['rise_time_s'])} ({r['thesis']['rise_time_s']:.0f})",
              f"{_fmt(r['settling_time_s'])} ({r['thesis']['settling_time_s']:.0f})",
              f"{_fmt(r['overshoot_pct'])} ({r['thesis']['overshoot_pct']:.0f})",
              _fmt(r['steady_state_error_m'] * 1e3), _fmt(r['solve_time_p99_ms'], 3)]
             for r in rows]
    if args.markdown:
        print('| ' + ' | '.join(head) + ' |')
        print('|' + '---|' * len(head))
        for line in lines:
            print('| ' + ' | '.join(line) + ' |')
    else:
        widths = [max(len(str(x)) for x in col) for col in zip(head, *lines)]
        for line in [head] + lines:
            print('  '.join(str(x).ljust(w) for x, w in zip(line, widths)))
    sys.stdout.flush()
    return 0
