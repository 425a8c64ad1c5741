"""Linearisation at hover and discretisation (Sec. 2-4, Eq. 2-30, 2-31).

The thesis writes ``A = I + Ts Ac``, ``B = Ts Bc`` (forward Euler) while calling it a zero-order
hold. The exact ZOH, ``[[A, B], [0, I]] = expm([[Ac, Bc], [0, 0]] Ts)``, is the default here: it is
what a sampled plant with held inputs really does. Euler stays available for comparison; at
Ts = 10 ms it misplaces the undamped swing pair outside the unit circle (|1 + j w Ts| > 1).
"""

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .errors import ParameterError
from .model import N_INPUTS, N_OUTPUTS, N_STATES, SlungLoadModel
from .params import VehicleParams

__all__ = ['LinearModel', 'linearise', 'discretise', 'output_matrix']


@dataclass(frozen=True)
class LinearModel:
    """A state-space model ``x+ = A x + B u``, ``y = C x`` about hover (deviation variables).

    Attributes:
        A: (14, 14). B: (14, 3). C: (7, 14).
        ts: Sampling period [s], or 0 for continuous time.
        u_eq: Hover input [N, rad, rad] that the deviation input is measured from.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    ts: float
    u_eq: np.ndarray

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A."""
        return np.linalg.eigvals(self.A)


def output_matrix(params: VehicleParams) -> np.ndarray:
    """C_xi (7 x 14) of Sec. 2-4: positions and swing from mocap, roll and pitch from telemetry."""
    C = np.zeros((N_OUTPUTS, N_STATES))
    C[0:5, 0:5] = np.eye(5)
    C[5, 10:12] = params.roll.C
    C[6, 12:14] = params.pitch.C
    return C


def linearise(params: VehicleParams, eps: float = 1e-6) -> LinearModel:
    """Continuous-time Jacobians of Eq. 2-29 at hover (Eq. 2-30), by central differences.

    The model is smooth and evaluated in double precision, so central differences with
    eps = 1e-6 give the Jacobians to about 1e-9, far below the 0.2 % eigenvalue tolerance.
    """
    model = SlungLoadModel(params)
    x0 = np.zeros(N_STATES)
    u0 = params.u_eq
    A = np.zeros((N_STATES, N_STATES))
    B = np.zeros((N_STATES, N_INPUTS))
    for i in range(N_STATES):
        dx = np.zeros(N_STATES)
        dx[i] = eps
        A[:, i] = (model.derivatives(x0 + dx, u0) - model.derivatives(x0 - dx, u0)) / (2 * eps)
    for i in range(N_INPUTS):
        du = np.zeros(N_INPUTS)
        du[i] = eps
        B[:, i] = (model.derivatives(x0, u0 + du) - model.derivatives(x0, u0 - du)) / (2 * eps)
    # Entries below 1e-9 are finite-difference round-off of exact zeros.
    A[np.abs(A) < 1e-9] = 0.0
    B[np.abs(B) < 1e-9] = 0.0
    return LinearModel(A, B, output_matrix(params), 0.0, u0)


def discretise(cont: LinearModel, ts: float, method: str = 'zoh') -> LinearModel:
    """Sample a continuous model with period ts [s].

    Args:
        cont: Continuous-time model (ts == 0).
        ts: Sampling period [s].
        method: 'zoh' (exact, matrix exponential) or 'euler' (the thesis's Eq. 2-31 form).
    """
    if cont.ts != 0.0:
        raise ParameterError(f'discretise: model is already discrete (ts = {cont.ts})')
    if not ts > 0:
        raise ParameterError(f'discretise: ts must be > 0, got {ts}')
    n, m = cont.B.shape
    if method == 'zoh':
        big = np.zeros((n + m, n + m))
        big[:n, :n] = cont.A
        big[:n, n:] = cont.B
        e = expm(big * ts)
        A, B = e[:n, :n], e[:n, n:]
    elif method == 'euler':
        A = np.eye(n) + ts * cont.A
        B = ts * cont.B
    else:
        raise ParameterError(f'controller.discretisation: expected zoh or euler, got {method!r}')
    return LinearModel(A, B, cont.C, ts, cont.u_eq)
