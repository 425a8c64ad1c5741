"""launch/flight.launch.py and rviz/slungload.rviz: what they declare, read without and with
ROS 2 launch (the launch test runs where ``launch`` and ``launch_ros`` are installed)."""

import ast
import os
import re

import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCH = os.path.join(ROOT, 'launch', 'flight.launch.py')
RVIZ = os.path.join(ROOT, 'rviz', 'slungload.rviz')

#: start_graph.sh option -> the launch argument that does the same.
SAME_AS = {'--ns': 'namespace', '--controller': 'controller', '--port-offset': 'port_offset',
           '--no-sim': 'sim', '--set': 'set', '--sim-set': 'sim_set', '--log-dir': 'params_dir',
           '--compose': 'compose'}


def _arguments():
    tree = ast.parse(open(LAUNCH).read())
    for node in tree.body:
        if isinstance(node, ast.Assign) and node.targets[0].id == 'ARGUMENTS':
            return ast.literal_eval(node.value)
    raise AssertionError('no ARGUMENTS in flight.launch.py')


def test_the_launch_file_has_an_argument_for_each_start_graph_option():
    names = [a[0] for a in _arguments()]
    assert len(names) == len(set(names))
    usage = open(os.path.join(ROOT, 'scripts', 'start_graph.sh')).read()
    options = set(re.findall(r'^\s+(--[a-z-]+)\)', usage, re.M))
    assert options == set(SAME_AS), 'start_graph.sh grew an option: give the launch file one'
    assert set(SAME_AS.values()) <= set(names)
    for name, default, text in _arguments():
        assert isinstance(default, str) and text, name


def test_setup_installs_the_launch_file_and_the_rviz_config():
    setup = open(os.path.join(ROOT, 'setup.py')).read()
    assert "glob('launch/*.launch.py')" in setup and "glob('rviz/*.rviz')" in setup


def test_the_rviz_config_shows_what_the_viz_node_publishes():
    from slungload_ros.params.schema import load_schema
    doc = yaml.safe_load(open(RVIZ))
    vm = doc['Visualization Manager']
    assert vm['Global Options']['Fixed Frame'] == load_schema().default('frames.world')
    topics = {d['Topic']['Value'] for d in vm['Displays'] if 'Topic' in d}
    publisher = {'/viz/markers': 'viz_node.py', '/viz/flown_path': 'viz_node.py',
                 '/viz/reference_path': 'viz_node.py', '/mission/plan': 'mission_node.py',
                 '/control/plan': 'controller_node.py'}
    assert topics == set(publisher)
    for topic, fname in publisher.items():
        node = open(os.path.join(ROOT, 'slungload_ros', 'nodes', fname)).read()
        assert f"'{topic[1:]}'" in node, (topic, fname)
    # The publishers latch; a reliable, transient-local display gets the last view at once.
    for d in vm['Displays']:
        if 'Topic' in d:
            assert d['Topic']['Durability Policy'] == 'Transient Local'


def test_the_launch_description_starts_the_registry_graph(tmp_path):
    pytest.importorskip('launch')
    pytest.importorskip('launch_ros')
    import importlib.util
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from slungload_ros.core.registry import GRAPH_ORDER
    spec = importlib.util.spec_from_file_location('flight_launch', LAUNCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ld = mod.generate_launch_description()
    declared = [e.name for e in ld.entities if isinstance(e, DeclareLaunchArgument)]
    assert declared == [a[0] for a in _arguments()]
    ctx = LaunchContext()
    ctx.launch_configurations.update({a[0]: a[1] for a in _arguments()})
    ctx.launch_configurations.update({'namespace': 'uav1', 'params_dir': str(tmp_path),
                                      'viz': 'true', 'set': 'controller.horizon=30'})
    opaque = [e for e in ld.entities if isinstance(e, OpaqueFunction)][0]
    nodes = opaque.execute(ctx)
    assert [n.node_executable for n in nodes] == list(GRAPH_ORDER) + ['viz']
    ctrl = yaml.safe_load(open(tmp_path / 'params' / 'controller.yaml'))
    assert ctrl['/**']['ros__parameters']['controller.horizon'] == 30
    # compose:=true: one chain process in place of the four it runs.
    ctx.launch_configurations.update({'compose': 'true', 'viz': 'false'})
    nodes = opaque.execute(ctx)
    from slungload_ros.core.registry import CHAIN_NODES
    assert [n.node_executable for n in nodes] == [
        'sim', 'chain', *[n for n in GRAPH_ORDER if n not in CHAIN_NODES + ('sim',)]]
    sections = yaml.safe_load(open(tmp_path / 'params' / 'chain.yaml'))
    assert sorted(sections) == sorted(f'/**/{n}' for n in CHAIN_NODES)
    assert sections['/**/controller']['ros__parameters']['controller.horizon'] == 30
