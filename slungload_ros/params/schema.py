"""The one parameter schema of every node, the simulator and the offline tools (no ROS).

Every key is declared once, in ``params/schema/*.yaml``, written in generate_parameter_library's
layout: a file holds one group (its top-level key), nested mappings are name prefixes, and a
leaf is a mapping with ``type``, ``default_value``, ``description`` (its unit in a trailing
``[...]``), optional ``read_only`` and ``validation`` (``bounds<>``, ``gt<>``, ``gt_eq<>``,
``lt_eq<>``, ``one_of<>``, ``fixed_size<>``, ``element_bounds<>``, ``not_empty<>``).
``params/schema/nodes.yaml`` says which keys each reader takes (prefixes), which of them it
changes at run time, its own defaults where one node's differs (``scheduling.*``), and which
sections of a parameter file it reads.

:func:`resolve` is what the nodes and the ``slungload`` commands share: it checks parameter
files and overrides against the reader's keys (an unknown key is an error naming the nearest
known key, never a silent default), converts values to their declared type (an integer for a
double is a double), checks ranges and choices, and fills in the schema defaults.
"""

from dataclasses import dataclass
import difflib
import functools
import math
import os
import re
from typing import Any, Dict, FrozenSet, Iterable, List, Mapping, Optional, Sequence, Tuple

import yaml

# libyaml's parser where PyYAML has it (the wheels do): the same documents, parsed about
# 9 times faster; the schema alone took 0.5 s of every command's and node's start.
_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)

__all__ = ['ParamDef', 'NodeSpec', 'Schema', 'load_schema', 'default_of', 'defaults_of',
           'resolve', 'check_files', 'file_problems', 'read_sections', 'read_yaml_mapping',
           'flatten', 'nearest', 'TYPES', 'IGNORED_NAMES']

SCHEMA_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'schema')
TYPES = ('bool', 'int', 'double', 'string', 'bool_array', 'int_array', 'double_array',
         'string_array')
#: Parameters rclpy itself declares or reads on every node; no schema of ours lists them.
IGNORED_NAMES = ('use_sim_time', 'start_type_description_service')
_IGNORED_PREFIXES = ('qos_overrides.',)
# PyYAML follows YAML 1.1, where 1.0e4 (no exponent sign) is a string; rcl reads a double.
_FLOAT = re.compile(r'^[-+]?(\d+\.\d*|\.\d+|\d+)([eE][-+]?\d+)$|^[-+]?(\d+\.\d*|\.\d+)$')
_UNIT = re.compile(r'\[([^\[\]]+)\]\s*$')


def _error(message: str) -> Exception:
    # Imported here: the core imports this module for its defaults at import time.
    from ..core.errors import ParameterError
    return ParameterError(message)


@dataclass(frozen=True)
class ParamDef:
    """One parameter as the schema declares it.

    Attributes:
        name: Flat dotted name (``vehicle.mass_quad_kg``).
        type: One of :data:`TYPES`.
        default: Default value, already of ``type``.
        description: Meaning, with its unit in a trailing ``[...]`` where it has one.
        read_only: True: never changes after start-up in any node (ports, addresses).
        lo, hi: Inclusive range of a number, or of each element of a number list.
        lo_open: The lower bound itself is excluded (``gt<>``).
        choices: Allowed values of a string.
        size: Required length of a list (None: any).
        not_empty: A list must have at least one element.
        group: Schema file (group) the key is declared in.
    """

    name: str
    type: str
    default: Any
    description: str
    read_only: bool = False
    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    choices: Tuple[Any, ...] = ()
    size: Optional[int] = None
    not_empty: bool = False
    group: str = ''

    @property
    def unit(self) -> str:
        """Unit from the description's trailing ``[...]`` ('' when it has none)."""
        m = _UNIT.search(self.description)
        return m.group(1) if m else ''

    @property
    def is_array(self) -> bool:
        """True for the ``*_array`` types."""
        return self.type.endswith('_array')

    def check(self, value: Any, where: str = '') -> Any:
        """``value`` converted to :attr:`type` and checked against range, choices and size.

        Args:
            value: As read from YAML, a ``--set`` or a ROS parameter (arrays as sequences).
            where: Where the value came from (file name), put in front of the message.

        Raises:
            ParameterError: Naming the key (and ``where``), the expected and the actual value.
        """
        pre = f'{where}: ' if where else ''
        value = self._convert(value, pre)
        items = value if self.is_array else [value]
        if self.is_array:
            if self.size is not None and len(value) != self.size:
                raise _error(f'{pre}{self.name}: expected {self.size} values, got {len(value)}')
            if self.not_empty and not value:
                raise _error(f'{pre}{self.name}: must not be empty')
        for v in items:
            if self.type in ('int', 'double', 'int_array', 'double_array'):
                if not math.isfinite(v):
                    raise _error(f'{pre}{self.name}: must be finite, got {v!r}')
                if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
                    rel = '>' if self.lo_open else '>='
                    raise _error(f'{pre}{self.name}: must be {rel} {self.lo:g}, got {v!r}')
                if self.hi is not None and v > self.hi:
                    raise _error(f'{pre}{self.name}: must be <= {self.hi:g}, got {v!r}')
            if self.choices and v not in self.choices:
                raise _error(f'{pre}{self.name}: expected one of '
                             f'{", ".join(map(str, self.choices))}, got {v!r}')
        return value

    def _convert(self, value: Any, pre: str) -> Any:
        base = self.type[:-6] if self.is_array else self.type
        if self.is_array:
            if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, '__iter__'):
                raise _error(f'{pre}{self.name}: expected a list ({self.type}), got {value!r}')
            return [self._scalar(v, base, pre) for v in value]
        return self._scalar(value, base, pre)

    def _scalar(self, v: Any, base: str, pre: str) -> Any:
        if hasattr(v, 'item') and not isinstance(v, (str, bytes)):
            v = v.item()  # numpy scalars from array parameters
        if base == 'bool':
            if isinstance(v, bool):
                return v
        elif base == 'string':
            if isinstance(v, str):
                return v
        elif base == 'int':
            if isinstance(v, int) and not isinstance(v, bool):
                return int(v)
        elif base == 'double':
            if isinstance(v, str) and _FLOAT.match(v.strip()):
                return float(v)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return float(v)
        raise _error(f'{pre}{self.name}: expected {base}, got {v!r}')


