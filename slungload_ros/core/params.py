"""Parameters of the vehicle, the estimator and the controllers, read from ROS 2 YAML files.

The files in ``config/`` are ordinary ROS 2 parameter files (``node: ros__parameters: ...``, with
shared values under ``/**``). The core reads them without ROS: nested keys are flattened to the
dotted names a node declares (``vehicle.mass_quad_kg``), so the nodes and ``slungload evaluate``
see exactly the same numbers.
"""

from dataclasses import dataclass, field
import os
from typing import Dict, Iterable, Optional, Sequence, Tuple

import numpy as np

from ..params.schema import default_of, flatten, read_yaml_mapping
from .errors import ParameterError
from .swing_bias import SwingBiasParams
from .thrust_map import ThrustMap

__all__ = [
    'AttitudeModel', 'VehicleParams', 'EstimatorParams', 'ControllerParams', 'SolverParams',
    'load_param_files', 'flatten', 'default_config_dir', 'default_config_files',
    'coerce_value', 'checked_float',
]

CONFIG_FILES = ('vehicle.yaml', 'estimator.yaml', 'controller.yaml', 'evaluate.yaml')


def default_config_dir() -> str:
    """Where the default parameter files are.

    In order: the ament index (a colcon or apt install, or AMENT_PREFIX_PATH set), the
    ``share/slungload_ros/config`` of the running Python's prefix (a pip install into a venv,
    where nothing sets AMENT_PREFIX_PATH), then the ``config/`` folder of a source checkout.
    """
    try:
        from ament_index_python.packages import get_package_share_directory
        share = get_package_share_directory('slungload_ros')
        path = os.path.join(share, 'config')
        if os.path.isdir(path):
            return path
    except Exception:  # noqa: BLE001 - any ament failure means "not installed", fall back.
        pass
    import sys
    prefixed = os.path.join(sys.prefix, 'share', 'slungload_ros', 'config')
    if os.path.isdir(prefixed):
        return prefixed
    here = os.path.dirname(os.path.abspath(__file__))
    src = os.path.normpath(os.path.join(here, '..', '..', 'config'))
    if os.path.isdir(src):
        return src
    raise ParameterError('config: no installed share/slungload_ros/config and no source '
                         'config/ folder; set AMENT_PREFIX_PATH to the install prefix')


def default_config_files(names: Sequence[str] = CONFIG_FILES) -> list:
    """Paths of the default parameter files, in load order."""
    d = default_config_dir()
    return [os.path.join(d, n) for n in names]


def load_param_files(paths: Iterable[str], node: Optional[str] = None) -> Dict[str, object]:
    """Read ROS 2 parameter files into one flat dict.

    Args:
        paths: Files, later ones overriding earlier ones.
        node: Only take ``/**`` and this node's section; None takes every section.

    Raises:
        ParameterError: unreadable file, or a file that is not a ROS 2 parameter file.
    """
    out: Dict[str, object] = {}
    for path in paths:
        doc = read_yaml_mapping(path)
        sections = sorted(doc.items(), key=lambda kv: kv[0] != '/**')
        for name, body in sections:
            if node is not None and name not in ('/**', node, '/' + node):
                continue
            if not isinstance(body, dict) or 'ros__parameters' not in body:
                raise ParameterError(f'{path}: section {name!r} has no ros__parameters')
            out.update(flatten(body['ros__parameters'] or {}))
    return out


