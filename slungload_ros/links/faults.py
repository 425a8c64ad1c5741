"""Deterministic network fault injection for the simulated UDP links.

:class:`FaultyTransport` sits between a sender and its real ``send(data, addr)`` function.
``send()`` decides the fate of each datagram from a seeded random stream and queues it;
``pump(now)`` hands every datagram that is due to the real send function. No threads: the
simulator calls ``pump`` from its own loop, so a run is reproducible from the seed.

Per datagram, in this order (exactly four random draws each, whatever the outcome, so the
fate of datagram *k* depends only on the seed and *k*):

1. lost with probability ``loss_pct``;
2. delayed by ``delay_ms`` plus a uniform jitter in ``[-jitter_ms, +jitter_ms]`` (never
   earlier than its send time); jitter alone can already reorder a fast stream;
3. duplicated with probability ``duplicate_pct`` (the copy leaves right after the original);
4. held back with probability ``reorder_pct``: it then leaves right after the next datagram
   (a swap), or after ``reorder_hold_ms`` if no next datagram comes. Only one datagram is held
   at a time; while one is held the next is never held too.
"""

from dataclasses import dataclass
import heapq
import logging
import random
import threading
import time
from typing import Any, Callable, List, Optional, Tuple

from ..core.errors import ParameterError
from ..params.config import schema_defaults
from .link_config import params_under

__all__ = ['FaultConfig', 'FaultStats', 'FaultyTransport']

_log = logging.getLogger(__name__)

SendFn = Callable[[bytes, Any], Any]


# Each link's fault keys have the same defaults (a clean link); the first link's stand
# for all of them.
@dataclass(frozen=True)
@schema_defaults('sim.faults.mavlink_tx.')
class FaultConfig:
    """Fault model of one link direction.

    Attributes:
        loss_pct: Probability that a datagram is dropped [%], 0..100.
        delay_ms: Fixed one-way delay [ms], >= 0.
        jitter_ms: Half-width of the uniform delay jitter [ms], >= 0.
        duplicate_pct: Probability that a datagram is sent twice [%], 0..100.
        reorder_pct: Probability that a datagram is swapped with the next one [%], 0..100.
        reorder_hold_ms: Longest time a held datagram waits for a successor [ms], > 0.
        max_queue: Datagrams in flight beyond which new ones are dropped (counted), >= 1.
        seed: Seed of the random stream.
    """

    loss_pct: float
    delay_ms: float
    jitter_ms: float
    duplicate_pct: float
    reorder_pct: float
    reorder_hold_ms: float
    max_queue: int
    seed: int

    def __post_init__(self):
        for name in ('loss_pct', 'duplicate_pct', 'reorder_pct'):
            value = getattr(self, name)
            if not 0.0 <= value <= 100.0:
                raise ParameterError(f'faults.{name}: must be in [0, 100] %, got {value}')
        for name in ('delay_ms', 'jitter_ms'):
            value = getattr(self, name)
            if not value >= 0.0:
                raise ParameterError(f'faults.{name}: must be >= 0 ms, got {value}')
        if not self.reorder_hold_ms > 0.0:
            raise ParameterError(
                f'faults.reorder_hold_ms: must be > 0 ms, got {self.reorder_hold_ms}')
        if self.max_queue < 1:
            raise ParameterError(f'faults.max_queue: must be >= 1, got {self.max_queue}')

    @property
    def is_clean(self) -> bool:
        """True when no fault is configured, so datagrams can go straight through."""
        return (self.loss_pct == 0.0 and self.delay_ms == 0.0 and self.jitter_ms == 0.0
                and self.duplicate_pct == 0.0 and self.reorder_pct == 0.0)

    @classmethod
    def from_params(cls, p: dict, prefix: str = 'faults.') -> 'FaultConfig':
        """Build from flat ROS-style parameters (``faults.loss_pct`` ...).

        Missing keys keep their defaults; unknown keys under ``prefix`` are an error, so a typo
        cannot silently disable a fault.

        Raises:
            ParameterError: Naming the parameter that is unknown or has a bad value.
        """
        floats = ('loss_pct', 'delay_ms', 'jitter_ms', 'duplicate_pct', 'reorder_pct',
                  'reorder_hold_ms')
        ints = ('max_queue', 'seed')
        kwargs = {}
        for key, name, value in params_under(p, prefix, floats + ints, 'fault parameter'):
            kwargs[name] = (_as_float if name in floats else _as_int)(key, value)
        try:
            return cls(**kwargs)
        except ParameterError as exc:
            # Re-raise with the caller's prefix, which may differ from the default one.
            raise ParameterError(str(exc).replace('faults.', prefix, 1)) from None


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ParameterError(f'{name}: expected a number, got {value!r}')
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{name}: expected a number, got {value!r}') from None


def _as_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(f'{name}: expected an integer, got {value!r}')
    return int(value)


@dataclass
class FaultStats:
    """Counters of one :class:`FaultyTransport` (datagrams).

    ``offered + duplicated == dropped_loss + dropped_overflow + delivered + send_errors +
    queued`` always holds, also for a copy taken from another thread while datagrams move.
    """

    offered: int = 0
    delivered: int = 0
    dropped_loss: int = 0
    dropped_overflow: int = 0
    duplicated: int = 0
    reordered: int = 0
    send_errors: int = 0
    queued: int = 0
    max_queued: int = 0


