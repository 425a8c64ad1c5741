"""What the MAVLink link carries and counts, in the thesis frames: setpoints, samples, status.

Plain dataclasses shared by the endpoint (links/mavlink_endpoint.py), the codec
(links/mavlink_codec.py) and the simulated vehicle; ROS-free.
"""

from dataclasses import dataclass
from typing import Optional, Tuple

from ..core.errors import SlungLoadError

__all__ = ['SetpointError', 'AttitudeSetpoint', 'AttitudeSample', 'BatteryStatus',
           'VehicleStatus', 'CommandResult', 'RxCounters', 'MavlinkStats']


class SetpointError(SlungLoadError, ValueError):
    """An attitude/thrust setpoint with a non-finite field."""


@dataclass(frozen=True)
class AttitudeSetpoint:
    """Attitude and thrust reference for the autopilot (thesis frames).

    Attributes:
        roll: phi [rad], about body x, ENU/FLU (positive accelerates -y).
        pitch: theta [rad], about body y (positive accelerates +x).
        yaw: psi [rad], heading from east, counter-clockwise (thesis holds 0).
        thrust_n: Collective thrust f [N].
        stamp: Caller's time stamp [s] of the data that produced it (latency tracing).
    """

    roll: float
    pitch: float
    yaw: float
    thrust_n: float
    stamp: float = 0.0


@dataclass(frozen=True)
class AttitudeSample:
    """One ATTITUDE message, converted to the thesis frames.

    Attributes:
        roll, pitch, yaw: phi, theta, psi [rad], ENU/FLU (Eq. 2-1).
        roll_rate, pitch_rate, yaw_rate: Body rates about FLU x, y, z [rad/s].
        time_boot_ms: Vehicle time since boot [ms] (ATTITUDE.time_boot_ms).
        recv_time: Local receive time [s] on the endpoint's clock.
    """

    roll: float
    pitch: float
    yaw: float
    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    time_boot_ms: int
    recv_time: float


@dataclass(frozen=True)
class BatteryStatus:
    """Battery part of SYS_STATUS; None where the vehicle reports "unknown".

    Attributes:
        voltage_v: Battery voltage [V].
        current_a: Battery current [A].
        remaining_pct: Remaining capacity [%].
        recv_time: Local receive time [s].
    """

    voltage_v: Optional[float]
    current_a: Optional[float]
    remaining_pct: Optional[int]
    recv_time: float


@dataclass(frozen=True)
class VehicleStatus:
    """What the endpoint knows about the vehicle (snapshot).

    Attributes:
        connected: A HEARTBEAT arrived within ``heartbeat_timeout_s``.
        heartbeat_age_s: Time since the last HEARTBEAT [s] (inf if none).
        armed: MAV_MODE_FLAG_SAFETY_ARMED of the last HEARTBEAT.
        base_mode, custom_mode, system_status, autopilot: Raw HEARTBEAT fields.
        mode: Readable mode, see :func:`mode_name`.
        offboard: The vehicle is in the mode that follows our setpoints
            (:func:`offboard_mode`); False before the first HEARTBEAT.
        battery: Last SYS_STATUS battery fields, or None.
        attitude: Last ATTITUDE sample, or None.
        streaming: Setpoint streaming is enabled.
        stream_running_s: How long setpoints have been streamed without a gap [s].
        peer: Address the endpoint sends to, or None while unknown (udpin before the first
            accepted message).
        signed: MAVLink 2 signing is on for this link.
        landing: The vehicle reports its land mode (:func:`land_mode`).
    """

    connected: bool
    heartbeat_age_s: float
    armed: bool
    base_mode: int
    custom_mode: int
    system_status: int
    autopilot: int
    mode: str
    offboard: bool
    battery: Optional[BatteryStatus]
    attitude: Optional[AttitudeSample]
    streaming: bool
    stream_running_s: float
    peer: Optional[Tuple[str, int]]
    signed: bool = False
    landing: bool = False