@dataclass(frozen=True)
class NodeSpec:
    """What one reader (a node, or ``evaluate`` for the offline tools) takes.

    Attributes:
        name: Node name (the section of a parameter file).
        keys: Every key it declares, in schema order.
        dynamic: Keys it takes at run time (``ros2 param set``); the rest are read-only.
        defaults: Its own defaults where they differ from the key's.
        sections: File sections it reads besides ``/**`` (its own name unless listed).
    """

    name: str
    keys: Tuple[str, ...]
    dynamic: FrozenSet[str]
    defaults: Mapping[str, Any]
    sections: Tuple[str, ...]


class Schema:
    """Every :class:`ParamDef` and :class:`NodeSpec`; see :func:`load_schema`."""

    def __init__(self, defs: Mapping[str, ParamDef], nodes: Mapping[str, NodeSpec]):
        self.defs = dict(defs)
        self.nodes = dict(nodes)

    def node(self, name: str) -> NodeSpec:
        """The reader ``name``.

        Raises:
            ParameterError: Unknown reader, naming the nearest one.
        """
        if name not in self.nodes:
            raise _error(f'{name}: no such node in the parameter schema'
                         f'{_hint(name, self.nodes)}')
        return self.nodes[name]

    def default(self, key: str, node: Optional[str] = None) -> Any:
        """Default of ``key`` (a copy for lists), the node's own where it has one."""
        if node is not None and key in self.nodes[node].defaults:
            value = self.nodes[node].defaults[key]
        else:
            value = self.defs[key].default
        return list(value) if isinstance(value, list) else value


def _leaves(tree: Mapping, prefix: str) -> Iterable[Tuple[str, Mapping]]:
    for key, value in tree.items():
        if not isinstance(value, Mapping):
            raise ValueError(f'{prefix}{key}: expected a parameter or a group')
        if 'type' in value and not isinstance(value['type'], Mapping):
            yield prefix + key, value
        else:
            yield from _leaves(value, f'{prefix}{key}.')


def _param(name: str, body: Mapping, group: str) -> ParamDef:
    kind = body['type']
    if kind not in TYPES:
        raise ValueError(f'{name}: type {kind!r} is not one of {TYPES}')
    val = dict(body.get('validation') or {})
    lo = hi = size = None
    lo_open = False
    choices: Tuple[Any, ...] = ()
    for rule, args in val.items():
        if rule in ('bounds<>', 'element_bounds<>'):
            lo, hi = args
        elif rule == 'gt_eq<>':
            lo = args[0] if isinstance(args, list) else args
        elif rule == 'gt<>':
            lo, lo_open = (args[0] if isinstance(args, list) else args), True
        elif rule == 'lt_eq<>':
            hi = args[0] if isinstance(args, list) else args
        elif rule == 'one_of<>':
            choices = tuple(args[0])
        elif rule == 'fixed_size<>':
            size = int(args[0] if isinstance(args, list) else args)
        elif rule != 'not_empty<>':
            raise ValueError(f'{name}: unknown validation {rule!r}')
    proto = ParamDef(name, kind, None, str(body.get('description', '')).strip(),
                     bool(body.get('read_only', False)), lo, hi, lo_open, choices, size,
                     'not_empty<>' in val, group)
    default = proto.check(body['default_value'], f'schema {group}')
    return ParamDef(**{**proto.__dict__, 'default': default})


