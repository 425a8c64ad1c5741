"""Scenario options of the simulated world, read from flat ROS-style parameters (``sim.*``).

One table, :data:`SIM_PARAMETERS`, lists every key with its default, unit, range and meaning:
:meth:`SimScenario.from_params` reads it (unknown ``sim.*`` keys are an error, so a typo cannot
leave a default silently in place), the ``sim`` node declares its ROS parameters from it, and
``config/sim.yaml`` and ``msg_docs/sim.md`` repeat it. The MAVLink vehicle, NatNet server and
fault keys come from the dataclasses that use them (:class:`MavlinkVehicleConfig`,
:class:`NatNetServerConfig`, :class:`FaultConfig`), so their defaults are defined once.

The gust model is a first-order Gauss-Markov (Ornstein-Uhlenbeck) force per axis and per body,
sampled exactly at the plant step ``dt``::

    F[k+1] = a F[k] + sqrt(1 - a^2) sigma w[k],   a = exp(-dt / tau),   w[k] ~ N(0, 1)

so its stationary standard deviation is ``sigma`` and its autocorrelation ``exp(-|t| / tau)``;
it starts at 0 and is seeded (``sim.gust.seed``), so a run is reproducible.
"""

from dataclasses import MISSING, dataclass, field, fields
import math
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..core.errors import ParameterError
from ..links.faults import FaultConfig
from .mavlink_vehicle import MavlinkVehicleConfig
from .natnet_server import DEFAULT_BODIES, NatNetServerConfig
from .plant import PlantConfig

__all__ = ['ParamSpec', 'SIM_PARAMETERS', 'VEHICLE_PARAMETERS', 'FAULT_LINKS',
           'FAILSAFE_ACTIONS', 'MAX_MOCAP_HZ', 'GustConfig', 'FailsafeConfig', 'SimScenario',
           'GustModel', 'sim_parameter_defaults']

