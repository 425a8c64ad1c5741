"""A MultiThreadedExecutor that does not starve its own worker threads.

rclpy's MultiThreadedExecutor (Jazzy 7.1.x, ros2/rclpy#1452) re-yields a callback that has been
handed to the thread pool but has not started yet, and returns from ``wait`` at once while
such a callback exists. The spinning thread then re-submits the same task in a tight loop,
holding the GIL, and the workers barely run: measured here with the estimator node, 15 of 191
mocap frames were processed in 4 s at 98 % CPU, against all of them at 28 % with a
SingleThreadedExecutor. The upstream fix (ros2/rclpy#1547) is not in the Jazzy wheels.

:class:`GraphExecutor` waits, after each submit, until the worker has actually started the
callback, so a queued callback is never yielded twice. Callback groups keep their meaning:
a slow callback in one group still runs in parallel with the others. Callbacks of an
:class:`InlineCallbackGroup` (short, never blocking) run in the spinning thread itself,
without the two thread hand-offs of the pool.

:class:`BoundedEventsExecutor` (``scheduling.executor: events``) spins a node with rclpy's
C++ ``EventsExecutor`` instead, which does not rebuild a wait set in Python at each wake-up.
It is single threaded and ignores callback groups, so :func:`events_refusal` keeps it from
the nodes whose design it would break.
"""

import ctypes
import signal
import sys
import threading
import time
from typing import Callable, List, Optional, Tuple

import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import InvalidHandle
from rclpy.logging import get_logger
from rclpy.executors import (ConditionReachedException, Executor, ExternalShutdownException,
                             MultiThreadedExecutor, ShutdownException, TimeoutException)

from ..core.errors import ParameterError, SlungLoadError
from ..io.dds_transport import apply_graph_dds_environment
from ..io.scheduling import SchedulingRequest, SchedulingResult, apply_scheduling
from ..params.schema import load_schema
from .params import descriptor, set_command_line
from .polled import PolledGroup

__all__ = ['GraphExecutor', 'InlineCallbackGroup', 'BoundedEventsExecutor', 'SideSpinner',
           'run_node', 'run_nodes',
           'tune_interpreter', 'configure_scheduling', 'publish_unless_shut_down',
           'EXECUTORS', 'executor_choice', 'events_refusal']

#: GIL switch interval of the graph's processes [s] (CPython's default is 5 ms).
SWITCH_INTERVAL_S = 0.0005


def tune_interpreter() -> None:
    """Shorten the GIL switch interval of a node process.

    A node with a thread besides the executor (the filter clock, the MAVLink and NatNet
    socket threads, the simulator's 1 kHz loop) otherwise waits up to 5 ms for the GIL each
    time that thread wakes, which alone would exceed the graph's 5 ms latency budget.
    """
    sys.setswitchinterval(SWITCH_INTERVAL_S)


def configure_scheduling(node, section: str) -> SchedulingResult:
    """Apply the node's ``scheduling.*`` parameters to its process.

    The node has declared them from the schema (its defaults are those of ``section`` in
    ``params/schema/nodes.yaml``, overrides from ``--params-file`` / ``-p`` win); a node that
    has not is given them here. A refusal by the kernel (no privilege) is logged as a warning
    with the reason, and the node runs on at normal priority: a bench test without privileges
    still works, but the log says why its timing is worse.

    Raises:
        ParameterError: A value is invalid (unknown policy or executor, priority outside
            1..99 for a real-time policy or not 0 for other, niceness outside -20..19).
    """
    schema = load_schema()
    keys = [k for k in schema.node(section).keys if k.startswith('scheduling.')]
    for key in keys:
        if not node.has_parameter(key):
            try:
                node.declare_parameter(key, schema.default(key, section),
                                       descriptor(schema.defs[key], False))
            except Exception as exc:  # noqa: BLE001 - rclpy's type and range errors.
                raise ParameterError(f'{key}: {exc}') from None
    params = {k: schema.defs[k].check(node.get_parameter(k).value) for k in keys}
    result = apply_scheduling(SchedulingRequest.from_params(params))
    if result.ok:
        if not result.request.default:
            node.get_logger().info(result.summary())
    else:
        node.get_logger().warning(result.summary())
    return result


#: Values of ``scheduling.executor``: the node's own executor, or rclpy's EventsExecutor.
EXECUTORS = ('default', 'events')

