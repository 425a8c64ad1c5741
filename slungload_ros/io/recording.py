"""The recorder's bag side, without ROS: a queue, a writer thread, the counters.

The recorder node's subscription callbacks hand serialized samples to
:meth:`BagRecording.put` and never touch the disk; the ``recorder-writer`` thread writes
them with :class:`~slungload_ros.io.bag.BagWriter`. A topic's connection (its type and the
publishers' offered QoS, which metadata.yaml must hold so ``ros2 bag play`` republishes a
latched topic latched) is added with its first sample. A latched sample can arrive before
the graph shows its publisher, so the samples of a topic whose offer is not known yet wait
in the thread, at most :data:`OFFER_WAIT_S`, and are then written with the subscription's
own profile as the offer. Closing drains the queue and lists every subscribed topic, even
one without a message, as ``ros2 bag record`` does.
"""

from dataclasses import dataclass, field
import queue
import threading
import time
from typing import Callable, Dict, Iterable, List, Optional, Tuple

from .bag import BagError, BagWriter, QosSpec

__all__ = ['OFFER_WAIT_S', 'RecorderStats', 'BagRecording', 'Offer', 'Sample']

#: Longest wait for a topic's offered QoS before its first samples are written anyway [s].
OFFER_WAIT_S = 2.0
#: How often the writer thread looks at the waiting topics while some wait [s].
_PENDING_POLL_S = 0.05
_STOP = object()
#: DiagnosticStatus levels as ints (the message wants them as one byte).
OK, WARN, ERROR = 0, 1, 2

#: The publishers' offered profiles of a topic and their type hash (RIHS01).
Offer = Tuple[Tuple[QosSpec, ...], Optional[str]]
#: A serialized sample: fully qualified topic, receive time [ns], CDR bytes.
Sample = Tuple[str, int, bytes]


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

    def copy(self) -> 'RecorderStats':
        """A copy with its own dicts."""
        return RecorderStats(dict(self.received), dict(self.written), dict(self.subscribed),
                             dict(self.skipped), self.resubscribed, self.dropped_queue_full,
                             self.write_errors)


