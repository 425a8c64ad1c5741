"""A NatNet connection that keeps itself up: connect, watch the frames, reconnect.

:class:`NatNetSession` runs one thread (``mocap-connect``) that starts a
:class:`~slungload_ros.links.natnet_client.NatNetClient`, retries every
``mocap.reconnect_period_s`` while the server does not answer, and drops and reconnects the
client when no frame came for ``mocap.reconnect_after_s`` (Motive restarted, the cable
pulled). Frames go through a :class:`~slungload_ros.links.mocap_tracking.MocapTracker`
(counting) to the caller's ``on_poses``, in the client's receive thread. ROS-free: the
mocap_bridge node gives it a publish callback and a log callback.
"""

import threading
import time
from typing import Callable, List, Mapping, Optional, Tuple

from .mocap_tracking import BodyPose, MocapTracker
from .natnet_client import NatNetClient, NatNetConfig, NatNetConnectionError
from .natnet_frames import MocapFrame
from .natnet_stats import NatNetStats

__all__ = ['NatNetSession', 'WATCH_PERIOD_S']

#: How often the connect thread checks that frames still come [s].
WATCH_PERIOD_S = 0.1


class NatNetSession:
    """The NatNet source of the mocap bridge (thread-safe).

    Args:
        config: Client configuration (its ``bodies`` are the ones the tracker picks).
        tracker: Counts the frames and connections and picks the poses.
        params: Returns the flat parameters (``mocap.reconnect_period_s``,
            ``mocap.reconnect_after_s``).
        on_poses: Called in the receive thread with (stamp [s], poses) for each frame; it
            returns False once nothing can be published any more (the process shuts down).
        log: ``log(level, text)`` with level 'info' or 'warning'.
    """

    def __init__(self, config: NatNetConfig, tracker: MocapTracker,
                 params: Callable[[], Mapping],
                 on_poses: Callable[[float, List[BodyPose]], bool],
                 log: Callable[[str, str], None]):
        self.config = config
        self.last_error = ''
        self._tracker, self._params, self._log = tracker, params, log
        self._on_poses = on_poses
        # _client and _connected change together under _lock (see state()).
        self._lock = threading.Lock()
        self._client: Optional[NatNetClient] = None
        self._connected = False
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None

    def start(self) -> 'NatNetSession':
        """Start the connect thread; returns self."""
        self._thread = threading.Thread(target=self._connect_loop, name='mocap-connect',
                                        daemon=True)
        self._thread.start()
        return self

    def state(self) -> Tuple[bool, Optional[NatNetClient]]:
        """(connected, the client while connected, else None), read together."""
        with self._lock:
            return self._connected, self._client

    @property
    def client(self) -> Optional[NatNetClient]:
        """The connected client (None while not connected)."""
        return self.state()[1]

    def stats(self) -> Optional[NatNetStats]:
        """The client's counters (None while not connected)."""
        client = self.client
        return client.stats() if client is not None else None

    def close(self, timeout_s: float = 10.0) -> None:
        """Stop and join the connect thread, then close the client (idempotent).

        Args:
            timeout_s: Longest wait for the thread [s].
        """
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            self._thread = None
        with self._lock:
            client, self._client = self._client, None
        if client is not None:
            client.close()

    def _on_frame(self, frame: MocapFrame) -> None:
        stamp_s, poses = self._tracker.natnet_frame(frame)
        self._on_poses(stamp_s, poses)

    def _connect_loop(self) -> None:
        p = self._params()
        while not self._stop.is_set():
            client = NatNetClient(self.config, on_frame=self._on_frame)
            try:
                info = client.start()
            except (NatNetConnectionError, OSError) as exc:
                failures = self._tracker.connect_failed()
                self.last_error = str(exc)
                if failures == 1 or failures % 10 == 0:
                    self._log('warning', f'NatNet connection failed ({failures} so far): {exc}')
                self._stop.wait(float(p['mocap.reconnect_period_s']))
                continue
            with self._lock:
                # Counted with the client set, so a reader of state() then the counters
                # never sees the new client with the old connection count.
                self._client = client
                self._connected = True
                self._tracker.connected()
            self.last_error = ''
            self._log('info', f'NatNet connected to {info.app_name} {info.app_version}')
            connected_at = time.monotonic()
            while not self._stop.wait(WATCH_PERIOD_S):
                if self._tracker.frames_stopped(connected_at, time.monotonic(),
                                                float(p['mocap.reconnect_after_s'])):
                    self._log('warning', 'no NatNet frame for '
                              f"{p['mocap.reconnect_after_s']:g} s: reconnecting")
                    break
            with self._lock:
                self._connected = False
                self._client = None
            client.close()
