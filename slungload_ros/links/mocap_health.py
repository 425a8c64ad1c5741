"""The mocap bridge's health over one diagnostics window, without ROS.

:class:`MocapHealth` turns two snapshots of the bridge counters (and of the NatNet client's
counters) into a level, a message and the key/values of the bridge's ``/diagnostics``
status: rates against ``rates.mocap_hz``, frame loss, the age of the newest pose, and the
datagrams the client rejected. Those rejections (a foreign host, a wrong port, a frame
number nothing confirmed) are datagrams nobody should have sent us, not frames of the stream
going missing, so they raise a WARN of their own instead of counting as loss.
"""

import math
from typing import Callable, Dict, List, Mapping, NamedTuple, Optional, Tuple

from ..core.errors import ParameterError
from .mocap_tracking import BODIES, BridgeCounters
from .natnet_stats import NatNetStats

__all__ = ['OK', 'WARN', 'ERROR', 'INJECTED', 'NATNET_KEYS', 'HealthReport', 'MocapHealth',
           'check_thresholds']

#: DiagnosticStatus levels as ints (the message wants them as one byte).
OK, WARN, ERROR = 0, 1, 2
#: NatNetStats drops that are rejected datagrams, not frame loss.
INJECTED = ('dropped_foreign', 'dropped_wrong_port', 'dropped_unconfirmed')
#: NatNetStats counters reported as ``natnet_<name>``.
NATNET_KEYS = ('packets', 'dropped_malformed', 'dropped_foreign', 'dropped_wrong_port',
               'dropped_stale', 'dropped_unconfirmed', 'dropped_unknown_message',
               'dropped_not_ready', 'dropped_unsolicited', 'resyncs')


def check_thresholds(p: Mapping) -> None:
    """Check that the ``diagnostics.*`` ratios of the flat parameters are ordered.

    Raises:
        ParameterError: The error rate ratio above the warn one, or the warn drop ratio
            above the error one.
    """
    if p['diagnostics.rate_error_ratio'] > p['diagnostics.rate_warn_ratio']:
        raise ParameterError('diagnostics.rate_error_ratio: must be <= '
                             'diagnostics.rate_warn_ratio')
    if p['diagnostics.drop_warn_ratio'] > p['diagnostics.drop_error_ratio']:
        raise ParameterError('diagnostics.drop_warn_ratio: must be <= '
                             'diagnostics.drop_error_ratio')


class HealthReport(NamedTuple):
    """One window's status.

    Attributes:
        level: :data:`OK`, :data:`WARN` or :data:`ERROR`.
        message: 'ok' or the reasons, '; '-separated.
        values: Status key/values (strings).
        rejected: The rejected datagrams of the window ('3 wrong port, ...'), '' for none.
        window_s: Length of the window [s].
    """

    level: int
    message: str
    values: Dict[str, str]
    rejected: str
    window_s: float


