"""The one list of the package's nodes and controller kinds; plain data, no imports.

setup.py reads this file with :func:`runpy.run_path` at build time (colcon builds before the
package's dependencies are importable), so it must stay dicts and tuples of literals.

Readers: setup.py (console_scripts), tools/graph.py (modules and start order, and
``python -m slungload_ros.tools.graph nodes`` for scripts/start_graph.sh), the ``--controller``
choices of ``slungload fly/evaluate/bench``, core/factory.py and the estimator node.
"""

__all__ = ['NODES', 'GRAPH_ORDER', 'CONTROLLER_KINDS', 'controller_kinds']

#: Executable (= node name = parameter section) -> where its ``main()`` is and what it does.
#: ``graph``: started by ``slungload fly`` and scripts/start_graph.sh (the recorder is
#: started on demand, teleop by hand).
NODES = {
    'sim': {'entry': 'slungload_ros.nodes.sim_node:main', 'graph': True,
            'role': 'simulated world: plant, MAVLink vehicle and NatNet server'},
    'mocap_bridge': {'entry': 'slungload_ros.nodes.mocap_bridge:main', 'graph': True,
                     'role': 'NatNet client: motion capture -> poses'},
    'drone_bridge': {'entry': 'slungload_ros.nodes.drone_bridge:main', 'graph': True,
                     'role': 'MAVLink endpoint: commands -> autopilot, attitude <- autopilot'},
    'estimator': {'entry': 'slungload_ros.nodes.estimator_node:main', 'graph': True,
                  'role': 'dual-rate Kalman filter: poses and attitude -> state estimate'},
    'controller': {'entry': 'slungload_ros.nodes.controller_node:main', 'graph': True,
                   'role': 'flight laws and LQI/MPC: state estimate -> attitude and thrust'},
    'mission': {'entry': 'slungload_ros.nodes.mission_node:main', 'graph': True,
                'role': 'mission supervisor: flight plan, geofence, arming and landing'},
    'recorder': {'entry': 'slungload_ros.nodes.recorder_node:main', 'graph': False,
                 'role': 'bag recorder of the graph topics'},
    'teleop': {'entry': 'slungload_ros.nodes.teleop:main', 'graph': False,
               'role': 'keyboard teleoperation of the mission'},
    'viz': {'entry': 'slungload_ros.nodes.viz_node:main', 'graph': False,
            'role': 'RViz / Foxglove markers and paths of the vehicle'},
}

#: Start order of the graph: the world first, so that the bridges find their peers.
GRAPH_ORDER = ('sim', 'mocap_bridge', 'drone_bridge', 'estimator', 'controller', 'mission')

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
}


def controller_kinds(predictive=None):
    """The ``controller.type`` names in registry order; only the QP ones when ``predictive``.

    Args:
        predictive: None for every kind, True for the MPCs only, False for the others.
    """
    return tuple(k for k, v in CONTROLLER_KINDS.items()
                 if predictive is None or v['predictive'] == predictive)
