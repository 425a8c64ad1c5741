"""`slungload params`: check parameter files against the schema, list it, regenerate msg_docs.

``check FILE...`` runs the check every node runs at start-up, offline: a key no node takes
(in a node's own section: that node does not declare it) is reported with the file, the key
and the nearest known key, and the exit status is 1.
"""

import sys

__all__ = ['register']


def _check(args) -> int:
    from ..params import file_problems
    problems = [p for path in args.files for p in file_problems(path)]
    for p in problems:
        print(p, file=sys.stderr)
    if not problems:
        print(f'{len(args.files)} file(s): every key is declared and valid')
    return 1 if problems else 0


def _list(args) -> int:
    from ..params import load_schema
    schema = load_schema()
    nodes = [schema.node(args.node)] if args.node else list(schema.nodes.values())
    for spec in nodes:
        print(f'{spec.name}:')
        for key in spec.keys:
            d = schema.defs[key]
            access = 'ro' if d.read_only else ('dynamic' if key in spec.dynamic else 'start')
            print(f'  {key} ({d.type}, {access}) = {schema.default(key, spec.name)!r}: '
                  f'{d.description}')
    return 0


def _docs(args) -> int:
    from ..params.docs import stale_blocks, write_docs
    try:
        if args.write:
            for path in write_docs():
                print(f'wrote {path}')
            return 0
        stale = stale_blocks()
    except OSError as exc:
        print(f'slungload params docs: {exc} (the tables live in msg_docs/ of a source '
              'checkout or of the installed share/slungload_ros)', file=sys.stderr)
        return 1
    for s in stale:
        print(f'stale: {s}', file=sys.stderr)
    return 1 if stale else 0


def register(subparsers) -> None:
    """Add ``params check | list | docs``."""
    p = subparsers.add_parser('params', help='check parameter files against the schema, '
                              'list the schema, regenerate the msg_docs tables')
    sub = p.add_subparsers(dest='params_command', metavar='ACTION')
    sub.required = True
    c = sub.add_parser('check', help='every key of these ROS 2 parameter files is declared '
                       'by the node(s) that read it, with a valid value')
    c.add_argument('files', nargs='+', metavar='FILE')
    c.set_defaults(func=_check)
    ls = sub.add_parser('list', help='print the schema')
    ls.add_argument('--node', help='only this node (e.g. controller, sim, evaluate)')
    ls.set_defaults(func=_list)
    d = sub.add_parser('docs', help='check (or --write) the parameter tables in msg_docs')
    d.add_argument('--write', action='store_true', help='regenerate them')
    d.set_defaults(func=_docs)
