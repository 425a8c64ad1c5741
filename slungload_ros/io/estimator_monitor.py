"""What the estimator node counts and reports about its inputs and its filter; no rclpy.

* :class:`InputLedger`: received and rejected samples per input (by reason), and the newest
  accepted stamp of each (an input's stamps must increase).
* :class:`HealthLog`: the estimate's health transitions worth a log line (only the loss and
  the return from it; short gaps are counted as predicting episodes).
* :class:`EstimatorMonitor`: both, the rate meters, and the 1 Hz diagnostics window:
  rates, rejections and the windowed normalised innovation squared (NIS) per measured value
  (chi-square mean 1 for a consistent filter), with the key/value content of the node's
  ``inputs`` and ``filter`` statuses. The node picks the levels and messages from it.
"""

from dataclasses import dataclass, replace
import math
import threading
from typing import Dict, Optional, Sequence, Tuple

from ..core.estimator import ATTITUDE, LOST, MOCAP, PREDICTING, EstimatorStats
from .rate import RateMeter

__all__ = ['INPUTS', 'InputLedger', 'HealthLog', 'FilterCounts', 'EstimatorWindow',
           'EstimatorMonitor']

#: The estimator's inputs, as counted and reported.
INPUTS = ('quad_pose', 'load_pose', 'attitude', 'command')
#: Its rate meters: mocap pairs added, attitude samples added, commands taken, filter steps.
METERS = ('pairs', 'attitude', 'command', 'steps')
#: Measured values per group: mocap (x, y, z, theta_l, phi_l) and attitude (phi, theta).
_MOCAP_VALUES = ('x', 'y', 'z', 'theta_l', 'phi_l')
_ATTITUDE_VALUES = ('phi', 'theta')


class InputLedger:
    """Received and rejected counts of a node's inputs, and each input's newest stamp.

    Args:
        inputs: The input names.
    """

    def __init__(self, inputs: Sequence[str]):
        self._lock = threading.Lock()
        self.received: Dict[str, int] = {k: 0 for k in inputs}
        self.rejected: Dict[str, Dict[str, int]] = {k: {} for k in inputs}
        self._last_ns: Dict[str, int] = {k: -1 for k in inputs}

    def receive(self, what: str) -> None:
        """Count a sample of ``what``, accepted or not."""
        self.received[what] += 1

    def reject(self, what: str, reason: str) -> None:
        """Count a rejected sample of ``what`` under ``reason``."""
        with self._lock:
            self.rejected[what][reason] = self.rejected[what].get(reason, 0) + 1

    def out_of_order(self, what: str, ns: int) -> Optional[str]:
        """Check that stamp ``ns`` [ns] of ``what`` is after the last one accepted.

        Returns:
            None, and ``ns`` becomes the newest stamp; or why not (the sample is not
            counted here: the caller rejects it with reason 'out_of_order').
        """
        last = self._last_ns[what]
        if ns <= last:
            return f'stamp {ns * 1e-9:.6f} s is not after {last * 1e-9:.6f} s'
        self._last_ns[what] = ns
        return None

    def counts(self) -> Tuple[Dict[str, int], Dict[str, Dict[str, int]]]:
        """Copies of (received, rejected by reason)."""
        with self._lock:
            return dict(self.received), {k: dict(v) for k, v in self.rejected.items()}


class HealthLog:
    """The health of the published estimate (core/estimator.py) and its transitions."""

    def __init__(self):
        self.health = 'none'
        self.predicting_episodes = 0

    def update(self, health: str, mocap_age_s: float) -> Optional[Tuple[str, str]]:
        """Take the health of a new estimate.

        Args:
            health: Its health (measured, predicting, lost).
            mocap_age_s: Age of its newest motion-capture correction [s].

        Returns:
            ``(severity, text)`` to log ('error' for a loss, 'warning' for the return from
            one), or None: short gaps (predicting) are counted, not logged.
        """
        if health == self.health:
            return None
        note = None
        if LOST in (health, self.health):
            text = (f'estimate {self.health} -> {health} (newest motion-capture correction '
                    f'{mocap_age_s:.2f} s old)')
            note = ('error' if health == LOST else 'warning', text)
        if health == PREDICTING:
            self.predicting_episodes += 1
        self.health = health
        return note


@dataclass(frozen=True)
class FilterCounts:
    """The filter's counters at one moment (read under the lock that guards the filter)."""

    initialised: bool
    with_disturbance: bool
    stats: EstimatorStats
    #: RMS innovation per group since the start [m, rad] (DualRateKalman.innovation_rms).
    innovation_rms: dict
    #: Bias taken off the measured [theta_L, phi_L] [rad] and the frames that taught it.
    swing_bias: tuple = (0.0, 0.0)
    swing_bias_frames: int = 0

    @classmethod
    def of(cls, kf) -> 'FilterCounts':
        """Copy the counters of a :class:`~slungload_ros.core.estimator.DualRateKalman`."""
        return cls(bool(kf.initialised), bool(kf.with_disturbance), replace(kf.stats),
                   kf.innovation_rms(), tuple(float(b) for b in kf.swing_bias.bias),
                   int(kf.swing_bias.frames))


