"""chain: the mocap bridge, the drone bridge, the estimator and the controller in one process.

``ros2 run slungload_ros chain --ros-args --params-file FILE ...`` starts the four nodes of
the control chain with their own names, parameters (each takes its section of the files and
the ``/**`` keys it declares), topics and services, as separate ``ros2 run`` would; the
mission, the recorder and the tools see the same graph. ``slungload fly --compose`` flies it.

What changes is the path between them (nodes/intra.py): the poses, the attitude, the estimate
and the command go from node to node inside the process, without DDS, serialisation or an
executor wake. A mocap frame is taken by the NatNet reader thread, which runs the filter step,
the control law and sends the setpoint datagram before it reads the next frame; a step of the
filter clock does the same in its thread. The observers outside the process (mission,
recorder, ``ros2 topic echo``) still get every message from DDS. docs/results.md gives both
modes' figures.

The trade: one process is one fault domain. A crash of this process stops all four nodes
at once, and the vehicle is left to the autopilot's own failsafe (loss of offboard setpoints:
PX4 ``COM_OF_LOSS_T``, the simulator's ``sim.failsafe.*``), where separate processes keep
the drone bridge alive to hand it to the autopilot's landing (msg_docs/bridges.md). Separate
processes stay the default for that reason.

A publisher of a link topic outside the process is not heard here; the process logs each one
it sees as an error every :data:`FOREIGN_CHECK_S`.
"""

from typing import List, Tuple

from rclpy.node import Node

from ..core.registry import CHAIN_NODES
from .controller_node import ControllerNode
from .drone_bridge import DroneBridge
from .estimator_node import EstimatorNode
from .executors import GraphExecutor, run_nodes
from .intra import IntraBus
from .mocap_bridge import MocapBridge

__all__ = ['build_chain', 'CHAIN_NODES', 'FOREIGN_CHECK_S', 'FLUSH_PERIOD_S', 'main']

#: Period of the check for publishers of the link topics outside the process [s].
FOREIGN_CHECK_S = 1.0
#: Longest wait of a deferred observers' copy when no command flows (nodes/intra.py) [s].
FLUSH_PERIOD_S = 0.02

_CLASSES = {'mocap_bridge': MocapBridge, 'drone_bridge': DroneBridge,
            'estimator': EstimatorNode, 'controller': ControllerNode}


def build_chain(bus: IntraBus = None, **kwargs) -> List[Tuple[str, Node]]:
    """The chain's nodes on one :class:`~.intra.IntraBus`, sources first.

    Args:
        bus: The bus (default: a new one with the chain's topics).
        **kwargs: Go to every node (``namespace``, ``context``, ``parameter_overrides``).

    Returns:
        ``[(schema section, node), ...]`` in :data:`CHAIN_NODES` order, the bus open. A node
        that fails to build destroys the ones built before it and raises.
    """
    bus = IntraBus() if bus is None else bus
    built: List[Tuple[str, Node]] = []
    try:
        for name in CHAIN_NODES:
            built.append((name, _CLASSES[name](intra=bus, **kwargs)))
    except BaseException:
        for _name, node in built:
            node.destroy_node()
        raise
    first = built[0][1]

    def check_foreign() -> None:
        for topic, count in sorted(bus.foreign_publishers(first).items()):
            first.get_logger().error(
                f'{topic}: {count} publisher(s) outside the chain process; the chain takes '
                'this topic from its own node only, so their messages are not used')

    first.create_timer(FOREIGN_CHECK_S, check_foreign)
    # The observers' attitude copies go out after each command; this sends them when no
    # command flows (Off, a stopped controller).
    first.create_timer(FLUSH_PERIOD_S, bus.flush_deferred)
    bus.open()
    return built


def main(args=None) -> None:
    """Entry point of ``ros2 run slungload_ros chain``."""
    # Each node's scheduling.executor is events by default: one EventsExecutor spins all four
    # (the drone bridge's blocking services beside it); otherwise a multi-threaded executor.
    run_nodes('chain', build_chain, lambda: GraphExecutor(num_threads=4), args)


if __name__ == '__main__':
    main()
