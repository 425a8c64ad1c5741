"""`slungload`: one command for the jobs a pip-only machine has no ros2 CLI for.

Each subcommand lives in its own module under ``slungload_ros.tools`` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a function
``func(args) -> int`` (the exit status). Modules are imported lazily by name so that a
subcommand that needs rclpy does not slow down or break the others.
"""

import argparse
import importlib
import logging
import sys

__all__ = ['main', 'SUBCOMMAND_MODULES']

#: Modules that register subcommands, in help order.
SUBCOMMAND_MODULES = (
    'slungload_ros.tools.paths_cmd',
    'slungload_ros.tools.params_cmd',
    'slungload_ros.tools.mavlink_key_cmd',
    'slungload_ros.tools.model_cmd',
    'slungload_ros.tools.evaluate_cmd',
    'slungload_ros.tools.bench_cmd',
    'slungload_ros.tools.thrust_cmd',
    'slungload_ros.tools.sim_cmd',
    'slungload_ros.tools.fly_cmd',
    'slungload_ros.tools.fault_cmd',
    'slungload_ros.tools.ros_cmds',
    'slungload_ros.tools.record_cmd',
    'slungload_ros.tools.plot_cmd',
    'slungload_ros.tools.fuzz_cmd',
    'slungload_ros.tools.churn_cmd',
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='slungload', description='Swing-free slung-load transport: evaluate, simulate, '
        'fly, and stand-ins for ros2 topic/service/bag on machines without the ros2 CLI.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # not part of this build
            raise
        module.register(sub)
    return parser


def main(argv=None) -> int:
    logging.basicConfig(level=logging.INFO, format='%(levelname)s %(name)s: %(message)s')
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # Output piped into `head` and closed early: not an error of the command.
        sys.stderr.close()
        return 0
    except Exception as exc:  # noqa: BLE001 - the CLI's contract: a message, not a traceback.
        from ..core.errors import SlungLoadError
        if isinstance(exc, (SlungLoadError, OSError)):
            print(f'slungload {args.command}: error: {exc}', file=sys.stderr)
            return 2
        raise


if __name__ == '__main__':
    sys.exit(main())