class BagRecording:
    """A bag being recorded from a queue by a writer thread; thread-safe.

    Args:
        writer: The bag (not opened yet: :meth:`start` opens it in the thread).
        queue_limit: Samples queued at most; more are dropped and counted.
        lookup_offer: Asks the graph for a topic's offer when none was noted (None: not
            known yet); called from the writer thread.
        log: ``log(level, text)`` with level 'error' or 'error_throttled'.
    """

    def __init__(self, writer: BagWriter, queue_limit: int,
                 lookup_offer: Callable[[str], Optional[Offer]],
                 log: Callable[[str, str], None]):
        self._bag = writer
        self.path = writer.path
        self._queue_limit = int(queue_limit)
        self._lookup_offer = lookup_offer
        self._log = log
        self._lock = threading.Lock()
        self._stats = RecorderStats()
        self._offered: Dict[str, Offer] = {}
        self._requests: Dict[str, QosSpec] = {}
        # Items are lists of samples (a batch of the node's), so the writer thread wakes once
        # per batch, not once per sample; _queued counts the samples in them.
        self._queue: 'queue.Queue' = queue.Queue()
        self._queued = 0
        self._closed = False
        self._opened: 'queue.Queue' = queue.Queue()
        self._thread = threading.Thread(target=self._write_loop, name='recorder-writer',
                                        daemon=True)
        self._health_prev: Optional[Tuple[float, int]] = None

    def start(self, now: Optional[float] = None) -> 'BagRecording':
        """Start the writer thread and wait until it opened the bag; returns self.

        Args:
            now: Monotonic time [s] the first :meth:`health` window starts at.

        Raises:
            BagError: The bag cannot be opened (e.g. the folder exists).
        """
        self._health_prev = (time.monotonic() if now is None else now, 0)
        self._thread.start()
        failure = self._opened.get()
        if failure is not None:
            self._thread.join()
            raise failure
        return self

    # ---- what the node tells it (executor thread) --------------------------------------

    def note_offer(self, topic: str, offers: Iterable[QosSpec], type_hash: str) -> None:
        """The publishers' offered profiles of a topic as the graph shows them now."""
        with self._lock:
            self._offered[topic] = (tuple(offers), type_hash)

    def subscribed(self, topic: str, msgtype: str, request: QosSpec) -> None:
        """A subscription was made: its type, and its profile (the offer of last resort)."""
        with self._lock:
            self._requests[topic] = request
            self._stats.subscribed[topic] = msgtype
            self._stats.received.setdefault(topic, 0)

    def resubscribed(self) -> None:
        """Count a subscription made again for an incompatible publisher."""
        with self._lock:
            self._stats.resubscribed += 1

    def skip(self, topic: str, msgtype: str) -> None:
        """A topic that cannot be recorded (its type is not known)."""
        with self._lock:
            self._stats.skipped[topic] = msgtype

    def is_skipped(self, topic: str) -> bool:
        """True for a topic given to :meth:`skip`."""
        with self._lock:
            return topic in self._stats.skipped

    def put(self, topic: str, t_ns: int, data: bytes) -> Optional[int]:
        """Queue a serialized sample received at ``t_ns`` [ns] for the writer.

        Returns:
            The topic's samples received so far, this one included; None when the queue is
            full and the sample was dropped (received and dropped both counted).
        """
        with self._lock:
            kept, _firsts = self._admit([(topic, t_ns, data)])
            n = self._stats.received[topic]
        if not kept:
            return None
        self._queue.put(kept)
        return n

    def put_many(self, samples: List[Sample]) -> List[str]:
        """Queue a batch of serialized samples ``(topic, t_ns, data)`` for the writer.

        The samples beyond ``queue_limit`` are dropped (received and dropped both counted).

        Returns:
            The topics whose first sample is among those queued.
        """
        with self._lock:
            kept, firsts = self._admit(samples)
        if kept:
            self._queue.put(kept)
        return firsts

    def _admit(self, samples: List[Sample]) -> Tuple[List[Sample], List[str]]:
        """Count ``samples`` received and take the room left: (those kept, the topics
        whose first sample is among them). The lock is held."""
        received = self._stats.received
        room = max(self._queue_limit - self._queued, 0)
        firsts = []
        for i, (topic, _t_ns, _data) in enumerate(samples):
            n = received[topic] = received.get(topic, 0) + 1
            if n == 1 and i < room:
                firsts.append(topic)
        kept = list(samples[:room])
        self._stats.dropped_queue_full += len(samples) - len(kept)
        self._queued += len(kept)
        return kept, firsts

    # ---- what it tells the node --------------------------------------------------------

    def stats(self) -> RecorderStats:
        """A copy of the counters."""
        with self._lock:
            return self._stats.copy()

    def queued(self) -> int:
        """Samples waiting for the writer thread."""
        with self._lock:
            return self._queued

    def health(self, now: float, queue_warn_ratio: float) -> Tuple[int, str, Dict[str, object]]:
        """(level, message, values) of the bag's status over the window that ends now.

        Args:
            now: Monotonic time [s].
            queue_warn_ratio: WARN when more than this share of ``queue_limit`` is queued.
        """
        st = self.stats()
        received = sum(st.received.values())
        t_prev, n_prev = self._health_prev or (now, received)
        self._health_prev = (now, received)
        rate = (received - n_prev) / max(now - t_prev, 1e-6)
        depth = self.queued()
        if st.dropped_queue_full or st.write_errors:
            level, text = ERROR, (f'{st.dropped_queue_full} dropped (queue full), '
                                  f'{st.write_errors} write errors')
        elif depth > queue_warn_ratio * self._queue_limit:
            level, text = WARN, f'writer behind: {depth} messages queued'
        else:
            level, text = OK, f'recording {len(st.subscribed)} topics at {rate:.0f} msg/s'
        values = {'bag': self.path, 'messages_per_s': rate, 'queued': depth,
                  'received': received, 'written': sum(st.written.values()),
                  'dropped_queue_full': st.dropped_queue_full,
                  'write_errors': st.write_errors, 'topics_subscribed': len(st.subscribed),
                  'topics_skipped': len(st.skipped)}
        return level, text, values

    def summary(self, expected: Iterable[str] = ()) -> str:
        """The closing log text: per-topic counts, the ``expected`` topics never published,
        drops and write errors."""
        s = self.stats()
        lines = [f'{t}: {s.written.get(t, 0)} written / {s.received.get(t, 0)} received'
                 for t in sorted(s.subscribed)]
        silent = sorted(set(expected) - set(s.subscribed))
        return (f'bag closed: {self.path}, {sum(s.written.values())} messages\n  '
                + '\n  '.join(lines or ['(no messages)'])
                + (f'\n  never published: {", ".join(silent)}' if silent else '')
                + (f'\n  dropped (queue full): {s.dropped_queue_full}'
                   if s.dropped_queue_full else '')
                + (f'\n  write errors: {s.write_errors}' if s.write_errors else ''))

    def close(self) -> None:
        """Drain the queue, finish the bag and join the writer thread (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._thread.is_alive():
            self._queue.put(_STOP)
            self._thread.join()

    # ---- writer thread -----------------------------------------------------------------

    def _write_loop(self) -> None:
        try:
            self._bag.open()
        except BagError as exc:
            self._opened.put(exc)
            return
        self._opened.put(None)
        pending: Dict[str, List[Tuple[int, bytes]]] = {}
        since: Dict[str, float] = {}
        while True:
            try:
                item = self._queue.get(timeout=_PENDING_POLL_S if pending else None)
            except queue.Empty:
                item = None
            if item is _STOP:
                for topic in list(pending):
                    self._flush(topic, pending.pop(topic), force=True)
                self._finish()
                return
            if item is not None:
                for topic, t_ns, data in item:
                    if self._bag.has_topic(topic):
                        self._write(topic, t_ns, data)
                    else:
                        pending.setdefault(topic, []).append((t_ns, data))
                        since.setdefault(topic, time.monotonic())
                with self._lock:
                    self._queued -= len(item)
            for topic in list(pending):
                force = time.monotonic() - since[topic] >= OFFER_WAIT_S
                if self._flush(topic, pending[topic], force):
                    del pending[topic]
                    del since[topic]

    def _finish(self) -> None:
        try:
            for topic in sorted(self.stats().subscribed):
                if not self._bag.has_topic(topic):
                    self._add_connection(topic)
            self._bag.close()
        except Exception as exc:  # noqa: BLE001 - report any storage failure, never hang
            self._log('error', f'{self.path}: closing failed: {exc}')

    def _flush(self, topic: str, items: list, force: bool) -> bool:
        """Add the topic's connection and write its waiting samples; False to wait more."""
        if not force and not self._offer_known(topic):
            return False
        try:
            self._add_connection(topic)
        except Exception as exc:  # noqa: BLE001 - the writer thread must outlive a bad topic
            with self._lock:
                self._stats.write_errors += len(items)
            self._log('error', f'{topic}: not recorded: {exc}')
            return True
        for t_ns, data in items:
            self._write(topic, t_ns, data)
        return True

    def _offer_known(self, topic: str) -> bool:
        with self._lock:
            if topic in self._offered:
                return True
        offer = self._lookup_offer(topic)
        if offer is None:
            return False
        with self._lock:
            self._offered[topic] = offer
        return True

    def _write(self, topic: str, t_ns: int, data: bytes) -> None:
        try:
            self._bag.write(topic, t_ns, data)
        except Exception as exc:  # noqa: BLE001 - the writer thread must outlive a bad write
            with self._lock:
                self._stats.write_errors += 1
            self._log('error_throttled', f'{topic}: not written: {exc}')
            return
        with self._lock:
            self._stats.written[topic] = self._stats.written.get(topic, 0) + 1

    def _add_connection(self, topic: str) -> None:
        with self._lock:
            offered, rihs01 = self._offered.get(topic, ((), None))
            request = self._requests[topic]
            msgtype = self._stats.subscribed[topic]
        if not offered:
            # No publisher ever showed up in the graph: the subscription profile is the offer.
            offered = (request,)
        self._bag.add_topic(topic, msgtype, offered, rihs01)
