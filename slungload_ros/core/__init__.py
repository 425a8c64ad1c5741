"""ROS-free core: model, estimator, controllers, mission logic, metrics.

Nothing in this package imports rclpy; ``test/test_core_no_ros.py`` proves it.
"""

from .augmented import dlqr, du_model, integral_model
from .commands import Command, ControllerStats, Reference
from .errors import (ParameterError, ShapeError, SlungLoadError, SolverError,
                     TransitionError, check_shape)
from .estimator import ATTITUDE, MOCAP, DualRateKalman, EstimatorStats, StateEstimate
from .factory import build_controller, build_estimator, build_model
from .ground_contact import GroundContact
from .kinematics import load_position, swing_angles, thrust_direction
from .linear import LinearModel, discretise, linearise, output_matrix
from .integral_hold import IntegralHold, IntegralHoldParams
from .lqi import IntegralState, LQIController
from .metrics import StepMetrics, cable_angle, percentiles, step_metrics, windup_overshoot
from .model import (INPUT_NAMES, N_INPUTS, N_OUTPUTS, N_STATES, OUTPUT_NAMES, STATE_NAMES,
                    Disturbance, SlungLoadModel, hover_state)
from .mpc import CondensedQP, MPCDuController, MPCIController, condense
from .params import (AttitudeModel, ControllerParams, EstimatorParams, SolverParams,
                     VehicleParams, default_config_dir, default_config_files, flatten,
                     load_param_files)
from .reference_shaping import MinJerkSegment, ReferenceShaper, ShapingParams
from .station_clock import StationClock
from .thrust_map import ThrustMap, fit_thrust_table

__all__ = [
    'dlqr', 'du_model', 'integral_model',
    'Command', 'ControllerStats', 'Reference',
    'ParameterError', 'ShapeError', 'SlungLoadError', 'SolverError', 'TransitionError',
    'check_shape',
    'ATTITUDE', 'MOCAP', 'DualRateKalman', 'EstimatorStats', 'StateEstimate',
    'build_controller', 'build_estimator', 'build_model',
    'GroundContact',
    'load_position', 'swing_angles', 'thrust_direction',
    'LinearModel', 'discretise', 'linearise', 'output_matrix',
    'IntegralHold', 'IntegralHoldParams',
    'IntegralState', 'LQIController',
    'StepMetrics', 'cable_angle', 'percentiles', 'step_metrics', 'windup_overshoot',
    'INPUT_NAMES', 'N_INPUTS', 'N_OUTPUTS', 'N_STATES', 'OUTPUT_NAMES', 'STATE_NAMES',
    'Disturbance', 'SlungLoadModel', 'hover_state',
    'CondensedQP', 'MPCDuController', 'MPCIController', 'condense',
    'AttitudeModel', 'ControllerParams', 'EstimatorParams', 'SolverParams', 'VehicleParams',
    'default_config_dir', 'default_config_files', 'flatten', 'load_param_files',
    'MinJerkSegment', 'ReferenceShaper', 'ShapingParams',
    'StationClock',
    'ThrustMap', 'fit_thrust_table',
]
