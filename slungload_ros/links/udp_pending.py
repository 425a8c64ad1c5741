"""Take the datagrams waiting on a non-blocking UDP socket, shared by the simulated vehicle and
NatNet server (each polls its socket from the world loop, never blocking it)."""

import logging
from typing import Callable, Iterator, TypeVar

__all__ = ['pending']

_log = logging.getLogger(__name__)

T = TypeVar('T')


def pending(recv: Callable[[], T], limit: int, what: str) -> Iterator[T]:
    """What ``recv()`` returns, call after call, while datagrams are waiting.

    Args:
        recv: Reads one datagram from a non-blocking socket (``sock.recvfrom``, or
            :func:`~slungload_ros.links.rx_timestamps.recv_stamped`).
        limit: At most this many per call, so that a flood cannot hold the caller's loop.
        what: Names the socket in the debug log.

    Stops at the first ``BlockingIOError`` (nothing waiting) or other ``OSError``, which is
    logged at debug level: a previous send's ICMP error can surface on a receive, and it
    concerns no waiting datagram.
    """
    for _ in range(limit):
        try:
            item = recv()
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            _log.debug('%s: %s', what, exc)
            return
        yield item
