"""Argument helpers shared by the subcommands."""

import json
import math
import os
import sys

from ..core.errors import ParameterError
from ..core.params import default_config_files

__all__ = ['add_config_args', 'add_namespace_arg', 'load_config', 'emit_json', 'json_safe',
           'parse_set']


def add_config_args(parser, default_names=None) -> None:
    parser.add_argument('--config', action='append', default=None, metavar='FILE',
                        help='ROS 2 parameter file (repeatable; later files override). '
                        'Default: the installed config/*.yaml.')
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                        help='override one parameter, VALUE in YAML syntax '
                        '(e.g. --set controller.horizon=40)')


def add_namespace_arg(parser, help: str = 'namespace of the graph') -> None:
    """``--ns NAME`` (default ''): the vehicle namespace that topic and service names are in."""
    parser.add_argument('--ns', default='', metavar='NAME', help=help)


def parse_set(items) -> dict:
    """KEY=VALUE strings (VALUE parsed as YAML) to a dict."""
    import yaml
    out = {}
    for item in items or []:
        if '=' not in item:
            raise ParameterError(f'--set {item!r}: expected KEY=VALUE')
        key, value = item.split('=', 1)
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise ParameterError(f'--set {key}: bad value {value!r}: {exc}') from exc
    return out


def load_config(args, names=None, reader: str = 'evaluate') -> dict:
    """Checked parameters of ``reader`` from --config files (or the defaults) and --set.

    Through the same schema as the nodes (:func:`slungload_ros.params.resolve`): a key no
    node takes, in a file or a ``--set``, is an error naming the nearest known key, and
    every key ``reader`` declares gets its value or its schema default.

    Raises:
        ParameterError: A missing file, an unknown key or a bad value.
    """
    from ..params import resolve
    files = args.config or (default_config_files(names) if names else default_config_files())
    for f in files:
        if not os.path.isfile(f):
            raise ParameterError(f'--config {f}: no such file')
    return resolve(reader, files, parse_set(getattr(args, 'set', [])), origin='--set')


def json_safe(obj):
    """``obj`` with every non-finite float (NaN, inf) as None, for strict JSON.

    Dicts, lists and tuples are copied recursively (tuples become lists); the rest is kept.
    """
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def emit_json(obj, stream=None) -> None:
    """Print strict JSON (NaN and inf become null)."""
    (stream or sys.stdout).write(json.dumps(json_safe(obj), indent=2, allow_nan=False) + '\n')
