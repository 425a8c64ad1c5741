"""Scenario options of the simulated world, read from flat ROS-style parameters (``sim.*``).

Every ``sim.*`` key is declared once, with its type, default, unit, range and meaning, in the
parameter schema (``params/schema/sim.yaml``): :meth:`SimScenario.from_params` checks each
value against it (an unknown ``sim.*`` key is an error naming the nearest known one, so a
typo cannot leave a default silently in place), the configuration dataclasses take their
defaults from it (:func:`~slungload_ros.params.config.schema_defaults`), the ``sim`` node
declares its ROS parameters from it, and ``params/schema/nodes.yaml`` says which keys the
running world takes at once (the disturbances; the others need a restart).

The gust model is a first-order Gauss-Markov (Ornstein-Uhlenbeck) force per axis and per body,
sampled exactly at the plant step ``dt``::

    F[k+1] = a F[k] + sqrt(1 - a^2) sigma w[k],   a = exp(-dt / tau),   w[k] ~ N(0, 1)

so its stationary standard deviation is ``sigma`` and its autocorrelation ``exp(-|t| / tau)``;
it starts at 0 and is seeded (``sim.gust.seed``), so a run is reproducible.
"""

from dataclasses import dataclass, field
import math
from typing import Any, Dict, FrozenSet, Mapping, Tuple

import numpy as np

from ..core.errors import ParameterError
from ..links.faults import FaultConfig
from ..params.config import schema_defaults, schema_kwargs
from ..params.schema import ParamDef, defaults_of, load_schema, nearest
from .mavlink_vehicle import MavlinkVehicleConfig
from .natnet_server import NatNetServerConfig
from .plant import PlantConfig

__all__ = ['FAULT_LINKS', 'FAILSAFE_ACTIONS', 'MAX_MOCAP_HZ', 'GustConfig', 'FailsafeConfig',
           'SimScenario', 'GustModel', 'live_keys']

#: Links with their own fault model: vehicle -> ground (telemetry, ACKs), ground -> vehicle
#: (setpoints, commands), and NatNet frames (server -> client, data channel only).
FAULT_LINKS = ('mavlink_tx', 'mavlink_rx', 'natnet')
FAILSAFE_ACTIONS: Tuple[str, ...] = load_schema().defs['sim.failsafe.action'].choices
#: Highest mocap frame rate [Hz]: the upper bound of ``sim.natnet.rate_hz``.
MAX_MOCAP_HZ: float = load_schema().defs['sim.natnet.rate_hz'].hi


def live_keys() -> FrozenSet[str]:
    """The ``sim.*`` keys the running world takes at once (the ``sim`` node's dynamic keys)."""
    return load_schema().node('sim').dynamic


def _definition(key: str) -> ParamDef:
    """The schema entry of the simulator key ``key``.

    Raises:
        ParameterError: ``key`` is no ``sim.*`` key of the schema (naming the nearest one).
    """
    defs = load_schema().defs
    if key.startswith('sim.') and key in defs:
        return defs[key]
    near = nearest(key, [k for k in defs if k.startswith('sim.')])
    raise ParameterError(f'{key}: unknown simulator parameter'
                         + (f' (nearest known: {near})' if near else ''))


@dataclass(frozen=True)
@schema_defaults('sim.gust.')
class GustConfig:
    """Gauss-Markov gust forces (see the module docstring).

    Attributes:
        std_quad_n, std_load_n: Stationary std per ENU axis on each body [N], shape (3,).
        tau_s: Correlation time [s].
        seed: Random seed.
    """

    std_quad_n: Tuple[float, float, float]
    std_load_n: Tuple[float, float, float]
    tau_s: float
    seed: int

    @property
    def enabled(self) -> bool:
        """True when any gust std is positive."""
        return any(v > 0.0 for v in self.std_quad_n + self.std_load_n)


