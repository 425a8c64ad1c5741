"""Dataclasses that flow between the estimator, the controllers and the mission."""

from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

__all__ = ['Reference', 'Command', 'ControllerStats']


@dataclass
class Reference:
    """Position set point of the quadrotor, ENU [m], and the held yaw [rad].

    Attributes:
        position: Set point, ENU [m], (3,).
        yaw: Held yaw [rad].
        hold_integral: Axes whose position integral v (Eq. 3-10) must not grow at this step,
            bool (3,) (:mod:`.integral_hold`); None integrates every axis, as the thesis.
    """

    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0
    hold_integral: Optional[np.ndarray] = None

    def xi_ref(self) -> np.ndarray:
        """xi_ref of Eq. 3-9: the position set point, zeros elsewhere (14,)."""
        x = np.zeros(14)
        x[0:3] = self.position
        return x


@dataclass
class Command:
    """Absolute input for the vehicle: u = [f, phi_ref, theta_ref].

    Attributes:
        thrust_n: Collective thrust f [N].
        phi_ref: Roll reference [rad] (ENU, thesis convention).
        theta_ref: Pitch reference [rad] (ENU, thesis convention).
        yaw_ref: Yaw reference [rad].
        stamp: Time of the estimate it was computed from [s].
        solve_time_ms: QP solve time (0 for LQI).
        iterations: Solver iterations (0 for LQI).
        fallback: True when the saturated LQ law replaced the QP solution.
        status: Solver status text.
    """

    thrust_n: float
    phi_ref: float
    theta_ref: float
    yaw_ref: float = 0.0
    stamp: float = 0.0
    solve_time_ms: float = 0.0
    iterations: int = 0
    fallback: bool = False
    status: str = 'ok'

    @property
    def u(self) -> np.ndarray:
        """[f, phi_ref, theta_ref] (3,)."""
        return np.array([self.thrust_n, self.phi_ref, self.theta_ref])


@dataclass
class ControllerStats:
    """Running counters of a controller."""

    steps: int = 0
    fallbacks: int = 0
    fallback_reasons: dict = field(default_factory=dict)
    solve_times_ms: List[float] = field(default_factory=list)
    iterations: List[int] = field(default_factory=list)
    bound_violations: int = 0
    #: Solves that used more than ``solver.time_budget_ms`` of CPU time. Their solutions are
    #: still applied: they are computed and valid, and the fallback law would not make the
    #: command any earlier. ``solver.max_iter`` is what bounds the solver's work.
    overruns: int = 0

    def count_fallback(self, reason: str) -> None:
        self.fallbacks += 1
        self.fallback_reasons[reason] = self.fallback_reasons.get(reason, 0) + 1
