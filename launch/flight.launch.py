"""The graph of one vehicle, as scripts/start_graph.sh starts it (msg_docs/bridges.md).

    ros2 launch slungload_ros flight.launch.py [sim:=true|false] [namespace:=uav1]
        [controller:=lqi|mpc_i|mpc_du|ltv_mpc] [port_offset:=N] [config_dir:=DIR] [params_dir:=DIR]
        [viz:=true|false] [record:=true|false] [compose:=true|false]
        [set:='KEY=VALUE;...'] [sim_set:='KEY=VALUE;...']

The parameter files are generated as start_graph.sh generates them (one per node, under
``/**`` so that they apply in any namespace, checked against the schema: a key no node
declares stops the launch with the file and the key) from ``config_dir`` (default: the
installed share/slungload_ros/config) into ``params_dir`` (default: a new temporary folder).
The nodes and their start order come from slungload_ros/core/registry.py. A pip-only
install has no ``launch``; it uses scripts/start_graph.sh, which does the same.
"""

import os
import tempfile

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node

#: (name, default, description) of each launch argument; start_graph.sh's options.
ARGUMENTS = (
    ('sim', 'true', 'start the simulated vehicle and motion capture (false: the real ones)'),
    ('namespace', '', 'ROS namespace of every node (start_graph.sh --ns)'),
    ('controller', '', 'controller.type: lqi, mpc_i or mpc_du (empty: the config file\'s)'),
    ('port_offset', '0', 'move every MAVLink and NatNet port by this (a second vehicle)'),
    ('config_dir', '', 'folder of the parameter files (empty: the installed config/)'),
    ('params_dir', '', 'where the generated per-node files go (empty: a temporary folder)'),
    ('viz', 'false', 'also start the viz node (viz/markers and paths for RViz, Foxglove)'),
    ('record', 'false', 'also start the recorder (a rosbag2 of the graph topics)'),
    ('compose', 'false', 'run mocap_bridge, drone_bridge, estimator and controller in one '
     'process, the chain executable (start_graph.sh --compose)'),
    ('set', '', 'KEY=VALUE overrides for every node but the simulator, ; between them (--set)'),
    ('sim_set', '', 'KEY=VALUE overrides for the simulator, ; between them (--sim-set)'),
)


def _nodes(context):
    from slungload_ros.core.registry import CONTROLLER_KINDS, GRAPH_ORDER
    from slungload_ros.tools.common import parse_set
    from slungload_ros.tools.graph import (config_files, graph_nodes, port_offset_overrides,
                                           write_node_params)

    def arg(name):
        return LaunchConfiguration(name).perform(context)

    def flag(name):
        value = arg(name).lower()
        if value not in ('true', 'false'):
            raise ValueError(f'{name}:={value}: must be true or false')
        return value == 'true'

    files = config_files(arg('config_dir') or None)
    node_ov, sim_ov = port_offset_overrides(int(arg('port_offset')), files)
    if arg('controller'):
        if arg('controller') not in CONTROLLER_KINDS:
            raise ValueError(f'controller:={arg("controller")}: must be one of '
                             f'{", ".join(CONTROLLER_KINDS)}')
        node_ov['controller.type'] = arg('controller')
    node_ov.update(parse_set([a for a in arg('set').split(';') if a.strip()]))
    sim_ov.update(parse_set([a for a in arg('sim_set').split(';') if a.strip()]))
    out_dir = arg('params_dir') or tempfile.mkdtemp(prefix='slungload_launch_')
    names = [n for n in graph_nodes(GRAPH_ORDER, flag('compose')) if n != 'sim' or flag('sim')]
    names += [n for n in ('viz', 'recorder') if flag({'viz': 'viz', 'recorder': 'record'}[n])]
    actions = []
    for name in names:
        path = write_node_params(name, files, os.path.join(out_dir, 'params', f'{name}.yaml'),
                                 sim_ov if name == 'sim' else node_ov)
        # The chain process holds four nodes: a name would remap every one of them to it.
        named = {} if name == 'chain' else {'name': name}
        actions.append(Node(package='slungload_ros', executable=name, **named,
                            namespace=arg('namespace'), parameters=[path], output='screen'))
    return actions


def generate_launch_description() -> LaunchDescription:
    """The launch arguments, then the nodes in the registry's start order."""
    return LaunchDescription(
        [DeclareLaunchArgument(n, default_value=d, description=t) for n, d, t in ARGUMENTS]
        # The graph runs on this machine (the links to Motive and the vehicle are UDP), so
        # DDS discovery stays on the loopback unless the caller opens it (msg_docs/topics.md).
        + [SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                  EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                      default_value='LOCALHOST')),
           OpaqueFunction(function=_nodes)])
