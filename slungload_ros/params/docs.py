"""Parameter tables of msg_docs/*.md, generated from the schema (``slungload params docs``).

A table sits between ``<!-- params:NODE -->`` and ``<!-- /params -->``; everything else in a
document is left as written. :func:`stale_blocks` says which blocks differ from the schema
(the test that keeps msg_docs current).
"""

import os
import re
from typing import Dict, List, Tuple

from .schema import load_schema

__all__ = ['DOC_NODES', 'node_table', 'render', 'stale_blocks', 'write_docs']

#: The nodes whose table each document carries, in order.
DOC_NODES: Dict[str, Tuple[str, ...]] = {
    'topics.md': ('estimator', 'controller', 'mission'),
    'bridges.md': ('drone_bridge', 'mocap_bridge'),
    'sim.md': ('sim',),
    'tools.md': ('recorder', 'teleop', 'viz', 'evaluate'),
}
_BLOCK = re.compile(r'<!-- params:(\w+) -->\n.*?<!-- /params -->', re.S)


def _value(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, list):
        return '[' + ', '.join(_value(x) for x in v) + ']'
    if isinstance(v, str):
        return repr(v)
    return f'{v:g}' if isinstance(v, float) else str(v)


def node_table(node: str) -> str:
    """The Markdown table of every key of ``node``: type, default, range or choices, access,
    description."""
    schema = load_schema()
    spec = schema.node(node)
    rows = [f'Parameters of `{node}` (generated from `slungload_ros/params/schema/`; '
            '`slungload params docs --write`). Access: `ro` read-only, `start` read at '
            'start-up (a change is refused, restart the node), `dynamic` taken at run time.',
            '', '| key | type | default | range / choices | access | description |',
            '| --- | --- | --- | --- | --- | --- |']
    for key in spec.keys:
        d = schema.defs[key]
        rng = ''
        if d.choices:
            rng = ' \\| '.join(map(str, d.choices))
        elif d.lo is not None or d.hi is not None:
            lo = '-inf' if d.lo is None else f'{d.lo:g}'
            hi = 'inf' if d.hi is None else f'{d.hi:g}'
            rng = f'{"(" if d.lo_open else "["}{lo}, {hi}]'
        if d.size is not None:
            rng = (rng + ', ' if rng else '') + f'{d.size} values'
        access = 'ro' if d.read_only else ('dynamic' if key in spec.dynamic else 'start')
        text = d.description.replace('|', '\\|')
        default = _value(schema.default(key, node)).replace('|', '\\|')
        if len(default) > 60:
            default = default[:57] + '...'
        rows.append(f'| `{key}` | {d.type} | `{default}` | {rng} | {access} | {text} |')
    return '\n'.join(rows)


def render(text: str) -> str:
    """``text`` with every params block regenerated."""
    return _BLOCK.sub(lambda m: f'<!-- params:{m.group(1)} -->\n{node_table(m.group(1))}\n'
                      '<!-- /params -->', text)


def _doc_dir() -> str:
    """msg_docs of the source checkout, else the installed share/slungload_ros/msg_docs."""
    here = os.path.dirname(os.path.abspath(__file__))
    source = os.path.normpath(os.path.join(here, '..', '..', 'msg_docs'))
    if os.path.isdir(source):
        return source
    from ..core.params import default_config_dir
    return os.path.normpath(os.path.join(default_config_dir(), '..', 'msg_docs'))


def stale_blocks(doc_dir: str = None) -> List[str]:
    """``file: node`` of each block that is missing or differs from the schema."""
    doc_dir = doc_dir or _doc_dir()
    out = []
    for name, nodes in DOC_NODES.items():
        with open(os.path.join(doc_dir, name)) as fh:
            text = fh.read()
        found = _BLOCK.findall(text)
        fresh = render(text)
        for node in nodes:
            if node not in found:
                out.append(f'{name}: {node} (no block)')
        if fresh != text:
            out.extend(f'{name}: {n}' for n in found
                       if f'<!-- params:{n} -->\n{node_table(n)}\n<!-- /params -->' not in text)
    return out


def write_docs(doc_dir: str = None) -> List[str]:
    """Regenerate the blocks (appending a section for a missing one); returns files written."""
    doc_dir = doc_dir or _doc_dir()
    written = []
    for name, nodes in DOC_NODES.items():
        path = os.path.join(doc_dir, name)
        with open(path) as fh:
            text = fh.read()
        found = _BLOCK.findall(text)
        for node in nodes:
            if node not in found:
                text = (text.rstrip('\n') + f'\n\n## Parameters: {node}\n\n'
                        f'<!-- params:{node} -->\n<!-- /params -->\n')
        fresh = render(text)
        with open(path) as fh:
            if fh.read() != fresh:
                with open(path, 'w') as out:
                    out.write(fresh)
                written.append(path)
    return written