def coerce_value(key: str, value, kind: type):
    """``value`` as ``kind`` (bool accepts 'true'/'false'/'1'/'0'/'yes'/'no').

    Raises:
        ParameterError: naming ``key`` when the value does not convert.
    """
    try:
        if kind is bool:
            if isinstance(value, str):
                if value.lower() in ('true', '1', 'yes'):
                    return True
                if value.lower() in ('false', '0', 'no'):
                    return False
                raise ValueError(value)
            return bool(value)
        return kind(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{key}: expected {kind.__name__}, got {value!r}') from None


def _get(p: dict, key: str, default=None):
    # The schema holds every default once; ``default`` is only for keys it does not know.
    if key in p:
        return p[key]
    from ..params.schema import load_schema
    defs = load_schema().defs
    if key in defs:
        return defs[key].default
    if default is None:
        raise ParameterError(f'{key}: missing parameter')
    return default


def checked_float(key: str, raw, lo: Optional[float] = None, hi: Optional[float] = None,
                  strict_lo: bool = False) -> float:
    """``raw`` as a finite float in ``[lo, hi]`` (``(lo, hi]`` when ``strict_lo``).

    The one check of a numeric parameter; the readers differ only in where ``raw`` comes
    from (:func:`_float`: the schema's default; the flight laws and the mission: their
    dataclass defaults).

    Args:
        key: Dotted parameter name, for the message.
        raw: The value as read (a number or a numeric string).
        lo: Lower bound, None for none (in the parameter's unit).
        hi: Upper bound, None for none (in the parameter's unit).
        strict_lo: Whether ``lo`` itself is excluded.

    Raises:
        ParameterError: Naming ``key``: not a number, not finite, or out of bounds.
    """
    try:
        v = float(raw)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'{key}: expected a number, got {raw!r}') from exc
    if not np.isfinite(v):
        raise ParameterError(f'{key}: must be finite, got {v}')
    if lo is not None and (v < lo or (strict_lo and v == lo)):
        raise ParameterError(f'{key}: must be {">" if strict_lo else ">="} {lo}, got {v}')
    if hi is not None and v > hi:
        raise ParameterError(f'{key}: must be <= {hi}, got {v}')
    return v


def _float(p: dict, key: str, default=None, lo=None, hi=None, strict_lo=False) -> float:
    # The value of ``key`` (else its schema default) through :func:`checked_float`.
    return checked_float(key, _get(p, key, default), lo, hi, strict_lo)


def _vector(p: dict, key: str, n: int, default=None) -> np.ndarray:
    raw = _get(p, key, default)
    try:
        v = np.asarray(raw, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f'{key}: expected a list of numbers, got {raw!r}') from exc
    if v.shape != (n,):
        raise ParameterError(f'{key}: expected {n} values (shape ({n},)), got shape {v.shape}')
    if not np.all(np.isfinite(v)):
        raise ParameterError(f'{key}: values must be finite')
    return v


def _weights(p: dict, key: str, n: int, default=None, positive=False) -> np.ndarray:
    """A diagonal weight given as its n diagonal entries, or a full n x n matrix (row-major)."""
    raw = np.asarray(_get(p, key, default), dtype=float).reshape(-1)
    if raw.shape == (n,):
        m = np.diag(raw)
    elif raw.shape == (n * n,):
        m = raw.reshape(n, n)
        if not np.allclose(m, m.T):
            raise ParameterError(f'{key}: matrix ({n}, {n}) is not symmetric')
    else:
        raise ParameterError(
            f'{key}: expected {n} diagonal entries or {n * n} matrix entries, got {raw.shape}')
    eig = np.linalg.eigvalsh(m)
    if eig.min() < -1e-12 or (positive and eig.min() <= 0):
        kind = 'positive definite' if positive else 'positive semidefinite'
        raise ParameterError(f'{key}: must be {kind}, smallest eigenvalue {eig.min():.3g}')
    return m


