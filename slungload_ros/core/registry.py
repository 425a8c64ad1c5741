"""The one list of the package's nodes and controller kinds; plain data, no imports.

setup.py reads this file with :func:`runpy.run_path` at build time (colcon builds before the
package's dependencies are importable), so it must stay plain data: literals, and the one
comprehension that builds :data:`NODES` from its table, with no imports.

Readers: setup.py (console_scripts), tools/graph.py (modules and start order, and
``python -m slungload_ros.tools.graph nodes`` for scripts/start_graph.sh), the ``--controller``
choices of ``slungload fly/evaluate/bench``, core/factory.py and the estimator node.
"""

__all__ = ['NODES', 'GRAPH_ORDER', 'CHAIN_NODES', 'CONTROLLER_KINDS', 'controller_kinds']

#: Start order of the graph (``slungload fly``, scripts/start_graph.sh): the world first, so
#: that the bridges find their peers. The recorder is started on demand, teleop and viz by
#: hand.
GRAPH_ORDER = ('sim', 'mocap_bridge', 'drone_bridge', 'estimator', 'controller', 'mission')

#: The nodes that ``chain`` (nodes/chain.py) runs in one process, in start order: the composed
#: mode of ``slungload fly --compose``, with the same node names, topics and services.
CHAIN_NODES = ('mocap_bridge', 'drone_bridge', 'estimator', 'controller')

#: (executable = node name = parameter section, module under ``slungload_ros.nodes`` whose
#: ``main()`` it runs, what it does).
_NODE_TABLE = (
    ('sim', 'sim_node', 'simulated world: plant, MAVLink vehicle and NatNet server'),
    ('mocap_bridge', 'mocap_bridge', 'NatNet client: motion capture -> poses'),
    ('drone_bridge', 'drone_bridge',
     'MAVLink endpoint: commands -> autopilot, attitude <- autopilot'),
    ('estimator', 'estimator_node',
     'dual-rate Kalman filter: poses and attitude -> state estimate'),
    ('controller', 'controller_node',
     'flight laws and LQI/MPC: state estimate -> attitude and thrust'),
    ('mission', 'mission_node', 'mission supervisor: flight plan, geofence, arming and landing'),
    ('chain', 'chain', 'mocap bridge, drone bridge, estimator and controller in one process'),
    ('recorder', 'recorder_node', 'bag recorder of the graph topics'),
    ('teleop', 'teleop', 'keyboard teleoperation of the mission'),
    ('viz', 'viz_node', 'RViz / Foxglove markers and paths of the vehicle'),
)

#: Executable -> ``entry`` (where its ``main()`` is), ``graph`` (whether it is in
#: :data:`GRAPH_ORDER`) and ``role`` (what it does).
NODES = {name: {'entry': f'slungload_ros.nodes.{module}:main', 'graph': name in GRAPH_ORDER,
                'role': role}
         for name, module, role in _NODE_TABLE}

#: ``controller.type`` -> its class, label and what it needs.
#: ``disturbance_states``: the estimator carries u_hat and d (input disturbance) states.
#: ``predictive``: a receding-horizon QP (what ``slungload bench`` times).
CONTROLLER_KINDS = {
    'lqi': {'class': 'slungload_ros.core.lqi:LQIController', 'label': 'LQI',
            'disturbance_states': False, 'predictive': False},
    'mpc_i': {'class': 'slungload_ros.core.mpc:MPCIController', 'label': 'MPC-I',
              'disturbance_states': False, 'predictive': True},
    'mpc_du': {'class': 'slungload_ros.core.mpc:MPCDuController', 'label': 'MPC-du',
               'disturbance_states': True, 'predictive': True},
    'ltv_mpc': {'class': 'slungload_ros.core.ltv_mpc:LTVMPCController', 'label': 'LTV MPC',
                'disturbance_states': True, 'predictive': True},
}


def controller_kinds(predictive=None):
    """The ``controller.type`` names in registry order; only the QP ones when ``predictive``.

    Args:
        predictive: None for every kind, True for the MPCs only, False for the others.
    """
    return tuple(k for k, v in CONTROLLER_KINDS.items()
                 if predictive is None or v['predictive'] == predictive)