#: Longest wait of one ``spin_once`` of :class:`BoundedEventsExecutor` [s]. Events end a wait
#: at once; the bound only sets how soon a stop without a wake-up is seen.
EVENTS_SLICE_S = 0.25


class BoundedEventsExecutor:
    """rclpy's C++ ``EventsExecutor`` (``rclpy.experimental``), never asked to wait unbounded.

    In the Jazzy wheels (rclpy 7.1.5 / 7.1.6 here) ``EventsExecutor.spin()`` and
    ``spin_once()`` without a timeout never dispatch anything and keep a core at 100 %
    (measured: a 100 Hz timer fired 0 times in 1 s, the spinning thread loops in
    ``pthread_cond_timedwait`` / ``clock_gettime``); with a timeout the same executor runs the
    timer 100 times a second at 2 % of a core. So every wait here has a bound,
    :data:`EVENTS_SLICE_S` unless the caller gives a shorter one; ``rclpy.spin(node, this)``
    (a ``spin_once()`` loop while the context is ok) therefore works as with rclpy's own
    executors.

    The C++ executor is single threaded and ignores callback groups: a
    :class:`~slungload_ros.nodes.polled.PolledGroup` subscription would be dispatched like
    any other, and a blocking callback would hold up every other one. :func:`run_node` uses it
    only for nodes that :func:`events_refusal` passes.

    Args:
        context: rclpy context (default: the global one).
    """

    def __init__(self, *, context=None):
        from rclpy.experimental import EventsExecutor
        self._context = rclpy.get_default_context() if context is None else context
        self._executor = EventsExecutor(context=self._context)
        self._stopped = False
        self._interrupt: Optional[str] = None

    @property
    def context(self):
        """The rclpy context the executor serves."""
        return self._context

    def add_node(self, node) -> bool:
        """Add a node whose entities the executor waits on (False after :meth:`shutdown`)."""
        executor = self._executor
        return False if executor is None else executor.add_node(node)

    def remove_node(self, node) -> None:
        """Remove a node (no callback of it runs afterwards)."""
        executor = self._executor
        if executor is not None:
            executor.remove_node(node)

    def get_nodes(self):
        """The nodes added (none after :meth:`shutdown`)."""
        executor = self._executor
        return [] if executor is None else executor.get_nodes()

    def wake(self) -> None:
        """End the current wait (e.g. to see a stop)."""
        executor = self._executor
        if executor is not None:
            executor.wake()

    def request_interrupt(self, why: str) -> None:
        """Make the spin raise KeyboardInterrupt(why) after the current wait (signal-safe)."""
        self._interrupt = why

    def interrupt_pending(self) -> None:
        """Raise the KeyboardInterrupt that :meth:`request_interrupt` asked for, if any."""
        why, self._interrupt = self._interrupt, None
        if why is not None:
            raise KeyboardInterrupt(why)

    def spin_once(self, timeout_sec: Optional[float] = None) -> None:
        """Run the ready callbacks, waiting for one at most ``timeout_sec`` [s].

        Args:
            timeout_sec: Longest wait; None or negative (rclpy's "forever") and anything
                longer than :data:`EVENTS_SLICE_S` wait that long and then return.
        """
        slice_s = EVENTS_SLICE_S
        if timeout_sec is not None and 0.0 <= timeout_sec < slice_s:
            slice_s = timeout_sec
        self._spin_slice(slice_s)

    def spin(self) -> None:
        """Spin until the context is shut down or :meth:`shutdown` is called."""
        while self._context.ok() and not self._stopped:
            self._spin_slice(EVENTS_SLICE_S)

    def _spin_slice(self, slice_s: float) -> None:
        self.interrupt_pending()
        executor = self._executor      # shutdown() may drop it from another thread
        if executor is None or self._stopped or not self._context.ok():
            return
        try:
            executor.spin_once(timeout_sec=slice_s)
        except Exception:  # noqa: BLE001 - rclpy raises RCLError (private type)
            # A signal shuts the context down from its handler, which can come between the
            # check above and the wait: the executor then cannot build its wait set
            # ("the given context is not valid"). That is the end of the spin, not an error;
            # nor is a shutdown() from another thread in that same gap.
            if self._context.ok() and not self._stopped:
                raise
        self.interrupt_pending()

    def shutdown(self, timeout_sec: Optional[float] = None) -> bool:
        """Stop running callbacks; True if the executor stopped in time.

        Args:
            timeout_sec: How long to wait [s]; None or negative: until it has stopped.
        """
        self._stopped = True
        executor = self._executor
        if executor is None:
            return True
        timeout = None if timeout_sec is None or timeout_sec < 0 else float(timeout_sec)
        done = bool(executor.shutdown(timeout_sec=timeout))
        # Detach the nodes first: their entities stop calling into the executor's queue.
        for node in list(executor.get_nodes()):
            executor.remove_node(node)
        # The C++ executor is never destroyed: its destructor aborts the process now and
        # then (SIGABRT, measured 1 in 12 exits when the garbage collector ran it after the
        # context was gone, and still 1 in 80 when run here, nodes detached, context alive).
        # It is retired instead: one idle object per executor the process made, reclaimed
        # with the process.
        _retire(executor)
        self._executor = None
        return done


