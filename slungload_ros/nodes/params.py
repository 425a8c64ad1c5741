"""Declare a node's parameters from the schema (:mod:`slungload_ros.params`), read them back.

:func:`declare_from_schema` declares every key the schema gives the node, each with a
:class:`~rcl_interfaces.msg.ParameterDescriptor` (description with unit, range, choices,
read-only), through rclpy's public API only: a key is first declared dynamically typed so
that rclpy hands over its override (``--params-file``, ``-p``, ``parameter_overrides``),
the schema checks and converts the value (an integer for a double is a double, as every node
always accepted), and the key is declared again with its type. A parameter given to the node
that its schema does not list stops the node with an error that names the file, the key and
the nearest known key; a ``/**`` key another node reads is left to that node.
"""

from array import array
import os
import sys
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, ParameterValue, SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.errors import ParameterError
from ..params.schema import IGNORED_NAMES, ParamDef, load_schema, nearest, read_sections
from .graph_diagnostics import DiagnosticThresholds

__all__ = ['declare_from_schema', 'descriptor', 'current_values', 'parameter_value_to_python',
           'to_python', 'reject_runtime_changes', 'set_command_line', 'params_files',
           'static_keys', 'SchemaNode']

_TYPES = {
    'bool': Parameter.Type.BOOL, 'int': Parameter.Type.INTEGER,
    'double': Parameter.Type.DOUBLE, 'string': Parameter.Type.STRING,
    'bool_array': Parameter.Type.BOOL_ARRAY, 'int_array': Parameter.Type.INTEGER_ARRAY,
    'double_array': Parameter.Type.DOUBLE_ARRAY, 'string_array': Parameter.Type.STRING_ARRAY,
}
_COMMAND_LINE: List[str] = []


def set_command_line(argv: Optional[Sequence[str]]) -> None:
    """Remember the process's arguments, so that errors can name the parameter file."""
    _COMMAND_LINE[:] = list(sys.argv if argv is None else argv)


def params_files(argv: Optional[Sequence[str]] = None) -> List[str]:
    """The ``--params-file`` paths after ``--ros-args`` in ``argv`` (default: as remembered
    by :func:`set_command_line`, else ``sys.argv``)."""
    argv = list(argv if argv is not None else (_COMMAND_LINE or sys.argv))
    out, ros = [], False
    for i, arg in enumerate(argv):
        if arg == '--ros-args':
            ros = True
        elif arg == '--' and ros:
            ros = False
        elif ros and arg == '--params-file' and i + 1 < len(argv):
            out.append(argv[i + 1])
    return [p for p in out if os.path.isfile(p)]


def descriptor(defn: ParamDef, dynamic: bool = True) -> ParameterDescriptor:
    """The ROS descriptor of a schema key.

    Args:
        defn: The key.
        dynamic: The node takes the key at run time; False adds 'read at start-up' to the
            description (the node refuses changes with that reason).
    """
    text = defn.description + ('' if dynamic or defn.read_only else ' (read at start-up)')
    d = ParameterDescriptor(name=defn.name, type=_TYPES[defn.type].value, description=text,
                            read_only=defn.read_only)
    constraints = []
    if defn.choices:
        constraints.append('one of: ' + ', '.join(map(str, defn.choices)))
    if defn.lo is not None or defn.hi is not None:
        lo = -1.0e9 if defn.lo is None else defn.lo
        hi = 1.0e9 if defn.hi is None else defn.hi
        if defn.type == 'double':
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
        elif defn.type == 'int':
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            constraints.append(f'each element in [{lo:g}, {hi:g}]')
        if defn.lo_open:
            constraints.append(f'> {lo:g}')
    if defn.size is not None:
        constraints.append(f'{defn.size} values')
    d.additional_constraints = '; '.join(constraints)
    return d


def _origin(key: str, node_name: str, files: Sequence[str]) -> Tuple[Optional[str], bool]:
    """(last file that sets ``key`` for ``node_name``, whether only its ``/**`` does)."""
    found, shared = None, True
    for path in files:
        try:
            sections = read_sections(path)
        except ParameterError:
            continue
        for section, flat in sections:
            if key in flat and section in (None, node_name):
                found, shared = path, section is None
    return found, shared