@dataclass(frozen=True)
class CommandResult:
    """Outcome of a command.

    Attributes:
        ok: True only if the vehicle acknowledged with MAV_RESULT_ACCEPTED, or nothing had to
            be sent ('not_required').
        result: 'accepted', 'temporarily_rejected', 'denied', 'unsupported', 'failed',
            'cancelled', 'command_long_only', 'command_int_only' (from COMMAND_ACK), or
            'timeout', 'refused_locally', 'superseded', 'closed', 'not_required'.
        detail: Human-readable reason (includes any STATUSTEXT that came with a rejection).
    """

    ok: bool
    result: str
    detail: str = ''


@dataclass
class RxCounters:
    """Receive-side counters shared by the endpoint and the simulated vehicle.

    Every datagram either parses into messages or increments at least one of rx_bad,
    rx_unknown, rx_unsigned_rejected and rx_bad_signature (``msg_docs/mavlink.md``).

    Attributes:
        rx_datagrams, rx_bytes: UDP datagrams and bytes received.
        rx_messages: Well-formed, known messages (any source).
        rx_accepted: Of those, from the configured peer system/component, and handled.
        rx_foreign: Well-formed messages from another system/component (dropped).
        rx_bad: Parse errors: bad prefix runs, CRC/length errors, frames cut off at the end
            of a datagram (also in rx_truncated), parser exceptions.
        rx_truncated: Frames cut off at the end of a datagram (included in rx_bad).
        rx_unknown: Frames with a message id outside the common dialect (CRC not checkable).
        rx_unsigned_rejected: Unsigned frames rejected because signing is on.
        rx_bad_signature: Signed frames with a wrong signature or a replayed timestamp.
        rx_invalid: Well-formed accepted messages with unusable values (NaN, bad quaternion,
            unsupported type_mask); dropped.
        rx_not_for_us: Accepted messages addressed to another system/component.
        rx_handler_errors: Unexpected exceptions while handling a datagram (logged).
        rx_wrong_endpoint: Messages with the right system/component (and signature) from an
            address other than the locked peer; dropped (ground endpoint only).
    """

    rx_datagrams: int = 0
    rx_bytes: int = 0
    rx_messages: int = 0
    rx_accepted: int = 0
    rx_foreign: int = 0
    rx_bad: int = 0
    rx_truncated: int = 0
    rx_unknown: int = 0
    rx_unsigned_rejected: int = 0
    rx_bad_signature: int = 0
    rx_invalid: int = 0
    rx_not_for_us: int = 0
    rx_handler_errors: int = 0
    rx_wrong_endpoint: int = 0


@dataclass
class MavlinkStats(RxCounters):
    """Counters of a :class:`MavlinkEndpoint` (see :class:`RxCounters` for rx_*).

    Attributes:
        attitude_received, heartbeats_received, acks_received, sys_status_received,
        statustext_received: Accepted messages by type.
        acks_unmatched: COMMAND_ACK for a command that is not pending.
        callback_errors: Exceptions raised by ``on_attitude`` (logged, reader keeps running).
        tx_messages: Datagrams sent.
        tx_heartbeats, tx_setpoints, tx_commands: Sent by type (commands with retries).
        tx_setpoints_stale: Stream ticks skipped because the setpoint was older than
            ``setpoint_timeout_s``.
        tx_no_peer: Sends skipped because no vehicle address is known yet.
        tx_errors: Socket send failures.
        heartbeat_unconfirmed: HEARTBEAT state changes (armed flag, custom_mode) contradicted
            before ``heartbeat_confirm`` HEARTBEATs agreed; discarded.
        peer_relearned: Times another address took the place of a silent locked peer.
    """

    attitude_received: int = 0
    heartbeats_received: int = 0
    acks_received: int = 0
    acks_unmatched: int = 0
    sys_status_received: int = 0
    statustext_received: int = 0
    callback_errors: int = 0
    tx_messages: int = 0
    tx_heartbeats: int = 0
    tx_setpoints: int = 0
    tx_setpoints_stale: int = 0
    tx_commands: int = 0
    tx_no_peer: int = 0
    tx_errors: int = 0
    heartbeat_unconfirmed: int = 0
    peer_relearned: int = 0
