"""Kernel receive timestamps of UDP datagrams (Linux ``SO_TIMESTAMPNS``), no ROS.

A datagram's arrival time read after ``recvfrom`` returns includes however long the receiving
thread waited for a core and for the GIL. The kernel stamps each datagram when it reaches the
socket; reading that stamp makes the arrival time independent of the receiver's scheduling.
The NatNet client stamps mocap frames with it (a frame's ROS stamp is its arrival minus the
latency Motive reports) and the simulated vehicle times setpoints with it. The stamp is the
wall clock (CLOCK_REALTIME, the clock of ``time.time()``). Where the platform has no such
option, the time after the read is used.
"""

import socket
import struct
import sys
import time
from typing import Tuple

__all__ = ['SO_TIMESTAMPNS', 'enable_rx_timestamps', 'recv_stamped']

#: Linux's SO_TIMESTAMPNS (= SCM_TIMESTAMPNS; asm-generic/socket.h), which Python's socket
#: module does not name; None elsewhere.
SO_TIMESTAMPNS = getattr(socket, 'SO_TIMESTAMPNS',
                         35 if sys.platform.startswith('linux') else None)
#: Ancillary buffer for one struct timespec.
_SPACE = socket.CMSG_SPACE(16) if hasattr(socket, 'CMSG_SPACE') else 0
_TIMESPEC = struct.Struct('qq')


def enable_rx_timestamps(sock: socket.socket) -> bool:
    """Ask the kernel to stamp every datagram ``sock`` receives; True if it will."""
    if SO_TIMESTAMPNS is None or not hasattr(sock, 'recvmsg'):
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return True


def recv_stamped(sock: socket.socket, bufsize: int,
                 stamped: bool) -> Tuple[bytes, Tuple[str, int], float]:
    """Receive one datagram and the wall-clock time it reached the socket [s].

    Args:
        sock: The socket (blocking or not; its exceptions pass through).
        bufsize: Largest datagram to read [bytes].
        stamped: :func:`enable_rx_timestamps` returned True for ``sock``.

    Returns:
        (data, source address, arrival time): the kernel's stamp, or ``time.time()`` after
        the read when there is none.
    """
    if not stamped:
        data, addr = sock.recvfrom(bufsize)
        return data, addr, time.time()
    data, anc, _flags, addr = sock.recvmsg(bufsize, _SPACE)
    for level, kind, raw in anc:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(raw) >= 16:
            sec, nsec = _TIMESPEC.unpack(raw[:16])
            return data, addr, sec + nsec * 1e-9
    return data, addr, time.time()
