"""Receive accounting of the NatNet client: every datagram lands in exactly one outcome.

The mocap bridge turns these counters into its diagnostics and the fuzz and fault harnesses
check that nothing goes uncounted (``accounted == packets``). ROS-free.
"""

from dataclasses import dataclass
from typing import Optional

__all__ = ['NatNetStats']


@dataclass
class NatNetStats:
    """Counters of :class:`NatNetClient` (each datagram lands in exactly one outcome).

    Attributes:
        packets: Datagrams received.
        frames: Frames delivered.
        bodies: Body samples delivered (valid or not).
        invalid_tracking: Delivered body samples flagged not tracked (tracking bit clear, or a
            non-finite or degenerate pose).
        dropped_malformed: Truncated, oversized or malformed datagrams.
        dropped_unknown_message: Datagrams with a message id the client does not handle.
        dropped_foreign: Datagrams from another host than the server.
        dropped_wrong_port: Datagrams from the server's host but not from the port their kind
            must come from (frames: the data source port; replies: the command port).
        dropped_stale: Frames within the stale window behind the last delivered one
            (duplicates, reordering).
        dropped_unconfirmed: Frames of a candidate sequence held back (neither continuing the
            accepted sequence nor stale) that did not complete a confirmation.
        dropped_not_ready: Frames that arrived before the handshake completed.
        dropped_unsolicited: NAT_SERVERINFO or NAT_RESPONSE nobody asked for.
        control_messages: Handshake answers and server messages handled.
        callback_errors: Exceptions raised by ``on_frame`` (logged, swallowed).
        last_frame_number: Number of the last frame delivered (None before the first).
        gaps: Frame numbers skipped between consecutive delivered frames (not across a
            resync).
        resyncs: Candidate sequences adopted after confirmation (the confirming frame is
            delivered and counted in ``frames``).
        data_source_port: The server's data source port in use (None while not learnt).
    """

    packets: int = 0
    frames: int = 0
    bodies: int = 0
    invalid_tracking: int = 0
    dropped_malformed: int = 0
    dropped_unknown_message: int = 0
    dropped_foreign: int = 0
    dropped_wrong_port: int = 0
    dropped_stale: int = 0
    dropped_unconfirmed: int = 0
    dropped_not_ready: int = 0
    dropped_unsolicited: int = 0
    control_messages: int = 0
    callback_errors: int = 0
    last_frame_number: Optional[int] = None
    gaps: int = 0
    resyncs: int = 0
    data_source_port: Optional[int] = None

    @property
    def dropped(self) -> int:
        """All dropped datagrams."""
        return (self.dropped_malformed + self.dropped_unknown_message + self.dropped_foreign
                + self.dropped_wrong_port + self.dropped_stale + self.dropped_unconfirmed
                + self.dropped_not_ready + self.dropped_unsolicited)

    @property
    def accounted(self) -> int:
        """Datagrams with an outcome: delivered frames, handled control messages, drops.

        Equals ``packets`` once the receive thread has handled everything it read.
        """
        return self.frames + self.control_messages + self.dropped
