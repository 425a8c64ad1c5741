"""One list of nodes and controller kinds (core/registry.py), read by all who need one."""

import ast
import os
import runpy
import subprocess
import sys

import pytest
import setuptools

from slungload_ros.core import registry
from slungload_ros.core.errors import ParameterError
from slungload_ros.core.factory import controller_class, needs_disturbance_states

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))


def test_registry_is_plain_data_that_setup_py_can_read_without_the_package():
    path = os.path.join(ROOT, 'slungload_ros', 'core', 'registry.py')
    with open(path, encoding='utf-8') as f:
        tree = ast.parse(f.read())
    assert not [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert runpy.run_path(path)['NODES'] == registry.NODES


def test_setup_py_exports_one_console_script_per_registered_node(monkeypatch):
    seen = {}
    monkeypatch.setattr(setuptools, 'setup', lambda **kw: seen.update(kw))
    monkeypatch.chdir(ROOT)
    runpy.run_path(os.path.join(ROOT, 'setup.py'), run_name='__main__')
    scripts = dict(s.replace(' ', '').split('=') for s in
                   seen['entry_points']['console_scripts'])
    assert scripts.pop('slungload') == 'slungload_ros.tools.cli:main'
    assert scripts == {name: spec['entry'] for name, spec in registry.NODES.items()}


def test_every_registered_node_module_has_a_main():
    for name, spec in registry.NODES.items():
        module, func = spec['entry'].split(':')
        path = os.path.join(ROOT, *module.split('.')) + '.py'
        with open(path, encoding='utf-8') as f:
            tree = ast.parse(f.read())
        assert func in {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}, name
        assert spec['role']


def test_graph_tool_and_start_graph_read_the_registry():
    from slungload_ros.tools import graph
    assert graph.GRAPH_ORDER == registry.GRAPH_ORDER
    assert set(registry.GRAPH_ORDER) == {n for n, s in registry.NODES.items() if s['graph']}
    assert graph.NODE_MODULES['teleop'] == 'slungload_ros.nodes.teleop'
    env = dict(os.environ, PYTHONPATH=ROOT)
    out = subprocess.run([sys.executable, '-m', 'slungload_ros.tools.graph', 'nodes', '--no-sim'],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    rows = [line.split() for line in out.stdout.splitlines()]
    assert [r[0] for r in rows] == list(registry.GRAPH_ORDER[1:])
    assert all(r[1] == graph.NODE_MODULES[r[0]] for r in rows)
    with open(os.path.join(ROOT, 'scripts', 'start_graph.sh'), encoding='utf-8') as f:
        script = f.read()
    assert 'estimator_node' not in script and '|mpc_du)' not in script


def test_start_graph_refuses_an_unregistered_controller_with_the_registered_ones(tmp_path):
    out = subprocess.run(['bash', os.path.join(ROOT, 'scripts', 'start_graph.sh'),
                          '--controller', 'pid', '--log-dir', str(tmp_path)],
                         env=dict(os.environ, PYTHON=sys.executable), capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2
    assert '--controller must be one of: lqi mpc_i mpc_du ltv_mpc' in out.stderr
    assert not (tmp_path / 'graph.pids').exists()


def test_controller_kinds_drive_the_factory_and_the_cli_choices():
    from slungload_ros.tools.cli import build_parser
    assert registry.controller_kinds() == ('lqi', 'mpc_i', 'mpc_du', 'ltv_mpc')
    assert registry.controller_kinds(predictive=True) == ('mpc_i', 'mpc_du', 'ltv_mpc')
    for kind, spec in registry.CONTROLLER_KINDS.items():
        assert controller_class(kind).kind == kind
        assert needs_disturbance_states(kind) == spec['disturbance_states']
    with pytest.raises(ParameterError, match="expected lqi, mpc_i, mpc_du or ltv_mpc, got 'pid'"):
        controller_class('pid')
    parser = build_parser()
    for cmd, kinds in (('fly', registry.controller_kinds()),
                       ('evaluate', registry.controller_kinds()),
                       ('bench', registry.controller_kinds(predictive=True))):
        sub = next(a for a in parser._actions if a.dest == 'command')
        action = next(a for a in sub.choices[cmd]._actions if a.dest == 'controller')
        assert tuple(action.choices) == kinds, cmd


def test_the_parameter_schema_offers_the_registered_controller_kinds():
    import yaml
    path = os.path.join(ROOT, 'slungload_ros', 'params', 'schema', 'controller.yaml')
    if not os.path.exists(path):
        pytest.skip('no parameter schema in this tree')
    with open(path, encoding='utf-8') as f:
        spec = yaml.safe_load(f)['controller']['controller']['type']
    assert spec['validation']['one_of<>'] == [list(registry.controller_kinds())]