def _matches(key: str, pattern: str) -> bool:
    return key == pattern or (pattern[-1] in '._' and key.startswith(pattern))


@functools.lru_cache(maxsize=None)
def load_schema(folder: str = SCHEMA_DIR) -> Schema:
    """Read every schema file of ``folder`` (cached).

    Raises:
        ValueError: A malformed schema (a bug of the package, not of a user's file).
    """
    defs: Dict[str, ParamDef] = {}
    for fname in sorted(os.listdir(folder)):
        if not fname.endswith('.yaml') or fname == 'nodes.yaml':
            continue
        with open(os.path.join(folder, fname)) as fh:
            doc = yaml.load(fh, Loader=_YAML_LOADER) or {}
        for group, tree in doc.items():
            for name, body in _leaves(tree, ''):
                if name in defs:
                    raise ValueError(f'{name}: declared twice ({defs[name].group}, {group})')
                defs[name] = _param(name, body, group)
    with open(os.path.join(folder, 'nodes.yaml')) as fh:
        node_doc = yaml.load(fh, Loader=_YAML_LOADER)
    nodes = {}
    for name, body in node_doc.items():
        keys = tuple(k for k in defs if any(_matches(k, p) for p in body['keys']))
        for p in body['keys']:
            if not any(_matches(k, p) for k in keys):
                raise ValueError(f'nodes.yaml {name}: {p!r} matches no key')
        dynamic = frozenset(k for k in keys if any(_matches(k, p)
                                                   for p in body.get('dynamic', ())))
        bad = sorted(k for k in dynamic if defs[k].read_only)
        if bad:
            raise ValueError(f'nodes.yaml {name}: read-only keys listed dynamic: {bad}')
        own = {k: defs[k].check(v, f'nodes.yaml {name}')
               for k, v in (body.get('defaults') or {}).items()}
        nodes[name] = NodeSpec(name, keys, dynamic, own,
                               tuple(body.get('sections', [name])))
    return Schema(defs, nodes)


def default_of(key: str) -> Any:
    """The schema default of ``key``: what a dataclass keeps for standalone use."""
    return load_schema().default(key)


def defaults_of(prefix: str) -> Dict[str, Any]:
    """Schema defaults of every key starting with ``prefix``."""
    return {k: load_schema().default(k) for k in load_schema().defs if k.startswith(prefix)}


def nearest(key: str, known: Iterable[str]) -> Optional[str]:
    """The known key closest to ``key`` (difflib), or None when nothing is close."""
    known = list(known)
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    if close:
        return close[0]
    # A key whose last part is right but sits under the wrong prefix (controller.x vs solver.x).
    tail = key.rsplit('.', 1)[-1]
    same = [k for k in known if k.rsplit('.', 1)[-1] == tail]
    return same[0] if same else None


def _hint(key: str, known: Iterable[str]) -> str:
    near = nearest(key, known)
    return f' (nearest known: {near})' if near else ''


