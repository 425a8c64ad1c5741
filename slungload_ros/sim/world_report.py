"""What the simulated world reports: ground truth, real-time lateness, latency, counters.

:class:`~slungload_ros.sim.world.SimWorld` fills these while it runs; the sim node
publishes them on /diagnostics and ``slungload sim`` prints them. ROS-free.
"""

from dataclasses import dataclass, field
import math
from typing import Any, Dict, Tuple
from ..links.faults import FaultStats
from .mavlink_vehicle import VehicleStats
from .natnet_server import NatNetServerStats
from .plant import PlantStats, SwingAttitude

__all__ = ['GroundTruth', 'LatenessSummary', 'RealtimeReport', 'LatencySample', 'WorldStats',
           'LatenessHistogram']


@dataclass(frozen=True)
class LatenessSummary:
    """Lateness (actual - scheduled) of a periodic activity.

    Attributes:
        count: Samples.
        p50_ms, p99_ms: Percentiles [ms] (upper edge of a 10 us bin).
        max_ms: Largest [ms] (exact).
        overruns: Steps that ended after the next deadline (integration), or sends more than
            1.5 requested intervals after the previous one (telemetry gaps).
    """

    count: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    overruns: int

    def to_dict(self) -> Dict[str, float]:
        """The JSON form of ``slungload sim --realtime-check --json``."""
        return {'p50_ms': round(self.p50_ms, 4), 'p99_ms': round(self.p99_ms, 4),
                'max_ms': round(self.max_ms, 4), 'overruns': self.overruns, 'count': self.count}


@dataclass(frozen=True)
class RealtimeReport:
    """Real-time behaviour since the last reset.

    Attributes:
        integration: Lateness of the integration steps.
        telemetry: Lateness of the ATTITUDE sends.
        steps: Steps taken.
        seconds: Wall time covered [s].
        resyncs: Times the loop fell behind by more than ``sim.realtime.max_catchup_s`` and
            re-anchored its clock.
    """

    integration: LatenessSummary
    telemetry: LatenessSummary
    steps: int
    seconds: float
    resyncs: int

    def to_dict(self) -> Dict[str, Any]:
        """JSON-ready dict."""
        return {'integration': self.integration.to_dict(),
                'telemetry': self.telemetry.to_dict(), 'steps': self.steps,
                'seconds': self.seconds, 'resyncs': self.resyncs}


@dataclass(frozen=True)
class LatencySample:
    """One mocap-frame-to-setpoint latency.

    Attributes:
        frame_number: NatNet frame number.
        frame_send_time: Wall clock when the frame went onto the wire [s] (``time.time()``).
        frame_publish_time: Wall clock when the world published it (before simulated network
            faults) [s].
        setpoint_recv_time: Wall clock when the vehicle took in the setpoint [s].
        time_boot_ms: The setpoint's ``time_boot_ms`` (low 32 bits of the source stamp [ms]).
        latency_s: ``setpoint_recv_time - frame_send_time`` [s].
        since_publish_s: ``setpoint_recv_time - frame_publish_time`` [s] (adds the simulated
            NatNet delay).
    """

    frame_number: int
    frame_send_time: float
    frame_publish_time: float
    setpoint_recv_time: float
    time_boot_ms: int
    latency_s: float
    since_publish_s: float


@dataclass(frozen=True)
class WorldStats:
    """Counters of the world and of what it owns.

    Attributes:
        steps: Integration steps since start.
        overruns: Steps that ended after the next deadline (since start).
        resyncs: Clock re-anchors after falling far behind.
        frames_published: NatNet frames published.
        setpoints_traced: Setpoints recorded for latency tracing.
        failsafe_activations: Offboard-loss failsafe engagements.
        failsafe_disarms: Disarms by the land failsafe after touchdown.
        commanded_landings: Landings in the autopilot's land mode that a command
            (MAV_CMD_DO_SET_MODE / MAV_CMD_NAV_LAND) asked for, not the failsafe.
        commanded_land_disarms: Disarms after the touchdown of a commanded landing.
        ground_truth_calls, ground_truth_errors: Callback calls and exceptions raised by it.
        vehicle, natnet, plant: Their own counters.
        faults: Per link (:data:`~slungload_ros.sim.scenario.FAULT_LINKS`).
    """

    steps: int
    overruns: int
    resyncs: int
    frames_published: int
    setpoints_traced: int
    failsafe_activations: int
    failsafe_disarms: int
    commanded_landings: int
    commanded_land_disarms: int
    ground_truth_calls: int
    ground_truth_errors: int
    vehicle: VehicleStats
    natnet: NatNetServerStats
    plant: PlantStats
    faults: Dict[str, FaultStats] = field(default_factory=dict)


class LatenessHistogram:
    """Constant-memory lateness record: 10 us bins up to 100 ms, exact max and count."""

    BIN_S = 1e-5
    BINS = 10000

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        """Forget every sample."""
        self._counts = [0] * (self.BINS + 1)
        self.count = 0
        self.max_s = 0.0
        self.events = 0

    def add(self, late_s: float) -> None:
        """Record one lateness [s] (negative values count as 0)."""
        if late_s < 0.0:
            late_s = 0.0
        i = int(late_s / self.BIN_S)
        self._counts[i if i < self.BINS else self.BINS] += 1
        self.count += 1
        if late_s > self.max_s:
            self.max_s = late_s

    def percentile_s(self, q: float) -> float:
        """Upper edge of the bin holding the q-th percentile [s] (0 without samples)."""
        if self.count == 0:
            return 0.0
        need = math.ceil(q / 100.0 * self.count)
        acc = 0
        for i, c in enumerate(self._counts):
            acc += c
            if acc >= need and c:
                return min((i + 1) * self.BIN_S, self.max_s) if i < self.BINS else self.max_s
        return self.max_s

    def summary(self) -> LatenessSummary:
        """p50/p99/max in ms and the event count."""
        return LatenessSummary(self.count, self.percentile_s(50.0) * 1e3,
                               self.percentile_s(99.0) * 1e3, self.max_s * 1e3, self.events)


@dataclass(frozen=True)
class GroundTruth(SwingAttitude):
    """The true state of the world at one instant (for tests and the ``sim`` node only); the
    swing and attitude fields are those of :class:`~slungload_ros.sim.plant.SwingAttitude`.

    Attributes:
        t: Simulation time since the world started [s] (steps times dt).
        wall_time: Wall clock when sampled (``time.time()``) [s].
        quad_pos, quad_vel: Quadrotor centre of mass, world ENU [m], [m/s].
        load_pos, load_vel: Load, world ENU [m], [m/s].
        thrust_n: Thrust applied [N].
        tension_n: Cable tension [N] (0 when slack).
        armed, killed: Vehicle arming state.
        mode: Vehicle flight mode ('OFFBOARD', 'AUTO.LAND', ...).
        cable_taut, quad_on_ground, load_on_ground: Plant contact state.
        failsafe: The offboard-loss failsafe is flying the vehicle.
        held: Airborne start, still held in place (not yet armed and offboard).
    """

    t: float
    wall_time: float
    quad_pos: Tuple[float, float, float]
    quad_vel: Tuple[float, float, float]
    load_pos: Tuple[float, float, float]
    load_vel: Tuple[float, float, float]
    thrust_n: float
    tension_n: float
    armed: bool
    killed: bool
    mode: str
    cable_taut: bool
    quad_on_ground: bool
    load_on_ground: bool
    failsafe: bool
    held: bool