def _retire(obj) -> None:
    """Keep ``obj`` alive for the rest of the process, interpreter finalisation included."""
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def executor_choice(node) -> str:
    """The node's ``scheduling.executor`` ('default' before :func:`configure_scheduling`).

    Raises:
        ParameterError: The value is not one of :data:`EXECUTORS`.
    """
    if not node.has_parameter('scheduling.executor'):
        return 'default'
    value = node.get_parameter('scheduling.executor').value
    if value not in EXECUTORS:
        raise ParameterError(f'scheduling.executor: {value!r} is not one of '
                             f'{", ".join(EXECUTORS)}')
    return str(value)


def events_refusal(node) -> Optional[str]:
    """Why the node cannot be spun by :class:`BoundedEventsExecutor`, or None if it can.

    A node whose callbacks block (a service that waits for the vehicle) keeps them on a
    companion node (``side_nodes``, :class:`SideSpinner`), so that is not a reason here.

    Args:
        node: The built node.
    """
    polled = [s.topic_name for s in node.subscriptions
              if isinstance(s.callback_group, PolledGroup)]
    if polled:
        return (f'it polls {", ".join(polled)} (PolledGroup), and the EventsExecutor '
                'ignores callback groups: it would run those callbacks itself')
    if list(node.guards):
        return 'it has guard conditions, which the EventsExecutor does not support'
    return None


class InlineCallbackGroup(MutuallyExclusiveCallbackGroup):
    """A mutually exclusive group whose callbacks :class:`GraphExecutor` runs in its own thread.

    For the latency-critical callbacks of a node that also has blocking ones (the drone
    bridge's setpoint subscription beside its arm/kill services): handing a callback to the
    pool costs two thread switches, each of which can wait for the GIL. An inline callback
    must be short and must never block, since nothing else is dispatched while it runs.
    """


