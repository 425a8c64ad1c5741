"""Build the estimator and controller that belong together from parameters."""

import importlib

from .errors import ParameterError
from .estimator import DualRateKalman
from .linear import LinearModel, discretise, linearise
from .params import ControllerParams, EstimatorParams, VehicleParams
from .registry import CONTROLLER_KINDS

__all__ = ['build_model', 'build_controller', 'build_estimator', 'controller_class',
           'needs_disturbance_states']


def _kind(kind: str) -> dict:
    try:
        return CONTROLLER_KINDS[kind]
    except KeyError:
        *rest, last = CONTROLLER_KINDS
        raise ParameterError(f'controller.type: expected {", ".join(rest)} or {last}, '
                             f'got {kind!r}') from None


def controller_class(kind: str) -> type:
    """The controller class of a ``controller.type`` (core/registry.py CONTROLLER_KINDS).

    Raises:
        ParameterError: Not a registered kind.
    """
    module, name = _kind(kind)['class'].split(':')
    return getattr(importlib.import_module(module), name)


def needs_disturbance_states(kind: str) -> bool:
    """Whether the estimator of a ``controller.type`` carries u_hat and d states.

    Raises:
        ParameterError: Not a registered kind.
    """
    return bool(_kind(kind)['disturbance_states'])


def build_model(vehicle: VehicleParams, ctrl: ControllerParams) -> LinearModel:
    """The discrete linear model at hover at the control rate, with the configured
    discretisation (ltv_mpc linearises along its plan itself, core/ltv_mpc.py)."""
    return discretise(linearise(vehicle), ctrl.ts, ctrl.discretisation)


def build_controller(vehicle: VehicleParams, ctrl: ControllerParams, model: LinearModel = None):
    """LQIController, MPCIController, MPCDuController or LTVMPCController per ``ctrl.kind``."""
    model = model or build_model(vehicle, ctrl)
    return controller_class(ctrl.kind)(vehicle, model, ctrl)


def build_estimator(vehicle: VehicleParams, ctrl: ControllerParams, est: EstimatorParams,
                    model: LinearModel = None) -> DualRateKalman:
    """The dual-rate KF; with input-disturbance states when the controller is MPC-du."""
    model = model or build_model(vehicle, ctrl)
    return DualRateKalman(model, est, disturbance_states=needs_disturbance_states(ctrl.kind))
