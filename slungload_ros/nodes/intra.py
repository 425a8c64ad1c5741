"""Intra-process delivery between the nodes of one process (the composed chain).

rclpy has no intra-process path: a message between two nodes of one process is serialised,
handed to DDS, taken and deserialised again, and the receiver's executor must wake for it.
Measured with the chain's nodes on one executor, that cost more than separate processes
(docs/results.md, "The graph's cost"). :class:`IntraBus` is the path rclcpp has and rclpy
lacks, for the topics that the chain's nodes pass to each other (:data:`CHAIN_TOPICS`):

* A link publisher (:meth:`IntraBus.publisher`) first hands the message object to each link
  subscription of the process, then publishes it on DDS as before, for every observer
  outside the process (mission, recorder, ``ros2 topic echo``); DDS is skipped only while
  nobody outside subscribes. In the process, a callback subscription runs in the
  publisher's thread, at once (no executor wake, no copy); a polled one
  (:class:`IntraQueue`) keeps it in a bounded queue like the middleware's keep-last
  history, which :func:`~.polled.take_queued` reads.
* A link subscription creates no DDS reader, so the process takes no sample twice; a second
  publisher of the topic outside the process is therefore not heard, and
  :meth:`IntraBus.foreign_publishers` names it (the chain logs it as an error).
* The observers' copies of :data:`DEFERRED_TOPICS` (the 500 Hz attitude) wait, in order,
  until a command (:data:`FLUSH_AFTER`) has gone out, at most :data:`DEFER_LIMIT` of them
  (the chain also flushes them every 20 ms): the MAVLink reader then holds the interpreter
  lock for a shorter time, while a mocap frame may be waiting for it, and the copies go out
  back to back (measured cheaper than one at a time, docs/results.md).
* Nothing is delivered in the process before :meth:`IntraBus.open` (every node of it is
  built) nor after :meth:`IntraBus.close`.
* Nodes built without a bus (their own process) get plain rclpy publishers and
  subscriptions from the same calls (:class:`LinkNodeMixin`), so the node code is the same
  in both modes.

A callback subscription runs in another node's thread: the receiving node must make it
exclusive with its own callbacks that share its state (the controller holds one lock around
every callback that touches its supervisor; the estimator takes attitude under its step
lock). Receivers must not change the message.
"""

from collections import deque
import threading
import time
from typing import Callable, Dict, List, Optional, Tuple

from rclpy.logging import get_logger

from .polled import PolledGroup

__all__ = ['IntraBus', 'IntraPublisher', 'IntraQueue', 'LinkNodeMixin', 'CHAIN_TOPICS',
           'DEFERRED_TOPICS', 'FLUSH_AFTER', 'DEFER_LIMIT']

#: The topics the chain's nodes pass to each other (relative names, as the nodes use them).
CHAIN_TOPICS = ('mocap/quad/pose', 'mocap/load/pose', 'drone/attitude', 'estimator/state',
                'control/attitude_thrust')
#: Link topics whose observers' copies wait (in order) until a command has gone out: the
#: 500 Hz attitude, published from the MAVLink reader, would otherwise hold the interpreter
#: lock for its DDS copy while a mocap frame waits for it.
DEFERRED_TOPICS = ('drone/attitude',)
#: Link topics after whose publication the waiting observers' copies go out.
FLUSH_AFTER = ('control/attitude_thrust',)
#: Most observers' copies that wait; the next one sends them all at once.
DEFER_LIMIT = 50


class IntraQueue:
    """A polled link subscription: the newest ``depth`` messages, oldest first.

    Args:
        topic: Resolved topic name.
        msg_type: Message class.
        depth: How many messages it keeps (older ones are dropped, as keep-last does).
    """

    def __init__(self, topic: str, msg_type, depth: int):
        self.topic_name = topic
        self.msg_type = msg_type
        self.depth = int(depth)
        self._queue: deque = deque(maxlen=self.depth)
        self.dropped = 0

    def put(self, msg) -> None:
        """Keep ``msg`` with its receive time (wall clock, as DDS stamps it) [ns]."""
        if len(self._queue) == self.depth:
            self.dropped += 1
        self._queue.append((msg, {'received_timestamp': time.time_ns()}))

    def take_link(self, limit: int) -> List[Tuple[object, dict]]:
        """Up to ``limit`` ``(message, info)`` pairs, oldest first, removed from the queue."""
        out = []
        q = self._queue
        while q and len(out) < limit:
            out.append(q.popleft())
        return out

    def destroy(self) -> None:
        """Forget what is queued."""
        self._queue.clear()


class _IntraCallback:
    """A callback link subscription (called in the publisher's thread)."""

    def __init__(self, topic: str, msg_type, callback: Callable):
        self.topic_name = topic
        self.msg_type = msg_type
        self.callback = callback

    def take_link(self, limit: int) -> list:
        # Delivered as published: nothing ever waits here.
        return []

    def destroy(self) -> None:
        self.callback = None