#: Links with their own fault model: vehicle -> ground (telemetry, ACKs), ground -> vehicle
#: (setpoints, commands), and NatNet frames (server -> client, data channel only).
FAULT_LINKS = ('mavlink_tx', 'mavlink_rx', 'natnet')
FAILSAFE_ACTIONS = ('land', 'level_descend')
MAX_MOCAP_HZ = 360.0


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its flat name, default (which also fixes its type), meaning and range.

    Attributes:
        name: Flat dotted name, as in the YAML file and the ROS node.
        default: Default value (bool, int, float, str or a non-empty list of one of these).
        description: Meaning and unit.
        lo, hi: Inclusive range of a number (or of each element of a number list); None = none.
        read_only: Fixed for the life of the node (ports and addresses).
        live: The running world takes a new value at once (disturbances); others need a restart.
    """

    name: str
    default: Any
    description: str
    lo: Optional[float] = None
    hi: Optional[float] = None
    read_only: bool = False
    live: bool = False


_OWN = (
    ParamSpec('sim.rate_hz', 1000.0, 'integration and loop rate [Hz]', 100.0, 2000.0),
    ParamSpec('sim.ground_truth_rate_hz', 100.0, 'ground-truth callback / topic rate [Hz]',
              1.0, 1000.0),
    ParamSpec('sim.ground_z_m', -0.5, 'ground plane height in the mocap (world ENU) frame [m]',
              -100.0, 100.0),
    ParamSpec('sim.quad_rest_height_m', 0.05,
              'height of the quadrotor reference point above the ground when landed [m]',
              1e-3, 1.0),
    ParamSpec('sim.load_rest_height_m', 0.0,
              'height of the load point above the ground when it lies there [m]', 0.0, 1.0),
    ParamSpec('sim.start_airborne', False,
              'start hovering at start_position_m with a taut cable (held until armed and '
              'offboard) instead of resting on the ground at start_xy_m'),
    ParamSpec('sim.start_xy_m', [0.0, 0.0], 'x, y where both bodies rest at start [m]',
              -100.0, 100.0),
    ParamSpec('sim.start_position_m', [0.0, 0.0, 1.0],
              'quadrotor position of an airborne start, ENU [m]', -100.0, 100.0),
    ParamSpec('sim.initial_theta_l_rad', 0.0, 'initial swing theta_L, airborne start only [rad]',
              -1.5, 1.5),
    ParamSpec('sim.initial_phi_l_rad', 0.0, 'initial swing phi_L, airborne start only [rad]',
              -1.5, 1.5),
    ParamSpec('sim.mass_mismatch', 0.0,
              'plant m_Q = (1 + mass_mismatch) * vehicle.mass_quad_kg [fraction]', -0.5, 2.0),
    ParamSpec('sim.attitude_bias_rad', [0.0, 0.0],
              'added to the achieved roll, pitch [rad]', -0.5, 0.5, live=True),
    ParamSpec('sim.pivot_offset_m', [0.0, 0.0, 0.0],
              'suspension point relative to the centre of mass, body FLU [m]', -0.5, 0.5),
    ParamSpec('sim.force_quad_n', [0.0, 0.0, 0.0],
              'constant external force on the quadrotor, ENU [N]', -20.0, 20.0, live=True),
    ParamSpec('sim.force_load_n', [0.0, 0.0, 0.0],
              'constant external force on the load (e.g. propeller wash: negative z), ENU [N]',
              -20.0, 20.0, live=True),
    ParamSpec('sim.gust.std_quad_n', [0.0, 0.0, 0.0],
              'stationary std of the gust force on the quadrotor per ENU axis [N]', 0.0, 20.0),
    ParamSpec('sim.gust.std_load_n', [0.0, 0.0, 0.0],
              'stationary std of the gust force on the load per ENU axis [N]', 0.0, 20.0),
    ParamSpec('sim.gust.tau_s', 1.0, 'gust correlation time [s]', 1e-3, 1000.0),
    ParamSpec('sim.gust.seed', 0, 'gust random seed', 0, 2 ** 31 - 1),
    ParamSpec('sim.failsafe.setpoint_timeout_s', 0.5,
              'armed in offboard without a setpoint for this long triggers the failsafe [s]',
              0.01, 60.0),
    ParamSpec('sim.failsafe.action', 'land',
              "'land': descend at land_speed_mps, disarm after touchdown; 'level_descend': "
              'level attitude, descend_thrust_fraction of hover thrust, stay armed'),
    ParamSpec('sim.failsafe.land_speed_mps', 0.5, 'descent speed of the land failsafe [m/s]',
              0.05, 5.0),
    ParamSpec('sim.failsafe.land_kp', 2.0,
              'land failsafe: thrust per vertical speed error [N/(m/s)]', 0.0, 100.0),
    ParamSpec('sim.failsafe.land_ki', 2.0,
              'land failsafe: thrust per integrated vertical speed error [N/m]', 0.0, 100.0),
    ParamSpec('sim.failsafe.descend_thrust_fraction', 0.95,
              'level_descend: thrust as a fraction of the nominal hover thrust', 0.0, 1.0),
    ParamSpec('sim.failsafe.disarm_delay_s', 1.0,
              'land failsafe: disarm after standing on the ground this long [s]', 0.0, 60.0),
    ParamSpec('sim.battery.start_pct', -1.0,
              'remaining charge reported in SYS_STATUS at start (-1: unknown, as a vehicle '
              'without a battery monitor) [%]', -1.0, 100.0),
    ParamSpec('sim.battery.drain_pct_per_s', 0.0,
              'charge used per second while the motors run [%/s]', 0.0, 100.0),
    ParamSpec('sim.battery.cells', 3,
              'LiPo cells in series; SYS_STATUS reports the resting voltage of the charge '
              '(0: voltage unknown)', 0, 14),
    ParamSpec('sim.battery.report_pct', True,
              'report the charge in SYS_STATUS (false: voltage only, as a monitor without a '
              'charge estimate)'),
    ParamSpec('sim.trace.max_samples', 100000,
              'latency trace: frames and setpoints kept (oldest dropped) [count]', 100, 10 ** 7),
    ParamSpec('sim.realtime.max_catchup_s', 0.1,
              'a loop further behind than this re-anchors its clock instead of catching up [s]',
              0.002, 10.0),
)

_MAVLINK_DOC = {
    'bind': ('local HOST:PORT the vehicle listens on (PX4 SITL offboard link)', True),
    'remote': ('HOST:PORT the vehicle sends to until a ground station talks to it', True),
    'system_id': ('own MAVLink system id', True),
    'component_id': ('own MAVLink component id', True),
    'peer_system': ('ground-station system id accepted (0 = any)', True),
    'peer_component': ('ground-station component id accepted (0 = any)', True),
    'profile': ("autopilot profile: 'px4', 'ardupilot' or 'generic'", False),
    'signing_key_file': ("MAVLink 2 signing key file (32 raw bytes or 64 hex); '' = off", False),
    'signing_link_id': ('link id of own signatures', False),
    'heartbeat_rate_hz': ('HEARTBEAT rate [Hz]', False),
    'offboard_min_rate_hz': ('PX4 OFFBOARD needs setpoints faster than this [Hz]', False),
    'offboard_warmup_s': ('... for at least this long [s]', False),
    'max_stream_rate_hz': ('requested stream rates are clamped to this [Hz]', False),
    'ardupilot_thrust_mode': ("ardupilot thrust field: 'thrust' or 'climb_rate'", False),
    'climb_rate_hover_thrust_n': ('climb_rate mode: thrust that 0.5 means [N]', False),
    'climb_rate_span_n': ('climb_rate mode: thrust span of full climb/descent [N]', False),
}
_MAVLINK_RANGE = {
    'system_id': (1, 255), 'component_id': (1, 255), 'peer_system': (0, 255),
    'peer_component': (0, 255), 'signing_link_id': (0, 255),
    'heartbeat_rate_hz': (0.01, 100.0), 'offboard_min_rate_hz': (0.1, 1000.0),
    'offboard_warmup_s': (0.0, 60.0), 'max_stream_rate_hz': (1.0, 10000.0),
    'climb_rate_hover_thrust_n': (0.0, 100.0), 'climb_rate_span_n': (0.01, 100.0),
}
_NATNET_DOC = {
    'local_address': ('interface the server binds and sends from', True),
    'command_port': ('NatNet command port (0 = ephemeral)', True),
    'data_port': ('NatNet data port announced and used for multicast', True),
    'multicast_group': ('multicast group of the frames', True),
    'use_multicast': ('true: frames to the group; false: unicast to connected clients', True),
    'natnet_version': ("bitstream version announced ('3.0', '3.1', '4.0', '4.1')", False),
    'app_name': ('application name in NAT_SERVERINFO', False),
    'app_version': ('application version in NAT_SERVERINFO', False),
    'rate_hz': (f'mocap frame rate [Hz], at most {MAX_MOCAP_HZ:g}', False),
    'up_axis': ("streamed axes: 'y' (Motive default, Y-up) or 'z' (ENU as is)", False),
    'position_noise_std_m': ('white mocap position noise per axis [m]', False),
    'seed': ('mocap noise seed', False),
    'clock_frequency_hz': ('server tick clock [Hz]', False),
    'camera_latency_s': ('camera latency written into the frame ticks [s]', False),
    'software_latency_s': ('software latency written into the frame ticks [s]', False),
    'client_timeout_s': ('drop silent unicast clients after this [s]; 0 = never', False),
    'stream_marker_sets': ('also stream one marker set per body', False),
    'multicast_ttl': ('multicast TTL', False),
    'data_source_port': ('local port frames are sent from (0 = ephemeral, as a client that '
                         'learns it sees)', True),
}
_NATNET_RANGE = {
    'command_port': (0, 65535), 'data_port': (0, 65535), 'data_source_port': (0, 65535),
    'rate_hz': (1.0, MAX_MOCAP_HZ),
    'position_noise_std_m': (0.0, 1.0), 'seed': (0, 2 ** 31 - 1),
    'clock_frequency_hz': (1, 2 ** 62), 'camera_latency_s': (0.0, 1.0),
    'software_latency_s': (0.0, 1.0), 'client_timeout_s': (0.0, 3600.0),
    'multicast_ttl': (0, 255),
}
_FAULT_DOC = {
    'loss_pct': ('datagrams lost [%]', (0.0, 100.0)),
    'delay_ms': ('fixed one-way delay [ms]', (0.0, 10000.0)),
    'jitter_ms': ('uniform delay jitter half-width [ms]', (0.0, 10000.0)),
    'duplicate_pct': ('datagrams sent twice [%]', (0.0, 100.0)),
    'reorder_pct': ('datagrams swapped with the next one [%]', (0.0, 100.0)),
    'reorder_hold_ms': ('longest hold of a reordered datagram [ms]', (0.001, 10000.0)),
    'max_queue': ('datagrams in flight beyond which new ones are dropped', (1, 10 ** 7)),
    'seed': ('fault random seed', (0, 2 ** 31 - 1)),
}
_LINK_DOC = {'mavlink_tx': 'MAVLink vehicle -> ground station',
             'mavlink_rx': 'MAVLink ground station -> vehicle',
             'natnet': 'NatNet frames server -> client'}


def _dataclass_default(f) -> Any:
    if f.default is not MISSING:
        return f.default
    return f.default_factory()  # pragma: no cover - the configs use plain defaults


def _build_specs() -> Tuple[ParamSpec, ...]:
    specs = list(_OWN)
    for f in fields(MavlinkVehicleConfig):
        desc, ro = _MAVLINK_DOC.get(f.name, (f.name.replace('_', ' '), False))
        lo, hi = _MAVLINK_RANGE.get(f.name, (None, None))
        specs.append(ParamSpec('sim.mavlink.' + f.name, _dataclass_default(f), desc, lo, hi,
                               read_only=ro))
    for f in fields(NatNetServerConfig):
        if f.name == 'bodies':
            continue
        desc, ro = _NATNET_DOC.get(f.name, (f.name.replace('_', ' '), False))
        lo, hi = _NATNET_RANGE.get(f.name, (None, None))
        specs.append(ParamSpec('sim.natnet.' + f.name, _dataclass_default(f), desc, lo, hi,
                               read_only=ro))
    specs.append(ParamSpec('sim.natnet.body_names', [b.name for b in DEFAULT_BODIES],
                           "rigid bodies streamed; must include 'quad' and 'load'",
                           read_only=True))
    specs.append(ParamSpec('sim.natnet.body_ids', [b.id for b in DEFAULT_BODIES],
                           'their streaming ids', 0, 2 ** 31 - 1, read_only=True))
    for link in FAULT_LINKS:
        for f in fields(FaultConfig):
            desc, (lo, hi) = _FAULT_DOC.get(f.name, (f.name.replace('_', ' '), (None, None)))
            specs.append(ParamSpec(f'sim.faults.{link}.{f.name}', _dataclass_default(f),
                                   f'{_LINK_DOC[link]}: {desc}', lo, hi))
    return tuple(specs)


#: Every ``sim.*`` parameter of the simulated world.
SIM_PARAMETERS: Tuple[ParamSpec, ...] = _build_specs()

#: The shared vehicle keys the world reads (``config/vehicle.yaml``, ``/**`` section); they
#: have no default here: the YAML file is their single source. (name, example, description).
VEHICLE_PARAMETERS: Tuple[ParamSpec, ...] = (
    ParamSpec('vehicle.mass_quad_kg', 0.451, 'm_Q, quadrotor mass [kg]', 1e-3, 100.0),
    ParamSpec('vehicle.mass_load_kg', 0.045, 'm_L, load mass [kg]', 1e-4, 100.0),
    ParamSpec('vehicle.cable_length_m', 1.12, 'l, suspension point to load [m]', 0.01, 100.0),
    ParamSpec('vehicle.gravity_mps2', 9.81, 'g [m/s^2]', 0.1, 100.0),
    ParamSpec('vehicle.yaw_rad', 0.0, 'held heading psi_0, ENU [rad]', -math.pi, math.pi),
    ParamSpec('attitude.roll.a', [0.0] * 4, 'identified roll A (2x2 row-major), Eq. 2-26'),
    ParamSpec('attitude.roll.b', [0.0] * 2, 'identified roll B, Eq. 2-26'),
    ParamSpec('attitude.roll.c', [0.0] * 2, 'identified roll C, Eq. 2-26'),
    ParamSpec('attitude.roll.k', [0.0] * 2, 'identified roll innovation gain, Eq. 2-26'),
    ParamSpec('attitude.pitch.a', [0.0] * 4, 'identified pitch A (2x2 row-major), Eq. 2-27'),
    ParamSpec('attitude.pitch.b', [0.0] * 2, 'identified pitch B, Eq. 2-27'),
    ParamSpec('attitude.pitch.c', [0.0] * 2, 'identified pitch C, Eq. 2-27'),
    ParamSpec('attitude.pitch.k', [0.0] * 2, 'identified pitch innovation gain, Eq. 2-27'),
    ParamSpec('bounds.thrust_min_n', 0.4, 'f_min [N]', 0.0, 1000.0),
    ParamSpec('bounds.thrust_max_n', 8.0, 'f_max [N]', 0.0, 1000.0),
    ParamSpec('bounds.angle_max_rad', 0.0872664626, '|phi_ref|, |theta_ref| bound [rad]',
              0.0, math.pi / 2),
    ParamSpec('rates.control_hz', 100.0, 'estimator and controller rate [Hz]', 1.0, 1000.0),
    ParamSpec('rates.mocap_hz', 50.0, 'motion capture rate the estimator expects [Hz]',
              1.0, 1000.0),
    ParamSpec('rates.attitude_hz', 500.0, 'attitude telemetry rate [Hz]', 1.0, 1000.0),
    ParamSpec('thrust_map.coefficients', [-71.2, 1751.0, -497.5],
              'Newton -> autopilot units polynomial, highest power first (Eq. 4-1)'),
    ParamSpec('thrust_map.scale_max', 9600.0, 'autopilot units at full thrust', 1e-9, 1e9),
    ParamSpec('thrust_map.f_range_n', [0.4, 8.0], 'thrust range of the map [N]', 0.0, 1000.0),
)

_SPEC_BY_NAME = {s.name: s for s in SIM_PARAMETERS}


def sim_parameter_defaults() -> Dict[str, Any]:
    """``{name: default}`` of every ``sim.*`` parameter (lists copied)."""
    return {s.name: (list(s.default) if isinstance(s.default, list) else s.default)
            for s in SIM_PARAMETERS}


def _number(key: str, value: Any, spec: ParamSpec, integer: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'{key}: expected {"an integer" if integer else "a number"}, '
                             f'got {value!r}')
    if integer and not isinstance(value, int):
        raise ParameterError(f'{key}: expected an integer, got {value!r}')
    if not math.isfinite(float(value)):
        raise ParameterError(f'{key}: must be finite, got {value!r}')
    if spec.lo is not None and value < spec.lo:
        raise ParameterError(f'{key}: must be >= {spec.lo}, got {value!r}')
    if spec.hi is not None and value > spec.hi:
        raise ParameterError(f'{key}: must be <= {spec.hi}, got {value!r}')
    return value


def _check(key: str, value: Any) -> Any:
    """Validate ``value`` against the spec of ``key`` (type from the default, and range)."""
    spec = _SPEC_BY_NAME[key]
    d = spec.default
    if isinstance(d, bool):
        if not isinstance(value, bool):
            raise ParameterError(f'{key}: expected true or false, got {value!r}')
        return value
    if isinstance(d, (int, float)):
        return _number(key, value, spec, isinstance(d, int))
    if isinstance(d, str):
        if not isinstance(value, str):
            raise ParameterError(f'{key}: expected a string, got {value!r}')
        return value
    # A list: same length as the default for vectors; any non-empty length for body lists.
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) and not isinstance(
            value, np.ndarray):
        raise ParameterError(f'{key}: expected a list, got {value!r}')
    value = list(value)
    fixed = not key.startswith('sim.natnet.body_')
    if fixed and len(value) != len(d):
        raise ParameterError(f'{key}: expected {len(d)} values (shape ({len(d)},)), got '
                             f'{len(value)}')
    if not value:
        raise ParameterError(f'{key}: must not be empty')
    if isinstance(d[0], str):
        if not all(isinstance(v, str) and v for v in value):
            raise ParameterError(f'{key}: expected non-empty strings, got {value!r}')
        return value
    return [_number(key, v, spec, isinstance(d[0], int)) for v in value]


@dataclass(frozen=True)
class GustConfig:
    """Gauss-Markov gust forces (see the module docstring).

    Attributes:
        std_quad_n, std_load_n: Stationary std per ENU axis on each body [N], shape (3,).
        tau_s: Correlation time [s].
        seed: Random seed.
    """

    std_quad_n: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    std_load_n: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    tau_s: float = 1.0
    seed: int = 0

    @property
    def enabled(self) -> bool:
        """True when any gust std is positive."""
        return any(v > 0.0 for v in self.std_quad_n + self.std_load_n)


@dataclass(frozen=True)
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

    setpoint_timeout_s: float = 0.5
    action: str = 'land'
    land_speed_mps: float = 0.5
    land_kp: float = 2.0
    land_ki: float = 2.0
    descend_thrust_fraction: float = 0.95
    disarm_delay_s: float = 1.0


@dataclass(frozen=True)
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

    rate_hz: float = 1000.0
    ground_truth_rate_hz: float = 100.0
    plant: PlantConfig = PlantConfig()
    start_airborne: bool = False
    start_xy_m: Tuple[float, float] = (0.0, 0.0)
    start_position_m: Tuple[float, float, float] = (0.0, 0.0, 1.0)
    initial_theta_l_rad: float = 0.0
    initial_phi_l_rad: float = 0.0
    mass_mismatch: float = 0.0
    attitude_bias_rad: Tuple[float, float] = (0.0, 0.0)
    pivot_offset_m: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    force_quad_n: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    force_load_n: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust: GustConfig = GustConfig()
    failsafe: FailsafeConfig = FailsafeConfig()
    battery_start_pct: float = -1.0
    battery_drain_pct_per_s: float = 0.0
    battery_cells: int = 3
    battery_report_pct: bool = True
    trace_max_samples: int = 100000
    max_catchup_s: float = 0.1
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
        sim = {k: v for k, v in p.items() if k.startswith('sim.')}
        for key in sim:
            if key not in _SPEC_BY_NAME:
                raise ParameterError(f'{key}: unknown simulator parameter')
        v = sim_parameter_defaults()
        for key, value in sim.items():
            v[key] = _check(key, value)
        plant = PlantConfig(ground_z_m=float(v['sim.ground_z_m']),
                            quad_rest_height_m=float(v['sim.quad_rest_height_m']),
                            load_rest_height_m=float(v['sim.load_rest_height_m']))
        action = v['sim.failsafe.action']
        if action not in FAILSAFE_ACTIONS:
            raise ParameterError(f'sim.failsafe.action: expected one of {FAILSAFE_ACTIONS}, '
                                 f'got {action!r}')
        failsafe = FailsafeConfig(
            setpoint_timeout_s=float(v['sim.failsafe.setpoint_timeout_s']), action=action,
            land_speed_mps=float(v['sim.failsafe.land_speed_mps']),
            land_kp=float(v['sim.failsafe.land_kp']), land_ki=float(v['sim.failsafe.land_ki']),
            descend_thrust_fraction=float(v['sim.failsafe.descend_thrust_fraction']),
            disarm_delay_s=float(v['sim.failsafe.disarm_delay_s']))
        gust = GustConfig(std_quad_n=_tuple(v['sim.gust.std_quad_n']),
                          std_load_n=_tuple(v['sim.gust.std_load_n']),
                          tau_s=float(v['sim.gust.tau_s']), seed=int(v['sim.gust.seed']))
        mav = MavlinkVehicleConfig.from_params(
            {k: val for k, val in v.items() if k.startswith('sim.mavlink.')}, 'sim.mavlink.')
        natnet = _natnet(v)
        faults = {}
        for link in FAULT_LINKS:
            pre = f'sim.faults.{link}.'
            faults[link] = FaultConfig.from_params(
                {k: val for k, val in v.items() if k.startswith(pre)}, pre)
        rate = float(v['sim.rate_hz'])
        if float(v['sim.ground_truth_rate_hz']) > rate:
            raise ParameterError(f'sim.ground_truth_rate_hz: must not exceed sim.rate_hz '
                                 f'({rate:g} Hz), got {v["sim.ground_truth_rate_hz"]}')
        if natnet.rate_hz > rate:
            raise ParameterError(f'sim.natnet.rate_hz: must not exceed sim.rate_hz '
                                 f'({rate:g} Hz), got {natnet.rate_hz}')
        return cls(
            rate_hz=rate, ground_truth_rate_hz=float(v['sim.ground_truth_rate_hz']),
            plant=plant, start_airborne=bool(v['sim.start_airborne']),
            start_xy_m=_tuple(v['sim.start_xy_m']),
            start_position_m=_tuple(v['sim.start_position_m']),
            initial_theta_l_rad=float(v['sim.initial_theta_l_rad']),
            initial_phi_l_rad=float(v['sim.initial_phi_l_rad']),
            mass_mismatch=float(v['sim.mass_mismatch']),
            attitude_bias_rad=_tuple(v['sim.attitude_bias_rad']),
            pivot_offset_m=_tuple(v['sim.pivot_offset_m']),
            force_quad_n=_tuple(v['sim.force_quad_n']),
            force_load_n=_tuple(v['sim.force_load_n']),
            gust=gust, failsafe=failsafe,
            battery_start_pct=float(v['sim.battery.start_pct']),
            battery_drain_pct_per_s=float(v['sim.battery.drain_pct_per_s']),
            battery_cells=int(v['sim.battery.cells']),
            battery_report_pct=bool(v['sim.battery.report_pct']),
            trace_max_samples=int(v['sim.trace.max_samples']),
            max_catchup_s=float(v['sim.realtime.max_catchup_s']),
            mavlink=mav, natnet=natnet, faults=faults)

    @staticmethod
    def check_live(key: str, value: Any) -> Any:
        """Validate one new value of a live parameter (see :attr:`ParamSpec.live`).

        Raises:
            ParameterError: If the key is unknown, not live, or the value is bad.
        """
        spec = _SPEC_BY_NAME.get(key)
        if spec is None:
            raise ParameterError(f'{key}: unknown simulator parameter')
        if not spec.live:
            raise ParameterError(f'{key}: read at start only; restart the simulator to change '
                                 'it')
        return _check(key, value)


def _tuple(values: Sequence[Any]) -> tuple:
    return tuple(float(x) for x in values)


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
    if cfg.rate_hz > MAX_MOCAP_HZ:
        raise ParameterError(f'sim.natnet.rate_hz: at most {MAX_MOCAP_HZ:g} Hz, '
                             f'got {cfg.rate_hz}')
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
