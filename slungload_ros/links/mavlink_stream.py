"""The endpoint's outgoing stream: SET_ATTITUDE_TARGET at the setpoint rate, and HEARTBEAT.

Part of :class:`~slungload_ros.links.mavlink_endpoint.MavlinkEndpoint`, which inherits it. A
new command can go out at once (:meth:`SetpointStream.send_setpoint_now`); the streamer
repeats the newest setpoint as a keep-alive when none came for a period, and stops sending
one older than ``setpoint_timeout_s``, so a stopped controller is noticed by the autopilot's
own offboard-loss failsafe. ROS-free; the loop runs in the endpoint's streamer thread.
"""

import logging
import math
import time
from typing import Optional

from pymavlink.dialects.v20 import common as mavlink2

from .attitude_frames import enu_rpy_to_ned_quaternion
from .deadlines import next_deadline
from .mavlink_messages import AttitudeSetpoint, SetpointError
from .mavlink_profiles import SETPOINT_TYPE_MASK, thrust_to_command

__all__ = ['SetpointStream']

# Logged as the endpoint's records, which they are (users filter by that logger name).
_log = logging.getLogger('slungload_ros.links.mavlink_endpoint')


class SetpointStream:
    """Setpoint and heartbeat stream of the endpoint; needs its ``config``,
    ``thrust_map``, ``_mav``, ``_clock``, ``_send``, ``_sp_*`` state, ``_tx_lock``, ``_stop``
    and ``_stats``."""

    def set_setpoint(self, sp: AttitudeSetpoint, time_boot_ms: Optional[int] = None) -> None:
        """Replace the setpoint that is streamed (takes effect at the next stream tick).

        Args:
            sp: The setpoint.
            time_boot_ms: Sent as SET_ATTITUDE_TARGET.time_boot_ms with this setpoint (low 32
                bits kept) [ms], e.g. the command's stamp in epoch ms so that the vehicle side
                can trace latency back to its source; None sends the time since the
                endpoint was created.

        Raises:
            SetpointError: If a field is not finite.
        """
        values = (sp.roll, sp.pitch, sp.yaw, sp.thrust_n)
        if not all(math.isfinite(float(v)) for v in values):
            raise SetpointError(f'setpoint has a non-finite field: {values}')
        q = enu_rpy_to_ned_quaternion(sp.roll, sp.pitch, sp.yaw)
        thrust = self.thrust_command(sp.thrust_n)
        with self._sp_lock:
            self._sp_fields = (q, thrust)
            self._sp_obj = sp
            self._sp_set_at = self._clock()
            self._sp_boot_ms = None if time_boot_ms is None else int(time_boot_ms) & 0xFFFFFFFF

    def send_setpoint_now(self) -> bool:
        """Send the newest setpoint now, from the caller's thread, if streaming is on.

        The streamer then skips its keep-alive until one stream period after this send, so a
        steady command flow is not doubled on the wire.

        Returns:
            True if a SET_ATTITUDE_TARGET went out.
        """
        with self._tx_lock:
            now = time.monotonic()
            sent = self._send_setpoint(now)
            if sent:
                self._last_immediate = now
                self._immediate_sends += 1
            return sent

    @property
    def immediate_sends(self) -> int:
        """SET_ATTITUDE_TARGETs sent by :meth:`send_setpoint_now`."""
        return self._immediate_sends

    @property
    def keepalive_sends(self) -> int:
        """SET_ATTITUDE_TARGETs sent by the streamer (no new setpoint for a period)."""
        return self._keepalive_sends

    def latest_setpoint(self) -> Optional[AttitudeSetpoint]:
        """The setpoint being streamed (with the caller's stamp, for latency tracing), or None."""
        with self._sp_lock:
            return self._sp_obj

    def thrust_command(self, thrust_n: float) -> float:
        """Normalised SET_ATTITUDE_TARGET.thrust for a thrust [N] under this profile."""
        cfg = self.config
        return thrust_to_command(thrust_n, self.thrust_map, cfg.uses_climb_rate,
                                 cfg.climb_rate_hover_thrust_n, cfg.climb_rate_span_n)

    def set_streaming(self, enabled: bool) -> None:
        """Enable or disable the SET_ATTITUDE_TARGET stream (HEARTBEAT always runs)."""
        with self._sp_lock:
            self._streaming = bool(enabled)
            if not enabled:
                self._stream_start = None

    def stream_running_s(self) -> float:
        """How long setpoints have been streamed without a skipped tick [s]."""
        with self._sp_lock:
            start = self._stream_start
        return 0.0 if start is None else max(time.monotonic() - start, 0.0)

    def _time_boot_ms(self) -> int:
        return int((time.monotonic() - self._boot) * 1000.0) & 0xFFFFFFFF

    def _send_heartbeat(self) -> None:
        msg = self._mav.heartbeat_encode(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                                         mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                         mavlink2.MAV_STATE_ACTIVE)
        if self._send(msg):
            with self._stats_lock:
                self._stats.tx_heartbeats += 1

    def _stream_tick(self, now: float) -> None:
        period = 1.0 / self.config.setpoint_rate_hz
        with self._tx_lock:
            # Only a setpoint sent at once makes the keep-alive redundant; the streamer's own
            # sends must not, or its wake-up jitter would skip every other tick.
            last = self._last_immediate
            if last is not None and now - last < period:
                return
            if self._send_setpoint(now):
                self._keepalive_sends += 1

    def _send_setpoint(self, now: float) -> bool:
        """One SET_ATTITUDE_TARGET of the newest setpoint if streaming; True if sent."""
        with self._sp_lock:
            fields_ = self._sp_fields
            boot_ms = self._sp_boot_ms
            streaming = self._streaming
            age = self._clock() - self._sp_set_at
        if not streaming:
            return False
        timeout = self.config.setpoint_timeout_s
        stale = fields_ is None or (timeout > 0.0 and age > timeout)
        if stale:
            if fields_ is not None:
                with self._stats_lock:
                    self._stats.tx_setpoints_stale += 1
            with self._sp_lock:
                self._stream_start = None
            return False
        q, thrust = fields_
        stamp_ms = self._time_boot_ms() if boot_ms is None else boot_ms
        msg = self._mav.set_attitude_target_encode(
            stamp_ms, self.config.target_system, self.config.target_component,
            SETPOINT_TYPE_MASK, list(q), 0.0, 0.0, 0.0, thrust)
        if self._send(msg):
            with self._stats_lock:
                self._stats.tx_setpoints += 1
            with self._sp_lock:
                if self._stream_start is None and self._streaming:
                    self._stream_start = now
            return True
        with self._sp_lock:
            self._stream_start = None
        return False

    def _stream_loop(self) -> None:
        hb_period = 1.0 / self.config.heartbeat_rate_hz
        sp_period = 1.0 / self.config.setpoint_rate_hz
        now = time.monotonic()
        next_hb = now
        next_sp = now
        while not self._stop.is_set():
            now = time.monotonic()
            try:
                if now >= next_hb:
                    self._send_heartbeat()
                    next_hb = next_deadline(next_hb, hb_period, now)
                if now >= next_sp:
                    self._stream_tick(now)
                    next_sp = next_deadline(next_sp, sp_period, now)
            except Exception:  # noqa: BLE001 - the stream must survive a bad send
                _log.exception('mavlink streamer tick failed')
            self._stop.wait(max(min(next_hb, next_sp) - time.monotonic(), 0.0))