class _Observers:
    """The DDS side of a link publisher."""

    def __init__(self, publisher):
        self._publisher = publisher

    def publish(self, msg) -> None:
        # The process's own readers are not DDS readers, so the count is of observers only.
        if self._publisher.get_subscription_count() > 0:
            self._publisher.publish(msg)


class IntraPublisher:
    """A DDS publisher that also hands each message to the link subscriptions of its process.

    Args:
        bus: The process's bus.
        publisher: The rclpy publisher (observers outside the process).
        topic: Resolved topic name.
        context: The node's context: nothing is published once it is shut down.
        defer: The observers' copies wait for the bus's next flush (``DEFERRED_TOPICS``).
        flush: Each publish flushes the bus's deferred copies after it (``FLUSH_AFTER``).
    """

    def __init__(self, bus: 'IntraBus', publisher, topic: str, context, defer: bool = False,
                 flush: bool = False):
        self._bus = bus
        self.publisher = publisher
        self.topic_name = topic
        self._context = context
        self._defer = defer
        self._flush = flush
        #: The DDS side alone (``observers.publish(msg)``), for a publisher that delivers a
        #: batch in the process first (the mocap bridge: both poses of a frame).
        self.observers = _Observers(publisher)

    def publish(self, msg) -> None:
        """Deliver in the process, then publish on DDS if anyone outside subscribes.

        The process's own receivers come first: the estimate and the command are on the
        latency path, the observers' copy is not. Nothing is published once the context is
        shut down (a signal ends the process while a socket or clock thread still runs).
        """
        if not self._context.ok():
            return
        self.deliver(msg)
        bus = self._bus
        if self._defer:
            bus.defer(self, msg)
        else:
            self.observers.publish(msg)
        if self._flush:
            bus.flush_deferred()

    def publish_observers(self, msg) -> None:
        """The observers' copy alone (a deferred one), unless the context is shut down."""
        if self._context.ok():
            self.observers.publish(msg)

    def deliver(self, msg) -> None:
        """Hand ``msg`` to the link subscriptions of the process (not to DDS)."""
        bus = self._bus
        if not bus.is_open:
            # Before the whole process is built, a receiver may be half made; a node alone
            # in its process does not run callbacks before its executor spins either.
            bus.closed_drops += 1
            return
        for sub in bus.subscribers(self.topic_name):
            if isinstance(sub, IntraQueue):
                sub.put(msg)
                continue
            callback = sub.callback
            if callback is None:
                continue
            try:
                callback(msg)
            except Exception as exc:  # noqa: BLE001 - the publisher's thread must go on
                bus.callback_failed(self.topic_name, exc)

    def get_subscription_count(self) -> int:
        """DDS subscribers plus the process's link subscriptions."""
        return (self.publisher.get_subscription_count()
                + len(self._bus.subscribers(self.topic_name)))

    def destroy(self) -> None:
        self.publisher.destroy()