def declare_from_schema(node, reader: Optional[str] = None, files: Optional[Sequence[str]] = None,
                        cli_args: Optional[Sequence[str]] = None) -> Dict[str, object]:
    """Declare every schema key of ``reader`` on ``node`` and return the values in force.

    Args:
        node: The rclpy node; it must be built with
            ``automatically_declare_parameters_from_overrides=True`` so that a parameter it
            does not declare cannot go unnoticed.
        reader: Schema node name (default: the node's name).
        files: Parameter files the node was given (default: those of the process's command
            line and of ``cli_args``).
        cli_args: The node's own ``cli_args`` (rclpy Node keyword), searched for
            ``--params-file`` too.

    Returns:
        ``{key: value}`` of every key, overrides applied and checked, arrays as lists.

    Raises:
        ParameterError: An undeclared parameter (naming file, key and the nearest known
            key), a value of the wrong type, out of range or not one of the choices.
    """
    schema = load_schema()
    spec = schema.node(reader or node.get_name())
    if files is None:
        files = params_files() + (params_files(cli_args) if cli_args else [])
    keys = set(spec.keys)
    given = {name: to_python(p.value) for name, p in node.get_parameters_by_prefix('').items()
             if p.type_ != Parameter.Type.NOT_SET}
    for name in list(given):
        if name in keys or name in IGNORED_NAMES or name.startswith('qos_overrides.'):
            continue
        path, shared = _origin(name, spec.name, files)
        if path is not None and shared and name in schema.defs:
            node.undeclare_parameter(name)  # a /** key that another node reads
            del given[name]
            continue
        near = nearest(name, spec.keys)
        raise ParameterError(f'{path or "parameter override"}: {name}: not a parameter of '
                             f'node {spec.name}' + (f' (nearest known: {near})' if near else ''))
    values = {}
    for key in spec.keys:
        defn = schema.defs[key]
        if key in given:
            path, _ = _origin(key, spec.name, files)
            value = defn.check(given[key], path or 'parameter override')
            node.undeclare_parameter(key)
        else:
            value = schema.default(key, spec.name)
        try:
            node.declare_parameter(key, value, descriptor(defn, key in spec.dynamic),
                                   ignore_override=True)
        except Exception as exc:  # noqa: BLE001 - rclpy raises several unrelated types here.
            raise ParameterError(f'{key}: {exc}') from exc
        values[key] = value
    return values


def to_python(value):
    """A parameter value as plain Python: arrays (array.array, numpy) become lists."""
    if isinstance(value, array):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return list(value)
    if hasattr(value, 'tolist') and not isinstance(value, (str, bytes)):
        return value.tolist()
    return value


def current_values(node, names: Iterable[str]) -> Dict[str, object]:
    """The node's values of ``names`` as a flat dict of plain Python values."""
    return {n: to_python(node.get_parameter(n).value) for n in names}


def parameter_value_to_python(pv: ParameterValue):
    """An ``rcl_interfaces/ParameterValue`` message as a plain Python value (lists for
    arrays, None for NOT_SET)."""
    t = pv.type
    if t == ParameterType.PARAMETER_BOOL:
        return bool(pv.bool_value)
    if t == ParameterType.PARAMETER_INTEGER:
        return int(pv.integer_value)
    if t == ParameterType.PARAMETER_DOUBLE:
        return float(pv.double_value)
    if t == ParameterType.PARAMETER_STRING:
        return str(pv.string_value)
    if t == ParameterType.PARAMETER_BYTE_ARRAY:
        return [bytes(b) if not isinstance(b, int) else b for b in pv.byte_array_value]
    if t == ParameterType.PARAMETER_BOOL_ARRAY:
        return [bool(v) for v in pv.bool_array_value]
    if t == ParameterType.PARAMETER_INTEGER_ARRAY:
        return [int(v) for v in pv.integer_array_value]
    if t == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(v) for v in pv.double_array_value]
    if t == ParameterType.PARAMETER_STRING_ARRAY:
        return [str(v) for v in pv.string_array_value]
    return None


def reject_runtime_changes(node, names: Iterable[str], dynamic_prefixes: Sequence[str] = (),
                           static: Iterable[str] = ()):
    """Refuse ``ros2 param set`` on ``names`` (they are read once at start-up), except
    names under ``dynamic_prefixes`` that are not in ``static``; the refusal says to restart
    the node."""
    static = set(static)
    fixed = {n for n in names
             if n in static or not any(n.startswith(p) for p in dynamic_prefixes)}

    def check(params):
        for prm in params:
            if prm.name in fixed:
                return SetParametersResult(
                    successful=False,
                    reason=f'{prm.name} is read at start-up; restart {node.get_name()} with '
                           f'the new value (--ros-args -p {prm.name}:=...)')
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(check)
    return check


def static_keys(reader: str) -> List[str]:
    """Keys of ``reader`` it reads once at start-up (neither dynamic nor read-only, which
    rclpy refuses by itself): :func:`reject_runtime_changes` refuses them with a reason."""
    spec = load_schema().node(reader)
    return [k for k in spec.keys if k not in spec.dynamic and not load_schema().defs[k].read_only]


class SchemaNode(Node):
    """A node whose parameters are the schema's keys of its name.

    Built with ``automatically_declare_parameters_from_overrides`` (see
    :func:`declare_from_schema`); :attr:`params` holds the values in force at start-up.

    Args:
        name: Node name, also its schema section (params/schema/nodes.yaml).
        **kwargs: Go to :class:`rclpy.node.Node` (``cli_args`` is searched for
            ``--params-file`` too).
    """

    def __init__(self, name: str, **kwargs):
        super().__init__(name, automatically_declare_parameters_from_overrides=True, **kwargs)
        self._schema_section = name
        self.params: Dict[str, object] = declare_from_schema(self, name,
                                                             cli_args=kwargs.get('cli_args'))

    def refuse_static_changes(self) -> None:
        """Refuse ``ros2 param set`` on the keys this node reads only at start-up."""
        reject_runtime_changes(self, static_keys(self._schema_section))

    def diagnostic_thresholds(self) -> DiagnosticThresholds:
        """The ``diagnostics.*`` thresholds in force now (they may change at run time)."""
        return DiagnosticThresholds.from_params(
            {n: self.get_parameter(n).value for n in self.params if n.startswith('diag')})
