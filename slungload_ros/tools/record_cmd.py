"""`slungload record` (``ros2 bag record``) and `slungload bag-info` (``ros2 bag info``).

``record`` runs the recorder node (nodes/recorder_node.py) in this process: topics and
their types/QoS from config/recorder.yaml (or ``--config``), ``--topics`` to choose a subset
or add others (a name listed in the YAML keeps its type and QoS there), ``-o`` the bag folder
(must not exist). It stops on Ctrl-C, SIGTERM or after ``--duration`` seconds, always with
metadata.yaml written, and prints the bag summary.

Exit status: 0 bag written; 2 bad arguments or the folder exists (nothing written).
"""

import os
import sys

from ..core.errors import ParameterError

__all__ = ['register', 'run_record', 'run_bag_info', 'recorder_overrides']


def register(sub) -> None:
    from .common import add_namespace_arg
    p = sub.add_parser('record', help='record topics into a rosbag2 folder (ros2 bag record)')
    p.add_argument('-o', '--output', default='', metavar='DIR',
                   help="bag folder to create (default rosbag2_<date>-<time>)")
    p.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                   help='name[:pkg/msg/Type[:stream|latched|events]] (default: the YAML list)')
    p.add_argument('-a', '--all', action='store_true', help='also every other topic')
    p.add_argument('-s', '--storage', choices=('mcap', 'sqlite3'), default=None,
                   help='storage plugin (default from the YAML: mcap)')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='stop after S seconds (default: until Ctrl-C / SIGTERM)')
    add_namespace_arg(p)
    p.add_argument('--config', default=None, metavar='FILE',
                   help='recorder parameter file (default: config/recorder.yaml)')
    p.add_argument('--json', action='store_true',
                   help='print the bag summary as JSON when recording stops')
    p.set_defaults(func=run_record)

    i = sub.add_parser('bag-info', help='summary of a rosbag2 folder (ros2 bag info)')
    i.add_argument('bag', metavar='BAG')
    i.add_argument('--json', action='store_true', help='machine-readable output')
    i.set_defaults(func=run_bag_info)


def recorder_overrides(args) -> dict:
    """Recorder parameters from the YAML and the command line (name -> value)."""
    from ..core.params import default_config_dir, load_param_files
    from ..io.bag import BagError, parse_topic_spec
    path = args.config or os.path.join(default_config_dir(), 'recorder.yaml')
    if not os.path.isfile(path):
        raise ParameterError(f'--config {path}: no such file')
    p = load_param_files([path], node='recorder')
    yaml_topics = list(p.get('topics', []))
    topics = yaml_topics
    if args.topics:
        by_name = {}
        for text in yaml_topics:
            by_name[parse_topic_spec(text).name.lstrip('/')] = text
        topics = []
        for text in args.topics:
            try:
                spec = parse_topic_spec(text)
            except BagError as exc:
                raise ParameterError(f'--topics: {exc}') from exc
            plain = spec.name.lstrip('/')
            topics.append(by_name.get(plain, text) if not spec.msgtype else text)
    out = {'output': args.output or '', 'topics': topics,
           'storage': args.storage or str(p.get('storage', 'mcap')),
           'all_topics': bool(args.all or p.get('all_topics', False)),
           'duration_s': float(args.duration if args.duration is not None
                               else p.get('duration_s', 0.0))}
    for key in ('depth', 'discovery_period_s', 'queue_limit'):
        if key in p:
            out[key] = p[key]
    if out['duration_s'] < 0:
        raise ParameterError(f'--duration: must be >= 0, got {out["duration_s"]}')
    return out


def run_record(args) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from ..nodes.recorder_node import Recorder, StopSignals, spin_until_stopped
    from ..io.bag import bag_info

    values = recorder_overrides(args)
    params = []
    for key, value in values.items():
        if key == 'topics':
            params.append(Parameter(key, Parameter.Type.STRING_ARRAY, list(value)))
        else:
            params.append(Parameter(key, value=value))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = StopSignals()
    node = None
    executor = None
    try:
        node = Recorder(parameter_overrides=params, namespace=args.ns or '')
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        why = spin_until_stopped(node, executor, stop)
        node.get_logger().info(f'stopping ({why})')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        stop.restore()
        rclpy.try_shutdown()
    _print_info(bag_info(node.bag_path), args.json)
    stats = node.stats()
    if not sum(stats.written.values()):
        print(f'slungload record: warning: no messages recorded in {node.bag_path}',
              file=sys.stderr)
    return 0


def _print_info(info, as_json: bool) -> None:
    import dataclasses
    from ..io.bag import format_bag_info
    from .common import emit_json
    if as_json:
        emit_json(dataclasses.asdict(info))
    else:
        print(format_bag_info(info))


def run_bag_info(args) -> int:
    from ..io.bag import bag_info
    _print_info(bag_info(args.bag), args.json)
    return 0