@dataclass(frozen=True)
@schema_defaults('sim.failsafe.')
class FailsafeConfig:
    """Offboard-loss failsafe of the simulated autopilot.

    Attributes:
        setpoint_timeout_s: Armed and in offboard without a setpoint this long triggers it [s].
        action: 'land' or 'level_descend'.
        land_speed_mps: Descent speed of 'land' [m/s].
        land_kp: Thrust per vertical speed error [N/(m/s)].
        land_ki: Thrust per integrated vertical speed error [N/m].
        descend_thrust_fraction: 'level_descend' thrust / nominal hover thrust.
        disarm_delay_s: 'land' disarms after standing on the ground this long [s].
    """

    setpoint_timeout_s: float
    action: str
    land_speed_mps: float
    land_kp: float
    land_ki: float
    descend_thrust_fraction: float
    disarm_delay_s: float


@dataclass(frozen=True)
@schema_defaults('sim.', keys={
    'battery_start_pct': 'sim.battery.start_pct',
    'battery_drain_pct_per_s': 'sim.battery.drain_pct_per_s',
    'battery_cells': 'sim.battery.cells', 'battery_report_pct': 'sim.battery.report_pct',
    'trace_max_samples': 'sim.trace.max_samples',
    'max_catchup_s': 'sim.realtime.max_catchup_s'})
class SimScenario:
    """Everything the simulated world is set up with, except the vehicle parameters.

    Attributes:
        rate_hz: Loop and integration rate [Hz].
        ground_truth_rate_hz: Ground-truth callback rate [Hz].
        plant: Ground plane and contact heights.
        start_airborne: Start in the air (held until armed and offboard) or on the ground.
        start_xy_m: Rest position on the ground [m], shape (2,).
        start_position_m: Airborne start position of the quadrotor [m], shape (3,).
        initial_theta_l_rad, initial_phi_l_rad: Airborne start swing [rad].
        mass_mismatch: Fraction added to m_Q in the plant.
        attitude_bias_rad: Roll, pitch bias [rad], shape (2,).
        pivot_offset_m: Suspension point offset, body FLU [m], shape (3,).
        force_quad_n, force_load_n: Constant external forces, ENU [N], shape (3,).
        gust: Gust model.
        failsafe: Offboard-loss failsafe.
        battery_start_pct: Charge reported at start [%]; negative: unknown.
        battery_drain_pct_per_s: Charge used per second of motors running [%/s].
        battery_cells: LiPo cells in series (0: no voltage reported). The voltage is the
            resting voltage of the charge (``sim.battery.LIPO_REST_CELL_V``); the sag under load
            is not modelled.
        battery_report_pct: Report the charge, not only the voltage.
        trace_max_samples: Latency-trace ring size.
        max_catchup_s: Behind by more than this, the loop re-anchors its clock [s].
        mavlink: Simulated MAVLink vehicle (ports, profile ...).
        natnet: Simulated NatNet server (ports, version, rate, noise ...).
        faults: Fault model per link (:data:`FAULT_LINKS`).
    """

    rate_hz: float
    ground_truth_rate_hz: float
    plant: PlantConfig = PlantConfig()
    start_airborne: bool
    start_xy_m: Tuple[float, float]
    start_position_m: Tuple[float, float, float]
    initial_theta_l_rad: float
    initial_phi_l_rad: float
    mass_mismatch: float
    attitude_bias_rad: Tuple[float, float]
    pivot_offset_m: Tuple[float, float, float]
    force_quad_n: Tuple[float, float, float]
    force_load_n: Tuple[float, float, float]
    gust: GustConfig = GustConfig()
    failsafe: FailsafeConfig = FailsafeConfig()
    battery_start_pct: float
    battery_drain_pct_per_s: float
    battery_cells: int
    battery_report_pct: bool
    trace_max_samples: int
    max_catchup_s: float
    mavlink: MavlinkVehicleConfig = MavlinkVehicleConfig()
    natnet: NatNetServerConfig = NatNetServerConfig()
    faults: Mapping[str, FaultConfig] = field(
        default_factory=lambda: {link: FaultConfig() for link in FAULT_LINKS})

    @property
    def dt(self) -> float:
        """Integration step [s]."""
        return 1.0 / self.rate_hz

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> 'SimScenario':
        """Build from flat parameters; keys outside ``sim.`` are ignored.

        Raises:
            ParameterError: Naming the key that is unknown or has a bad value.
        """
        v = defaults_of('sim.')
        for key, value in p.items():
            if key.startswith('sim.'):
                v[key] = _definition(key).check(value)
        mav = MavlinkVehicleConfig.from_params(
            {k: val for k, val in v.items() if k.startswith('sim.mavlink.')}, 'sim.mavlink.')
        natnet = _natnet(v)
        faults = {}
        for link in FAULT_LINKS:
            pre = f'sim.faults.{link}.'
            faults[link] = FaultConfig.from_params(
                {k: val for k, val in v.items() if k.startswith(pre)}, pre)
        rate = v['sim.rate_hz']
        if v['sim.ground_truth_rate_hz'] > rate:
            raise ParameterError(f'sim.ground_truth_rate_hz: must not exceed sim.rate_hz '
                                 f'({rate:g} Hz), got {v["sim.ground_truth_rate_hz"]}')
        if natnet.rate_hz > rate:
            raise ParameterError(f'sim.natnet.rate_hz: must not exceed sim.rate_hz '
                                 f'({rate:g} Hz), got {natnet.rate_hz}')
        return cls(plant=PlantConfig(**schema_kwargs(PlantConfig, v)),
                   gust=GustConfig(**schema_kwargs(GustConfig, v)),
                   failsafe=FailsafeConfig(**schema_kwargs(FailsafeConfig, v)),
                   mavlink=mav, natnet=natnet, faults=faults, **schema_kwargs(cls, v))

    @staticmethod
    def check_live(key: str, value: Any) -> Any:
        """Validate one new value of a live parameter (see :func:`live_keys`).

        Raises:
            ParameterError: If the key is unknown, not live, or the value is bad.
        """
        spec = _definition(key)
        if key not in live_keys():
            raise ParameterError(f'{key}: read at start only; restart the simulator to change '
                                 'it')
        return spec.check(value)


