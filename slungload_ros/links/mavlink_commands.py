"""MAVLink commands with COMMAND_ACK: arm, disarm, kill, mode, land, message intervals.

The command half of :class:`~slungload_ros.links.mavlink_endpoint.MavlinkEndpoint`, which
inherits it: a command blocks its caller until the vehicle's COMMAND_ACK (retried on
timeout), and an acknowledged change of the armed flag or the mode is expected, so the
endpoint adopts it from the next HEARTBEAT without waiting for confirmations. ROS-free.
"""

import logging
import math
import time
from typing import Any, Optional, Sequence

from pymavlink.dialects.v20 import common as mavlink2
from .mavlink_messages import CommandResult
from .mavlink_profiles import (COPTER_MODE_GUIDED_NOGPS, COPTER_MODE_LAND, FORCE_DISARM_MAGIC,
                               PX4_AUTO_SUB_MODE_LAND, PX4_MAIN_MODE_AUTO, PX4_MAIN_MODE_OFFBOARD,
                               mode_key)

__all__ = ['MavlinkCommands', 'PendingCommand']

# Logged as the endpoint's records, which they are (users filter by that logger name).
_log = logging.getLogger('slungload_ros.links.mavlink_endpoint')

_ACK_NAMES = {
    mavlink2.MAV_RESULT_ACCEPTED: 'accepted',
    mavlink2.MAV_RESULT_TEMPORARILY_REJECTED: 'temporarily_rejected',
    mavlink2.MAV_RESULT_DENIED: 'denied',
    mavlink2.MAV_RESULT_UNSUPPORTED: 'unsupported',
    mavlink2.MAV_RESULT_FAILED: 'failed',
    6: 'cancelled',  # MAV_RESULT_CANCELLED, not in every generated dialect
    mavlink2.MAV_RESULT_COMMAND_LONG_ONLY: 'command_long_only',
    mavlink2.MAV_RESULT_COMMAND_INT_ONLY: 'command_int_only',
}


def _command_name(command: int) -> str:
    entry = mavlink2.enums['MAV_CMD'].get(command)
    return entry.name if entry is not None else f'MAV_CMD_{command}'


class PendingCommand:
    """A command waiting for its COMMAND_ACK."""

    def __init__(self, command: int, sent_at: float, params: Sequence[float] = ()):
        self.command = command
        self.sent_at = sent_at
        self.params = tuple(params)
        self.final: Optional[CommandResult] = None
        self.progress_events = 0


