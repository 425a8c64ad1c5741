"""Arming a vehicle for attitude-thrust offboard control over a MavlinkEndpoint; ROS-free.

The drone bridge's ``drone/arm``, ``drone/disarm`` and ``drone/kill`` services and its idle
hold are thin wrappers around :class:`ArmSequence`:

* **px4**: stream the setpoint for ``offboard_warmup_s`` (PX4 refuses OFFBOARD without a
  stream that already runs), ask for OFFBOARD, retrying while the vehicle answers denied or
  temporarily rejected (its warm-up runs on its own clock), then arm.
* **ardupilot**: ask for GUIDED_NOGPS, then arm (no warm-up).
* **generic**: arm only; the autopilot is expected to take the stream as it is.

Until the controller commands, the streamed setpoint is the idle setpoint (zero tilt, idle
thrust): while arming, and for ``idle_hold_s`` after the arm (the idle hold). A disarm, a
kill or a landing aborts an arm in progress, so that it never restarts the stream behind them.
See ``msg_docs/bridges.md``.
"""

from dataclasses import dataclass
import threading
import time
from typing import Callable, Optional, Tuple

from .mavlink_endpoint import MavlinkEndpoint
from .mavlink_messages import AttitudeSetpoint

__all__ = ['ArmOutcome', 'ArmSequence', 'OFFBOARD_MODES', 'RETRY_RESULTS', 'epoch_ms']

#: Modes in which the stream is flown (PX4, ArduPilot).
OFFBOARD_MODES = ('OFFBOARD', 'GUIDED_NOGPS')
#: Mode-change answers that mean "not yet" rather than "no".
RETRY_RESULTS = ('denied', 'temporarily_rejected', 'refused_locally')
_MODE_LABEL = {'px4': 'OFFBOARD', 'ardupilot': 'GUIDED_NOGPS'}
_ABORTED = 'aborted by drone/kill or drone/disarm'


