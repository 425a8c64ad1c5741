"""Build the estimator and controller that belong together from parameters."""

from .estimator import DualRateKalman
from .linear import LinearModel, discretise, linearise
from .lqi import LQIController
from .mpc import MPCDuController, MPCIController
from .params import ControllerParams, EstimatorParams, VehicleParams

__all__ = ['build_model', 'build_controller', 'build_estimator']

_CONTROLLERS = {'lqi': LQIController, 'mpc_i': MPCIController, 'mpc_du': MPCDuController}


def build_model(vehicle: VehicleParams, ctrl: ControllerParams) -> LinearModel:
    """The discrete linear model at the control rate, with the configured discretisation."""
    return discretise(linearise(vehicle), ctrl.ts, ctrl.discretisation)


def build_controller(vehicle: VehicleParams, ctrl: ControllerParams, model: LinearModel = None):
    """LQIController, MPCIController or MPCDuController per ``ctrl.kind``."""
    model = model or build_model(vehicle, ctrl)
    return _CONTROLLERS[ctrl.kind](vehicle, model, ctrl)


def build_estimator(vehicle: VehicleParams, ctrl: ControllerParams, est: EstimatorParams,
                    model: LinearModel = None) -> DualRateKalman:
    """The dual-rate KF; with input-disturbance states when the controller is MPC-du."""
    model = model or build_model(vehicle, ctrl)
    return DualRateKalman(model, est, disturbance_states=ctrl.kind == 'mpc_du')
