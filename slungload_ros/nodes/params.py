"""Declare a node's parameters from the flat defaults of the YAML files, and read them back.

Every node builds a flat dict of defaults from ``config/*.yaml`` (:func:`load_defaults`), then
:func:`declare_flat` declares each key as a ROS 2 parameter with a
:class:`~rcl_interfaces.msg.ParameterDescriptor` (description from :data:`PARAMETERS`, type
inferred from the default, ranges and read-only where the table says so) and returns the
node's current values, overrides from ``--params-file`` / ``-p`` included, as a flat dict
that the core ``from_params`` constructors take.

A double parameter given as an integer in a user's file (``p0: 1``) is accepted as 1.0, as is
an integer list for a double array; rclpy alone would refuse the node with a type error.
"""

from array import array
from dataclasses import dataclass
import os
import re
from typing import Dict, Iterable, Optional, Sequence, Tuple

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, ParameterValue, SetParametersResult)
from rclpy.parameter import Parameter

from ..core.errors import ParameterError
from ..core.params import default_config_dir, load_param_files

__all__ = ['ParamSpec', 'PARAMETERS', 'load_defaults', 'declare_flat', 'current_values',
           'parameter_value_to_python', 'to_python', 'reject_runtime_changes']

_BIG = 1.0e9
# PyYAML follows YAML 1.1, which reads 1.0e4 (no exponent sign) as a string; rcl's parameter
# file parser reads it as a double. Defaults must get the type the node will get from rcl.
_FLOAT = re.compile(r'^[-+]?(\d+\.\d*|\.\d+|\d+)([eE][-+]?\d+)$|^[-+]?(\d+\.\d*|\.\d+)$')


@dataclass(frozen=True)
class ParamSpec:
    """How one parameter is described to ROS.

    Attributes:
        description: What it is, with units.
        lo, hi: Inclusive range of a scalar number (None: unbounded on that side).
        kind: Force a type: 'double', 'integer', 'string', 'bool', 'double_array',
            'integer_array', 'string_array' (None: inferred from the default).
        read_only: Cannot change after start-up (ports).
        choices: Allowed strings (put into ``additional_constraints``).
    """

    description: str
    lo: Optional[float] = None
    hi: Optional[float] = None
    kind: Optional[str] = None
    read_only: bool = False
    choices: Tuple[str, ...] = ()