def _natnet(v: Dict[str, Any]) -> NatNetServerConfig:
    flat = {k: val for k, val in v.items() if k.startswith('sim.natnet.')}
    try:
        cfg = NatNetServerConfig.from_params(flat, prefix='sim.natnet.', strict=True)
    except ParameterError as exc:
        msg = str(exc)
        raise ParameterError(msg if msg.startswith('sim.') else 'sim.natnet.' + msg) from None
    names = [b.name for b in cfg.bodies]
    for needed in ('quad', 'load'):
        if needed not in names:
            raise ParameterError(f"sim.natnet.body_names: must include {needed!r}, got {names}")
    return cfg


class GustModel:
    """Seeded Gauss-Markov gust forces on the quadrotor and the load.

    Args:
        config: Stds, correlation time and seed.
        dt: Sample period [s] (the plant step).
    """

    def __init__(self, config: GustConfig, dt: float):
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self._a = math.exp(-dt / config.tau_s)
        self._b = math.sqrt(max(1.0 - self._a * self._a, 0.0))
        self._std = np.array(config.std_quad_n + config.std_load_n, dtype=float)
        self._f = np.zeros(6)

    @property
    def force_quad(self) -> np.ndarray:
        """Current gust force on the quadrotor, ENU [N]."""
        return self._f[0:3].copy()

    @property
    def force_load(self) -> np.ndarray:
        """Current gust force on the load, ENU [N]."""
        return self._f[3:6].copy()

    def step(self) -> None:
        """Advance the gust by one sample period."""
        self._f = self._a * self._f + self._b * self._std * self._rng.standard_normal(6)

    def samples(self, n: int) -> np.ndarray:
        """Advance n periods and return the forces, shape (n, 6): quad xyz then load xyz."""
        out = np.empty((n, 6))
        for i in range(n):
            self.step()
            out[i] = self._f
        return out
