"""`slungload paths`: where the installed package, its config and its docs are."""

import os

from ..core.params import default_config_dir
from .common import emit_json

__all__ = ['register']


def register(sub) -> None:
    p = sub.add_parser('paths', help='show the config and docs directories in use')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=run)


def run(args) -> int:
    cfg = default_config_dir()
    out = {'config_dir': cfg,
           'config_files': sorted(f for f in os.listdir(cfg) if f.endswith('.yaml')),
           'msg_docs_dir': os.path.join(os.path.dirname(cfg), 'msg_docs')}
    if args.json:
        emit_json(out)
    else:
        for k, v in out.items():
            print(f'{k}: {v}')
    return 0