_P = ParamSpec
#: Descriptions of every parameter the estimator, controller and mission nodes declare.
PARAMETERS: Dict[str, ParamSpec] = {
    # vehicle.yaml
    'vehicle.mass_quad_kg': _P('Quadrotor mass m_Q [kg]', 1e-3, 100.0),
    'vehicle.mass_load_kg': _P('Load mass m_L [kg]', 1e-4, 100.0),
    'vehicle.cable_length_m': _P('Cable length l, suspension point to load [m]', 0.01, 20.0),
    'vehicle.gravity_mps2': _P('Gravity g [m/s^2]', 0.1, 30.0),
    'vehicle.yaw_rad': _P('Held heading psi_0, ENU [rad]', -3.1416, 3.1416),
    'attitude.roll.a': _P('Identified roll loop A (2x2, row-major), Eq. 2-26 [1/s]'),
    'attitude.roll.b': _P('Identified roll loop B (2), Eq. 2-26'),
    'attitude.roll.c': _P('Identified roll loop C (2), Eq. 2-26'),
    'attitude.roll.k': _P('Identified roll innovation gain K (2), Eq. 2-26'),
    'attitude.pitch.a': _P('Identified pitch loop A (2x2, row-major), Eq. 2-27 [1/s]'),
    'attitude.pitch.b': _P('Identified pitch loop B (2), Eq. 2-27'),
    'attitude.pitch.c': _P('Identified pitch loop C (2), Eq. 2-27'),
    'attitude.pitch.k': _P('Identified pitch innovation gain K (2), Eq. 2-27'),
    'bounds.thrust_min_n': _P('Minimum collective thrust f_min, also the idle thrust [N]',
                              0.0, 1000.0),
    'bounds.thrust_max_n': _P('Maximum collective thrust f_max [N]', 0.0, 1000.0),
    'bounds.angle_max_rad': _P('Bound on |phi_ref| and |theta_ref| [rad]', 1e-4, 1.5708),
    'rates.control_hz': _P('Estimator and controller rate, 1/Ts [Hz]', 1.0, 1000.0),
    'rates.mocap_hz': _P('Expected motion-capture frame rate [Hz]', 1.0, 2000.0),
    'rates.attitude_hz': _P('Expected attitude telemetry rate [Hz]', 1.0, 5000.0),
    'thrust_map.coefficients': _P('Thrust map polynomial, highest power first (Eq. 4-1)'),
    'thrust_map.scale_max': _P('Autopilot thrust units at full thrust', 1e-6, 1e9),
    'thrust_map.f_range_n': _P('Thrust range [N] on which the map is valid (2 values)'),
    # estimator.yaml
    'estimator.q_diag': _P('Process noise diagonal of the 14 states (or 196 matrix entries)'),
    'estimator.r_diag': _P('Measurement noise diagonal of [x y z thL phL phi theta] '
                           '[m^2, rad^2]'),
    'estimator.p0': _P('Initial covariance P0 = p0 * I', 1e-12, 1e12),
    'estimator.qd_diag': _P('Random-walk noise of the 3 input-disturbance states (MPC-du) '
                            '[N^2, rad^2]'),
    'estimator.gain': _P('Kalman gain: time_varying or steady_state',
                         choices=('time_varying', 'steady_state')),
    'estimator.max_age_s': _P('Measurements older than this w.r.t. the filter are rejected '
                              '[s]', 1e-4, 10.0),
    'estimator.measured_age_s': _P('Estimate health is measured while its newest motion-capture '
                                   'correction is at most this old [s]', 1e-3, 10.0),
    'estimator.max_prediction_s': _P('Past this without a motion-capture correction the '
                                     'estimate is lost [s]', 1e-3, 10.0),
    'estimator.gate_chi2': _P('Chi-square threshold (3 dof) of the position innovation gate; '
                              '0 = off', 0.0, 1e6),
    'estimator.gate_sigma_m': _P('Position innovation sigma per axis right after a correction '
                                 '[m]', 1e-4, 10.0),
    'estimator.gate_accel_mps2': _P('Unmodelled acceleration that widens the gate with the '
                                    'time since the last correction [m/s^2]', 0.0, 100.0),
    # controller.yaml
    'controller.type': _P('Formulation: lqi, mpc_i or mpc_du (the estimator adds '
                          'disturbance states for mpc_du)', choices=('lqi', 'mpc_i', 'mpc_du')),
    'controller.feedback': _P('error (xi - xi_ref, Eq. 3-9) or position (xi)',
                              choices=('error', 'position')),
    'controller.horizon': _P('MPC horizon N [steps]', 1, 200, kind='integer'),
    'controller.discretisation': _P('zoh (exact) or euler (the thesis\'s I + Ts Ac)',
                                    choices=('zoh', 'euler')),
    'controller.q_diag': _P('State weight Q diagonal (14) or matrix (196)'),
    'controller.r_diag': _P('Input weight R diagonal (3) or matrix (9)'),
    'controller.qi_diag': _P('Integral weight Qi diagonal (3) or matrix (9)'),
    'controller.qu_diag': _P('MPC-du weight on the input states (3) or matrix (9)'),
    'controller.du_constraint': _P('MPC-du bounds: soft (exact penalty) or first_step (thesis)',
                                   choices=('soft', 'first_step')),
    'controller.slack_weight': _P('Exact-penalty weight rho of the soft MPC-du slack',
                                  1e-9, 1e12),
    'controller.du_max': _P('Slew bound on |du| per step (3 values, 0 = none)'),
    'controller.shaping.max_speed_mps': _P('Peak speed of the minimum-jerk set-point path to '
                                           'each new target (0 = no limit) [m/s]', 0.0, 100.0),
    'controller.shaping.max_accel_mps2': _P('Peak acceleration of the minimum-jerk set-point '
                                            'path (0 = no limit; both 0: steps) [m/s^2]',
                                            0.0, 100.0),
    'controller.integral_hold.zone_m': _P('LQI/MPC-I: an axis whose set point moved integrates '
                                          'again once within this of it (0 = off, the '
                                          'thesis) [m]', 0.0, 10.0),
    'controller.integral_hold.max_hold_s': _P('LQI/MPC-I: integration resumes at the latest '
                                              'this long after the set point stopped [s]',
                                              1e-3, 60.0),
    'solver.eps_abs': _P('ProxSuite absolute tolerance', 1e-15, 1.0),
    'solver.max_iter': _P('ProxSuite iteration limit', 1, 100000, kind='integer'),
    'solver.time_budget_ms': _P('A solve using more CPU time is counted as an overrun '
                                '(solver diagnostics WARN); its solution is still used [ms]',
                                1e-3, 1000.0),
    'solver.warm_start': _P('Warm-start each solve from the shifted previous solution'),
    # mission.yaml, shared
    'frames.world': _P('frame_id of mocap poses, goals, references and odometry'),
    'frames.base': _P('frame_id expected on drone/attitude'),
    'frames.child': _P('child_frame_id of estimator/odometry'),
    'freshness.mocap_timeout_s': _P('Link loss after no pose of either body for this long '
                                    '[s]', 1e-3, 60.0),
    'freshness.attitude_timeout_s': _P('Link loss after no drone/attitude for this long [s]',
                                       1e-3, 60.0),
    'freshness.estimate_timeout_s': _P('Estimate older than this is stale: mission lands, '
                                       'controller descends open-loop [s]', 1e-3, 60.0),
    'freshness.mission_timeout_s': _P('The controller stops commanding when mission/heartbeat '
                                      'is older than this [s]', 1e-3, 60.0),
    'freshness.station_stall_s': _P('Mission lands when its own update did not run for this '
                                    'long while flying (station stall); shorter stalls restart '
                                    'the link timeouts [s]', 1e-3, 60.0),
    'flight.takeoff_rate_mps': _P('Climb rate of the hover law\'s altitude set point [m/s]',
                                  1e-3, 5.0),
    'flight.landing_rate_mps': _P('Descent rate of the landing law [m/s]', 1e-3, 5.0),
    'flight.ground_z_m': _P('World z of the quadrotor standing on the ground [m]',
                            -100.0, 100.0),
    'landing.on_estimate_loss': _P('No estimate in flight: autopilot (stop commanding, the '
                                   'drone bridge asks the autopilot to land) or open_loop '
                                   '(open-loop descent, for autopilots without a land mode)',
                                   choices=('autopilot', 'open_loop')),
    'landing.touchdown_height_m': _P('Touchdown once z - ground_z is at most this [m]',
                                     0.0, 10.0),
    'landing.ground_check_m': _P('Init refused when the quadrotor on the ground is further '
                                 'than this from flight.ground_z_m in z; 0: no check [m]',
                                 0.0, 10.0),
    'landing.touchdown_speed_mps': _P('Stalled descent: |vz| below this [m/s]', 1e-4, 5.0),
    'landing.touchdown_hold_s': _P('Stalled descent must last this long [s]', 0.0, 60.0),
    'landing.stall_error_m': _P('Stalled: this far above the descending set point [m]',
                                1e-3, 10.0),
    'landing.open_loop_thrust_ratio': _P('Open-loop descent thrust / hover thrust',
                                         0.01, 0.999),
    'landing.open_loop_margin_s': _P('Added to the free-fall time of the open-loop descent '
                                     '[s]', 0.0, 60.0),
    'landing.open_loop_max_s': _P('Longest expected open-loop descent; the thrust is kept [s]',
                                  1e-3, 120.0),
    'landing.spool_down_s': _P('After touchdown the thrust falls to bounds.thrust_min_n at the '
                               'rate that takes hover thrust there in this time (0 = cut at '
                               'once) [s]', 0.0, 10.0),
    'diagnostics.period_s': _P('/diagnostics period [s]', 0.05, 60.0),
    'diagnostics.rate_warn_ratio': _P('Measured/expected rate below this: WARN', 0.0, 1.0),
    'diagnostics.rate_error_ratio': _P('Measured/expected rate below this: ERROR', 0.0, 1.0),
    'diagnostics.rejected_warn_ratio': _P('Rejected/received inputs above this: WARN',
                                          0.0, 1.0),
    'diagnostics.rejected_error_ratio': _P('Rejected/received inputs above this: ERROR',
                                           0.0, 1.0),
    'diagnostics.nis_warn': _P('Mean NIS per measured value above this: WARN', 0.0, 1e6),
    'diagnostics.nis_error': _P('Mean NIS per measured value above this: ERROR', 0.0, 1e6),
    'diagnostics.solver_warn_ms': _P('p99 solve time above this: WARN [ms]', 0.0, 1e4),
    'diagnostics.solver_error_ms': _P('p99 solve time above this: ERROR [ms]', 0.0, 1e4),
    'diagnostics.fallback_warn_ratio': _P('Fallbacks/solves above this: WARN', 0.0, 1.0),
    'diagnostics.fallback_error_ratio': _P('Fallbacks/solves above this: ERROR', 0.0, 1.0),
    # mission.yaml, estimator
    'estimator_node.pair_tolerance_s': _P('Quad and load poses closer than this in stamp are '
                                          'one mocap frame [s]', 0.0, 1.0),
    'estimator_node.phase_lock_ratio': _P('A mocap frame triggers a step once this * Ts has '
                                          'passed since the last step', 0.0, 1.0),
    'estimator_node.ground_contact_m': _P('Standing on the floor within this of '
                                          'flight.ground_z_m: below hover thrust the filter '
                                          'predicts with hover thrust (0 = off) [m]', 0.0, 1.0),
    'estimator_node.command_timeout_s': _P('Predict with u_eq when the last command is older '
                                           'than this (Off, before the first command) [s]',
                                           1e-3, 60.0),
    # mission.yaml, controller
    'hover_law.kp_z': _P('Hover law altitude gain [N/m]', 1e-6, 1e3),
    'hover_law.ki_z': _P('Hover law altitude integral gain [N/(m s)]', 0.0, 1e3),
    'hover_law.kd_z': _P('Hover law vertical velocity damping [N s/m]', 1e-6, 1e3),
    'hover_law.i_limit_n': _P('Hover law |integral contribution| bound (anti-windup) [N]',
                              0.0, 100.0),
    'hover_law.kp_xy': _P('Hover law tilt per metre of position error [rad/m]', 0.0, 10.0),
    'hover_law.kd_xy': _P('Hover law tilt per m/s of velocity [rad s/m]', 0.0, 10.0),
    'hover_law.k_swing_rate': _P('Hover law swing-rate damping [rad per rad/s]', -10.0, 10.0),
    'hover_law.k_swing_angle': _P('Hover law swing-angle phase lead [rad per rad]',
                                  -10.0, 10.0),
    'hover_law.max_angle_rad': _P('Hover law tilt bound (bounds.angle_max_rad also applies) '
                                  '[rad]', 1e-4, 1.5708),
    # mission.yaml, mission
    'mission.hover_height_m': _P('Take-off altitude above flight.ground_z_m [m]', 0.01, 100.0),
    'mission.altitude_tolerance_m': _P('Take-off complete within this of the hover altitude '
                                       '[m]', 1e-3, 10.0),
    'mission.free_swing_rad': _P('Load hangs free: cable angle from vertical below this '
                                 '[rad]', 1e-4, 1.5708),
    'mission.free_hold_s': _P('Hangs-free conditions must hold this long [s]', 0.0, 600.0),
    'mission.cable_taut_ratio': _P('Taut cable: measured quad-load distance >= ratio * '
                                   'cable length', 0.01, 1.0),
    'mission.takeoff_timeout_s': _P('Land if the take-off has not completed by then [s]',
                                    0.1, 3600.0),
    'mission.drone_timeout_s': _P('Wait this long for drone/arm, drone/disarm, drone/kill '
                                  '[s]', 0.01, 120.0),
    'mission.heartbeat_hz': _P('mission/heartbeat rate; the controller stops commanding when '
                               'it goes silent [Hz]', 0.5, 1000.0),
    'mission.disarm_floor_m': _P('An unsigned disarm report in flight is believed only with the '
                                 'quadrotor this close to the floor [m]', 1e-3, 10.0),
    'mission.update_hz': _P('State machine update and freshness check rate [Hz]', 1.0, 1000.0),
    'mission.battery.min_start_pct': _P('Refuse init and takeoff below this remaining charge '
                                        '(drone/status battery_pct; 0 = no check) [%]',
                                        0.0, 100.0),
    'mission.battery.land_pct': _P('Land once the charge stays below this for '
                                   'mission.battery.low_for_s (0 = no check) [%]', 0.0, 100.0),
    'mission.battery.low_for_s': _P('How long the charge or the cell voltage must stay below '
                                    'its landing limit [s]', 0.0, 600.0),
    'mission.battery.cells': _P('Cells in series of the pack, for the per-cell voltage checks '
                                '(drone/status battery_v; 0 = no voltage checks)', 0, 14,
                                kind='integer'),
    'mission.battery.min_start_cell_v': _P('Refuse init and takeoff below this voltage per '
                                           'cell (0 = no check) [V]', 0.0, 4.45),
    'mission.battery.land_cell_v': _P('Land once the voltage per cell stays below this for '
                                      'mission.battery.low_for_s (0 = no check) [V]',
                                      0.0, 4.45),
    'mission.telemetry_source': _P('Telemetry freshness from drone/status attitude_age_s '
                                   '(status) or from the drone/attitude stream (stream)',
                                   choices=('status', 'stream'), read_only=True),
    'plan.waypoints_m': _P('Flight plan waypoints as flattened x, y, z triples, world frame '
                           '[m]', kind='double_array'),
    'plan.dwell_s': _P('Settled time at each waypoint (1 value for all, or 1 per waypoint) '
                       '[s]', kind='double_array'),
    'plan.position_tolerance_m': _P('Waypoint arrival radius [m]', 1e-3, 10.0),
    'plan.swing_threshold_rad': _P('Arrival: cable angle from vertical below this for the '
                                   'dwell [rad]', 1e-4, 1.5708),
    'plan.land_at_end': _P('Land after the last waypoint instead of holding it'),
    'geofence.min_m': _P('Geofence minimum corner, world frame [m]', kind='double_array'),
    'geofence.max_m': _P('Geofence maximum corner, world frame [m]', kind='double_array'),
    'geofence.breach_margin_m': _P('Land when the vehicle is this far outside the fence [m]',
                                   0.0, 100.0),
}

