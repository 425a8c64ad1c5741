"""recorder node: the topics of config/recorder.yaml into a rosbag2 folder (``ros2 bag record``).

* Subscriptions are raw (``raw=True``): the serialized CDR bytes go into a queue with their
  receive time (the middleware's ``received_timestamp``; the node clock under sim time) and
  are never decoded. A writer thread, not the executor, writes them with rosbags
  (:class:`~slungload_ros.io.bag.BagWriter`), so a slow disk never delays a callback.
* Samples are taken in batches: after a wake the executor's callback takes every sample
  queued on every subscription, and the next wait starts ``batch_period_s`` later. One wake
  per sample costs rclpy's executor about 0.2 ms, which at the graph's 1,500 msg/s was a
  third of a core on a machine whose other processes have a few-millisecond latency budget.
  The samples wait in the middleware's history (``depth``) meanwhile, and the receive times
  are the middleware's, so batching changes neither the bag's contents nor its times.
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

from dataclasses import dataclass, field
import datetime
import fnmatch
import queue
import signal
import sys
import threading
import time
from typing import Dict, List, Optional

import rclpy
import rclpy.exceptions
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from diagnostic_msgs.msg import DiagnosticArray

from ..core.errors import ParameterError, SlungLoadError
from ..io.bag import STORAGES, BagError, BagWriter, TopicSpec, known_type, parse_topic_spec
from ..params.schema import default_of
from .rosutil import adapt_qos, import_type, named_qos, qos_spec
from .executors import configure_scheduling
from .params import declare_from_schema
from .graph_diagnostics import ERROR, OK, WARN, make_array, make_status
from .polled import take_queued
from .qos import EVENTS

__all__ = ['Recorder', 'RecorderStats', 'StopSignals', 'default_topics', 'default_bag_name',
           'spin_until_stopped', 'main']

_STOP = object()
#: Longest wait for a topic's offered QoS before its first samples are written anyway [s].
OFFER_WAIT_S = 2.0
_FALLBACK_QOS = QoSProfile(depth=10)


def default_topics() -> List[str]:
    """The schema default of ``topics`` (the list config/recorder.yaml also holds)."""
    return list(default_of('topics'))


def default_bag_name() -> str:
    """'rosbag2_YYYY_MM_DD-HH_MM_SS', the folder name ``ros2 bag record`` picks."""
    return datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


@dataclass
class RecorderStats:
    """What the recorder did, per fully qualified topic.

    Attributes:
        received: Messages taken by the subscription callbacks.
        written: Messages written to the bag.
        subscribed: Topic -> type of every subscription made.
        skipped: Topic -> type of topics that cannot be recorded (type unknown to the Jazzy
            typestore or not installed).
        resubscribed: Subscriptions made again after an incompatible publisher appeared.
        dropped_queue_full: Messages dropped because the writer queue was full.
        write_errors: Messages the bag refused (unknown type, storage error).
    """

    received: Dict[str, int] = field(default_factory=dict)
    written: Dict[str, int] = field(default_factory=dict)
    subscribed: Dict[str, str] = field(default_factory=dict)
    skipped: Dict[str, str] = field(default_factory=dict)
    resubscribed: int = 0
    dropped_queue_full: int = 0
    write_errors: int = 0


class Recorder(Node):
    """The recorder node (module docstring, msg_docs/tools.md).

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
        self._specs: Dict[str, TopicSpec] = {}
        self._patterns: Dict[str, TopicSpec] = {}
        try:
            for text in gp('topics').value or []:
                if not str(text).strip():
                    continue                     # rclpy has no empty string array: [''] is one
                spec = parse_topic_spec(text)
                if any(c in spec.name for c in '*?['):
                    self._patterns[self._resolve_pattern(spec.name)] = spec
                else:
                    self._specs[self.resolve_topic_name(spec.name)] = spec
        except (BagError, rclpy.exceptions.InvalidTopicNameException) as exc:
            raise ParameterError(f'topics: {exc}') from exc
        self._all = bool(gp('all_topics').value)
        if not self._specs and not self._patterns and not self._all:
            raise ParameterError('topics: empty and all_topics is false: nothing to record')
        self._depth = int(gp('depth').value)
        self.batch_period_s = float(gp('batch_period_s').value)
        self._batched = False
        self._queue_limit = int(gp('queue_limit').value)
        output = gp('output').value or default_bag_name()
        self._bag = BagWriter(output, storage, open_now=False)
        self.bag_path = self._bag.path
        self.finished = Future()

        self._lock = threading.Lock()
        self._stats = RecorderStats()
        self._subs: Dict[str, tuple] = {}
        self._takers: Dict[str, tuple] = {}
        self._offered: Dict[str, tuple] = {}
        self._skipped: Dict[str, str] = {}
        self._queue: 'queue.Queue' = queue.Queue()
        self._closed = False
        self._open_result: 'queue.Queue' = queue.Queue()
        self._writer = threading.Thread(target=self._write_loop, name='recorder-writer',
                                        daemon=True)
        self._writer.start()
        failure = self._open_result.get()
        if failure is not None:
            self._writer.join()
            raise failure

        self._own_status = f'{self.get_fully_qualified_name()}: bag'.encode()
        self._discover()
        self.create_timer(float(gp('discovery_period_s').value), self._discover)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS)
        self._diag_prev = (time.monotonic(), 0)
        self.create_timer(float(gp('diagnostics.period_s').value), self._on_diagnostics)
        duration = float(gp('duration_s').value)
        if duration > 0.0:
            self._stop_timer = self.create_timer(duration, self._on_duration)
        self.get_logger().info(
            f'recording to {self.bag_path} ({storage}): '
            f'{"all topics" if self._all else ", ".join([*self._specs, *self._patterns])}'
            f'{f" for {duration:g} s" if duration > 0 else ""}')

    # ---- diagnostics -------------------------------------------------------------------

    def _on_diagnostics(self) -> None:
        st = self.stats()
        now = time.monotonic()
        received = sum(st.received.values())
        t_prev, n_prev = self._diag_prev
        self._diag_prev = (now, received)
        rate = (received - n_prev) / max(now - t_prev, 1e-6)
        depth = self._queue.qsize()
        warn = float(self.get_parameter('diagnostics.queue_warn_ratio').value)
        if st.dropped_queue_full or st.write_errors:
            level, text = ERROR, (f'{st.dropped_queue_full} dropped (queue full), '
                                  f'{st.write_errors} write errors')
        elif depth > warn * self._queue_limit:
            level, text = WARN, f'writer behind: {depth} messages queued'
        else:
            level, text = OK, f'recording {len(st.subscribed)} topics at {rate:.0f} msg/s'
        values = {'bag': self.bag_path, 'messages_per_s': rate, 'queued': depth,
                  'received': received, 'written': sum(st.written.values()),
                  'dropped_queue_full': st.dropped_queue_full,
                  'write_errors': st.write_errors, 'topics_subscribed': len(st.subscribed),
                  'topics_skipped': len(st.skipped)}
        name = self.get_fully_qualified_name()
        self._pub_diag.publish(make_array(self.get_clock().now().to_msg(),
                                          [make_status(f'{name}: bag', name, level, text,
                                                       values)]))

    # ---- parameters --------------------------------------------------------------------

    # ---- public helpers ----------------------------------------------------------------

    def stats(self) -> RecorderStats:
        """A copy of the counters."""
        with self._lock:
            s = self._stats
            return RecorderStats(dict(s.received), dict(s.written), dict(s.subscribed),
                                 dict(self._skipped), s.resubscribed, s.dropped_queue_full,
                                 s.write_errors)

    # ---- discovery (executor thread) ---------------------------------------------------

    def _resolve_pattern(self, pattern: str) -> str:
        if pattern.startswith('/'):
            return pattern
        ns = self.get_namespace().rstrip('/')
        return f'{ns}/{pattern}'

    def _wanted(self) -> Dict[str, TopicSpec]:
        wanted = dict(self._specs)
        if self._all or self._patterns:
            for name, _types in self.get_topic_names_and_types():
                if name in wanted:
                    continue
                if self._all or any(fnmatch.fnmatchcase(name, pat) for pat in self._patterns):
                    wanted[name] = TopicSpec(name)
        return wanted

    def _discover(self) -> None:
        if self._closed:
            return
        graph_types = None
        for topic, spec in self._wanted().items():
            pubs = self.get_publishers_info_by_topic(topic)
            if pubs:
                with self._lock:
                    self._offered[topic] = (tuple(qos_spec(p.qos_profile) for p in pubs),
                                            str(pubs[0].topic_type_hash))
            current = self._subs.get(topic)
            if current is not None:
                if pubs and not _compatible(current[1], pubs):
                    self._resubscribe(topic, current, pubs)
                continue
            if topic in self._skipped:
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
            with self._lock:
                self._skipped[topic] = msgtype
            self.get_logger().error(f'{topic}: type {msgtype} is not in the Jazzy typestore '
                                    'of rosbags; not recorded')
            return
        try:
            cls = import_type(msgtype)
        except BagError as exc:
            with self._lock:
                self._skipped[topic] = msgtype
            self.get_logger().error(f'{topic}: {exc}; not recorded')
            return

        own = self._own_status if topic == '/diagnostics' else None

        def take(data, info, topic=topic):
            # The recorder's own status goes to /diagnostics for the operator, not into the
            # bag it writes (a bag holds what the graph published, as rosbag2's would). The
            # status name is in the serialised bytes, so no message is decoded here.
            if own is not None and own in data:
                return
            self._enqueue(topic, data, info)

        def callback(data, info):
            take(data, info)
            if self.batch_period_s > 0.0:
                self._take_queued()
        sub = self.create_subscription(cls, topic, callback, qos, raw=True)
        with self._lock:
            self._subs[topic] = (sub, qos, msgtype)
            self._takers[topic] = (sub, take)
            self._stats.subscribed[topic] = msgtype
            self._stats.received.setdefault(topic, 0)
        self.get_logger().info(f'subscribed {topic} [{msgtype}] '
                               f'{_qos_text(qos)}')

    def _resubscribe(self, topic: str, current: tuple, pubs) -> None:
        sub, old, msgtype = current
        qos = adapt_qos(pubs, self._depth)
        self.destroy_subscription(sub)
        with self._lock:
            del self._subs[topic]
            del self._takers[topic]
            self._stats.resubscribed += 1
        self.get_logger().warning(f'{topic}: a publisher offers QoS incompatible with '
                                  f'{_qos_text(old)}; subscribing again with {_qos_text(qos)}')
        self._subscribe(topic, msgtype, qos)

    # ---- hot path (executor thread): no decoding, no disk ------------------------------

    def _take_queued(self) -> None:
        """Take every sample waiting on every subscription (the batch of one wake)."""
        with self._lock:
            takers = list(self._takers.values())
        for sub, take in takers:
            # Bounded by the history depth, so a flood on one topic cannot hold the thread;
            # a subscription destroyed meanwhile (resubscription, shutdown) gives nothing.
            for data, info in take_queued(sub, limit=max(self._depth, 1)):
                take(data, info)
        self._batched = True

    def batch_done(self) -> bool:
        """True once after each wake that took a batch (then the spin loop waits)."""
        done, self._batched = self._batched, False
        return done

    def _enqueue(self, topic: str, data: bytes, info) -> None:
        clock = self.get_clock()
        t_ns = 0
        if not clock.ros_time_is_active and isinstance(info, dict):
            t_ns = int(info.get('received_timestamp') or 0)
        if t_ns <= 0:
            t_ns = clock.now().nanoseconds
        with self._lock:
            n = self._stats.received.get(topic, 0) + 1
            self._stats.received[topic] = n
            if self._queue.qsize() >= self._queue_limit:
                self._stats.dropped_queue_full += 1
                return
        self._queue.put((topic, t_ns, data))
        if n == 1:
            # When each topic starts being recorded (slungload fly waits for the latched
            # mission topics: DDS discovery can take seconds on a loaded machine).
            self.get_logger().info(f'first sample on {topic}')

    # ---- writer thread -----------------------------------------------------------------

    def _write_loop(self) -> None:
        # Samples of a topic whose publishers' offered QoS is not known yet wait here (at
        # most OFFER_WAIT_S): a latched sample can arrive before the graph cache shows its
        # publisher, and the offer is what metadata.yaml must say.
        try:
            self._bag.open()
        except BagError as exc:
            self._open_result.put(exc)
            return
        self._open_result.put(None)
        pending: Dict[str, list] = {}
        since: Dict[str, float] = {}
        while True:
            try:
                item = self._queue.get(timeout=0.05 if pending else None)
            except queue.Empty:
                item = None
            if item is _STOP:
                for topic in list(pending):
                    self._flush(topic, pending.pop(topic), force=True)
                self._finish()
                return
            if item is not None:
                topic, t_ns, data = item
                if self._bag.has_topic(topic):
                    self._write(topic, t_ns, data)
                else:
                    pending.setdefault(topic, []).append((t_ns, data))
                    since.setdefault(topic, time.monotonic())
            for topic in list(pending):
                force = time.monotonic() - since[topic] >= OFFER_WAIT_S
                if self._flush(topic, pending[topic], force):
                    del pending[topic]
                    del since[topic]

    def _finish(self) -> None:
        try:
            # As ros2 bag record: every subscribed topic is listed, even with no message.
            for topic in sorted(self.stats().subscribed):
                if not self._bag.has_topic(topic):
                    self._add_connection(topic)
            self._bag.close()
        except Exception as exc:  # noqa: BLE001 - report any storage failure, never hang
            self.get_logger().error(f'{self.bag_path}: closing failed: {exc}')

    def _flush(self, topic: str, items: list, force: bool) -> bool:
        """Add the topic's connection and write its waiting samples; False to wait more."""
        if not force and not self._offer_known(topic):
            return False
        try:
            self._add_connection(topic)
        except Exception as exc:  # noqa: BLE001 - the writer thread must outlive a bad topic
            with self._lock:
                self._stats.write_errors += len(items)
            self.get_logger().error(f'{topic}: not recorded: {exc}')
            return True
        for t_ns, data in items:
            self._write(topic, t_ns, data)
        return True

    def _offer_known(self, topic: str) -> bool:
        with self._lock:
            if topic in self._offered:
                return True
        pubs = self.get_publishers_info_by_topic(topic)
        if not pubs:
            return False
        with self._lock:
            self._offered[topic] = (tuple(qos_spec(p.qos_profile) for p in pubs),
                                    str(pubs[0].topic_type_hash))
        return True

    def _write(self, topic: str, t_ns: int, data: bytes) -> None:
        try:
            self._bag.write(topic, t_ns, data)
        except Exception as exc:  # noqa: BLE001 - the writer thread must outlive a bad write
            with self._lock:
                self._stats.write_errors += 1
            self.get_logger().error(f'{topic}: not written: {exc}', throttle_duration_sec=1.0)
            return
        with self._lock:
            self._stats.written[topic] = self._stats.written.get(topic, 0) + 1

    def _add_connection(self, topic: str) -> None:
        with self._lock:
            offered, rihs01 = self._offered.get(topic, ((), None))
            sub = self._subs.get(topic)
            msgtype = self._stats.subscribed[topic]
        qos = sub[1] if sub is not None else _FALLBACK_QOS
        if not offered:
            # No publisher ever showed up in the graph: the subscription profile is the offer.
            offered = (qos_spec(qos),)
        self._bag.add_topic(topic, msgtype, offered, rihs01)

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
        for sub, _qos, _type in list(self._subs.values()):
            self.destroy_subscription(sub)
        self._queue.put(_STOP)
        self._writer.join()
        s = self.stats()
        lines = [f'{t}: {s.written.get(t, 0)} written / {s.received.get(t, 0)} received'
                 for t in sorted(s.subscribed)]
        silent = sorted(set(self._specs) - set(s.subscribed))
        self.get_logger().info(
            f'bag closed: {self.bag_path}, {sum(s.written.values())} messages\n  '
            + '\n  '.join(lines or ['(no messages)'])
            + (f'\n  never published: {", ".join(silent)}' if silent else '')
            + (f'\n  dropped (queue full): {s.dropped_queue_full}'
               if s.dropped_queue_full else '')
            + (f'\n  write errors: {s.write_errors}' if s.write_errors else ''))

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def _deeper(profile: QoSProfile, depth: int) -> QoSProfile:
    # Latched topics too: samples wait in this history until the next batch (batch_period_s)
    # and two state changes within one would otherwise leave only the second. The publisher
    # keeps its own depth, so a late joiner still gets just the last value.
    return QoSProfile(history=profile.history, depth=max(int(profile.depth), depth),
                      reliability=profile.reliability, durability=profile.durability)