class GraphExecutor(MultiThreadedExecutor):
    """MultiThreadedExecutor with the re-submission busy loop removed.

    Args:
        num_threads: Worker threads (at least 2).
        context: rclpy context (default: the global one).
    """

    def __init__(self, num_threads: int = 2, *, context=None):
        super().__init__(num_threads=max(2, int(num_threads)), context=context)

    def shutdown(self, timeout_sec: Optional[float] = None) -> bool:
        """Stop executing callbacks, wait for the running ones, and collect how they ended.

        rclpy's ``Executor.shutdown`` (Jazzy wheels) does not wait for callbacks in flight,
        although its docstring says so, and ``MultiThreadedExecutor`` leaves its pool
        running: a node destroyed right after would race its own callbacks, which then end
        in InvalidHandle ("The following exception was never retrieved" at exit). This
        waits for them, so the node can be destroyed next.

        Args:
            timeout_sec: How long to wait [s]; None or negative: until they are done.

        Returns:
            True if every running callback finished in time.
        """
        super().shutdown(timeout_sec)
        deadline = (None if timeout_sec is None or timeout_sec < 0
                    else time.monotonic() + timeout_sec)
        finished = True
        while any(not f.done() for f in self._futures):
            if deadline is not None and time.monotonic() >= deadline:
                finished = False
                break
            time.sleep(0.002)
        for future in self._futures[:]:
            if future.done():
                self._futures.remove(future)
                exc = future.exception()
                # InvalidHandle is what a callback that raced the shutdown meets.
                if exc is not None and not isinstance(exc, InvalidHandle):
                    get_logger('executor').error(
                        f'a callback failed during the shutdown: {exc!r}')
        self._executor.shutdown(wait=False)
        return finished

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False) -> None:
        try:
            handler, _entity, _node = self.wait_for_ready_callbacks(timeout_sec, None,
                                                                    wait_condition)
        except (ExternalShutdownException, ShutdownException, TimeoutException,
                ConditionReachedException):
            return
        if isinstance(getattr(_entity, 'callback_group', None), InlineCallbackGroup):
            handler()
            exception = handler.exception()
            if exception is not None:
                raise exception
            return
        started = threading.Event()
        finished = threading.Event()

        def run():
            started.set()
            try:
                handler()
            finally:
                finished.set()
        # Listed before it can start, so that a shutdown never misses a running callback.
        self._futures.append(handler)
        self._executor.submit(run)
        while not started.wait(0.1):
            if self._is_shutdown:
                return
        # A coroutine that awaits returns without being done: 'finished' ends the wait then.
        while not (handler.executing() or handler.done() or finished.is_set()):
            time.sleep(0)
        for future in self._futures[:]:
            if future.done():
                self._futures.remove(future)
                try:
                    future.result()  # re-raise what the callback raised
                except InvalidHandle:
                    # A callback that raced the shutdown met a destroyed guard condition or
                    # entity; only outside a shutdown is that an error.
                    if not self._is_shutdown:
                        raise


#: How long a node process waits for its running callbacks at exit [s]: far longer than a
#: callback takes, shorter than the graph's SIGINT grace (tools/graph.py, 8 s). A service
#: call blocked on the vehicle (drone/arm: up to mission.drone_timeout_s) may outlast it.
_SHUTDOWN_WAIT_S = 2.0


def publish_unless_shut_down(node: 'rclpy.node.Node', publisher, msg) -> bool:
    """Publish from a non-executor thread; False (and nothing raised) once the context is
    shut down, which SIGINT does before destroy_node() can stop the link threads."""
    if not node.context.ok():
        return False
    try:
        publisher.publish(msg)
    except Exception:  # noqa: BLE001 - rclpy raises RCLError (private type) on a dead context
        if node.context.ok():
            raise
        return False
    return True


def _stop_events_on_signals(executor: BoundedEventsExecutor) -> None:
    """End an EventsExecutor spin on SIGINT and SIGTERM without shutting the context down.

    rclpy's own handlers shut the context down from the signal, while the C++ executor still
    holds its entities (measured: SIGABRT at exit, 4 times in 30 SIGTERMs to the estimator).
    Raising KeyboardInterrupt from the handler is no better: the handler runs in whatever
    Python code the spinning thread is in, often a callback, where the C++ executor catches
    the exception, logs it as FATAL and spins on. So the handler only asks for the stop;
    :meth:`BoundedEventsExecutor.interrupt_pending` turns it into KeyboardInterrupt between two
    waits (at most :data:`EVENTS_SLICE_S` later), and :func:`run_node` tears down in order:
    executor, node, then the context.
    """
    def on_signal(signum, _frame):
        executor.request_interrupt(signal.Signals(signum).name)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)


class SideSpinner:
    """Spin a node's blocking companions (``node.side_nodes``) on a :class:`GraphExecutor`
    in a thread of their own, beside a :class:`BoundedEventsExecutor` in the main thread.

    The EventsExecutor is single threaded: a service that waits for the vehicle (the drone
    bridge's arm) would hold up every other callback. rclpy cannot hand one node's callback
    groups to two executors, so the blocking services are on a second node of the process;
    its executor sleeps in ``rcl_wait`` (no GIL held) until a request comes.

    Args:
        nodes: The companion nodes.
        num_threads: Worker threads of their executor.
    """

    def __init__(self, nodes, num_threads: int = 4):
        self.executor = GraphExecutor(num_threads=num_threads, context=nodes[0].context)
        for n in nodes:
            self.executor.add_node(n)
        self._stopped = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='side-spin', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        context = self.executor.context
        while context.ok() and not self._stopped.is_set():
            try:
                self.executor.spin_once(timeout_sec=EVENTS_SLICE_S)
            except (ExternalShutdownException, ShutdownException):
                return
            except Exception as exc:  # noqa: BLE001 - one failed callback must not end it
                if not context.ok() or self._stopped.is_set():
                    return
                get_logger('executor').error(f'a side-node callback failed: {exc!r}')

    def stop(self, timeout_s: float) -> None:
        """Stop the thread and wait up to ``timeout_s`` for the running callbacks."""
        self._stopped.set()
        self.executor.wake()
        self._thread.join(timeout_s)
        self.executor.shutdown(timeout_sec=timeout_s)


