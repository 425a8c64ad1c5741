"""Augmented prediction models and the LQ gain (Eq. 3-6, 3-14, 3-16)."""

from typing import Tuple

import numpy as np
from scipy.linalg import solve_discrete_are

from .errors import SolverError
from .linear import LinearModel

__all__ = ['integral_model', 'du_model', 'dlqr']


def integral_model(lm: LinearModel) -> Tuple[np.ndarray, np.ndarray]:
    """[[A, 0], [C_I C, I]], [[B], [0]]: xi plus the position integrals v (Eq. 3-6, 3-14)."""
    n, m = lm.B.shape
    A = np.zeros((n + 3, n + 3))
    A[:n, :n] = lm.A
    A[n:, :3] = np.eye(3)
    A[n:, n:] = np.eye(3)
    B = np.zeros((n + 3, m))
    B[:n] = lm.B
    return A, B


def du_model(lm: LinearModel) -> Tuple[np.ndarray, np.ndarray]:
    """[[A, B], [0, I]], [[B], [I]]: xi plus the previous input, driven by du (Eq. 3-16)."""
    n, m = lm.B.shape
    A = np.zeros((n + m, n + m))
    A[:n, :n] = lm.A
    A[:n, n:] = lm.B
    A[n:, n:] = np.eye(m)
    B = np.vstack([lm.B, np.eye(m)])
    return A, B


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray):
    """Discrete LQR: gain K (u = -K x) and the DARE solution P (the MPC terminal cost).

    Raises:
        SolverError: the DARE has no stabilising solution for these weights.
    """
    try:
        P = solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(f'DARE failed for A {A.shape}, B {B.shape}: {exc}') from exc
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    rho = max(abs(np.linalg.eigvals(A - B @ K)))
    if rho >= 1.0:
        raise SolverError(f'LQ closed loop is not stable (spectral radius {rho:.6f})')
    return K, P