class IntraBus:
    """The link topics of one process (see the module docstring)."""

    def __init__(self, topics=CHAIN_TOPICS, deferred=DEFERRED_TOPICS, flush_after=FLUSH_AFTER,
                 defer_limit: int = DEFER_LIMIT):
        self.topics = tuple(topics)
        self.deferred = tuple(deferred)
        self.flush_after = tuple(flush_after)
        self.defer_limit = int(defer_limit)
        self._later: deque = deque()
        self._flushing = threading.Lock()
        #: Callbacks that raised, by topic (each is logged, throttled).
        self.failures: Dict[str, int] = {}
        #: Whether messages are delivered in the process (:meth:`open`).
        self.is_open = False
        #: Messages published before :meth:`open` (DDS observers had them; the process not).
        self.closed_drops = 0
        self._lock = threading.Lock()
        self._subs: Dict[str, tuple] = {}
        self._pubs: Dict[str, List[IntraPublisher]] = {}

    def carries(self, node, topic: str) -> bool:
        """Whether ``topic`` (as ``node`` names it) is one of the bus's link topics."""
        return topic in self.topics or node.resolve_topic_name(topic) in self.topics

    def open(self) -> None:
        """Start delivering in the process: every node of it is built."""
        self.is_open = True

    def close(self) -> None:
        """Stop delivering in the process (before its nodes are destroyed)."""
        self.is_open = False

    def callback_failed(self, topic: str, exc: Exception) -> None:
        """Count and log a link callback that raised; the next message is delivered anyway.

        In a node's own process the executor would have ended the spin: here the publisher
        is another node's thread (the NatNet reader, the filter clock), which must go on.
        """
        self.failures[topic] = self.failures.get(topic, 0) + 1
        get_logger('intra').error(f'{topic}: a callback in the process raised {exc!r} '
                                  f'({self.failures[topic]} so far)',
                                  throttle_duration_sec=1.0)

    def defer(self, pub: IntraPublisher, msg) -> None:
        """Keep the observers' copy of ``msg`` for :meth:`flush_deferred` (in order)."""
        self._later.append((pub, msg))
        if len(self._later) >= self.defer_limit:
            self.flush_deferred()

    def flush_deferred(self) -> int:
        """Publish the waiting observers' copies, oldest first; returns how many.

        One thread flushes at a time (a second one returns at once: the first drains what
        it added), so each topic keeps its order on DDS.
        """
        if not self._later or not self._flushing.acquire(blocking=False):
            return 0
        n = 0
        try:
            later = self._later
            while later:
                pub, msg = later.popleft()
                pub.publish_observers(msg)
                n += 1
        finally:
            self._flushing.release()
        return n

    @property
    def waiting(self) -> int:
        """Observers' copies waiting for :meth:`flush_deferred`."""
        return len(self._later)

    def subscribers(self, resolved: str) -> tuple:
        """The link subscriptions of a resolved topic (a tuple: safe to iterate unlocked)."""
        return self._subs.get(resolved, ())

    def publisher(self, node, msg_type, topic: str, qos) -> IntraPublisher:
        """A link publisher of ``node`` (its DDS side uses ``qos``)."""
        resolved = node.resolve_topic_name(topic)
        pub = IntraPublisher(self, node.create_publisher(msg_type, topic, qos), resolved,
                             node.context, defer=topic in self.deferred,
                             flush=topic in self.flush_after)
        with self._lock:
            self._pubs.setdefault(resolved, []).append(pub)
        return pub

    def subscription(self, node, msg_type, topic: str, callback: Optional[Callable],
                     depth: int = 10):
        """A link subscription: ``callback(msg)`` per message, or polled if it is None."""
        resolved = node.resolve_topic_name(topic)
        sub = (IntraQueue(resolved, msg_type, depth) if callback is None
               else _IntraCallback(resolved, msg_type, callback))
        with self._lock:
            self._subs[resolved] = self._subs.get(resolved, ()) + (sub,)
        return sub

    def remove(self, sub) -> None:
        """Stop delivering to ``sub``."""
        with self._lock:
            self._subs[sub.topic_name] = tuple(
                s for s in self._subs.get(sub.topic_name, ()) if s is not sub)
        sub.destroy()

    def foreign_publishers(self, node) -> Dict[str, int]:
        """Link topics with publishers that are not this process's: ``{topic: how many}``.

        Their messages do not reach the process's link subscriptions.
        """
        out = {}
        with self._lock:
            own = {t: len(p) for t, p in self._pubs.items()}
            topics = [t for t in self._subs if self._subs[t]]
        for topic in topics:
            extra = node.count_publishers(topic) - own.get(topic, 0)
            if extra > 0:
                out[topic] = extra
        return out


class LinkNodeMixin:
    """Mixin (before :class:`rclpy.node.Node`) for a node of the chain: its link topics go
    through an :class:`IntraBus` when it is built with one (``intra=bus``), else DDS.

    Args:
        intra: The process's bus, or None (the node is alone in its process).
    """

    def __init__(self, *args, intra: Optional[IntraBus] = None, **kwargs):
        self.intra = intra
        super().__init__(*args, **kwargs)

    def create_link_publisher(self, msg_type, topic: str, qos):
        """A publisher of a link topic (in the process too, with a bus)."""
        if self.intra is not None and self.intra.carries(self, topic):
            return self.intra.publisher(self, msg_type, topic, qos)
        return self.create_publisher(msg_type, topic, qos)

    def create_link_subscription(self, msg_type, topic: str, callback, qos, *,
                                 polled: bool = False, callback_group=None):
        """A subscription of a link topic: in the process only, with a bus.

        Args:
            msg_type: Message class.
            topic: Topic name, as the node names it.
            callback: Called with each message (a polled one: None, or called only when
                polling does not apply, i.e. with a bus).
            qos: Its DDS profile (a polled queue in the process keeps ``qos.depth``).
            polled: Read with :func:`~.polled.take_queued` on the node's own schedule: a
                :class:`IntraQueue` with a bus, else a DDS reader in a
                :class:`~.polled.PolledGroup` (``callback_group`` is then ignored).
            callback_group: The DDS reader's group (without a bus).
        """
        if self.intra is not None and self.intra.carries(self, topic):
            sub = self.intra.subscription(self, msg_type, topic, None if polled else callback,
                                          qos.depth)
            self._link_subs = getattr(self, '_link_subs', []) + [sub]
            return sub
        if polled:
            callback_group = PolledGroup()
        return self.create_subscription(msg_type, topic, callback or _never_called, qos,
                                        callback_group=callback_group)

    def destroy_node(self):
        """Leave the bus, then destroy the node."""
        for sub in getattr(self, '_link_subs', ()):
            self.intra.remove(sub)
        self._link_subs = []
        return super().destroy_node()


def _never_called(_msg) -> None:
    """The callback of a polled DDS reader without one (its group never runs it)."""
