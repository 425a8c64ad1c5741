"""The layers of slungload_ros point one way: core <- io <- links <- sim <- nodes <- tools.

A module may import its own layer or a lower one. The import graph is read from the source
with :mod:`ast` (nothing is imported), so an import inside a function, which runs only on
some paths, counts as much as one at the top: it is still a dependency the layer takes on.
"""

import ast
import os
from typing import Dict, Iterator, List, Optional, Tuple

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))
PACKAGE = 'slungload_ros'

#: Layer of each subpackage, lowest first. ``params`` (the parameter schema) sits with core:
#: every layer reads parameters. ``io`` holds the ROS-free plumbing that nodes and tools
#: share (bag files, message layouts, stamps, rate meters, process scheduling). Modules
#: directly under the package (``slungload_ros/__init__.py``) sit with core.
LAYERS: Dict[str, int] = {'': 0, 'core': 0, 'params': 0, 'io': 1, 'links': 2, 'sim': 3,
                          'nodes': 4, 'tools': 5}


def _module_name(root: str, path: str) -> Tuple[str, bool]:
    """Dotted name of a source file under ``root`` and whether it is a package __init__."""
    rel = os.path.relpath(path, root)[:-len('.py')].split(os.sep)
    is_pkg = rel[-1] == '__init__'
    if is_pkg:
        rel = rel[:-1]
    return '.'.join(rel), is_pkg


def _modules(root: str, package: str) -> Iterator[Tuple[str, bool, str]]:
    for dirpath, dirnames, filenames in os.walk(os.path.join(root, package)):
        dirnames[:] = sorted(d for d in dirnames if d != '__pycache__')
        for name in sorted(filenames):
            if name.endswith('.py'):
                path = os.path.join(dirpath, name)
                yield _module_name(root, path) + (path,)