class FaultyTransport:
    """Wrap ``send_fn(data, addr)`` with loss, delay, jitter, duplication and reordering.

    Args:
        send_fn: The real send function, e.g. ``socket.sendto`` bound to a socket. An
            ``OSError`` it raises is counted in ``send_errors`` (a real UDP send can fail the
            same way) and does not stop the pump.
        config: The fault model.
        clock: Time source [s] used by :meth:`send` to stamp datagrams and by :meth:`pump`
            when called without ``now``; the simulator passes its own (possibly simulated)
            clock. Defaults to ``time.monotonic``.
    """

    def __init__(self, send_fn: SendFn, config: Optional[FaultConfig] = None,
                 clock: Callable[[], float] = time.monotonic):
        self._send_fn = send_fn
        self.config = config if config is not None else FaultConfig()
        self._clock = clock
        self._rng = random.Random(self.config.seed)
        # Heap of (due_s, order, data, addr); order breaks ties first-in first-out.
        self._heap: List[Tuple[float, int, bytes, Any]] = []
        self._order = 0
        self._held: Optional[Tuple[float, float, bytes, Any]] = None  # (due, held_at, d, a)
        self._stats = FaultStats()
        # The sender's thread moves datagrams while diagnostics read the counters from
        # another: a copy taken between 'offered' and its outcome broke the invariant (seen
        # in CI: delivered 215 of 293 offered with 77 lost and none queued).
        self._lock = threading.Lock()

    def stats(self) -> FaultStats:
        """A consistent copy of the counters."""
        with self._lock:
            s = FaultStats(**vars(self._stats))
            s.queued = self._pending()
        return s

    def pending(self) -> int:
        """Datagrams (originals and copies) not yet handed to the send function."""
        with self._lock:
            return self._pending()

    def _pending(self) -> int:
        return len(self._heap) + (1 if self._held else 0)

    def send(self, data: bytes, addr: Any = None) -> None:
        """Offer one datagram; it leaves on a later :meth:`pump` (or now, if faults are off).

        Args:
            data: The datagram.
            addr: Destination, passed through unchanged to the send function.
        """
        with self._lock:
            self._send(data, addr)

    def _send(self, data: bytes, addr: Any) -> None:
        self._stats.offered += 1
        if self.config.is_clean and self._held is None and not self._heap:
            self._deliver(data, addr)
            return
        now = self._clock()
        cfg = self.config
        u_loss, u_jit, u_dup, u_reo = (self._rng.random() for _ in range(4))
        if u_loss * 100.0 < cfg.loss_pct:
            self._stats.dropped_loss += 1
            return
        if self._pending() >= cfg.max_queue:
            self._stats.dropped_overflow += 1
            return
        delay_s = (cfg.delay_ms + cfg.jitter_ms * (2.0 * u_jit - 1.0)) * 1e-3
        due = now + max(delay_s, 0.0)
        duplicate = u_dup * 100.0 < cfg.duplicate_pct
        if self._held is None and u_reo * 100.0 < cfg.reorder_pct:
            self._held = (due, now, data, addr)
            self._stats.reordered += 1
            if duplicate:
                self._push(due, data, addr)
                self._stats.duplicated += 1
            return
        self._push(due, data, addr)
        if duplicate:
            self._push(due, data, addr)
            self._stats.duplicated += 1
        if self._held is not None:
            held_due, _, held_data, held_addr = self._held
            self._held = None
            # Pushed after the successor with a due time no earlier: it leaves right after it.
            self._push(max(held_due, due), held_data, held_addr)

    def pump(self, now: Optional[float] = None) -> int:
        """Hand every datagram that is due at ``now`` to the send function.

        Args:
            now: Current time [s] on the transport's clock; ``None`` reads the clock.

        Returns:
            The number of datagrams sent in this call.
        """
        with self._lock:
            return self._pump(now)

    def _pump(self, now: Optional[float]) -> int:
        if now is None:
            now = self._clock()
        if self._held is not None:
            held_due, held_at, data, addr = self._held
            if now - held_at >= self.config.reorder_hold_ms * 1e-3:
                self._held = None
                self._push(max(held_due, now), data, addr)
        sent = 0
        while self._heap and self._heap[0][0] <= now:
            _, _, data, addr = heapq.heappop(self._heap)
            self._deliver(data, addr)
            sent += 1
        return sent

    def flush(self) -> int:
        """Send everything still queued, then the held datagram, ignoring due times.

        Returns:
            The number of datagrams sent.
        """
        with self._lock:
            return self._flush()

    def _flush(self) -> int:
        held, self._held = self._held, None
        sent = 0
        while self._heap:
            _, _, data, addr = heapq.heappop(self._heap)
            self._deliver(data, addr)
            sent += 1
        if held is not None:
            self._deliver(held[2], held[3])
            sent += 1
        return sent

    def _push(self, due: float, data: bytes, addr: Any) -> None:
        heapq.heappush(self._heap, (due, self._order, data, addr))
        self._order += 1
        self._stats.max_queued = max(self._stats.max_queued, self._pending())

    def _deliver(self, data: bytes, addr: Any) -> None:
        try:
            self._send_fn(data, addr)
        except OSError as exc:
            self._stats.send_errors += 1
            _log.debug('faulty transport: send failed: %s', exc)
            return
        self._stats.delivered += 1
