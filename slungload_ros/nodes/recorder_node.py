"""recorder node: the topics of config/recorder.yaml into a rosbag2 folder (``ros2 bag record``).

* Subscriptions are raw (``raw=True``): the serialized CDR bytes go into a queue with their
  receive time (the middleware's ``received_timestamp``; the node clock under sim time) and
  are never decoded. A writer thread, not the executor, writes them with rosbags
  (:class:`~slungload_ros.io.recording.BagRecording`), so a slow disk never delays a callback.
* Samples are taken in batches: the subscriptions are polled (a
  :class:`~slungload_ros.nodes.polled.PolledGroup`, which the executor never waits on), and
  a timer of period ``batch_period_s`` takes every sample queued on every subscription: the
  executor waits on timers only. One wake per sample costs rclpy's executor about
  0.2 ms, which at the graph's 1,500 msg/s was a third of a core on a machine whose other
  processes have a few-millisecond latency budget, and even one executor wake per batch
  rebuilt a wait set of every subscription. The samples wait in the middleware's history
  (``depth``) meanwhile, and the receive times are the middleware's, so batching changes
  neither the bag's contents nor its times; closing takes what is still queued. The batch
  goes to the writer thread as one item (one lock, one wake-up), and the graph poll reads the
  publishers' profiles only of topics whose publisher count changed, and of all once every
  :data:`FULL_LOOK_S`. ``batch_period_s`` 0 makes each sample an executor callback.
* Topics are ``name[:pkg/msg/Type[:qos]]`` (relative names resolve in the node's namespace).
  With a type and a QoS the subscription is made at once, so the first sample of a stream
  and the latched state are recorded even when the recorder starts before the graph; without
  them the recorder waits until the graph shows a publisher and adapts to its offered QoS
  (reliable only if every publisher is, transient-local only if every publisher is). A
  publisher whose offer is incompatible with an early subscription (e.g. a volatile
  publisher on a topic configured latched) makes the recorder subscribe again, adapted.
* The offered QoS of the publishers and the type hash go into metadata.yaml, so ``ros2 bag
  play`` republishes latched topics latched.
* On SIGINT/SIGTERM or after ``duration_s`` the writer drains its queue, the storage file is
  finished and metadata.yaml written; the per-topic counts are logged.

Parameters (config/recorder.yaml): ``output`` (bag folder, '' = rosbag2_<date>-<time> in the
working directory), ``storage`` (mcap | sqlite3), ``topics``, ``all_topics``, ``duration_s``,
``depth``, ``discovery_period_s``, ``batch_period_s``, ``queue_limit``. See
msg_docs/tools.md.
"""

import time
from typing import Dict, List, Optional

import rclpy.exceptions
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.task import Future
from diagnostic_msgs.msg import DiagnosticArray

from ..core.errors import ParameterError
from ..io.bag import STORAGES, BagError, BagWriter, known_type
from ..io.recording import OFFER_WAIT_S, BagRecording, Offer, RecorderStats
from ..io.topic_selection import (TopicSelection, default_bag_name, default_topics,
                                  offers_satisfy, qos_text)
from .rosutil import adapt_qos, import_type, named_qos, qos_spec
from .graph_diagnostics import make_array, make_status
from .node_hooks import level_log
from .node_main import StopSignals, run_stoppable
from .params import declare_from_schema
from .polled import PolledGroup, PollingNode, take_queued
from .qos import EVENTS

#: Every this long [s] a graph poll reads the publishers' profiles of every topic; between
#: those looks, only of a topic whose publisher count changed.
FULL_LOOK_S = 1.0

__all__ = ['Recorder', 'RecorderStats', 'StopSignals', 'default_topics', 'default_bag_name',
           'spin_until_stopped', 'main', 'OFFER_WAIT_S']