def _resolve(module: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ''
    base = module.split('.') if is_pkg else module.split('.')[:-1]
    base = base[:len(base) - (node.level - 1)]
    return '.'.join(base + ([node.module] if node.module else []))


def import_edges(root: str, package: str = PACKAGE) -> List[Tuple[str, str, int, str]]:
    """Every import of ``package`` by ``package``: (module, imported module, line, path).

    ``from . import x`` names the module ``x`` when it is one (else the package).
    """
    known = {m for m, _, _ in _modules(root, package)}
    edges = []
    for module, is_pkg, path in _modules(root, package):
        with open(path, encoding='utf-8') as f:
            tree = ast.parse(f.read(), filename=path)
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(module, is_pkg, node)
                targets = [f'{base}.{a.name}' if f'{base}.{a.name}' in known else base
                           for a in node.names]
            else:
                continue
            for target in targets:
                if target == package or target.startswith(package + '.'):
                    edges.append((module, target, node.lineno, path))
    return edges


def _layer(module: str, package: str, subpackages) -> Optional[int]:
    """Rank of a module's layer; None outside the package or in a subpackage not in LAYERS."""
    parts = module.split('.')
    if parts[0] != package:
        return None
    # A module directly under the package (slungload_ros/x.py) sits with core.
    sub = parts[1] if len(parts) > 1 and parts[1] in subpackages else ''
    return LAYERS.get(sub)


def layer_violations(root: str, package: str = PACKAGE) -> List[str]:
    """One line per import against the layer order, or per module outside every layer."""
    subpackages = {m.split('.')[1] for m, is_pkg, _ in _modules(root, package)
                   if is_pkg and m.count('.') == 1}
    out = []
    for module, target, line, path in import_edges(root, package):
        lm, lt = _layer(module, package, subpackages), _layer(target, package, subpackages)
        rel = os.path.relpath(path, root)
        if lm is None:
            out.append(f'{rel}:{line}: {module} is in no layer (add it to LAYERS)')
        elif lt is None:
            out.append(f'{rel}:{line}: {module} imports {target}, which is in no layer')
        elif lt > lm:
            out.append(f'{rel}:{line}: {module} imports {target}, a higher layer')
    for module, _, path in _modules(root, package):
        if _layer(module, package, subpackages) is None:
            out.append(f'{os.path.relpath(path, root)}: {module} is in no layer')
    return sorted(set(out))


def test_package_imports_point_down_only():
    bad = layer_violations(ROOT)
    assert not bad, 'imports against core <- io <- links <- sim <- nodes <- tools:\n' + \
        '\n'.join(bad)


def test_import_graph_sees_every_kind_of_import():
    edges = {(m, t) for m, t, _, _ in import_edges(ROOT)}
    # A relative import two levels up, and one inside a function (ros_cmds imports lazily).
    assert ('slungload_ros.nodes.estimator_node', 'slungload_ros.core.factory') in edges
    assert ('slungload_ros.tools.ros_cmds', 'slungload_ros.io.rate') in edges
    # An absolute import, and `from . import module`.
    assert ('slungload_ros.sim.natnet_server', 'slungload_ros.links.natnet_protocol') in edges
    assert ('slungload_ros.tools.fault_cmd', 'slungload_ros.tools.fly_cmd') in edges
    assert len(edges) > 200


def _write(root, rel, text):
    path = os.path.join(str(root), *rel.split('/'))
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as f:
        f.write(text)


def test_checker_fails_on_planted_back_edges(tmp_path):
    for pkg in ('core', 'io', 'links', 'nodes', 'tools'):
        _write(tmp_path, f'pkg/{pkg}/__init__.py', '')
    _write(tmp_path, 'pkg/__init__.py', '')
    _write(tmp_path, 'pkg/tools/cli.py', 'from ..nodes import base\n')
    _write(tmp_path, 'pkg/nodes/base.py', 'from ..io import helpers\n')
    _write(tmp_path, 'pkg/io/helpers.py', 'import os\n')
    assert layer_violations(str(tmp_path), 'pkg') == []

    # Back-edges: a relative one at the top, an absolute one inside a function, and an
    # import of a package that is in no layer.
    _write(tmp_path, 'pkg/io/helpers.py',
           'import os\nfrom ..tools.cli import main\n\n\ndef f():\n'
           '    import pkg.nodes.base\n    return pkg.nodes.base\n')
    _write(tmp_path, 'pkg/core/model.py', 'from ..extras import x\n')
    _write(tmp_path, 'pkg/extras/__init__.py', '')
    _write(tmp_path, 'pkg/extras/x.py', '')
    bad = layer_violations(str(tmp_path), 'pkg')
    io_helpers = os.path.join('pkg', 'io', 'helpers.py')
    assert f'{io_helpers}:2: pkg.io.helpers imports pkg.tools.cli, a higher layer' in bad
    assert f'{io_helpers}:6: pkg.io.helpers imports pkg.nodes.base, a higher layer' in bad
    model = os.path.join('pkg', 'core', 'model.py')
    assert f'{model}:1: pkg.core.model imports pkg.extras.x, which is in no layer' in bad
    assert any('pkg.extras is in no layer' in line for line in bad)


def test_checker_fails_on_a_back_edge_in_a_copy_of_the_package(tmp_path):
    import shutil
    shutil.copytree(os.path.join(ROOT, PACKAGE), os.path.join(str(tmp_path), PACKAGE),
                    ignore=shutil.ignore_patterns('__pycache__', '*.csv', '*.yaml'))
    assert layer_violations(str(tmp_path)) == []
    _write(tmp_path, f'{PACKAGE}/core/planted.py',
           '"""A planted back-edge."""\n\n\ndef f():\n'
           '    from ..nodes import executors\n    return executors\n')
    planted = os.path.join(PACKAGE, 'core', 'planted.py')
    assert layer_violations(str(tmp_path)) == [
        f'{planted}:5: slungload_ros.core.planted imports slungload_ros.nodes.executors, '
        'a higher layer']