_TYPES = {
    'bool': Parameter.Type.BOOL, 'integer': Parameter.Type.INTEGER,
    'double': Parameter.Type.DOUBLE, 'string': Parameter.Type.STRING,
    'bool_array': Parameter.Type.BOOL_ARRAY, 'integer_array': Parameter.Type.INTEGER_ARRAY,
    'double_array': Parameter.Type.DOUBLE_ARRAY, 'string_array': Parameter.Type.STRING_ARRAY,
}


def load_defaults(sources: Iterable[Tuple[str, str]], prefixes: Sequence[str],
                  config_dir: Optional[str] = None) -> Dict[str, object]:
    """Flat defaults from the package's parameter files.

    Args:
        sources: (file name in the config folder, node section) pairs, in load order; each
            file contributes its ``/**`` block and that section.
        prefixes: Keep keys equal to an entry, or starting with an entry that ends in '.'
            or '_' (a group of keys such as ``diagnostics.rate_``).
        config_dir: Folder of the files (default: installed share/ or the source tree).
    """
    d = config_dir or default_config_dir()
    out: Dict[str, object] = {}
    for name, section in sources:
        out.update(load_param_files([os.path.join(d, name)], node=section))
    return {k: _numbers(v) for k, v in out.items()
            if any(k == p or (p[-1] in '._' and k.startswith(p)) for p in prefixes)}


