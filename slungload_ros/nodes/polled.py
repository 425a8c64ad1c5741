"""Subscriptions a node reads on its own schedule instead of one executor wake per sample.

rclpy's executor costs about 0.2 ms of Python per wake (it rebuilds its wait set from every
entity of the node). A node that only needs a stream's newest samples at its own rate (the
mission supervisor at 50 Hz, the estimator at each filter step, the flight harness) puts the
subscription in a :class:`PolledGroup`, which the executor never waits on, and takes what is
queued with :func:`take_queued` when it runs. The samples wait in the middleware's history
meanwhile (:data:`POLLED`, keep last 100) and keep the middleware's receive time, so nothing
is lost or re-timed, and the node no longer wakes at the moments the latency-critical
mocap -> estimator -> controller -> drone chain needs the CPU.
"""

from typing import Any, List, Optional, Tuple

from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import InvalidHandle

from .qos import profile

__all__ = ['POLLED', 'POLLED_DEEP', 'PolledGroup', 'PollingNode', 'take_queued',
           'receive_time_s']

#: A stream read by polling: best effort like STREAM (nodes/qos.py), with room for the samples
#: of a few polling periods (100 = 0.2 s of 500 Hz telemetry).
POLLED = profile(100)
#: The same for a reader that measures the graph and must not lose samples while it is
#: starved itself: the `slungload fly` probe runs time-shared beside real-time graphs
#: (2000 = 20 s of a 100 Hz stream).
POLLED_DEEP = profile(2000)


class PolledGroup(CallbackGroup):
    """A callback group whose entities the executor never waits on or runs.

    Its subscriptions are read with :func:`take_queued`; their callbacks are never called by
    an executor.
    """

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


class PollingNode:
    """Mixin (before :class:`rclpy.node.Node`) that keeps polled subscriptions from executors.

    rclpy's Python executors skip a :class:`PolledGroup` (``can_execute`` is False), but the
    C++ EventsExecutor ignores callback groups and would dispatch every subscription that
    :attr:`subscriptions` lists, 500 Hz telemetry included, in its own thread beside the
    node's poller. Listing only the others there gives both kinds of executor the same view;
    the node still owns and destroys all of them.
    """

    @property
    def subscriptions(self):
        """The node's subscriptions that an executor waits on (not the polled ones)."""
        return (s for s in super().subscriptions
                if not isinstance(s.callback_group, PolledGroup))


def take_queued(subscription, limit: int = 1000) -> List[Tuple[Any, dict]]:
    """Take the samples queued on a subscription, oldest first.

    Args:
        subscription: An rclpy Subscription (normally in a :class:`PolledGroup`), or a link
            subscription of :mod:`~slungload_ros.nodes.intra`.
        limit: Most samples taken in one call (bounds the time spent on a flooded topic).

    Returns:
        ``(message, info)`` pairs; ``info`` is the middleware's message info
        (``received_timestamp``, ``source_timestamp`` in ns). Empty when nothing is queued or
        the subscription has been destroyed.
    """
    take_link = getattr(subscription, 'take_link', None)
    if take_link is not None:  # A queue of the process's own messages (nodes/intra.py).
        return take_link(limit)
    out: List[Tuple[Any, dict]] = []
    try:
        with subscription.handle:
            while len(out) < limit:
                got = subscription.handle.take_message(subscription.msg_type,
                                                       subscription.raw)
                if got is None:
                    break
                out.append(got)
    except InvalidHandle:
        pass
    return out


def receive_time_s(info: Optional[dict], fallback_s: float) -> float:
    """The middleware's receive time of a sample [s], or ``fallback_s`` if it has none.

    Args:
        info: Message info from :func:`take_queued`.
        fallback_s: Time to use without a receive timestamp (e.g. the node clock now) [s].
    """
    ns = int(info.get('received_timestamp') or 0) if isinstance(info, dict) else 0
    return ns * 1e-9 if ns > 0 else fallback_s