class MocapHealth:
    """Diagnostics windows of the mocap bridge (called from one timer thread).

    Args:
        source: 'natnet' or 'relay'.
        params: Returns the current flat parameters (``rates.mocap_hz``,
            ``diagnostics.*``), read at each report so a ``ros2 param set`` applies.
    """

    def __init__(self, source: str, params: Callable[[], Mapping]):
        self._source = source
        self._params = params
        self._prev: Optional[Tuple[float, BridgeCounters, int, int, Dict[str, int]]] = None

    def report(self, now: float, cur: BridgeCounters, st: Optional[NatNetStats],
               connected: bool, last_error: str = '') -> Optional[HealthReport]:
        """The status of the window that ends now; None for the first call, or after a new
        NatNet connection (its client counts from zero again), which only start a window.

        Args:
            now: Monotonic time [s].
            cur: The bridge's counters now.
            st: The NatNet client's counters (None in relay mode or while not connected).
            connected: Whether the NatNet client is connected (ignored for relay).
            last_error: Why the last connection attempt failed ('' if it did not).
        """
        p = self._params()
        gaps = st.gaps if st is not None else 0
        injected = {k: getattr(st, k) if st is not None else 0 for k in INJECTED}
        dropped = (st.dropped - sum(injected.values()) if st is not None
                   else cur.out_of_order)
        prev = self._prev
        self._prev = (now, cur, gaps, dropped, injected)
        if prev is None or prev[1].connects != cur.connects:
            return None
        dt = max(now - prev[0], 1e-6)
        expected = float(p['rates.mocap_hz'])
        rates = {b: (cur.published[b] - prev[1].published[b]) / dt for b in BODIES}
        d_frames = cur.frames - prev[1].frames
        d_lost = max(gaps - prev[2], 0) + max(dropped - prev[3], 0)
        drop_ratio = d_lost / max(d_frames + d_lost, 1)
        ages = {b: (math.inf if cur.last_pose_time[b] is None else now - cur.last_pose_time[b])
                for b in BODIES}
        levels: List[int] = []
        reasons: List[str] = []

        def raise_to(lvl, why):
            levels.append(lvl)
            reasons.append(why)

        if self._source == 'natnet' and not connected:
            raise_to(ERROR, 'NatNet not connected' + (f': {last_error}' if last_error else ''))
        for b in BODIES:
            if ages[b] > float(p['diagnostics.stale_error_s']):
                raise_to(ERROR, f'{b}: no pose for {ages[b]:.2f} s')
            elif rates[b] < float(p['diagnostics.rate_error_ratio']) * expected:
                raise_to(ERROR, f'{b}: {rates[b]:.1f} Hz')
            elif rates[b] < float(p['diagnostics.rate_warn_ratio']) * expected:
                raise_to(WARN, f'{b}: {rates[b]:.1f} Hz')
        if drop_ratio > float(p['diagnostics.drop_error_ratio']):
            raise_to(ERROR, f'drops {drop_ratio * 100:.1f} %')
        elif drop_ratio > float(p['diagnostics.drop_warn_ratio']):
            raise_to(WARN, f'drops {drop_ratio * 100:.1f} %')
        d_injected = {k: max(injected[k] - prev[4][k], 0) for k in INJECTED}
        rejected = ', '.join(f'{n} {k[len("dropped_"):].replace("_", " ")}'
                             for k, n in d_injected.items() if n)
        if rejected:
            raise_to(WARN, f'rejected datagrams: {rejected}')
        lat = cur.latency_sum_s - prev[1].latency_sum_s
        n_lat = cur.latency_count - prev[1].latency_count
        values = {
            'source': self._source,
            'connected': str(connected if self._source == 'natnet' else True).lower(),
            'quad_rate_hz': f"{rates['quad']:.2f}",
            'load_rate_hz': f"{rates['load']:.2f}",
            'expected_rate_hz': f'{expected:.2f}',
            'quad_age_s': f"{ages['quad']:.3f}",
            'load_age_s': f"{ages['load']:.3f}",
            'frames_total': str(cur.frames),
            'frames_lost_window': str(d_lost),
            'rejected_window': str(sum(d_injected.values())),
            'drop_ratio_window': f'{drop_ratio:.4f}',
            'gaps_total': str(gaps),
            'dropped_total': str(dropped),
            'rejected_total': str(sum(injected.values())),
            'quad_invalid_total': str(cur.invalid['quad']),
            'load_invalid_total': str(cur.invalid['load']),
            'quad_missing_total': str(cur.missing['quad']),
            'load_missing_total': str(cur.missing['load']),
            'latency_ms_mean': f'{lat / n_lat * 1e3:.3f}' if n_lat else 'unknown',
            'latency_unknown_total': str(cur.latency_unknown),
            'connects': str(cur.connects),
            'connect_failures': str(cur.connect_failures),
            'reconnects': str(cur.reconnects),
            'out_of_order_total': str(cur.out_of_order),
        }
        if st is not None:
            values.update({'natnet_' + k: str(getattr(st, k)) for k in NATNET_KEYS})
            values['natnet_data_source_port'] = (str(st.data_source_port)
                                                 if st.data_source_port is not None
                                                 else 'unknown')
        return HealthReport(max(levels, default=OK), '; '.join(reasons) or 'ok', values,
                            rejected, dt)
