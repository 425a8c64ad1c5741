"""The main of a node process that stops on a signal by itself (recorder, teleop).

Most nodes spin with :func:`~slungload_ros.nodes.executors.run_node`, where rclpy's signal
handlers shut the context down. A node that must finish something first (the recorder
closes its bag, teleop restores the terminal) installs :class:`StopSignals` instead and
spins in a loop of its own that checks them: :func:`run_stoppable` is that main.
"""

import signal
import sys
from typing import Callable, List, Optional

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from ..core.errors import SlungLoadError
from ..io.dds_transport import apply_graph_dds_environment
from .executors import configure_scheduling

__all__ = ['StopSignals', 'run_stoppable', 'ERROR_EXIT_STATUS']

#: Exit status of a node that could not be built (bad parameter, existing output).
ERROR_EXIT_STATUS = 2


class StopSignals:
    """SIGINT and SIGTERM request a stop instead of killing the context mid-write.

    rclpy's own handlers shut the context down from the signal, so the bag would be closed
    with a dead context (its last log lines lost) and a SIGTERM can surface as an RCLError
    from the executor. Here the signal only sets a flag that the spin loop checks between
    callbacks; the previous handlers come back on :meth:`restore`.
    """

    def __init__(self):
        self.requested = None
        self._old = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, signum, _frame) -> None:
        self.requested = signal.Signals(signum).name

    def restore(self) -> None:
        """Put the previous handlers back."""
        for s, h in self._old.items():
            signal.signal(s, h)


def run_stoppable(make_node: Callable[[], 'rclpy.node.Node'],
                  spin: Callable[['rclpy.node.Node', SingleThreadedExecutor, StopSignals],
                                 None],
                  args: Optional[List[str]] = None, name: Optional[str] = None) -> None:
    """``rclpy.init`` without signal handlers, build the node, spin it until ``spin`` returns.

    Ctrl-C and an external shutdown end it quietly; ``finally`` the node is destroyed, the
    executor shut down, the previous signal handlers restored and ``rclpy.try_shutdown``
    called.

    Args:
        make_node: Builds the node (after ``rclpy.init``).
        spin: ``spin(node, executor, stop)``: spins until the node is done or
            ``stop.requested``; its own ``finally`` runs before the node is destroyed.
        args: Command-line arguments for ``rclpy.init`` (None: ``sys.argv``).
        name: The node's schema section: with it, ``scheduling.*`` is applied, and a
            :class:`SlungLoadError` while building the node is one line on stderr and exit
            status :data:`ERROR_EXIT_STATUS`, not a traceback.
    """
    apply_graph_dds_environment()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopSignals()
    node = None
    if name is None:
        node = make_node()
    else:
        try:
            node = make_node()
            configure_scheduling(node, name)
        except SlungLoadError as exc:
            sys.stderr.write(f'{name}: error: {exc}\n')
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
            sys.exit(ERROR_EXIT_STATUS)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        spin(node, executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        executor.shutdown()
        stop.restore()
        rclpy.try_shutdown()
