"""Which HEARTBEAT state the ground station believes: confirmed changes only.

Part of :class:`~slungload_ros.links.mavlink_endpoint.MavlinkEndpoint`, which inherits it. A
change of the armed flag or the flight mode is adopted once ``heartbeat_confirm`` consecutive
HEARTBEATs agree (one with signing on), or at once when an acknowledged command of ours
announced it: a single spoofed or corrupted HEARTBEAT cannot flip the vehicle's state as the
rest of the graph sees it. ROS-free; runs in the endpoint's reader thread.
"""

import logging
from typing import Any, Tuple

from pymavlink.dialects.v20 import common as mavlink2
from .mavlink_profiles import mode_key, mode_name

__all__ = ['HeartbeatTracking']

# Logged as the endpoint's records, which they are (users filter by that logger name).
_log = logging.getLogger('slungload_ros.links.mavlink_endpoint')


class HeartbeatTracking:
    """HEARTBEAT adoption of the endpoint; needs its ``config``, ``_hb*`` state,
    ``_confirm_n``, ``_expect_*`` and ``_stats``."""

    def _hb_state(self, hb: Tuple[int, int, int, int]) -> Tuple[bool, int]:
        return (bool(hb[0] & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
                mode_key(self.config.profile, hb[1]))

    def _on_heartbeat(self, msg: Any, now: float) -> None:
        hb = (int(msg.base_mode), int(msg.custom_mode), int(msg.system_status),
              int(msg.autopilot))
        # Freshness follows every accepted HEARTBEAT; the state it reports may not (yet).
        self._hb_time = now
        with self._stats_lock:
            self._stats.heartbeats_received += 1
        if not self._hb_adopted:
            self._hb = hb
            self._hb_adopted = True
            return
        new = self._hb_state(hb)
        cur = self._hb_state(self._hb)
        if new == cur:
            self._drop_candidate()
            self._hb = hb
            return
        if self._is_expected(new, cur, now):
            self._drop_candidate(count=False)
            self._adopt(hb, 'as commanded')
            return
        cand = self._hb_candidate
        if cand is not None and self._hb_state(cand) == new:
            self._hb_candidate_n += 1
        else:
            self._drop_candidate()
            self._hb_candidate = hb
            self._hb_candidate_n = 1
        if self._hb_candidate_n >= self._confirm_n:
            n = self._hb_candidate_n
            self._drop_candidate(count=False)
            self._adopt(hb, f'confirmed by {n} HEARTBEAT(s)')

    def _drop_candidate(self, count: bool = True) -> None:
        if self._hb_candidate is not None and count:
            with self._stats_lock:
                self._stats.heartbeat_unconfirmed += 1
            _log.warning('mavlink: HEARTBEAT state change (armed/mode) contradicted after %d '
                         'of %d HEARTBEAT(s); ignored', self._hb_candidate_n, self._confirm_n)
        self._hb_candidate = None
        self._hb_candidate_n = 0

    def _adopt(self, hb: Tuple[int, int, int, int], why: str) -> None:
        old = self._hb
        self._hb = hb
        profile = self.config.profile
        armed = bool(hb[0] & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        was = bool(old[0] & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        _log.info('vehicle: %s %s -> %s %s (%s)', 'armed' if was else 'disarmed',
                  mode_name(profile, old[1]), 'armed' if armed else 'disarmed',
                  mode_name(profile, hb[1]), why)

    def _is_expected(self, new: Tuple[bool, int], cur: Tuple[bool, int], now: float) -> bool:
        """Every changed part of ``new`` is what an acknowledged command of ours asked for."""
        with self._expect_lock:
            ea, em = self._expect_armed, self._expect_mode
            if new[0] != cur[0] and not (ea is not None and now <= ea[1] and ea[0] == new[0]):
                return False
            if new[1] != cur[1] and not (em is not None and now <= em[1] and em[0] == new[1]):
                return False
            if new[0] != cur[0]:
                self._expect_armed = None
            if new[1] != cur[1]:
                self._expect_mode = None
            return True
