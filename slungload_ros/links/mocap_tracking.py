"""What the mocap bridge does with a pose before it becomes a message, without ROS.

:class:`MocapTracker` takes NatNet frames (choosing the configured quad and load bodies by
name or streaming id) and relayed poses of another mocap driver (converting their frame,
choosing their stamp, dropping the out-of-order ones), and keeps the bridge's counters
(:class:`BridgeCounters`) under one lock, since frames arrive in the NatNet client's
receive thread and the counters are read by the diagnostics timer. It gives back what to
publish; building and publishing the message is the node's part (nodes/mocap_bridge.py).
"""

from dataclasses import dataclass, field, replace
import math
import threading
import time
from typing import Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

from scipy.spatial.transform import Rotation

from ..core.errors import ParameterError
from .natnet_frames import MocapFrame
from .natnet_protocol import yup_to_enu_position, yup_to_enu_quaternion

__all__ = ['SOURCES', 'FRAME_CONVERSIONS', 'RELAY_STAMPS', 'BODIES', 'convert_pose',
           'valid_pose', 'body_key', 'check_source', 'check_relay', 'BridgeCounters',
           'BodyPose', 'RelayedPose', 'MocapTracker']

SOURCES = ('natnet', 'relay')
#: Relay input frames: ``none`` (already ENU/FLU), ``yup_to_enu`` (raw Motive Y-up),
#: ``ned_to_enu`` (NED world, FRD body, as PX4-oriented drivers publish).
FRAME_CONVERSIONS = ('none', 'yup_to_enu', 'ned_to_enu')
#: Relay stamps: the input's own header stamp, or the bridge's receive time.
RELAY_STAMPS = ('source', 'receive')
BODIES = ('quad', 'load')