def _compatible(sub_qos: QoSProfile, pubs) -> bool:
    """True when every publisher's offer satisfies the subscription's request."""
    for p in pubs:
        q = p.qos_profile
        if (sub_qos.reliability == ReliabilityPolicy.RELIABLE
                and q.reliability != ReliabilityPolicy.RELIABLE):
            return False
        if (sub_qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and q.durability != DurabilityPolicy.TRANSIENT_LOCAL):
            return False
    return True


def _qos_text(q: QoSProfile) -> str:
    rel = 'reliable' if q.reliability == ReliabilityPolicy.RELIABLE else 'best_effort'
    dur = ('transient_local' if q.durability == DurabilityPolicy.TRANSIENT_LOCAL
           else 'volatile')
    return f'({rel}, {dur}, depth {q.depth})'


class StopSignals:
    """SIGINT and SIGTERM request a stop instead of killing the context mid-write.

    rclpy's own handlers shut the context down from the signal, so the bag would be closed
    with a dead context (its last log lines lost) and a SIGTERM can surface as an RCLError
    from the executor. Here the signal only sets a flag that :func:`spin_until_stopped`
    checks between callbacks; the previous handlers come back on :meth:`restore`.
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
        if node.batch_done():
            # The other subscriptions the last wait found ready were emptied by this batch;
            # they come back from the executor without a sample and cost no callback.
            time.sleep(node.batch_period_s)


def main(args: Optional[List[str]] = None) -> None:
    """``ros2 run slungload_ros recorder [--ros-args -p output:=DIR ...]``."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopSignals()
    node = None
    try:
        node = Recorder()
        configure_scheduling(node, 'recorder')
    except SlungLoadError as exc:
        # A bad parameter or an existing folder: one line, not a traceback.
        sys.stderr.write(f'recorder: error: {exc}\n')
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        sys.exit(2)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        why = spin_until_stopped(node, executor, stop)
        node.get_logger().info(f'stopping ({why})')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        executor.shutdown()
        stop.restore()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