class Recorder(PollingNode, Node):
    """The recorder node (module docstring, msg_docs/tools.md).

    Graph and subscriptions here; the topics to record are a
    :class:`~slungload_ros.io.topic_selection.TopicSelection`, the queue, writer thread and
    counters a :class:`~slungload_ros.io.recording.BagRecording`.

    Args:
        node_name: ROS node name.
        **kwargs: Passed to rclpy Node (``parameter_overrides``, ``namespace``, ``context``).

    Raises:
        ParameterError: Bad parameter (storage, topic spec).
        BagError: The output folder exists.
    """

    def __init__(self, node_name: str = 'recorder', **kwargs):
        super().__init__(node_name, automatically_declare_parameters_from_overrides=True,
                         **kwargs)
        declare_from_schema(self, 'recorder', cli_args=kwargs.get('cli_args'))
        gp = self.get_parameter
        storage = gp('storage').value
        if storage not in STORAGES:
            raise ParameterError(f'storage: expected one of {", ".join(STORAGES)}, '
                                 f'got {storage!r}')
        try:
            self._topics = TopicSelection.parse(gp('topics').value, self.resolve_topic_name,
                                                self.get_namespace(),
                                                bool(gp('all_topics').value))
        except (BagError, rclpy.exceptions.InvalidTopicNameException) as exc:
            raise ParameterError(f'topics: {exc}') from exc
        self._depth = int(gp('depth').value)
        self.batch_period_s = float(gp('batch_period_s').value)
        # Batched (batch_period_s > 0), the subscriptions are polled: the executor waits only
        # on the timers, and the spin loop takes every queued sample once per period.
        self._polled = PolledGroup() if self.batch_period_s > 0.0 else None
        output = gp('output').value or default_bag_name()
        self._bag = BagRecording(BagWriter(output, storage, open_now=False),
                                 int(gp('queue_limit').value), self._graph_offer,
                                 level_log(self, 1.0)).start()
        self.bag_path = self._bag.path
        self.finished = Future()
        self._subs: Dict[str, tuple] = {}
        self._takers: Dict[str, tuple] = {}
        self._closed = False

        self._own_status = f'{self.get_fully_qualified_name()}: bag'.encode()
        period = float(gp('discovery_period_s').value)
        self._pub_counts: Dict[str, int] = {}
        self._polls = 0
        self._full_every = max(1, round(FULL_LOOK_S / period))
        self._discover()
        self.create_timer(period, self._discover)
        if self._polled is not None:
            self.create_timer(self.batch_period_s, self.take_batch)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        self.create_timer(float(gp('diagnostics.period_s').value), self._on_diagnostics)
        duration = float(gp('duration_s').value)
        if duration > 0.0:
            self._stop_timer = self.create_timer(duration, self._on_duration)
        self.get_logger().info(
            f'recording to {self.bag_path} ({storage}): {self._topics.describe()}'
            f'{f" for {duration:g} s" if duration > 0 else ""}')

    def _on_diagnostics(self) -> None:
        level, text, values = self._bag.health(
            time.monotonic(), float(self.get_parameter('diagnostics.queue_warn_ratio').value))
        name = self.get_fully_qualified_name()
        self._pub_diag.publish(make_array(self.get_clock().now().to_msg(),
                                          [make_status(f'{name}: bag', name, bytes([level]),
                                                       text, values)]))

    def stats(self) -> RecorderStats:
        """A copy of the counters."""
        return self._bag.stats()

    # ---- discovery (executor thread) ---------------------------------------------------

    def _graph_offer(self, topic: str) -> Optional[Offer]:
        """The offered profiles and type hash of the topic's publishers (None: none yet)."""
        pubs = self.get_publishers_info_by_topic(topic)
        if not pubs:
            return None
        return tuple(qos_spec(p.qos_profile) for p in pubs), str(pubs[0].topic_type_hash)

    def _discover(self) -> None:
        if self._closed:
            return
        graph_types = None
        wanted = self._topics.wanted(lambda: [n for n, _ in self.get_topic_names_and_types()])
        full = self._polls % self._full_every == 0
        self._polls += 1
        for topic, spec in wanted.items():
            current = self._subs.get(topic)
            if (current is not None and not full
                    and self.count_publishers(topic) == self._pub_counts.get(topic)):
                # The same publishers as at the last look, most likely: their profiles are
                # read again (the costly part of a poll) only at the full look.
                continue
            pubs = self.get_publishers_info_by_topic(topic)
            self._pub_counts[topic] = len(pubs)
            if pubs:
                self._bag.note_offer(topic, (qos_spec(p.qos_profile) for p in pubs),
                                     str(pubs[0].topic_type_hash))
            if current is not None:
                if pubs and not offers_satisfy(qos_spec(current[1]),
                                               (qos_spec(p.qos_profile) for p in pubs)):
                    self._resubscribe(topic, current, pubs)
                continue
            if self._bag.is_skipped(topic):
                continue
            msgtype = spec.msgtype
            if not msgtype and pubs:
                if graph_types is None:
                    graph_types = dict(self.get_topic_names_and_types())
                types = graph_types.get(topic) or [pubs[0].topic_type]
                msgtype = types[0]
                if len(types) > 1:
                    self.get_logger().warning(f'{topic}: several types {types}; recording '
                                              f'{msgtype}')
            if not msgtype:
                continue
            if pubs:
                qos = adapt_qos(pubs, self._depth)
            elif spec.qos:
                qos = _deeper(named_qos(spec.qos), self._depth)
            else:
                continue
            self._subscribe(topic, msgtype, qos)

    def _subscribe(self, topic: str, msgtype: str, qos: QoSProfile) -> None:
        if not known_type(msgtype):
            self._bag.skip(topic, msgtype)
            self.get_logger().error(f'{topic}: type {msgtype} is not in the Jazzy typestore '
                                    'of rosbags; not recorded')
            return
        try:
            cls = import_type(msgtype)
        except BagError as exc:
            self._bag.skip(topic, msgtype)
            self.get_logger().error(f'{topic}: {exc}; not recorded')
            return

        # The recorder's own status goes to /diagnostics for the operator, not into the bag
        # it writes (a bag holds what the graph published, as rosbag2's would). The status
        # name is in the serialised bytes, so no message is decoded for it.
        own = self._own_status if topic == '/diagnostics' else None

        def callback(data, info, topic=topic):
            if own is None or own not in data:
                self._take_batch([(topic, data, info)])
        sub = self.create_subscription(cls, topic, callback, qos, raw=True,
                                       callback_group=self._polled)
        self._subs[topic] = (sub, qos, msgtype)
        self._takers[topic] = (sub, own)
        self._bag.subscribed(topic, msgtype, qos_spec(qos))
        self.get_logger().info(f'subscribed {topic} [{msgtype}] '
                               f'{qos_text(qos_spec(qos))}')

    def _resubscribe(self, topic: str, current: tuple, pubs) -> None:
        sub, old, msgtype = current
        qos = adapt_qos(pubs, self._depth)
        self.destroy_subscription(sub)
        del self._subs[topic]
        del self._takers[topic]
        self._bag.resubscribed()
        self.get_logger().warning(f'{topic}: a publisher offers QoS incompatible with '
                                  f'{qos_text(qos_spec(old))}; subscribing again with '
                                  f'{qos_text(qos_spec(qos))}')
        self._subscribe(topic, msgtype, qos)

    # ---- hot path (executor thread): no decoding, no disk ------------------------------

    def take_batch(self) -> None:
        """Queue every sample waiting on every subscription, in one hand-over to the writer
        (the batch of one period: the batch timer, and the close)."""
        raw = []
        for topic, (sub, own) in list(self._takers.items()):
            # Bounded by the history depth, so a flood on one topic cannot hold the thread; a
            # subscription destroyed meanwhile (resubscription, shutdown) gives nothing.
            for data, info in take_queued(sub, limit=max(self._depth, 1)):
                if own is None or own not in data:
                    raw.append((topic, data, info))
        if raw:
            self._take_batch(raw)

    def _take_batch(self, raw: list) -> None:
        """Hand ``(topic, data, info)`` samples to the writer thread, stamped."""
        clock = self.get_clock()
        received = not clock.ros_time_is_active
        now_ns = clock.now().nanoseconds
        batch = []
        for topic, data, info in raw:
            t_ns = 0
            if received and isinstance(info, dict):
                t_ns = int(info.get('received_timestamp') or 0)
            batch.append((topic, t_ns if t_ns > 0 else now_ns, data))
        for topic in self._bag.put_many(batch):
            # When each topic starts being recorded (slungload fly waits for the latched
            # mission topics: DDS discovery can take seconds on a loaded machine).
            self.get_logger().info(f'first sample on {topic}')

    # ---- shutdown ----------------------------------------------------------------------

    def _on_duration(self) -> None:
        self._stop_timer.cancel()
        if not self.finished.done():
            self.finished.set_result(True)

    def close(self) -> None:
        """Stop recording: drain the queue, finish the bag, log the counts (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self.context.ok():
            # What arrived since the last batch is still in the middleware's histories.
            self.take_batch()
        for sub, _qos, _type in list(self._subs.values()):
            self.destroy_subscription(sub)
        self._bag.close()
        self.get_logger().info(self._bag.summary(self._topics.specs))

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def _deeper(profile: QoSProfile, depth: int) -> QoSProfile:
    # Latched topics too: samples wait in this history until the next batch (batch_period_s)
    # and two state changes within one would otherwise leave only the second. The publisher
    # keeps its own depth, so a late joiner still gets just the last value.
    return QoSProfile(history=profile.history, depth=max(int(profile.depth), depth),
                      reliability=profile.reliability, durability=profile.durability)


def spin_until_stopped(node: Recorder, executor, stop: StopSignals,
                       poll_s: float = 0.2) -> str:
    """Spin until a stop signal, ``duration_s`` elapsed or the context shut down.

    Returns:
        Why it stopped: 'SIGINT', 'SIGTERM', 'duration' or 'shutdown'.
    """
    while True:
        if stop.requested:
            return stop.requested
        if node.finished.done():
            return 'duration'
        if not node.context.ok():
            return 'shutdown'
        executor.spin_once(timeout_sec=poll_s)


def _spin_and_say_why(node: Recorder, executor, stop: StopSignals) -> None:
    why = spin_until_stopped(node, executor, stop)
    node.get_logger().info(f'stopping ({why})')


def main(args: Optional[List[str]] = None) -> None:
    """``ros2 run slungload_ros recorder [--ros-args -p output:=DIR ...]``."""
    run_stoppable(Recorder, _spin_and_say_why, args, name='recorder')


if __name__ == '__main__':
    main()