def flatten(tree: Mapping, prefix: str = '') -> Dict[str, Any]:
    """Flatten nested mappings to dotted keys, as ROS 2 does for parameter names."""
    out: Dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, Mapping):
            out.update(flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def read_yaml_mapping(path: str, where: Optional[str] = None, what: str = 'parameter file',
                      keys: str = 'node names') -> Dict[str, Any]:
    """The top-level mapping of the YAML file ``path`` ({} for an empty file).

    What reads the YAML files a user hands in (parameter files, ``slungload fly --plan``).

    Args:
        path: The file.
        where: How messages name the file (default ``path``), e.g. ``'--plan FILE'``.
        what: What the file is, for the message of an unreadable file.
        keys: What the top-level keys are, for the message of a file that is no mapping.

    Raises:
        ParameterError: The file cannot be read or parsed, or its top level is not a mapping.
    """
    where = path if where is None else where
    try:
        with open(path) as fh:
            doc = yaml.load(fh, Loader=_YAML_LOADER) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise _error(f'{where}: cannot read {what}: {exc}') from exc
    if not isinstance(doc, Mapping):
        raise _error(f'{where}: top level must be a mapping of {keys}')
    return doc


def section_node(section: str) -> Optional[str]:
    """Node name a file section applies to ('/ns/controller' -> 'controller'); None: all."""
    name = section.rstrip('/').rsplit('/', 1)[-1]
    return None if name in ('**', '*', '') else name


def read_sections(path: str) -> List[Tuple[Optional[str], Dict[str, Any]]]:
    """(node or None for wildcard sections, flat values) of each section of a parameter file.

    Raises:
        ParameterError: Unreadable file, or not a ROS 2 parameter file.
    """
    out = []
    for name, body in read_yaml_mapping(path).items():
        if not isinstance(body, Mapping) or 'ros__parameters' not in body:
            raise _error(f'{path}: section {name!r} has no ros__parameters')
        out.append((section_node(str(name)), flatten(body['ros__parameters'] or {})))
    # Wildcard sections first: a node's own section wins over /** of the same file (rcl).
    out.sort(key=lambda s: s[0] is not None)
    return out


def _ignored(key: str) -> bool:
    return key in IGNORED_NAMES or key.startswith(_IGNORED_PREFIXES)


def file_problems(path: str, schema: Optional[Schema] = None) -> List[str]:
    """Every key of ``path`` that no reader would take, as messages (empty: the file is fine).

    A ``/**`` key must be declared for some node (each node takes the ones it reads); a key
    in a node's own section must be declared by that node. Values are checked too.
    """
    schema = schema or load_schema()
    problems = []
    try:
        sections = read_sections(path)
    except Exception as exc:  # noqa: BLE001 - reported as a problem of this file.
        return [str(exc)]
    for node, flat in sections:
        if node is not None and node not in schema.nodes:
            problems.append(f'{path}: section {node!r} is no node of slungload_ros'
                            f'{_hint(node, schema.nodes)}')
            continue
        known = schema.defs if node is None else schema.nodes[node].keys
        for key, value in flat.items():
            if _ignored(key):
                continue
            if key not in known:
                where = 'any node' if node is None else f'node {node}'
                problems.append(f'{path}: {key}: not a parameter of {where}'
                                f'{_hint(key, known)}')
                continue
            try:
                schema.defs[key].check(value, path)
            except Exception as exc:  # noqa: BLE001 - ParameterError, collected.
                problems.append(str(exc))
    return problems


def check_files(paths: Sequence[str]) -> None:
    """Raise on the first file with a key no reader takes (see :func:`file_problems`).

    Raises:
        ParameterError: All problems of the files, one per line.
    """
    problems = [p for path in paths for p in file_problems(path)]
    if problems:
        raise _error('\n'.join(problems))


def resolve(node: str, files: Sequence[str] = (), overrides: Optional[Mapping] = None,
            origin: str = 'override', strict_files: bool = True,
            shared_overrides: bool = False) -> Dict[str, Any]:
    """The checked and defaulted values of every key of ``node``.

    Args:
        node: Reader name (``controller``, ``evaluate``, ...).
        files: ROS 2 parameter files in load order; each contributes its ``/**`` sections and
            the sections of ``node`` (see :class:`NodeSpec` ``sections``).
        overrides: Flat keys applied last (``--set``, ``-p``, ROS parameter overrides); each
            must be declared by ``node``.
        origin: How to name the overrides in a message (``--set``).
        strict_files: Also refuse keys of other sections no reader takes
            (:func:`file_problems`).
        shared_overrides: The overrides go to several nodes (``slungload fly --set``), as a
            ``/**`` section: a key must be declared by some node, ``node`` takes its own.

    Returns:
        ``{key: value}`` for every key of the node, in schema order.

    Raises:
        ParameterError: An unknown key (with the file, and the nearest known key), a value
            of the wrong type, out of range, or not one of the choices.
    """
    schema = load_schema()
    spec = schema.node(node)
    keys = set(spec.keys)
    if strict_files:
        check_files(files)
    values: Dict[str, Any] = {}
    where: Dict[str, str] = {}
    for path in files:
        for section, flat in read_sections(path):
            if section is not None and section not in spec.sections:
                continue
            for key, value in flat.items():
                if _ignored(key):
                    continue
                if key not in keys:
                    if section is None and key in schema.defs:
                        continue  # a shared key some other node reads
                    raise _error(f'{path}: {key}: not a parameter of node {node}'
                                 f'{_hint(key, keys)}')
                values[key], where[key] = value, path
    for key, value in (overrides or {}).items():
        if _ignored(key):
            continue
        if key not in keys:
            if shared_overrides and key in schema.defs:
                continue
            known = schema.defs if shared_overrides else keys
            where = 'any node' if shared_overrides else f'node {node}'
            raise _error(f'{origin}: {key}: not a parameter of {where}{_hint(key, known)}')
        values[key], where[key] = value, origin
    out = {}
    for key in spec.keys:
        if key in values:
            out[key] = schema.defs[key].check(values[key], where[key])
        else:
            out[key] = schema.default(key, node)
    return out