def run_node(name: str, make_node: Callable[[], 'rclpy.node.Node'],
             make_executor: Callable[[], Executor], args: Optional[List[str]] = None) -> None:
    """The Jazzy-safe main of a node process (``ros2 run slungload_ros <name>``).

    ``rclpy.init``, then spin in ``try``; Ctrl-C and an external shutdown end it quietly; a
    :class:`SlungLoadError` while building or running the node (a bad parameter, a port in
    use, ``scheduling.executor: events`` for a node that refuses it) is one line on stderr
    and exit status 1; ``finally`` the node is destroyed and ``rclpy.try_shutdown`` called.

    Args:
        name: Node name for the error line, and its schema section.
        make_node: Builds the node (after ``rclpy.init``).
        make_executor: Builds the node's own executor (``scheduling.executor: default``).
        args: Command-line arguments for ``rclpy.init`` (None: ``sys.argv``).

    A node's ``side_nodes`` (its blocking services' node,
    :class:`~.node_hooks.ServiceNodeMixin`) are spun on a :class:`SideSpinner` beside the
    EventsExecutor, or added to the node's own executor.
    """
    run_nodes(name, lambda: [(name, make_node())], make_executor, args)


def run_nodes(name: str, make_nodes: Callable[[], List[Tuple[str, 'rclpy.node.Node']]],
              make_executor: Callable[[], Executor], args: Optional[List[str]] = None) -> None:
    """:func:`run_node` for the nodes of one process on one executor (the composed chain).

    Args:
        name: The process's name for the error line.
        make_nodes: Builds ``[(schema section, node), ...]``; the process takes the
            ``scheduling.*`` of each in turn (the chain's nodes ask for the same), and the
            EventsExecutor only if every node asks for it and none refuses it.
        make_executor: The executor otherwise.
        args: Command-line arguments for ``rclpy.init`` (None: ``sys.argv``).
    """
    tune_interpreter()
    set_command_line(args)
    # Before the participant exists: no shared memory (io/dds_transport.py).
    apply_graph_dds_environment()
    rclpy.init(args=args)
    nodes: List = []
    executor = None
    side = None
    failed = False
    try:
        built = make_nodes()
        nodes = [node for _section, node in built]
        for section, node in built:
            configure_scheduling(node, section)
        side_nodes = tuple(n for node in nodes for n in getattr(node, 'side_nodes', ()))
        choices = {executor_choice(node) for node in nodes}
        if choices == {'events'}:
            for section, node in built:
                why = events_refusal(node)
                if why is not None:
                    raise ParameterError(f'{section}: scheduling.executor: events is refused: '
                                         f'{why}')
            executor = BoundedEventsExecutor()
            _stop_events_on_signals(executor)
            nodes[0].get_logger().info('spinning with the EventsExecutor (scheduling.executor)')
            if side_nodes:
                side = SideSpinner(side_nodes)
        else:
            if len(nodes) > 1:
                asked = ', '.join(f'{section}: {executor_choice(node)}'
                                  for section, node in built)
                nodes[0].get_logger().warning(
                    f'scheduling.executor differs between the nodes ({asked}): one '
                    'multi-threaded Python executor spins them all, at a higher CPU cost')
            executor = make_executor()
            for extra in side_nodes:
                executor.add_node(extra)
        for node in nodes[1:]:
            executor.add_node(node)
        rclpy.spin(nodes[0], executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SlungLoadError as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        failed = True
    finally:
        if side is not None:
            side.stop(_SHUTDOWN_WAIT_S)
        if executor is not None:
            # Callbacks still running in a pool must end before their node is destroyed.
            executor.shutdown(timeout_sec=_SHUTDOWN_WAIT_S)
        # In build order: the sources (the socket readers) stop before their consumers.
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    if failed:
        sys.exit(1)
