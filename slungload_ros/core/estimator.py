"""Dual-rate Kalman filter (thesis Sec. 3-2, Eq. 3-3 to 3-5).

The filter predicts every control step and corrects only with the measurement groups that are
new in that step: motion capture (x_Q, y_Q, z_Q, theta_L, phi_L) at its own rate and attitude
telemetry (phi, theta) at its own. Selecting the rows of C and R of the groups that arrived is
Eq. 3-5 with one ``a`` per group, and it keeps P consistent (the thesis's single ``a`` would
still shrink P with no measurement).

With ``disturbance_states=True`` the state is augmented with a constant input disturbance d
(``xi+ = A xi + B (u + d)``, ``d+ = d``), so ``u_hat = u_applied + d_hat`` is *estimated*, as
MPC-du needs (Sec. 3-4-4), not copied from the last command.

The measured swing angles reach the filter less their bias (a cable hung off the centre of
mass; :mod:`slungload_ros.core.swing_bias`, not in the thesis), which the filter learns from
the frames it is given while the load must hang vertically. The estimate's swing angles are
the pendulum's.

Every estimate says what it is built on (not in the thesis): the age of the newest
motion-capture correction it used, and a health of MEASURED, PREDICTING or LOST
(``measured_age_s``, ``max_prediction_s``). Motion capture is the only measurement of
position, so an estimate past ``max_prediction_s`` is a model run open loop and must not be
flown on. A chi-square gate on the position innovation rejects poses the filter cannot explain
(a replayed or foreign frame); a rejected pose is not a correction, so persistent rejection
ages the estimate into LOST instead of moving it. The gate cannot use the filter's own S: the
thesis's R (0.1 m^2 on positions, sigma 0.32 m) would pass a 1 m jump, so it uses a physical
model of the innovation (``gate_sigma_m``, widened by ``gate_accel_mps2`` with the time since
the last correction).
"""

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .errors import ShapeError, check_shape
from .linear import LinearModel
from .model import N_INPUTS, N_STATES
from .params import EstimatorParams
from .swing_bias import SwingBias

__all__ = ['StateEstimate', 'EstimatorStats', 'DualRateKalman', 'MOCAP', 'ATTITUDE',
           'MEASURED', 'PREDICTING', 'LOST', 'HEALTH_CODES', 'health_from_code']

MOCAP = 'mocap'
ATTITUDE = 'attitude'
_ROWS = {MOCAP: slice(0, 5), ATTITUDE: slice(5, 7)}

#: Health of an estimate: corrected by motion capture recently, predicting on the model alone
#: for a while, or predicting for longer than ``max_prediction_s``.
MEASURED = 'measured'
PREDICTING = 'predicting'
LOST = 'lost'
#: The number that carries the health on estimator/state (msg_docs/topics.md).
HEALTH_CODES = {MEASURED: 0, PREDICTING: 1, LOST: 2}


def health_from_code(code: float) -> str:
    """The health for its code on estimator/state; anything unknown counts as LOST."""
    for name, value in HEALTH_CODES.items():
        if code == value:
            return name
    return LOST


@dataclass
class StateEstimate:
    """Filtered state at one control step.

    Attributes:
        stamp: Filter time [s].
        xi: The 14 model states (absolute positions, deviation attitude states), shape (14,).
        u_hat: Estimated effective input [N, rad, rad] (absolute), or None without
            disturbance states.
        disturbance: Estimated input disturbance d_hat, shape (3,) (zeros without them).
        covariance_diag: Diagonal of P, shape (14,) or (17,).
        mocap_used: Whether a motion-capture correction was applied this step.
        attitude_used: Whether an attitude correction was applied this step.
        mocap_age_s: Filter time since the newest motion-capture correction used [s] (inf
            before the first).
        health: MEASURED, PREDICTING or LOST (see the module docstring).
        swing_bias: Bias taken off the measured [theta_L, phi_L] [rad], shape (2,).
    """

    stamp: float
    xi: np.ndarray
    u_hat: Optional[np.ndarray]
    disturbance: np.ndarray
    covariance_diag: np.ndarray
    mocap_used: bool = False
    attitude_used: bool = False
    mocap_age_s: float = float('inf')
    health: str = LOST
    swing_bias: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass
class EstimatorStats:
    """Counters and innovation statistics (normalised innovation squared, NIS)."""

    predictions: int = 0
    mocap_updates: int = 0
    attitude_updates: int = 0
    rejected_stale: int = 0
    rejected_out_of_order: int = 0
    rejected_invalid: int = 0
    #: Motion-capture poses rejected by the innovation gate.
    rejected_gate: int = 0
    #: Gate rejections in a row, reset by the next accepted pose.
    gate_rejections_in_row: int = 0
    #: Times a pose re-initialised the position after the estimate was LOST.
    reacquisitions: int = 0
    nis_mocap_mean: float = 0.0
    nis_attitude_mean: float = 0.0
    innovation_rms: dict = field(default_factory=dict)


