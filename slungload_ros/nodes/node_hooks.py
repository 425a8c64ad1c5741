"""Wiring that several nodes repeat: schema parameters, checked run-time changes, log levels.

* :func:`declare_static`: declare a node's parameters from the schema and refuse run-time
  changes of the keys it reads once at start-up.
* :func:`watch_parameters`: run each ``ros2 param set`` through a
  :class:`~slungload_ros.io.live_params.LiveParams` check; a refusal carries its reason.
* :func:`level_log`: the ``log(level, text)`` callback that the ROS-free classes of the
  links and io layers take, on the node's logger.
* :class:`ServiceNodeMixin`: the companion node that holds a node's blocking services,
  spun apart (:class:`~slungload_ros.nodes.executors.SideSpinner`).
"""

from typing import Callable, Optional, Sequence

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from ..io.live_params import LiveParams
from .params import declare_from_schema, reject_runtime_changes, static_keys

__all__ = ['declare_static', 'watch_parameters', 'level_log', 'ServiceNodeMixin',
           'LOG_LEVELS']

#: The levels :func:`level_log` knows; any other level logs as an error.
LOG_LEVELS = ('info', 'warning', 'warning_throttled', 'error', 'error_throttled')


def declare_static(node, reader: str, cli_args: Optional[Sequence[str]] = None) -> dict:
    """Declare every parameter of ``reader`` from the schema (descriptions, ranges,
    read-only) and refuse run-time changes of its start-up keys.

    Args:
        node: The rclpy node.
        reader: The node's section of the schema (``params/schema/nodes.yaml``).
        cli_args: The node's ``cli_args`` (``-p`` overrides win over the YAML).

    Returns:
        The flat values (an integer given for a double is taken as a double).
    """
    values = declare_from_schema(node, reader, cli_args=cli_args)
    reject_runtime_changes(node, static_keys(reader))
    return values


def watch_parameters(node, live: LiveParams) -> None:
    """Let ``ros2 param set`` change ``live`` when its check passes, else refuse with why."""
    def on_set(params) -> SetParametersResult:
        reason = live.propose({prm.name: prm.value for prm in params})
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(on_set)


def level_log(node, throttle_s: float) -> Callable[[str, str], None]:
    """A ``log(level, text)`` callback on ``node.get_logger()``.

    rclpy binds one severity and one throttle to each call site, so each level has a call
    site of its own here; the logger is looked up at each call (a test may replace it).

    Args:
        node: The rclpy node.
        throttle_s: Shortest interval between two lines of a ``*_throttled`` level [s].
    """
    calls = {
        'info': lambda log, text: log.info(text),
        'warning': lambda log, text: log.warning(text),
        'warning_throttled': lambda log, text: log.warning(
            text, throttle_duration_sec=throttle_s),
        'error_throttled': lambda log, text: log.error(text, throttle_duration_sec=throttle_s),
    }

    def log(level: str, text: str) -> None:
        call = calls.get(level)
        if call is None:
            node.get_logger().error(text)
        else:
            call(node.get_logger(), text)
    return log


class ServiceNodeMixin:
    """Mixin (before :class:`rclpy.node.Node`) for a node whose blocking services and
    clients live on a companion node, ``<name>_services``, made by :meth:`add_service_node`.

    rclpy cannot give one node's callback groups to two executors, so a node that must run on
    the single-threaded EventsExecutor puts its services that wait (on the vehicle, on
    another node) there; :attr:`side_nodes` lists it for
    :func:`~slungload_ros.nodes.executors.run_node` to spin on a multi-threaded executor, and
    :meth:`destroy_node` destroys it with the node. The companion ignores the process's
    global arguments: a ``-r __node:=NAME`` remap would otherwise name both nodes alike. It
    takes the node's namespace, remapped or not, so the service names do not change, and has
    no parameters of its own.
    """

    #: The companion node (None before :meth:`add_service_node`).
    service_node: Optional[Node] = None

    def add_service_node(self) -> Node:
        """Make the companion node, in this node's namespace and context."""
        self.service_node = Node(f'{self.get_name()}_services',
                                 namespace=self.get_namespace(), context=self.context,
                                 use_global_arguments=False, start_parameter_services=False)
        return self.service_node

    @property
    def side_nodes(self):
        """Nodes of this process that :func:`~.executors.run_node` spins apart (blocking)."""
        return () if self.service_node is None else (self.service_node,)

    def destroy_node(self) -> None:
        """Destroy the companion node, then this one."""
        if self.service_node is not None:
            self.service_node.destroy_node()
        super().destroy_node()