@dataclass(frozen=True)
class EstimatorWindow:
    """One diagnostics window of the estimator."""

    #: Rates of the meters over the window [Hz] (keys of METERS).
    rates: Dict[str, float]
    #: Expected rates [Hz]: 'pairs' (mocap), 'attitude', 'steps' (control).
    expected: Dict[str, float]
    #: Samples received and rejected in the window.
    received: int
    rejected: int
    #: Windowed NIS per measured value of the mocap and attitude updates (0 without any).
    nis_mocap: float
    nis_attitude: float
    #: Mocap poses the innovation gate rejected in the window.
    gated: int
    initialised: bool
    health: str
    #: Key/values of the inputs and filter statuses.
    input_values: Dict[str, object]
    filter_values: Dict[str, object]


class EstimatorMonitor:
    """Counters, rate meters and diagnostics windows of the estimator node.

    Args:
        t0: Start time of the rate meters [s].
        mocap_hz: Expected mocap frame rate [Hz].
        attitude_hz: Expected attitude rate [Hz].
        control_hz: Filter step rate 1/Ts [Hz].
    """

    def __init__(self, t0: float, mocap_hz: float, attitude_hz: float, control_hz: float):
        self.ledger = InputLedger(INPUTS)
        self.health = HealthLog()
        self.meters = {k: RateMeter(t0) for k in METERS}
        self.expected = {'pairs': mocap_hz, 'attitude': attitude_hz, 'steps': control_hz}
        self._win = {'rx': 0, 'rej': 0, 'nis': (0, 0.0, 0, 0.0), 'gate': 0}

    def tick(self, meter: str) -> None:
        """Count one event of a rate meter (one of METERS)."""
        self.meters[meter].tick()

    def window(self, t: float, counts: FilterCounts, unpaired: int) -> EstimatorWindow:
        """Close the diagnostics window at ``t`` [s] and start the next.

        Args:
            t: Now [s].
            counts: The filter's counters now.
            unpaired: Poses waiting for their partner body (core/pose_pairing.py).
        """
        rates = {k: m.sample(t)[0] for k, m in self.meters.items()}
        received, rejected = self.ledger.counts()
        st = counts.stats
        rej_total = sum(sum(v.values()) for v in rejected.values())
        rx_total = sum(received.values())
        w = self._win
        pn_m, pm_m, pn_a, pm_a = w['nis']
        n_m, m_m = st.mocap_updates, st.nis_mocap_mean
        n_a, m_a = st.attitude_updates, st.nis_attitude_mean
        # Windowed NIS from the running means, (n2 m2 - n1 m1) / (n2 - n1), per value.
        nis_m = ((n_m * m_m - pn_m * pm_m) / (n_m - pn_m) / len(_MOCAP_VALUES)
                 if n_m > pn_m else 0.0)
        nis_a = ((n_a * m_a - pn_a * pm_a) / (n_a - pn_a) / len(_ATTITUDE_VALUES)
                 if n_a > pn_a else 0.0)
        d_gate = st.rejected_gate - w['gate']
        self._win = {'rx': rx_total, 'rej': rej_total, 'nis': (n_m, m_m, n_a, m_a),
                     'gate': st.rejected_gate}
        ex = self.expected
        vals = {'mocap_frames_hz': rates['pairs'], 'mocap_expected_hz': ex['pairs'],
                'attitude_hz': rates['attitude'], 'attitude_expected_hz': ex['attitude'],
                'command_hz': rates['command'], 'unpaired_poses': unpaired,
                'rejected_total': rej_total}
        for k in INPUTS:
            vals[f'{k}_received'] = received[k]
            for reason, n in sorted(rejected[k].items()):
                vals[f'{k}_rejected_{reason}'] = n
        health = self.health.health
        fvals = {'steps_hz': rates['steps'], 'expected_hz': ex['steps'],
                 'disturbance_states': counts.with_disturbance,
                 'nis_per_value_mocap': nis_m, 'nis_per_value_attitude': nis_a,
                 'mocap_updates': n_m, 'attitude_updates': n_a,
                 'rejected_stale': st.rejected_stale,
                 'rejected_out_of_order': st.rejected_out_of_order,
                 'rejected_invalid': st.rejected_invalid, 'health': health,
                 'rejected_gate': st.rejected_gate, 'rejected_gate_window': d_gate,
                 'reacquisitions': st.reacquisitions,
                 'predicting_episodes': self.health.predicting_episodes,
                 'swing_bias_theta_deg': math.degrees(counts.swing_bias[0]),
                 'swing_bias_phi_deg': math.degrees(counts.swing_bias[1]),
                 'swing_bias_frames': counts.swing_bias_frames}
        rms = counts.innovation_rms
        for group, names in ((MOCAP, _MOCAP_VALUES), (ATTITUDE, _ATTITUDE_VALUES)):
            for i, name in enumerate(names):
                fvals[f'innovation_rms_{name}'] = float(rms[group][i])
        return EstimatorWindow(rates, dict(ex), rx_total - w['rx'], rej_total - w['rej'],
                               nis_m, nis_a, d_gate, counts.initialised, health, vals, fvals)
