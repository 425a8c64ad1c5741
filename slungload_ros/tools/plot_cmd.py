"""`slungload plot BAG -o DIR`: thesis-style figures and report.md of a recorded flight.

No ROS needed (rosbags + matplotlib Agg): works on any rosbag2 folder with the graph
contract's topics, also one recorded on another machine (tools/flight_report.py defines the
metrics). Thrust and angle bounds come from vehicle.yaml (``--config`` to use other files).

Exit status: 0 written; 2 unreadable bag, no position topic, or bad parameters.
"""

import os

__all__ = ['register', 'run_plot', 'vehicle_bounds', 'metrics_params']


def register(sub) -> None:
    from .common import add_namespace_arg
    p = sub.add_parser('plot', help='PNG figures and report.md of a recorded flight (no ROS)')
    p.add_argument('bag', metavar='BAG', help='rosbag2 folder (or .mcap/.db3 file)')
    p.add_argument('-o', '--output', required=True, metavar='DIR', help='output folder')
    add_namespace_arg(p, 'vehicle namespace in the bag (default: unnamespaced or the only one)')
    p.add_argument('--tail', type=float, default=None, metavar='S',
                   help='averaging window of the delivery error [s] (default: '
                   'metrics.delivery_window_s, as slungload fly)')
    p.add_argument('--residual', type=float, default=None, metavar='S',
                   help='window of the residual swing after arrival [s] (default: '
                   'metrics.residual_window_s, as slungload fly)')
    p.add_argument('--delivery-leg', type=int, default=None, metavar='N',
                   help='1-based transport leg that delivers the load (default: the one '
                   'whose target is farthest from the start, as slungload fly)')
    p.add_argument('--config', action='append', default=None, metavar='FILE',
                   help='parameter files for the bounds and metrics.* (default: '
                   'vehicle.yaml and evaluate.yaml)')
    p.add_argument('--json', action='store_true', help='print the metrics as JSON')
    p.set_defaults(func=run_plot)


def vehicle_bounds(files=None) -> dict:
    """thrust_min_n, thrust_max_n, angle_max_rad from vehicle.yaml (validated)."""
    from ..core.params import VehicleParams, default_config_dir, load_param_files
    files = files or [os.path.join(default_config_dir(), 'vehicle.yaml')]
    v = VehicleParams.from_params(load_param_files(files))
    return {'thrust_min_n': v.f_min, 'thrust_max_n': v.f_max, 'angle_max_rad': v.angle_max}


def metrics_params(files=None):
    """The ``metrics.*`` thresholds from ``files`` (default: evaluate.yaml), checked."""
    from ..core.params import default_config_dir, load_param_files
    from ..core.transport_metrics import MetricsParams
    files = files or [os.path.join(default_config_dir(), 'evaluate.yaml')]
    flat = load_param_files(files)
    return MetricsParams.from_params({k: v for k, v in flat.items() if k.startswith('metrics.')})


def run_plot(args) -> int:
    from dataclasses import asdict

    from .common import emit_json
    from .flight_report import make_report
    metrics, paths = make_report(args.bag, args.output, vehicle_bounds(args.config),
                                 ns=args.ns, tail_s=args.tail, residual_s=args.residual,
                                 delivery_leg=args.delivery_leg,
                                 metrics=metrics_params(args.config))
    if args.json:
        emit_json({**asdict(metrics), 'files': paths})
        return 0
    for path in paths:
        print(path)
    m = metrics
    print(f'delivery error {m.delivery_error_m:.4f} m, max swing {m.max_swing_transport_deg:.2f}'
          f' deg (initial {m.initial_swing_deg:.2f}), residual swing '
          f'{m.residual_swing_deg:.2f} deg, command latency p50 '
          f'{m.command_latency_ms["p50"]:.2f} ms, fallbacks {m.fallback_samples}')
    return 0