def _numbers(value):
    """Strings that rcl would read as doubles (``1.0e4``) as floats, also inside lists."""
    if isinstance(value, str) and _FLOAT.match(value.strip()):
        return float(value)
    if isinstance(value, list):
        return [_numbers(v) for v in value]
    return value


def _infer(name: str, value, spec: Optional[ParamSpec]) -> Parameter.Type:
    if spec is not None and spec.kind is not None:
        return _TYPES[spec.kind]
    if isinstance(value, bool):
        return Parameter.Type.BOOL
    if isinstance(value, int):
        return Parameter.Type.INTEGER
    if isinstance(value, float):
        return Parameter.Type.DOUBLE
    if isinstance(value, str):
        return Parameter.Type.STRING
    if isinstance(value, (list, tuple, array)):
        items = list(value)
        if not items:
            raise ParameterError(f'{name}: empty list default needs a kind in PARAMETERS')
        if all(isinstance(v, bool) for v in items):
            return Parameter.Type.BOOL_ARRAY
        if all(isinstance(v, str) for v in items):
            return Parameter.Type.STRING_ARRAY
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
            # Numbers in a list are vectors and weights: ints there are floats written short.
            return Parameter.Type.DOUBLE_ARRAY
    raise ParameterError(f'{name}: cannot infer a parameter type from {value!r}')