class MavlinkCommands:
    """Commands of the endpoint; needs its ``config``, ``_codec``, ``_clock``, ``_send``,
    ``_cmd_cond``, ``_pending``, ``_expect_lock`` and ``_stats``."""

    def send_command(self, command: int, params: Sequence[float] = (),
                     timeout_s: Optional[float] = None,
                     retries: Optional[int] = None) -> CommandResult:
        """Send COMMAND_LONG and wait for its COMMAND_ACK.

        Re-sends (confirmation + 1) after each ``timeout_s`` without an answer, up to
        ``retries`` times. MAV_RESULT_IN_PROGRESS extends the wait without re-sending. A newer
        call with the same command id supersedes a pending one, so a kill never waits behind
        an arm.

        Args:
            command: MAV_CMD id.
            params: Up to 7 parameters (missing ones are 0).
            timeout_s: Per-attempt wait [s]; default ``command_timeout_s``.
            retries: Re-sends; default ``command_retries``.
        """
        cfg = self.config
        timeout_s = cfg.command_timeout_s if timeout_s is None else float(timeout_s)
        retries = cfg.command_retries if retries is None else int(retries)
        name = _command_name(command)
        if len(params) > 7:
            return CommandResult(False, 'refused_locally', f'{name}: more than 7 parameters')
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        if self._closed or not self._started:
            return CommandResult(False, 'refused_locally', f'{name}: endpoint not running')
        if self._peer is None:
            return CommandResult(False, 'refused_locally',
                                 f'{name}: no vehicle address yet (nothing accepted from '
                                 f'system {cfg.target_system})')
        slot = PendingCommand(command, self._clock(), p)
        with self._cmd_cond:
            old = self._pending.get(command)
            if old is not None and old.final is None:
                old.final = CommandResult(False, 'superseded',
                                          f'{name}: superseded by a newer {name}')
            self._pending[command] = slot
            self._cmd_cond.notify_all()
        try:
            for attempt in range(retries + 1):
                msg = self._mav.command_long_encode(cfg.target_system, cfg.target_component,
                                                    command, min(attempt, 255), *p)
                if not self._send(msg):
                    return CommandResult(False, 'refused_locally',
                                         f'{name}: could not send (see tx_errors)')
                with self._stats_lock:
                    self._stats.tx_commands += 1
                result = self._wait_ack(slot, timeout_s)
                if result is not None:
                    return result
            return CommandResult(False, 'timeout',
                                 f'{name}: no COMMAND_ACK after {retries + 1} attempt(s) of '
                                 f'{timeout_s:g} s')
        finally:
            with self._cmd_cond:
                if self._pending.get(command) is slot:
                    del self._pending[command]

    def _wait_ack(self, slot: PendingCommand, timeout_s: float) -> Optional[CommandResult]:
        deadline = time.monotonic() + timeout_s
        with self._cmd_cond:
            seen = slot.progress_events
            while slot.final is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    return None
                self._cmd_cond.wait(remaining)
                if slot.progress_events != seen:
                    seen = slot.progress_events
                    deadline = time.monotonic() + timeout_s
            return slot.final

    def request_message_interval(self, message: Any, rate_hz: float) -> CommandResult:
        """Ask the vehicle to stream a message at ``rate_hz`` (MAV_CMD_SET_MESSAGE_INTERVAL).

        Args:
            message: Message id (int) or name ('ATTITUDE').
            rate_hz: Rate [Hz]; <= 0 stops the stream (interval -1).
        """
        if isinstance(message, str):
            msg_id = getattr(mavlink2, 'MAVLINK_MSG_ID_' + message.upper(), None)
            if msg_id is None:
                return CommandResult(False, 'refused_locally', f'unknown message {message!r}')
        else:
            msg_id = int(message)
        interval_us = -1.0 if rate_hz <= 0.0 else 1e6 / float(rate_hz)
        return self.send_command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_us))

    def request_attitude_stream(self) -> CommandResult:
        """Ask for ATTITUDE at ``attitude_rate_hz`` (500 Hz by default)."""
        return self.request_message_interval(mavlink2.MAVLINK_MSG_ID_ATTITUDE,
                                             self.config.attitude_rate_hz)

    def arm(self) -> CommandResult:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 1."""
        return self.send_command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0))

    def disarm(self) -> CommandResult:
        """MAV_CMD_COMPONENT_ARM_DISARM param1 = 0 (the autopilot may refuse in flight)."""
        return self.send_command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 0.0))

    def kill(self) -> CommandResult:
        """Force disarm now, in flight too: param1 = 0, param2 = 21196."""
        return self.send_command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
                                 (0.0, float(FORCE_DISARM_MAGIC)))

    def set_mode(self) -> CommandResult:
        """Enter the profile's external-attitude mode.

        * px4: OFFBOARD (MAV_CMD_DO_SET_MODE, custom main mode 6), only once the setpoint
          stream has run ``offboard_warmup_s``; before that it is refused locally, because
          PX4 rejects OFFBOARD without a prior stream.
        * ardupilot: GUIDED_NOGPS (copter mode 20).
        * generic: no mode exists; nothing is sent and the result is 'not_required'.
        """
        cfg = self.config
        flag = float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if cfg.profile == 'px4':
            with self._sp_lock:
                streaming, have_sp = self._streaming, self._sp_fields is not None
            running = self.stream_running_s()
            if not streaming or not have_sp:
                return CommandResult(False, 'refused_locally',
                                     'OFFBOARD: setpoint streaming is off or no setpoint set')
            if running < cfg.offboard_warmup_s:
                return CommandResult(False, 'refused_locally',
                                     f'OFFBOARD: setpoints streamed for {running:.2f} s, PX4 '
                                     f'needs {cfg.offboard_warmup_s:g} s first')
            return self.send_command(mavlink2.MAV_CMD_DO_SET_MODE,
                                     (flag, float(PX4_MAIN_MODE_OFFBOARD), 0.0))
        if cfg.profile == 'ardupilot':
            return self.send_command(mavlink2.MAV_CMD_DO_SET_MODE,
                                     (flag, float(COPTER_MODE_GUIDED_NOGPS)))
        return CommandResult(True, 'not_required',
                             'generic profile: the autopilot takes SET_ATTITUDE_TARGET as is')

    def land(self) -> CommandResult:
        """Ask the autopilot to land on its own (its land mode; no setpoints needed).

        * px4: MAV_CMD_DO_SET_MODE(custom, main mode 4 AUTO, sub mode 6 LAND).
        * ardupilot: MAV_CMD_DO_SET_MODE(custom, copter mode 9 LAND).
        * Either: when the mode command is not accepted (rejected or no ACK), MAV_CMD_NAV_LAND
          at the current position.
        * generic: no land mode is known; nothing is sent, result 'unsupported'.

        The caller should stop the setpoint stream first, so that the autopilot cannot fall
        back into stale setpoints (and PX4's own offboard-loss failsafe lands if the command
        is lost).
        """
        cfg = self.config
        if cfg.profile == 'generic':
            return CommandResult(False, 'unsupported',
                                 'land: the generic profile knows no land mode; the '
                                 "autopilot's own setpoint timeout decides")
        flag = float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if cfg.profile == 'px4':
            name = 'AUTO.LAND'
            res = self.send_command(mavlink2.MAV_CMD_DO_SET_MODE,
                                    (flag, float(PX4_MAIN_MODE_AUTO),
                                     float(PX4_AUTO_SUB_MODE_LAND)))
        else:
            name = 'LAND'
            res = self.send_command(mavlink2.MAV_CMD_DO_SET_MODE,
                                    (flag, float(COPTER_MODE_LAND)))
        if res.ok:
            return CommandResult(True, res.result, f'{name} (MAV_CMD_DO_SET_MODE): accepted')
        if res.result in ('refused_locally', 'closed'):
            return res
        # Yaw, latitude, longitude, altitude NaN: land here, keep the heading.
        nan = math.nan
        res2 = self.send_command(mavlink2.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, nan, nan, nan, nan))
        detail = (f'{name} (MAV_CMD_DO_SET_MODE): {res.result} ({res.detail}); '
                  f'MAV_CMD_NAV_LAND: {res2.result}')
        if not res2.ok and res2.detail:
            detail += f' ({res2.detail})'
        return CommandResult(res2.ok, res2.result, detail)

    def _expect_from_ack(self, slot: PendingCommand, now: float) -> None:
        """Record the state an accepted command leads to (reader thread, under _cmd_cond)."""
        cmd, p = slot.command, slot.params
        profile = self.config.profile
        until = now + self.config.heartbeat_timeout_s
        with self._expect_lock:
            if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM and p:
                self._expect_armed = (p[0] == 1.0, until)
            elif cmd == mavlink2.MAV_CMD_DO_SET_MODE and len(p) >= 3 and profile != 'generic':
                if not all(math.isfinite(v) for v in p[:3]):
                    return
                if profile == 'px4':
                    custom = (int(p[1]) & 0xFF) << 16 | (int(p[2]) & 0xFF) << 24
                else:
                    custom = int(p[1])
                self._expect_mode = (mode_key(profile, custom), until)
            elif cmd == mavlink2.MAV_CMD_NAV_LAND and profile != 'generic':
                custom = ((PX4_MAIN_MODE_AUTO << 16 | PX4_AUTO_SUB_MODE_LAND << 24)
                          if profile == 'px4' else COPTER_MODE_LAND)
                self._expect_mode = (mode_key(profile, custom), until)

    def _on_ack(self, msg: Any, now: float) -> None:
        cfg = self.config
        with self._stats_lock:
            self._stats.acks_received += 1
        tsys = getattr(msg, 'target_system', 0)
        tcomp = getattr(msg, 'target_component', 0)
        if (tsys and tsys != cfg.source_system) or (tcomp and tcomp != cfg.source_component):
            with self._stats_lock:
                self._stats.rx_not_for_us += 1
            return
        with self._cmd_cond:
            slot = self._pending.get(int(msg.command))
            if slot is None or slot.final is not None:
                with self._stats_lock:
                    self._stats.acks_unmatched += 1
                return
            if msg.result == mavlink2.MAV_RESULT_IN_PROGRESS:
                slot.progress_events += 1
            else:
                result = _ACK_NAMES.get(int(msg.result), f'result_{int(msg.result)}')
                name = _command_name(slot.command)
                detail = f'{name}: {result}'
                if msg.result != mavlink2.MAV_RESULT_ACCEPTED:
                    texts = [t for ts, t in self._statustexts if ts >= slot.sent_at]
                    if msg.result_param2:
                        detail += f' (result_param2={msg.result_param2})'
                    if texts:
                        detail += ': ' + '; '.join(texts)
                slot.final = CommandResult(msg.result == mavlink2.MAV_RESULT_ACCEPTED,
                                           result, detail)
                if msg.result == mavlink2.MAV_RESULT_ACCEPTED:
                    self._expect_from_ack(slot, now)
            self._cmd_cond.notify_all()