class DualRateKalman:
    """Kalman filter on the discrete linear model, with per-group measurement updates.

    Args:
        model: Discrete linear model (A (14,14), B (14,3), C (7,14), u_eq).
        params: Q, R, P0, Qd, gain type and maximum measurement age.
        disturbance_states: Augment with 3 input-disturbance states (MPC-du).
    """

    def __init__(self, model: LinearModel, params: EstimatorParams,
                 disturbance_states: bool = False):
        check_shape('model.A', model.A, (N_STATES, N_STATES))
        check_shape('model.B', model.B, (N_STATES, N_INPUTS))
        self.model = model
        self.params = params
        self.with_disturbance = disturbance_states
        n = N_STATES + (N_INPUTS if disturbance_states else 0)
        self.n = n
        A = np.zeros((n, n))
        A[:N_STATES, :N_STATES] = model.A
        B = np.zeros((n, N_INPUTS))
        B[:N_STATES] = model.B
        C = np.zeros((7, n))
        C[:, :N_STATES] = model.C
        Q = np.zeros((n, n))
        Q[:N_STATES, :N_STATES] = params.Q
        if disturbance_states:
            A[:N_STATES, N_STATES:] = model.B
            A[N_STATES:, N_STATES:] = np.eye(N_INPUTS)
            Q[N_STATES:, N_STATES:] = params.Qd
        self.A, self.B, self.C, self.Q, self.R = A, B, C, Q, params.R
        self._eye = np.eye(n)
        self._groups = {}
        self._steady = None
        if params.gain == 'steady_state':
            self._steady = self._steady_state_gains()
        self.stats = EstimatorStats()
        self.swing_bias = SwingBias(params.swing_bias)
        self.reset()

    def reset(self, xi0: Optional[np.ndarray] = None, stamp: float = 0.0) -> None:
        """Restart from xi0 (default zeros) with P = P0 I."""
        self.x = np.zeros(self.n)
        if xi0 is not None:
            check_shape('xi0', np.asarray(xi0, dtype=float), (N_STATES,))
            self.x[:N_STATES] = xi0
        self.P = self.params.P0 * np.eye(self.n)
        self.swing_bias.reset()
        self.stamp = stamp
        self._pending = {}
        self._last_stamp = {MOCAP: -np.inf, ATTITUDE: -np.inf}
        # Measurement time of the newest motion-capture pose used in a correction.
        self._mocap_used_stamp = stamp if xi0 is not None else -np.inf
        self._pending_mocap_stamp = -np.inf
        self._resumed_at = -np.inf
        self._nis = {MOCAP: [0, 0.0], ATTITUDE: [0, 0.0]}
        self._sq = {MOCAP: np.zeros(5), ATTITUDE: np.zeros(2)}
        self.initialised = xi0 is not None

    def adopt(self, other: 'DualRateKalman') -> None:
        """Continue on the model and gains of ``other`` (built elsewhere for a new load),
        keeping this filter's state, covariance, stamps and counters.

        The states mean the same on both models (absolute positions, swing angles), so the
        estimate carries over. The input-disturbance states (MPC-du) do not: they hold what
        the old hover input lacked, so they move by the change of u_eq and the predicted
        force stays the same at the swap.

        Raises:
            ShapeError: ``other`` has another state layout.
        """
        if other.n != self.n or other.with_disturbance != self.with_disturbance:
            raise ShapeError(f'adopt: a filter of {other.n} states (disturbance '
                             f'{other.with_disturbance}) for one of {self.n} '
                             f'({self.with_disturbance})')
        if self.with_disturbance:
            self.x[N_STATES:] += other.model.u_eq - self.model.u_eq
        self.model, self.params = other.model, other.params
        self.A, self.B, self.C, self.Q, self.R = other.A, other.B, other.C, other.Q, other.R
        self._steady = other._steady
        if other._steady is not None:
            self.P_steady = other.P_steady

    def _steady_state_gains(self):
        # The measurement pattern is periodic (mocap every `mocap_every` steps, attitude every
        # step), so the stationary filter is periodic too. Iterate the Riccati recursion over
        # that pattern until it converges and keep the gain of each measurement subset at the
        # phase where it occurs. (A plain DARE has no solution for the attitude-only subset:
        # positions are not detectable from attitude alone.)
        k = self.params.mocap_every
        both = slice(0, 7)
        P = self.params.P0 * np.eye(self.n)
        gains = {}
        for it in range(5000):
            P_prev = P.copy()
            for phase in range(k):
                Pm = self.A @ P @ self.A.T + self.Q
                rows = both if phase == 0 else _ROWS[ATTITUDE]
                C = self.C[rows]
                R = self.R[rows, rows]
                S = C @ Pm @ C.T + R
                K = np.linalg.solve(S, C @ Pm).T
                gains['both' if phase == 0 else ATTITUDE] = (K, S)
                if phase == 0:
                    Cm = self.C[_ROWS[MOCAP]]
                    Sm = Cm @ Pm @ Cm.T + self.R[_ROWS[MOCAP], _ROWS[MOCAP]]
                    gains[MOCAP] = (np.linalg.solve(Sm, Cm @ Pm).T, Sm)
                ikc = np.eye(self.n) - K @ C
                P = ikc @ Pm @ ikc.T + K @ R @ K.T
            if it > 10 and np.max(np.abs(P - P_prev)) < 1e-12 * max(1.0, np.max(np.abs(P))):
                break
        if ATTITUDE not in gains:
            Pm = self.A @ P @ self.A.T + self.Q
            C = self.C[_ROWS[ATTITUDE]]
            S = C @ Pm @ C.T + self.R[_ROWS[ATTITUDE], _ROWS[ATTITUDE]]
            gains[ATTITUDE] = (np.linalg.solve(S, C @ Pm).T, S)
        self.P_steady = P
        return gains

    def add_measurement(self, kind: str, stamp: float, values,
                        cable_taut: Optional[bool] = None) -> bool:
        """Queue a measurement for the next step.

        Args:
            kind: MOCAP (values = [x_Q, y_Q, z_Q, theta_L, phi_L]) or ATTITUDE ([phi, theta]).
            stamp: Measurement time [s] on the filter's clock.
            values: The measured values (m, rad).
            cable_taut: MOCAP: whether the measured distance says the cable is taut; the
                swing bias learns only from taut frames (None: not known, it does not learn).

        Returns:
            True if accepted; False if rejected as stale, out of order or invalid (counted).
        """
        v = np.asarray(values, dtype=float).reshape(-1)
        expected = 5 if kind == MOCAP else 2
        if kind not in _ROWS:
            raise ShapeError(f'measurement kind must be {MOCAP!r} or {ATTITUDE!r}, got {kind!r}')
        if v.shape != (expected,) or not np.isfinite(v).all():
            self.stats.rejected_invalid += 1
            return False
        if stamp <= self._last_stamp[kind]:
            self.stats.rejected_out_of_order += 1
            return False
        if self.initialised and stamp < self.stamp - self.params.max_age_s:
            self.stats.rejected_stale += 1
            return False
        self._last_stamp[kind] = stamp
        if kind == MOCAP:
            if self.initialised:
                self.swing_bias.observe(stamp, v[3:5], float(np.linalg.norm(self.x[5:8])),
                                        self.x[8:10], bool(cable_taut))
            v = v.copy()
            v[3:5] -= self.swing_bias.bias
        # Several attitude samples may arrive per step: the newest one carries the most news.
        self._pending[kind] = v
        if kind == MOCAP:
            self._pending_mocap_stamp = stamp
            if not self.initialised:
                self.x[:5] = v
                self.initialised = True
                self._mocap_used_stamp = stamp
        return True

    def mocap_age(self, now: Optional[float] = None) -> float:
        """Time since the newest motion-capture pose used in a correction [s] (inf before)."""
        t = self.stamp if now is None else now
        return max(0.0, t - self._mocap_used_stamp) if np.isfinite(self._mocap_used_stamp) \
            else float('inf')

    def health(self, now: Optional[float] = None) -> str:
        """MEASURED, PREDICTING or LOST at filter time ``now`` (default: the last step).

        After a stall of the filter itself (no step for longer than ``measured_age_s``: the
        estimator's process did not run, and the frames of that time may still be queued),
        the age counts from the resume, as the mission and controller count theirs: a paused
        estimator is not a lost motion capture.
        """
        t = self.stamp if now is None else now
        if self.mocap_age(t) <= self.params.measured_age_s:
            return MEASURED
        if t - max(self._mocap_used_stamp, self._resumed_at) <= self.params.max_prediction_s:
            return PREDICTING
        return LOST

    def _gate(self, y: np.ndarray) -> bool:
        """Whether the motion-capture pose ``y`` passes the innovation gate (3 dof)."""
        p = self.params
        if p.gate_chi2 <= 0.0:
            return True
        t = self.mocap_age()
        sigma = float(np.hypot(p.gate_sigma_m, 0.5 * p.gate_accel_mps2 * t * t))
        e = y[0:3] - self.x[0:3]
        return float(e @ e) / (sigma * sigma) <= p.gate_chi2

    def predict(self, u_applied) -> None:
        """Time update (Eq. 3-3) with the absolute input applied over the last period."""
        u = np.asarray(u_applied, dtype=float) - self.model.u_eq
        self.x = self.A @ self.x + self.B @ u
        self.P = self.A @ self.P @ self.A.T + self.Q
        self.stats.predictions += 1

    def correct(self) -> tuple:
        """Measurement update (Eq. 3-4, 3-5) with the groups that are new since last step."""
        if MOCAP in self._pending:
            y = self._pending[MOCAP]
            if self.health() == LOST:
                # Nothing the filter holds is worth defending: start again from the pose, at
                # rest (the velocities of a long prediction are as wrong as its positions).
                self.x[:5] = y
                self.x[5:10] = 0.0
                self.P = self.params.P0 * np.eye(self.n)
                self._mocap_used_stamp = self._pending_mocap_stamp
                self.stats.reacquisitions += 1
                self.stats.gate_rejections_in_row = 0
                del self._pending[MOCAP]
            elif not self._gate(y):
                self.stats.rejected_gate += 1
                self.stats.gate_rejections_in_row += 1
                del self._pending[MOCAP]
            else:
                self.stats.gate_rejections_in_row = 0
                self._mocap_used_stamp = self._pending_mocap_stamp
        kinds = tuple(k for k in (MOCAP, ATTITUDE) if k in self._pending)
        if not kinds:
            return False, False
        y = np.concatenate([self._pending[k] for k in kinds])
        C, R = self._group_rows(kinds)
        innov = y - C @ self.x
        if self._steady is not None:
            key = 'both' if len(kinds) == 2 else kinds[0]
            K, S = self._steady[key]
            self.x = self.x + K @ innov
        else:
            CP = C @ self.P
            S = CP @ C.T + R
            K = np.linalg.solve(S, CP).T
            self.x = self.x + K @ innov
        # Joseph form: keeps P symmetric and positive over long runs, and is right for any
        # gain, so with the steady-state gains P still grows while motion capture is missing
        # (it equals P_steady on the nominal measurement pattern).
        ikc = self._eye - K @ C
        self.P = ikc @ self.P @ ikc.T + K @ R @ K.T
        offset = 0
        for k in kinds:
            n = 5 if k == MOCAP else 2
            e = innov[offset:offset + n]
            Sk = S[offset:offset + n, offset:offset + n]
            cnt, mean = self._nis[k]
            nis = float(e @ np.linalg.solve(Sk, e))
            self._nis[k] = [cnt + 1, mean + (nis - mean) / (cnt + 1)]
            self._sq[k] += e * e
            offset += n
        self._pending.clear()
        m = MOCAP in kinds
        a = ATTITUDE in kinds
        self.stats.mocap_updates += int(m)
        self.stats.attitude_updates += int(a)
        self.stats.nis_mocap_mean = self._nis[MOCAP][1]
        self.stats.nis_attitude_mean = self._nis[ATTITUDE][1]
        return m, a

    def _group_rows(self, kinds: tuple) -> tuple:
        """(rows of C, block of R) of the measurement groups ``kinds``.

        Built once per combination of groups, not in every step (the fancy indexing cost
        more than the products); rebuilt when C or R is another matrix (adopt).
        """
        hit = self._groups.get(kinds)
        if hit is not None and hit[0] is self.C and hit[1] is self.R:
            return hit[2], hit[3]
        rows = np.concatenate([np.arange(7)[_ROWS[k]] for k in kinds])
        C, R = self.C[rows], self.R[np.ix_(rows, rows)]
        self._groups[kinds] = (self.C, self.R, C, R)
        return C, R

    def step(self, stamp: float, u_applied) -> StateEstimate:
        """Predict with the input applied since the last step, then correct with what is new."""
        if self.initialised and stamp - self.stamp > self.params.measured_age_s:
            self._resumed_at = stamp
        self.stamp = stamp
        self.predict(u_applied)
        m, a = self.correct()
        return self.estimate(np.asarray(u_applied, dtype=float), m, a)

    def estimate(self, u_applied=None, mocap_used=False, attitude_used=False) -> StateEstimate:
        """The current estimate as a :class:`StateEstimate`."""
        xi = self.x[:N_STATES].copy()
        if self.with_disturbance:
            d = self.x[N_STATES:].copy()
            u_hat = None if u_applied is None else np.asarray(u_applied, dtype=float) + d
        else:
            d = np.zeros(N_INPUTS)
            u_hat = None
        return StateEstimate(self.stamp, xi, u_hat, d, np.diag(self.P).copy(),
                             mocap_used, attitude_used, self.mocap_age(), self.health(),
                             self.swing_bias.bias.copy())

    def innovation_rms(self) -> dict:
        """RMS innovation per output group since reset (m and rad)."""
        out = {}
        for k in (MOCAP, ATTITUDE):
            n = self._nis[k][0]
            out[k] = (np.sqrt(self._sq[k] / n) if n else np.zeros_like(self._sq[k])).tolist()
        return out