def _coerce(name: str, value, ptype: Parameter.Type):
    """``value`` as ``ptype``; ints widen to doubles; anything else must already match."""
    T = Parameter.Type
    try:
        if ptype == T.DOUBLE and isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if ptype == T.DOUBLE_ARRAY and isinstance(value, (list, tuple, array)):
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                return [float(v) for v in value]
        if ptype == T.INTEGER_ARRAY and isinstance(value, (list, tuple, array)):
            if all(isinstance(v, int) and not isinstance(v, bool) for v in value):
                return [int(v) for v in value]
        if ptype in (T.BOOL_ARRAY, T.STRING_ARRAY) and isinstance(value, (list, tuple)):
            return list(value)
        if ptype == T.INTEGER and isinstance(value, float) and value.is_integer():
            return int(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'{name}: cannot convert {value!r} to {ptype.name}') from exc
    return value


def _descriptor(name: str, ptype: Parameter.Type, spec: Optional[ParamSpec]):
    spec = spec or ParamSpec('(no description: add it to slungload_ros/nodes/params.py)')
    d = ParameterDescriptor(name=name, type=ptype.value, description=spec.description,
                            read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.lo is not None or spec.hi is not None:
        lo = -_BIG if spec.lo is None else spec.lo
        hi = _BIG if spec.hi is None else spec.hi
        if ptype == Parameter.Type.DOUBLE:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
        elif ptype == Parameter.Type.INTEGER:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


def declare_flat(node, defaults: Dict[str, object],
                 table: Optional[Dict[str, ParamSpec]] = None) -> Dict[str, object]:
    """Declare every key of ``defaults`` on ``node`` and return the current values.

    Args:
        node: The rclpy node.
        defaults: Flat dotted names to default values (from :func:`load_defaults`).
        table: Descriptions (default :data:`PARAMETERS`).

    Returns:
        Flat dict of the values in force (overrides applied), arrays as lists.

    Raises:
        ParameterError: a value has the wrong type, is out of range or a string is not one
            of the allowed choices (the message names the parameter).
    """
    table = PARAMETERS if table is None else table
    # rclpy keeps the --params-file / -p values here until each name is declared.
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    for name, default in defaults.items():
        spec = table.get(name)
        ptype = _infer(name, default, spec)
        value = _coerce(name, default, ptype)
        if name in overrides:
            value = _coerce(name, to_python(overrides[name].value), ptype)
        if spec is not None and spec.choices and value not in spec.choices:
            raise ParameterError(f'{name}: expected one of {", ".join(spec.choices)}, '
                                 f'got {value!r}')
        try:
            node.declare_parameter(name, value, _descriptor(name, ptype, spec),
                                   ignore_override=True)
        except Exception as exc:  # noqa: BLE001 - rclpy raises several unrelated types here.
            raise ParameterError(f'{name}: {exc}') from exc
    return current_values(node, defaults.keys())


def to_python(value):
    """A parameter value as plain Python: arrays (array.array, numpy) become lists."""
    if isinstance(value, array):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return list(value)
    if hasattr(value, 'tolist') and not isinstance(value, (str, bytes)):
        return value.tolist()
    return value


def current_values(node, names: Iterable[str]) -> Dict[str, object]:
    """The node's values of ``names`` as a flat dict of plain Python values."""
    return {n: to_python(node.get_parameter(n).value) for n in names}


def parameter_value_to_python(pv: ParameterValue):
    """An ``rcl_interfaces/ParameterValue`` message as a plain Python value (lists for
    arrays, None for NOT_SET)."""
    t = pv.type
    if t == ParameterType.PARAMETER_BOOL:
        return bool(pv.bool_value)
    if t == ParameterType.PARAMETER_INTEGER:
        return int(pv.integer_value)
    if t == ParameterType.PARAMETER_DOUBLE:
        return float(pv.double_value)
    if t == ParameterType.PARAMETER_STRING:
        return str(pv.string_value)
    if t == ParameterType.PARAMETER_BYTE_ARRAY:
        return [bytes(b) if not isinstance(b, int) else b for b in pv.byte_array_value]
    if t == ParameterType.PARAMETER_BOOL_ARRAY:
        return [bool(v) for v in pv.bool_array_value]
    if t == ParameterType.PARAMETER_INTEGER_ARRAY:
        return [int(v) for v in pv.integer_array_value]
    if t == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(v) for v in pv.double_array_value]
    if t == ParameterType.PARAMETER_STRING_ARRAY:
        return [str(v) for v in pv.string_array_value]
    return None


def reject_runtime_changes(node, names: Iterable[str], dynamic_prefixes: Sequence[str] = (),
                           static: Iterable[str] = ()):
    """Refuse ``ros2 param set`` on ``names`` (they are read once at start-up), except
    names under ``dynamic_prefixes`` that are not in ``static``; the refusal says to restart
    the node."""
    static = set(static)
    fixed = {n for n in names
             if n in static or not any(n.startswith(p) for p in dynamic_prefixes)}

    def check(params):
        for prm in params:
            if prm.name in fixed:
                return SetParametersResult(
                    successful=False,
                    reason=f'{prm.name} is read at start-up; restart {node.get_name()} with '
                           f'the new value (--ros-args -p {prm.name}:=...)')
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(check)
    return check