@dataclass(frozen=True)
class AttitudeModel:
    """Identified closed-loop attitude subsystem (Eq. 2-25 to 2-27), continuous time.

    ``x' = A x + B ref``, ``angle = C x``; ``K`` is the innovation gain of the identified
    innovation form (kept for reference, not used by the simulator).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray

    @classmethod
    def from_params(cls, p: dict, prefix: str) -> 'AttitudeModel':
        A = _vector(p, prefix + 'a', 4).reshape(2, 2)
        if np.any(np.linalg.eigvals(A).real >= 0):
            raise ParameterError(f'{prefix}a: identified closed loop must be stable, '
                                 f'eigenvalues {np.linalg.eigvals(A)}')
        return cls(A, _vector(p, prefix + 'b', 2), _vector(p, prefix + 'c', 2),
                   _vector(p, prefix + 'k', 2))

    @property
    def dc_gain(self) -> float:
        """Steady-state angle per unit reference: -C A^-1 B."""
        return float(-self.C @ np.linalg.solve(self.A, self.B))


@dataclass(frozen=True)
class VehicleParams:
    """Quadrotor, load and limits (Sec. 2-2, 3-4-2, 4-1-1).

    Attributes:
        m_q: Quadrotor mass [kg].
        m_l: Load mass [kg].
        l: Cable length [m].
        g: Gravity [m/s^2].
        yaw: Held heading [rad] (psi_0, ENU).
        roll, pitch: Identified closed-loop attitude models (Eq. 2-26, 2-27).
        f_min, f_max: Collective thrust limits [N].
        angle_max: Bound on |phi_ref| and |theta_ref| [rad].
        thrust_map: Newton-to-autopilot map (Eq. 4-1).
    """

    m_q: float = default_of('vehicle.mass_quad_kg')
    m_l: float = default_of('vehicle.mass_load_kg')
    l: float = default_of('vehicle.cable_length_m')
    g: float = default_of('vehicle.gravity_mps2')
    yaw: float = default_of('vehicle.yaw_rad')
    roll: AttitudeModel = None
    pitch: AttitudeModel = None
    f_min: float = default_of('bounds.thrust_min_n')
    f_max: float = default_of('bounds.thrust_max_n')
    angle_max: float = default_of('bounds.angle_max_rad')
    thrust_map: ThrustMap = field(default_factory=ThrustMap)

    @property
    def f_eq(self) -> float:
        """Hover thrust (m_Q + m_L) g [N]."""
        return (self.m_q + self.m_l) * self.g

    @property
    def u_eq(self) -> np.ndarray:
        """Hover input [f, phi_ref, theta_ref] (Sec. 2-4)."""
        return np.array([self.f_eq, 0.0, 0.0])

    @property
    def u_min(self) -> np.ndarray:
        """Lower input bound in absolute units (Eq. 3-13)."""
        return np.array([self.f_min, -self.angle_max, -self.angle_max])

    @property
    def u_max(self) -> np.ndarray:
        """Upper input bound in absolute units (Eq. 3-13)."""
        return np.array([self.f_max, self.angle_max, self.angle_max])

    @property
    def pendulum_frequency(self) -> float:
        """sqrt(g (m_Q + m_L) / (m_Q l)) [rad/s], the swing pair of the linear model."""
        return float(np.sqrt(self.g * (self.m_q + self.m_l) / (self.m_q * self.l)))

    def with_masses(self, m_q: float = None, m_l: float = None) -> 'VehicleParams':
        """A copy with other masses (for a mass-mismatched plant)."""
        import dataclasses
        return dataclasses.replace(self, m_q=self.m_q if m_q is None else m_q,
                                   m_l=self.m_l if m_l is None else m_l)

    def with_load(self, m_l: float, l: float) -> 'VehicleParams':
        """A copy carrying another load (an identified one, core/load_id.py).

        Raises:
            ParameterError: A mass or length that is not finite and positive, or a hover
                thrust outside the thrust bounds.
        """
        import dataclasses
        m_l = checked_float('load mass', m_l, 0.0, strict_lo=True)
        l = checked_float('cable length', l, 0.0, strict_lo=True)
        f_eq = (self.m_q + m_l) * self.g
        if not self.f_min < f_eq < self.f_max:
            raise ParameterError(f'load {m_l:.3f} kg: hover thrust {f_eq:.3f} N is outside '
                                 f'[{self.f_min}, {self.f_max}] N')
        return dataclasses.replace(self, m_l=m_l, l=l)

    @classmethod
    def from_params(cls, p: dict) -> 'VehicleParams':
        m_q = _float(p, 'vehicle.mass_quad_kg', lo=0.0, strict_lo=True)
        m_l = _float(p, 'vehicle.mass_load_kg', lo=0.0, strict_lo=True)
        length = _float(p, 'vehicle.cable_length_m', lo=0.0, strict_lo=True)
        g = _float(p, 'vehicle.gravity_mps2', lo=0.0, strict_lo=True)
        f_min = _float(p, 'bounds.thrust_min_n', lo=0.0)
        f_max = _float(p, 'bounds.thrust_max_n', lo=0.0)
        if not f_max > f_min:
            raise ParameterError(f'bounds.thrust_max_n: inverted bound, max {f_max} <= '
                                 f'min {f_min} (bounds.thrust_min_n)')
        if not f_min < (m_q + m_l) * g < f_max:
            raise ParameterError(f'bounds.thrust_*_n: hover thrust {(m_q + m_l) * g:.3f} N '
                                 f'is outside [{f_min}, {f_max}]')
        angle = _float(p, 'bounds.angle_max_rad', lo=0.0, hi=np.pi / 2, strict_lo=True)
        return cls(m_q=m_q, m_l=m_l, l=length, g=g,
                   yaw=_float(p, 'vehicle.yaw_rad'),
                   roll=AttitudeModel.from_params(p, 'attitude.roll.'),
                   pitch=AttitudeModel.from_params(p, 'attitude.pitch.'),
                   f_min=f_min, f_max=f_max, angle_max=angle,
                   thrust_map=ThrustMap.from_params(p))


@dataclass(frozen=True)
class EstimatorParams:
    """Dual-rate Kalman filter tuning (Sec. 3-2).

    Attributes:
        Q: Process noise covariance of the 14 model states.
        R: Measurement noise covariance of the 7 outputs.
        P0: Initial covariance (scalar times identity in the thesis).
        Qd: Process noise of the 3 input-disturbance states (MPC-du mode).
        swing_bias: How the bias of the measured swing angles is learned
            (:mod:`slungload_ros.core.swing_bias`).
        gain: 'time_varying' (Eq. 3-3 to 3-5 every step) or 'steady_state'.
        max_age_s: Measurements older than this (w.r.t. the filter clock) are rejected.
        mocap_every: Control steps per mocap frame (rates.control_hz / rates.mocap_hz), the
            period of the measurement pattern the steady-state gains are computed for.
        measured_age_s: An estimate whose newest motion-capture correction is at most this
            old is 'measured'; older, it is 'predicting' [s].
        max_prediction_s: Past this without a motion-capture correction the estimate is
            'lost': it no longer claims to know where the vehicle is [s].
        gate_chi2: Chi-square threshold (3 degrees of freedom) of the innovation gate on the
            measured quadrotor position; 0 turns the gate off [-].
        gate_sigma_m: Standard deviation per axis of a position innovation right after a
            correction (marker noise plus one frame of model error) [m].
        gate_accel_mps2: Unmodelled acceleration that widens the gate with the time t since
            the last correction: sigma(t) = hypot(gate_sigma_m, gate_accel_mps2 t^2 / 2)
            [m/s^2].
    """

    Q: np.ndarray
    R: np.ndarray
    P0: float = default_of('estimator.p0')
    Qd: np.ndarray = None
    swing_bias: SwingBiasParams = field(default_factory=SwingBiasParams)
    gain: str = default_of('estimator.gain')
    max_age_s: float = default_of('estimator.max_age_s')
    mocap_every: int = 2
    measured_age_s: float = default_of('estimator.measured_age_s')
    max_prediction_s: float = default_of('estimator.max_prediction_s')
    gate_chi2: float = default_of('estimator.gate_chi2')
    gate_sigma_m: float = default_of('estimator.gate_sigma_m')
    gate_accel_mps2: float = default_of('estimator.gate_accel_mps2')

    @classmethod
    def from_params(cls, p: dict) -> 'EstimatorParams':
        gain = str(_get(p, 'estimator.gain'))
        if gain not in ('time_varying', 'steady_state'):
            raise ParameterError(f'estimator.gain: expected time_varying or steady_state, '
                                 f'got {gain!r}')
        return cls(Q=_weights(p, 'estimator.q_diag', 14),
                   R=_weights(p, 'estimator.r_diag', 7, positive=True),
                   P0=_float(p, 'estimator.p0', lo=0.0, strict_lo=True),
                   Qd=_weights(p, 'estimator.qd_diag', 3),
                   swing_bias=SwingBiasParams.from_params(p),
                   gain=gain,
                   max_age_s=_float(p, 'estimator.max_age_s', lo=0.0, strict_lo=True),
                   mocap_every=max(1, int(round(rates(p)[0] / rates(p)[1]))),
                   measured_age_s=_float(p, 'estimator.measured_age_s', lo=0.0,
                                         strict_lo=True),
                   max_prediction_s=_float(p, 'estimator.max_prediction_s', lo=0.0,
                                           strict_lo=True),
                   gate_chi2=_float(p, 'estimator.gate_chi2', lo=0.0),
                   gate_sigma_m=_float(p, 'estimator.gate_sigma_m', lo=0.0,
                                       strict_lo=True),
                   gate_accel_mps2=_float(p, 'estimator.gate_accel_mps2', lo=0.0))

    def __post_init__(self):
        if self.measured_age_s > self.max_prediction_s:
            raise ParameterError(f'estimator.measured_age_s: {self.measured_age_s} s must not '
                                 f'exceed estimator.max_prediction_s {self.max_prediction_s} s')


@dataclass(frozen=True)
class SolverParams:
    """QP solver, its settings and the real-time budget of one solve.

    Attributes:
        qp: 'proxsuite' or 'active_set' (:mod:`slungload_ros.core.box_qp`, bounds only).
        eps_abs: ProxSuite's absolute tolerance.
        max_iter: Iteration limit (ProxSuite's, or the active-set updates).
        time_budget_ms: A solve over this CPU time is counted as an overrun [ms].
        warm_start: Start from the shifted previous solution.
    """

    eps_abs: float = default_of('solver.eps_abs')
    max_iter: int = default_of('solver.max_iter')
    time_budget_ms: float = default_of('solver.time_budget_ms')
    warm_start: bool = default_of('solver.warm_start')
    qp: str = default_of('solver.qp')

    @classmethod
    def from_params(cls, p: dict) -> 'SolverParams':
        return cls(eps_abs=_float(p, 'solver.eps_abs', lo=0.0, strict_lo=True),
                   max_iter=int(_float(p, 'solver.max_iter', lo=1)),
                   time_budget_ms=_float(p, 'solver.time_budget_ms', lo=0.0,
                                         strict_lo=True),
                   warm_start=bool(_get(p, 'solver.warm_start')),
                   qp=str(_get(p, 'solver.qp')))

    def __post_init__(self):
        if self.qp not in ('proxsuite', 'active_set'):
            raise ParameterError(f'solver.qp: proxsuite or active_set, got {self.qp!r}')


@dataclass(frozen=True)
class ControllerParams:
    """Weights, horizon and formulation (Sec. 3-3, 3-4, 3-6).

    Attributes:
        kind: 'lqi', 'mpc_i', 'mpc_du' or 'ltv_mpc'.
        feedback: 'error' (feed xi - xi_ref, Eq. 3-9) or 'position' (feed xi).
        Q: State weight (14 x 14): ``controller.q_diag`` for LQI and MPC-I,
            ``controller.mpc_du_q_diag`` for MPC-du. R: input weight (3 x 3). Qi: integral
            weight (3 x 3).
        Qu: Weight on the previous-input states of MPC-du (3 x 3).
        horizon: N, prediction steps.
        ts: Control period [s].
        discretisation: 'zoh' (exact, default) or 'euler' (the thesis's A = I + Ts Ac).
        du_constraint: MPC-du constraint handling: 'soft' (exact-penalty slack) or
            'first_step' (the thesis's relaxation of the first step).
        slack_weight: Exact-penalty weight rho on the slack (linear) of the soft variant.
        du_max: Optional slew bound on |du| per step (3 values, <= 0 means none).
        aggressive_angle_max: ltv_mpc's bound on |phi_ref|, |theta_ref| [rad]
            (``controller.aggressive.angle_max_rad``), in place of ``bounds.angle_max_rad``.
        swing_slack_weight: ltv_mpc's exact-penalty weight of the soft swing bound [1/rad].
        swing_margin: ltv_mpc's soft swing bound beyond the plan's [rad].
        planner: ltv_mpc's :class:`~slungload_ros.core.trajectory_planner.PlannerParams`
            (None for the other kinds, which need no CasADi).
    """

    kind: str = default_of('controller.type')
    feedback: str = default_of('controller.feedback')
    Q: np.ndarray = None
    R: np.ndarray = None
    Qi: np.ndarray = None
    Qu: np.ndarray = None
    horizon: int = default_of('controller.horizon')
    ts: float = 1.0 / default_of('rates.control_hz')
    discretisation: str = default_of('controller.discretisation')
    du_constraint: str = default_of('controller.du_constraint')
    slack_weight: float = default_of('controller.slack_weight')
    du_max: np.ndarray = None
    solver: SolverParams = field(default_factory=SolverParams)
    aggressive_angle_max: float = default_of('controller.aggressive.angle_max_rad')
    swing_slack_weight: float = default_of('controller.ltv.swing_slack_weight')
    swing_margin: float = default_of('controller.ltv.swing_margin_rad')
    planner: object = None

    @classmethod
    def from_params(cls, p: dict, kind: str = None, feedback: str = None) -> 'ControllerParams':
        kind = kind or str(_get(p, 'controller.type'))
        if kind not in ('lqi', 'mpc_i', 'mpc_du', 'ltv_mpc'):
            raise ParameterError(f'controller.type: expected lqi, mpc_i, mpc_du or ltv_mpc, '
                                 f'got {kind!r}')
        feedback = feedback or str(_get(p, 'controller.feedback'))
        if feedback not in ('error', 'position'):
            raise ParameterError(f'controller.feedback: expected error or position, '
                                 f'got {feedback!r}')
        horizon = _float(p, 'controller.horizon', lo=1)
        if horizon != int(horizon):
            raise ParameterError(f'controller.horizon: must be an integer >= 1, got {horizon}')
        disc = str(_get(p, 'controller.discretisation'))
        if disc not in ('zoh', 'euler'):
            raise ParameterError(f'controller.discretisation: expected zoh or euler, got {disc!r}')
        du_c = str(_get(p, 'controller.du_constraint'))
        if du_c not in ('soft', 'first_step'):
            raise ParameterError(f'controller.du_constraint: expected soft or first_step, '
                                 f'got {du_c!r}')
        du_max = _vector(p, 'controller.du_max', 3)
        planner = None
        if kind == 'ltv_mpc':
            # Imported here: only the LTV MPC needs CasADi.
            from .trajectory_planner import PlannerParams
            planner = PlannerParams.from_params(p)
        # Both state weights are checked, whichever this kind flies: a bad one in the file
        # is an error now, not when the controller type is changed.
        weights = {key: _weights(p, key, 14)
                   for key in ('controller.q_diag', 'controller.mpc_du_q_diag')}
        return cls(kind=kind, feedback=feedback,
                   Q=weights['controller.mpc_du_q_diag' if kind == 'mpc_du'
                             else 'controller.q_diag'],
                   R=_weights(p, 'controller.r_diag', 3, positive=True),
                   Qi=_weights(p, 'controller.qi_diag', 3),
                   Qu=_weights(p, 'controller.qu_diag', 3),
                   horizon=int(horizon),
                   ts=_float(p, 'rates.control_hz', lo=0.0, strict_lo=True) ** -1,
                   discretisation=disc, du_constraint=du_c,
                   slack_weight=_float(p, 'controller.slack_weight', lo=0.0,
                                       strict_lo=True),
                   du_max=du_max,
                   solver=SolverParams.from_params(p),
                   aggressive_angle_max=_float(p, 'controller.aggressive.angle_max_rad',
                                               lo=0.0, strict_lo=True),
                   swing_slack_weight=_float(p, 'controller.ltv.swing_slack_weight', lo=0.0,
                                             strict_lo=True),
                   swing_margin=_float(p, 'controller.ltv.swing_margin_rad', lo=0.0),
                   planner=planner)


def rates(p: dict) -> Tuple[float, float, float]:
    """(control_hz, mocap_hz, attitude_hz) from ``rates.*``."""
    return (_float(p, 'rates.control_hz', lo=0.0, strict_lo=True),
            _float(p, 'rates.mocap_hz', lo=0.0, strict_lo=True),
            _float(p, 'rates.attitude_hz', lo=0.0, strict_lo=True))
