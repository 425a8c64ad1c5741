"""LQ control with integral action, the benchmark controller (Sec. 3-3, Eq. 3-6 to 3-10)."""

import numpy as np
from scipy.linalg import block_diag

from .augmented import dlqr, integral_model
from .commands import Command, ControllerStats, Reference
from .estimator import StateEstimate
from .linear import LinearModel
from .params import ControllerParams, VehicleParams

__all__ = ['LQIController', 'IntegralState']


class IntegralState:
    """Position-error integrals v (Eq. 3-10), one step of error per control period.

    With position feedback (Sec. 3-8-1) the set point enters only through v, so at the first
    step v is set so that the feedback is zero there (bumpless start); otherwise the vehicle
    would be commanded towards the world origin until the integral catches up. For the same
    reason ``ref.hold_integral`` applies to error feedback only: holding v there would hold
    the set point.
    """

    def __init__(self):
        self.v = np.zeros(3)
        self.started = False

    def reset(self):
        self.v = np.zeros(3)
        self.started = False

    def augmented(self, xi: np.ndarray, ref: Reference, feedback: str,
                  K: np.ndarray) -> np.ndarray:
        """Advance v by one step of position error and return the 17-state [xi (-ref); v].

        Args:
            xi: Estimated 14-state.
            ref: Set point.
            feedback: 'error' or 'position'.
            K: LQ gain (3, 17) of the integral model, used for the bumpless start.
        """
        e = xi[0:3] - ref.position
        if feedback == 'error' and ref.hold_integral is not None:
            e = np.where(ref.hold_integral, 0.0, e)
        self.v = self.v + e
        if feedback == 'error':
            return np.concatenate([xi - ref.xi_ref(), self.v])
        if not self.started:
            # Bumpless start: choose v so that K_xi xi + K_v v has no position part.
            self.v = -np.linalg.lstsq(K[:, 14:17], K[:, 0:3] @ xi[0:3], rcond=None)[0]
        self.started = True
        return np.concatenate([xi, self.v])


class LQIController:
    """u = -K [xi - xi_ref; v] (error feedback) or -K [xi; v] (position feedback), plus u_eq.

    The applied input is saturated to the bounds of Eq. 3-13 (LQ has no constraint handling).

    Args:
        vehicle: Limits and u_eq.
        model: Discrete linear model.
        params: Weights Q, Qi, R and the feedback kind.
    """

    kind = 'lqi'

    def __init__(self, vehicle: VehicleParams, model: LinearModel, params: ControllerParams):
        self.vehicle = vehicle
        self.params = params
        A, B = integral_model(model)
        self.K, self.P = dlqr(A, B, block_diag(params.Q, params.Qi), params.R)
        self.integral = IntegralState()
        self.stats = ControllerStats()

    def reset(self) -> None:
        self.integral.reset()

    def compute(self, est: StateEstimate, ref: Reference) -> Command:
        """Command for the current estimate and set point."""
        x0 = self.integral.augmented(est.xi, ref, self.params.feedback, self.K)
        u = -self.K @ x0 + self.vehicle.u_eq
        sat = np.clip(u, self.vehicle.u_min, self.vehicle.u_max)
        self.stats.steps += 1
        self.stats.bound_violations += int(np.any(sat != u))
        return Command(float(sat[0]), float(sat[1]), float(sat[2]), ref.yaw, est.stamp)