_ENU_FROM_NED = Rotation.from_matrix([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_FROM_FRD = Rotation.from_matrix([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])

Vector3 = Tuple[float, float, float]
Quaternion = Tuple[float, float, float, float]


def convert_pose(position, quat_xyzw, conversion: str) -> Tuple[Vector3, Quaternion]:
    """Convert a pose into ENU (world) / FLU (body).

    Args:
        position: (x, y, z) [m] in the input frame.
        quat_xyzw: Body-to-world quaternion (x, y, z, w) in the input frames.
        conversion: One of :data:`FRAME_CONVERSIONS`.

    Returns:
        (position [m], quaternion (x, y, z, w)) in ENU/FLU.

    Raises:
        ParameterError: For an unknown conversion.
    """
    if conversion == 'none':
        return tuple(float(v) for v in position), tuple(float(v) for v in quat_xyzw)
    if conversion == 'yup_to_enu':
        return yup_to_enu_position(position), yup_to_enu_quaternion(quat_xyzw)
    if conversion == 'ned_to_enu':
        p = (float(position[1]), float(position[0]), -float(position[2]))
        # R_enu_flu = T R_ned_frd F (msg_docs/mavlink.md, Frames).
        r = _ENU_FROM_NED * Rotation.from_quat(quat_xyzw) * _FLU_FROM_FRD
        q = r.as_quat()
        if q[3] < 0.0:
            q = -q
        return p, tuple(float(v) for v in q)
    raise ParameterError(f'relay.frame_conversion: expected one of {FRAME_CONVERSIONS}, '
                         f'got {conversion!r}')


def valid_pose(position, quat) -> bool:
    """True for a finite position [m] and a quaternion within 0.1 of unit norm."""
    if not all(math.isfinite(float(v)) for v in tuple(position) + tuple(quat)):
        return False
    return abs(math.sqrt(sum(float(v) ** 2 for v in quat)) - 1.0) <= 0.1


def body_key(value) -> Union[int, str]:
    """A ``mocap.*_body`` parameter as NatNet names it: digits are a streaming id."""
    text = str(value).strip()
    return int(text) if text.isdigit() else text


def check_source(p: Mapping) -> str:
    """``mocap.source`` of the flat parameters, checked.

    Raises:
        ParameterError: Not one of :data:`SOURCES`.
    """
    source = str(p['mocap.source'])
    if source not in SOURCES:
        raise ParameterError(f'mocap.source: expected one of {SOURCES}, got {source!r}')
    return source


def check_relay(p: Mapping) -> None:
    """Check ``relay.frame_conversion`` and ``relay.stamp`` of the flat parameters.

    Raises:
        ParameterError: A value outside :data:`FRAME_CONVERSIONS` or :data:`RELAY_STAMPS`.
    """
    conv = str(p['relay.frame_conversion'])
    if conv not in FRAME_CONVERSIONS:
        raise ParameterError(f'relay.frame_conversion: expected one of '
                             f'{FRAME_CONVERSIONS}, got {conv!r}')
    if str(p['relay.stamp']) not in RELAY_STAMPS:
        raise ParameterError(f"relay.stamp: expected 'source' or 'receive', "
                             f"got {p['relay.stamp']!r}")


@dataclass
class BridgeCounters:
    """Counters of the bridge itself (the NatNet client keeps its own, see NatNetStats).

    Attributes:
        published: Poses published per body ('quad', 'load').
        invalid: Samples not published because tracking was lost or the pose is degenerate.
        missing: Frames that did not contain the body at all.
        latency_unknown: NatNet frames without latency information (stamp = receive time).
        latency_sum_s: Sum of the NatNet latencies subtracted from the stamps [s].
        latency_count: Frames in ``latency_sum_s``.
        frames: Frames (NatNet) or input messages (relay) handled.
        connects: Successful NatNet handshakes.
        connect_failures: Failed NatNet handshakes.
        reconnects: Reconnections after frames stopped.
        out_of_order: Relay inputs whose stamp is older than the previous one (dropped).
        last_pose_time: Monotonic time of the newest published pose per body [s].
        last_frame_time: Monotonic time of the newest frame or input, valid or not [s].
    """

    published: Dict[str, int] = field(default_factory=lambda: dict.fromkeys(BODIES, 0))
    invalid: Dict[str, int] = field(default_factory=lambda: dict.fromkeys(BODIES, 0))
    missing: Dict[str, int] = field(default_factory=lambda: dict.fromkeys(BODIES, 0))
    latency_unknown: int = 0
    latency_sum_s: float = 0.0
    latency_count: int = 0
    frames: int = 0
    connects: int = 0
    connect_failures: int = 0
    reconnects: int = 0
    out_of_order: int = 0
    last_pose_time: Dict[str, Optional[float]] = field(
        default_factory=lambda: dict.fromkeys(BODIES, None))
    last_frame_time: Optional[float] = None

    def copy(self) -> 'BridgeCounters':
        """A copy with its own dicts."""
        return replace(self, published=dict(self.published), invalid=dict(self.invalid),
                       missing=dict(self.missing), last_pose_time=dict(self.last_pose_time))


class BodyPose(NamedTuple):
    """One body's pose to publish: 'quad' or 'load', position [m] and quaternion (x, y, z, w)."""

    body: str
    position: Vector3
    quaternion_xyzw: Quaternion


class RelayedPose(NamedTuple):
    """A relayed input to republish.

    Attributes:
        position: ENU position [m].
        quaternion_xyzw: FLU-to-ENU quaternion.
        source_stamp: True to keep the input's stamp, False to stamp with the receive time.
    """

    position: Vector3
    quaternion_xyzw: Quaternion
    source_stamp: bool


class MocapTracker:
    """Body selection, frame conversion and the counters of the mocap bridge; thread-safe.

    Args:
        bodies: 'quad' and 'load' -> NatNet body name or streaming id (see :func:`body_key`);
            only the NatNet source needs them.
    """

    def __init__(self, bodies: Optional[Mapping[str, Union[int, str]]] = None):
        self._lock = threading.Lock()
        self._counters = BridgeCounters()
        self._body_of = {v: k for k, v in (bodies or {}).items()}
        self._last_stamp: Dict[str, float] = dict.fromkeys(BODIES, -math.inf)

    def counters(self) -> BridgeCounters:
        """A copy of the counters."""
        with self._lock:
            return self._counters.copy()

    # ---- NatNet (the client's receive thread) ------------------------------------------

    def natnet_frame(self, frame: MocapFrame,
                     now: Optional[float] = None) -> Tuple[float, List[BodyPose]]:
        """Count a NatNet frame and pick the poses to publish.

        Args:
            frame: The client's frame (bodies in ENU when the client converts them).
            now: Monotonic time of the frame [s] (default: now).

        Returns:
            (stamp [s]: the receive wall time minus Motive's latency, i.e. the mocap time of
            the frame; the tracking-valid configured bodies in frame order).
        """
        now = time.monotonic() if now is None else now
        received = frame.received_time if frame.received_time is not None else time.time()
        latency = frame.server_latency_s
        seen = set()
        poses, invalid = [], []
        for body in frame.bodies:
            key = self._body_of.get(body.name, self._body_of.get(body.id))
            if key is None:
                continue
            seen.add(key)
            if body.tracking_valid:
                poses.append(BodyPose(key, body.position, body.quaternion_xyzw))
            else:
                invalid.append(key)
        with self._lock:
            c = self._counters
            c.frames += 1
            if latency is None:
                c.latency_unknown += 1
            else:
                c.latency_sum_s += latency
                c.latency_count += 1
            for key in BODIES:
                if key not in seen:
                    c.missing[key] += 1
            for key in invalid:
                c.invalid[key] += 1
            for pose in poses:
                c.published[pose.body] += 1
                c.last_pose_time[pose.body] = now
            c.last_frame_time = now
        return received - (latency or 0.0), poses

    def connect_failed(self) -> int:
        """Count a failed handshake; returns the failures so far."""
        with self._lock:
            self._counters.connect_failures += 1
            return self._counters.connect_failures

    def connected(self) -> None:
        """Count a successful handshake."""
        with self._lock:
            self._counters.connects += 1

    def frames_stopped(self, connected_at: float, now: float, after_s: float) -> bool:
        """True, and a reconnect counted, when no frame came for ``after_s`` [s].

        Args:
            connected_at: Monotonic time of the handshake [s]: the silence counts from it
                when it is newer than the last frame.
            now: Monotonic time [s].
            after_s: Longest silence [s].
        """
        with self._lock:
            last = self._counters.last_frame_time
            last = connected_at if last is None else max(last, connected_at)
            if now - last > after_s:
                self._counters.reconnects += 1
                return True
        return False

    # ---- relay (the node's executor thread) --------------------------------------------

    def relay(self, body: str, position: Sequence[float], quat_xyzw: Sequence[float],
              source_stamp_s: float, receive_stamp_s: float, stamp_mode: str,
              conversion: str, now: Optional[float] = None) -> Optional[RelayedPose]:
        """Count a relayed input and convert it; None when it is not to be republished.

        Args:
            body: 'quad' or 'load'.
            position: Input position [m] in the input frame.
            quat_xyzw: Input quaternion in the input frames.
            source_stamp_s: The input's header stamp [s].
            receive_stamp_s: The bridge's clock now [s].
            stamp_mode: One of :data:`RELAY_STAMPS`; an input without a stamp (0) gets the
                receive time in either mode.
            conversion: One of :data:`FRAME_CONVERSIONS`.
            now: Monotonic time [s] (default: now).

        Returns:
            The converted pose, or None for a degenerate pose (counted invalid) or one older
            than the body's previous (counted out of order).
        """
        now = time.monotonic() if now is None else now
        with self._lock:
            self._counters.frames += 1
            self._counters.last_frame_time = now
            if not valid_pose(position, quat_xyzw):
                self._counters.invalid[body] += 1
                return None
            use_source = stamp_mode != 'receive' and source_stamp_s > 0.0
            t = source_stamp_s if use_source else receive_stamp_s
            if t < self._last_stamp[body]:
                self._counters.out_of_order += 1
                return None
            self._last_stamp[body] = t
        pos, q = convert_pose(position, quat_xyzw, conversion)
        with self._lock:
            self._counters.published[body] += 1
            self._counters.last_pose_time[body] = now
        return RelayedPose(pos, q, use_source)