def epoch_ms(ns: int) -> int:
    """Low 32 bits of an epoch time in milliseconds, the time_boot_ms trace.

    Args:
        ns: Epoch time [ns].
    """
    return (int(ns) // 1_000_000) & 0xFFFFFFFF


@dataclass(frozen=True)
class ArmOutcome:
    """Result of :meth:`ArmSequence.arm` (and of disarm/kill).

    Attributes:
        ok: Armed (or disarmed, killed) as asked, now or already before.
        refused: Nothing was tried (link down, another arm in progress).
        message: What happened, without the service name.
        already: The vehicle was in the asked state before the call; nothing changed.
    """

    ok: bool
    refused: bool
    message: str
    already: bool = False


class ArmSequence:
    """Arm/offboard sequencing, abort and the idle hold of one endpoint.

    Thread-safe: :meth:`arm` blocks its caller (a service thread) for up to the warm-up plus
    ``timeout_s``; :meth:`abort` from any other thread ends it within about 50 ms.

    Args:
        endpoint: A started endpoint; its ``config.profile`` picks the sequence.
        idle: Returns (idle thrust [N], held yaw [rad], ENU) when the idle setpoint is set;
            read each time, so that a changed parameter applies.
        stop: Set when the owner shuts down; an arm in progress then fails.
        clock: Monotonic time source [s] for command ages, deadlines and the idle hold.
        wall_ns: Epoch time source [ns] for the idle setpoint's stamp.
    """

    def __init__(self, endpoint: MavlinkEndpoint, idle: Callable[[], Tuple[float, float]],
                 stop: Optional[threading.Event] = None,
                 clock: Callable[[], float] = time.monotonic,
                 wall_ns: Callable[[], int] = time.time_ns):
        self.endpoint = endpoint
        self._idle = idle
        self._stop = stop or threading.Event()
        self._clock = clock
        self._wall_ns = wall_ns
        self._abort = threading.Event()
        self._arm_lock = threading.Lock()
        self._lock = threading.Lock()
        self._last_command = -float('inf')
        self._hold_until = 0.0

    # ---- commands and the idle setpoint ------------------------------------------------

    def note_command(self) -> None:
        """Record that a valid command was given to the endpoint (now)."""
        with self._lock:
            self._last_command = self._clock()

    @property
    def last_command_time(self) -> float:
        """Clock time of the newest valid command, -inf before the first [s]."""
        with self._lock:
            return self._last_command

    @property
    def hold_until(self) -> float:
        """End of the idle hold on the clock; 0 when no arm started one (or it was ended) [s]."""
        with self._lock:
            return self._hold_until

    def command_fresh(self, within_s: float = 0.2) -> bool:
        """A valid command came less than ``within_s`` ago [s]."""
        with self._lock:
            return self._clock() - self._last_command < within_s

    def set_idle(self) -> None:
        """Make the idle setpoint (zero tilt, idle thrust, held yaw) the streamed one."""
        thrust_n, yaw = self._idle()
        now_ns = self._wall_ns()
        sp = AttitudeSetpoint(0.0, 0.0, float(yaw), float(thrust_n), stamp=now_ns * 1e-9)
        self.endpoint.set_setpoint(sp, epoch_ms(now_ns))

    def hold_idle(self) -> bool:
        """The idle hold's tick: while it lasts and no command came for 0.1 s, send idle.

        Called periodically (every 50 ms in the bridge), so that an armed vehicle waiting for
        its controller keeps receiving a fresh idle setpoint.

        Returns:
            True if the idle setpoint was sent.
        """
        if not (self._clock() < self.hold_until and not self.command_fresh(0.1)
                and self.endpoint.vehicle_status().streaming):
            return False
        self.set_idle()
        return self.endpoint.send_setpoint_now()

    def end_hold(self) -> None:
        """End the idle hold (and with it the command-loss watch that follows it)."""
        with self._lock:
            self._hold_until = 0.0

    def stop_stream(self) -> None:
        """Stop the setpoint stream and end the idle hold."""
        self.endpoint.set_streaming(False)
        self.end_hold()

    # ---- arm, disarm, kill ---------------------------------------------------------------

    def abort(self) -> None:
        """Make an arm in progress fail (a disarm, kill or landing takes over)."""
        self._abort.set()

    def arm(self, timeout_s: float, idle_hold_s: float) -> ArmOutcome:
        """Stream, enter the profile's offboard mode and arm; one call at a time.

        Args:
            timeout_s: Give up this long after the PX4 warm-up (after the start otherwise) [s].
            idle_hold_s: After the arm, hold the idle setpoint until the first command, for
                at most this long [s].
        """
        if not self._arm_lock.acquire(blocking=False):
            return ArmOutcome(False, True, 'an arm is in progress')
        try:
            return self._arm(timeout_s, idle_hold_s)
        finally:
            self._arm_lock.release()

    def _arm(self, timeout_s: float, idle_hold_s: float) -> ArmOutcome:
        ep = self.endpoint
        cfg = ep.config
        st = ep.vehicle_status()
        if not st.connected:
            return ArmOutcome(False, True,
                              f'link down (no HEARTBEAT for {st.heartbeat_age_s:.1f} s)')
        in_mode = cfg.profile == 'generic' or st.mode in OFFBOARD_MODES
        if st.armed and in_mode and st.streaming:
            return ArmOutcome(True, False, f'already armed in {st.mode}', already=True)
        self._abort.clear()
        was_streaming = st.streaming
        self._idle_unless_commanded()
        ep.set_streaming(True)
        ep.send_setpoint_now()

        def fail(reason: str) -> ArmOutcome:
            # A stream this call started must not outlive it; one that ran before stays.
            if not was_streaming:
                ep.set_streaming(False)
            return ArmOutcome(False, False, reason)

        need = cfg.offboard_warmup_s + 0.05 if cfg.profile == 'px4' else 0.0
        deadline = self._clock() + need + float(timeout_s)
        if cfg.profile == 'px4':
            while ep.stream_running_s() < need:
                if self._abort.is_set():
                    return fail(_ABORTED)
                if self._clock() > deadline or self._stop.is_set():
                    return fail(f'setpoint stream did not run {need:.2f} s (stream '
                                f'{ep.stream_running_s():.2f} s)')
                self._idle_unless_commanded()
                self._abort.wait(0.05)
        if self._abort.is_set():
            return fail(_ABORTED)
        while not in_mode:
            res = ep.set_mode()
            if res.ok:
                break
            # PX4 times the warm-up on its own clock; a vehicle (or simulator) that runs
            # behind ours denies OFFBOARD a little longer, so keep streaming and ask again.
            retry = res.result in RETRY_RESULTS
            if not retry or self._clock() + 0.2 > deadline or self._abort.is_set():
                return fail(f'mode: {res.result}: {res.detail}')
            self._idle_unless_commanded()
            self._abort.wait(0.2)
        if self._abort.is_set():
            return fail(_ABORTED)
        res = ep.arm()
        if not res.ok:
            return fail(f'arm: {res.result}: {res.detail}')
        with self._lock:
            self._hold_until = self._clock() + float(idle_hold_s)
        mode = _MODE_LABEL.get(cfg.profile, 'generic')
        return ArmOutcome(True, False, f'armed ({cfg.profile}, {mode})')

    def _idle_unless_commanded(self) -> None:
        # A controller that already commands keeps its setpoint; otherwise idle is streamed.
        if not self.command_fresh():
            self.set_idle()

    def disarm(self) -> ArmOutcome:
        """Abort an arm in progress and disarm; the stream stops only if the vehicle agreed."""
        self._abort.set()
        res = self.endpoint.disarm()
        if res.ok:
            self.stop_stream()
            return ArmOutcome(True, False, 'disarmed')
        return ArmOutcome(False, False, f'{res.result}: {res.detail}')

    def kill(self) -> ArmOutcome:
        """Abort an arm in progress, stop the stream and stop the motors."""
        self._abort.set()
        # The stream stops whatever the ACK says: without setpoints the autopilot's own
        # offboard-loss failsafe takes over even if the kill command itself was lost.
        self.stop_stream()
        res = self.endpoint.kill()
        if res.ok:
            return ArmOutcome(True, False, 'motors stopped')
        return ArmOutcome(False, False, f'{res.result}: {res.detail} (setpoint stream stopped)')
