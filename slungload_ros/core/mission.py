"""Mission state machine (thesis Sec. 4-2, Fig. 4-3), as a plain class with no clock.

States Off, Idle, Hover, Auto, Manual; events init, takeoff, manual, automatic, land, kill.
Every method that depends on time takes ``now`` [s], so the same object runs in the mission
node (ROS clock) and in tests (any numbers). Transitions:

=========  =====================  ============================================================
event      from                   guard (a refused event changes nothing and says why)
=========  =====================  ============================================================
init       Off                    motion capture of both bodies and telemetry are fresh
takeoff    Idle                   not landing (phase idle or landed); links and estimate fresh
manual     Hover, Auto            Hover only once hovering; links fresh
automatic  Hover, Manual          Hover only once hovering; links fresh; the load identified
                                  within its limits (core/mission_load.py)
land       Hover, Auto, Manual    none (landing must always be possible)
kill       any                    none: the emergency stop (the thesis allowed it only on
                                  the ground; here it stops the motors wherever the vehicle is)
=========  =====================  ============================================================

While flying (Hover, Auto, Manual) the mission lands by itself, and says why, on the loss of
attitude telemetry, on leaving the geofence, when the take-off does not complete in time, and
after the last waypoint if the plan says so. The loss of the measurement chain (no motion
capture of either body, no estimate, or an estimate whose health is 'lost') leaves nothing a
landing law could close its loop on: in flight or during a landing, the mission then hands the
vehicle to the autopilot's own land mode (a Notice with ``action='autopilot_land'``, which
the node turns into a drone/land call) and goes Off, so the controller commands nothing.
Phases: 'off', 'idle', 'taking_off', 'hovering', 'waypoint i/n', 'holding', 'manual',
'landing', 'landed'.
"""

from dataclasses import dataclass
import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .errors import ParameterError
from .estimator import LOST, MEASURED
from .flight_laws import LandingParams, TouchdownDetector
from .flight_plan import FlightPlan, Geofence, PlanProgress
from .metrics import cable_angle
from .params import checked_float
from .station_clock import StationClock
from .mission_guards import CELL_V_RANGE, MissionGuards
from .mission_load import MissionLoad
from .mission_states import (AUTOPILOT_LAND, Decision, Event, FLYING, MEASUREMENT_CHAIN,
                             MissionCounters, MissionState, Notice, Phase, TRANSITIONS,
                             VehicleSnapshot)

__all__ = ['MissionConfig', 'Mission']


_LINKS = ('quad', 'load', 'attitude')
_LINK_TEXT = {'quad': 'motion capture of the quadrotor', 'load': 'motion capture of the load',
              'attitude': 'attitude telemetry', 'estimate': 'state estimate'}


def _num(p: dict, key: str, default: float, lo: float = 0.0, strict: bool = True) -> float:
    # ``key`` of ``p`` (else the dataclass default) through the one numeric check.
    return checked_float(key, p.get(key, default), lo, strict_lo=strict)


def _pct(p: dict, key: str, default: float) -> float:
    v = _num(p, key, default, strict=False)
    if v > 100.0:
        raise ParameterError(f'{key}: a charge in percent must be <= 100, got {v}')
    return v


def _cell_limits(p: dict) -> Dict[str, object]:
    """``mission.battery.cells`` and the two per-cell thresholds, checked together."""
    raw = p.get('mission.battery.cells', 0)
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or int(raw) != raw \
            or not 0 <= raw <= 14:
        raise ParameterError(f'mission.battery.cells: expected an integer 0..14 (0: no '
                             f'voltage checks), got {raw!r}')
    cells = int(raw)
    out: Dict[str, object] = {'battery_cells': cells}
    for name in ('min_start_cell_v', 'land_cell_v'):
        key = f'mission.battery.{name}'
        v = _num(p, key, 0.0, strict=False)
        if v > 0.0 and not CELL_V_RANGE[0] <= v <= CELL_V_RANGE[1]:
            raise ParameterError(f'{key}: {v} V per cell is outside {CELL_V_RANGE[0]}.. '
                                 f'{CELL_V_RANGE[1]} V (0: no check)')
        if v > 0.0 and cells == 0:
            raise ParameterError(f'{key}: {v} V per cell needs mission.battery.cells '
                                 f'(the cells in series), which is 0')
        out[f'battery_{name}'] = v
    start, land = out['battery_min_start_cell_v'], out['battery_land_cell_v']
    if start > 0.0 and land > 0.0 and land >= start:
        raise ParameterError(f'mission.battery.land_cell_v: {land} V must be below '
                             f'min_start_cell_v {start} V, or a pack could start a flight '
                             f'it must end at once')
    return out


@dataclass(frozen=True)
class MissionConfig:
    """Thresholds and timeouts of the mission.

    Attributes:
        hover_height_m: Take-off altitude above ``flight.ground_z_m`` [m].
        altitude_tolerance_m: Take-off is complete within this of the hover altitude [m].
        free_swing_rad: Cable angle from vertical below which the load hangs free [rad].
        free_hold_s: How long altitude, taut cable and small swing must hold together [s].
        cable_taut_ratio: Measured quad-to-load distance over the cable length that counts
            as a taut cable (a load still on the floor gives a shorter distance) [-].
        takeoff_timeout_s: Land if the take-off has not completed after this [s].
        mocap_timeout_s: Link loss after this long without a pose of either body [s].
        attitude_timeout_s: Link loss after this long without attitude telemetry [s].
        estimate_timeout_s: Link loss after this long without a state estimate [s].
        station_stall_s: Land if the mission itself was not run for this long while flying:
            the ground station stalled, so its setpoints stopped too [s]. A shorter stall
            (longer than half the shortest link timeout) is not taken for link loss: the link
            timeouts then count from the end of the stall.
        breach_margin_m: The vehicle may leave the geofence by this much before it lands [m].
        cable_length_m: l [m] (vehicle.cable_length_m).
        ground_check_m: Init is refused when the quadrotor, standing on the ground (Off),
            is further than this from ``flight.ground_z_m`` in z: touchdown detection and the
            open-loop descent both count height from that value [m]. 0 turns the check off.
        battery_min_start_pct: Init and take-off are refused below this remaining charge
            (drone/status ``battery_pct``) [%]; 0 = no check.
        battery_land_pct: Flying, the mission lands once the remaining charge has stayed
            below this for ``battery_low_for_s`` [%]; 0 = no check.
        battery_low_for_s: How long the charge (or the cell voltage) must stay low before
            the landing, so that the sag of a hard manoeuvre is not taken for an empty pack
            [s].
        battery_cells: Cells in series of the pack; 0 turns the voltage checks off. The
            voltage checks work without the autopilot's charge estimate, which needs a
            calibrated battery monitor (PX4's ``BAT1_*``); the voltage needs none.
        battery_min_start_cell_v: Init and take-off are refused below this voltage per cell
            (drone/status ``battery_v`` / ``battery_cells``) [V]; 0 = no check.
        battery_land_cell_v: Flying, the mission lands once the voltage per cell has stayed
            below this for ``battery_low_for_s`` [V]; 0 = no check.
        disarm_floor_m: A disarm reported over an unsigned MAVLink link while the vehicle
            flies is believed only once motion capture has the quadrotor within this of
            ``flight.ground_z_m``: a real disarm in the air drops it there, a forged one
            does not [m].
    """

    hover_height_m: float = 1.0
    altitude_tolerance_m: float = 0.1
    free_swing_rad: float = 0.1
    free_hold_s: float = 1.0
    cable_taut_ratio: float = 0.9
    takeoff_timeout_s: float = 30.0
    mocap_timeout_s: float = 0.5
    attitude_timeout_s: float = 0.5
    estimate_timeout_s: float = 0.3
    station_stall_s: float = 0.5
    breach_margin_m: float = 0.3
    cable_length_m: float = 1.12
    ground_check_m: float = 0.05
    battery_min_start_pct: float = 0.0
    battery_land_pct: float = 0.0
    battery_low_for_s: float = 3.0
    battery_cells: int = 0
    battery_min_start_cell_v: float = 0.0
    battery_land_cell_v: float = 0.0
    disarm_floor_m: float = 0.1

    @classmethod
    def from_params(cls, p: dict) -> 'MissionConfig':
        ratio = _num(p, 'mission.cable_taut_ratio', cls.cable_taut_ratio)
        if ratio > 1.0:
            raise ParameterError(f'mission.cable_taut_ratio: must be <= 1, got {ratio}')
        return cls(hover_height_m=_num(p, 'mission.hover_height_m', cls.hover_height_m),
                   altitude_tolerance_m=_num(p, 'mission.altitude_tolerance_m',
                                             cls.altitude_tolerance_m),
                   free_swing_rad=_num(p, 'mission.free_swing_rad', cls.free_swing_rad),
                   free_hold_s=_num(p, 'mission.free_hold_s', cls.free_hold_s, strict=False),
                   cable_taut_ratio=ratio,
                   takeoff_timeout_s=_num(p, 'mission.takeoff_timeout_s',
                                          cls.takeoff_timeout_s),
                   mocap_timeout_s=_num(p, 'freshness.mocap_timeout_s', cls.mocap_timeout_s),
                   attitude_timeout_s=_num(p, 'freshness.attitude_timeout_s',
                                           cls.attitude_timeout_s),
                   estimate_timeout_s=_num(p, 'freshness.estimate_timeout_s',
                                           cls.estimate_timeout_s),
                   station_stall_s=_num(p, 'freshness.station_stall_s', cls.station_stall_s),
                   breach_margin_m=_num(p, 'geofence.breach_margin_m', cls.breach_margin_m,
                                        strict=False),
                   cable_length_m=_num(p, 'vehicle.cable_length_m', cls.cable_length_m),
                   ground_check_m=_num(p, 'landing.ground_check_m', cls.ground_check_m,
                                       strict=False),
                   battery_min_start_pct=_pct(p, 'mission.battery.min_start_pct',
                                              cls.battery_min_start_pct),
                   battery_land_pct=_pct(p, 'mission.battery.land_pct', cls.battery_land_pct),
                   battery_low_for_s=_num(p, 'mission.battery.low_for_s',
                                          cls.battery_low_for_s, strict=False),
                   disarm_floor_m=_num(p, 'mission.disarm_floor_m', cls.disarm_floor_m),
                   **_cell_limits(p))


class Mission(MissionGuards, MissionLoad):
    """The mission state machine.

    Args:
        config: Thresholds and timeouts.
        plan: The automatic flight plan.
        fence: The geofence for goals and the vehicle.
        landing: Descent rate, ground height and touchdown detection (shared with the
            controller's landing law).
        world_frame: The only frame id accepted for goals.
    """

    def __init__(self, config: MissionConfig, plan: FlightPlan, fence: Geofence,
                 landing: LandingParams, world_frame: str = 'map'):
        plan.check_inside(fence)
        self.cfg = config
        self.plan = plan
        self.fence = fence
        self.landing = landing
        self.world_frame = world_frame
        self.state = MissionState.OFF
        self.phase = Phase.OFF
        self.reference: Optional[np.ndarray] = None
        self.takeoff_point: Optional[np.ndarray] = None
        self.progress = PlanProgress(plan)
        self.counters = MissionCounters()
        self.snapshot: Optional[VehicleSnapshot] = None
        self._seen: Dict[str, float] = {}
        self._pose: Dict[str, np.ndarray] = {}
        self._drone_armed: Optional[bool] = None
        self._drone_link: Optional[bool] = None
        self._drone_offboard: Optional[bool] = None
        self._battery_pct: Optional[float] = None
        self._battery_v: Optional[float] = None
        self._battery_low_since: Optional[float] = None
        self._t_takeoff = 0.0
        self._free_since: Optional[float] = None
        self._detector = TouchdownDetector(landing)
        self._touched_at: Optional[float] = None
        self._land_t0 = 0.0
        self._landing_automatic = False
        self._land_z0 = 0.0
        self._estimate_lost = False
        self._disarm_unconfirmed = False
        # A gap of half the shortest link timeout would already eat into it: a stall.
        self._clock = StationClock(0.5 * min(config.mocap_timeout_s, config.attitude_timeout_s,
                                             config.estimate_timeout_s))

    # ----------------------------------------------------------------- inputs
    def on_mocap(self, now: float, body: str, position: Sequence[float]) -> None:
        """A tracking-valid pose of ``body`` ('quad' or 'load') arrived at ``now``."""
        if body not in ('quad', 'load'):
            raise ParameterError(f"mocap body must be 'quad' or 'load', got {body!r}")
        self._seen[body] = now
        self._pose[body] = np.asarray(position, dtype=float).copy()

    def on_attitude(self, now: float) -> None:
        """Attitude telemetry arrived at ``now``."""
        self._seen['attitude'] = now

    def on_estimate(self, now: float, snapshot: VehicleSnapshot) -> None:
        """A state estimate arrived at ``now``.

        One whose health is LOST is not an estimate: it refreshes nothing, and the
        estimate link counts as lost at once.
        """
        self._estimate_lost = snapshot.health == LOST
        if self._estimate_lost:
            return
        self._seen['estimate'] = now
        self.snapshot = snapshot

    def on_drone_status(self, now: float, armed: Optional[bool], link_up: Optional[bool],
                        offboard: Optional[bool] = None, mode: str = '',
                        battery_pct: Optional[float] = None,
                        battery_v: Optional[float] = None,
                        signed: Optional[bool] = None) -> List[Notice]:
        """drone/status: what the vehicle reports about itself (None: not reported).

        - A disarm while the mission is not Off means the motors stopped, so the mission
          follows to Off. With the vehicle in the air (Hover, Auto, Manual, or landing) and a
          link that is not signed, anybody on the network could have forged it, and going Off
          would stop the controller of a vehicle that still flies: such a report is believed
          only once motion capture has the quadrotor within ``disarm_floor_m`` of the floor
          (where a real disarm drops it), and is logged as unconfirmed until then.
        - The vehicle leaving offboard control (``offboard`` true -> false) while armed and
          the mission is not Off means something else flies it: a safety pilot's mode switch,
          or the autopilot's own failsafe (PX4's offboard-loss failsafe lands in AUTO.LAND).
          The mission goes to Off, so the controller streams nothing: the autopilot cannot be
          switched back into a stream of stale setpoints, and the integrators restart at the
          next take-off instead of carrying what they gathered while ignored. Flying again
          takes a new ``mission/init``.

        Args:
            now: Receive time [s].
            armed: The vehicle's armed flag.
            link_up: Whether its HEARTBEAT is fresh.
            offboard: Whether it is in the mode that follows our setpoints.
            mode: Its readable mode, for the message.
            battery_pct: Remaining charge [%] (None: unknown; the checks of
                ``battery_min_start_pct`` and ``battery_land_pct`` then do not apply).
            battery_v: Pack voltage [V] (None: unknown; the per-cell checks then do not
                apply).
            signed: Whether the MAVLink link is signed (None: not reported, as unsigned).
        """
        notices = []
        self._battery_pct = battery_pct
        self._battery_v = battery_v
        was = self._drone_armed
        was_offboard = self._drone_offboard
        if armed is not None:
            self._drone_armed = armed
        if link_up is not None:
            self._drone_link = link_up
        if offboard is not None:
            self._drone_offboard = offboard
        if self.state == MissionState.OFF:
            return notices
        old = self.state
        if armed is True:
            self._disarm_unconfirmed = False
        if was is True and armed is False:
            if signed or not self._in_air() or self._on_floor(now):
                self._to_off(f'drone reports disarmed in {old.value}')
                notices.append(Notice('warn', f'drone reports disarmed: {old.value} -> Off'))
            else:
                self._disarm_unconfirmed = True
                self.counters.unconfirmed_disarms += 1
                notices.append(Notice('error', self._unconfirmed_text(now)))
        elif was_offboard is True and offboard is False and self._drone_armed is not False:
            why = (f'vehicle left offboard control (now {mode or "unknown mode"}): a pilot or '
                   f'an autopilot failsafe flies it')
            self.counters.offboard_losses += 1
            self._to_off(f'{why} (in {old.value})')
            notices.append(Notice('warn', f'{why}; {old.value} -> Off, nothing is commanded '
                                          f'until mission/init'))
        return notices

    def _in_air(self) -> bool:
        return self.state in FLYING or (self.state == MissionState.IDLE
                                        and self.phase == Phase.LANDING)

    def _on_floor(self, now: float) -> bool:
        """Whether fresh motion capture has the quadrotor on the floor."""
        quad = self._pose.get('quad')
        if quad is None or self.age(now, 'quad') > self.cfg.mocap_timeout_s:
            return False
        return float(quad[2]) - self.landing.ground_z_m <= self.cfg.disarm_floor_m

    def _unconfirmed_text(self, now: float) -> str:
        quad = self._pose.get('quad')
        where = ('no fresh motion capture of the quadrotor' if quad is None
                 or self.age(now, 'quad') > self.cfg.mocap_timeout_s else
                 f'motion capture has the quadrotor '
                 f'{float(quad[2]) - self.landing.ground_z_m:.2f} m above the floor')
        return (f'drone reports disarmed in {self.state.value} over an unsigned link, but '
                f'{where}: not believed until it is within mission.disarm_floor_m '
                f'{self.cfg.disarm_floor_m:.2f} m of the floor (sign the link: '
                'msg_docs/mavlink.md)')

    # ----------------------------------------------------------------- queries
    def age(self, now: float, what: str) -> float:
        """Seconds since ``what`` ('quad', 'load', 'attitude', 'estimate') was last seen.

        After a stall of the mission itself (:meth:`update`), counted from the end of the
        stall: nothing could have been received while the station did not run.
        """
        return self._clock.age(now, self._seen.get(what))

    def _timeout(self, what: str) -> float:
        return {'quad': self.cfg.mocap_timeout_s, 'load': self.cfg.mocap_timeout_s,
                'attitude': self.cfg.attitude_timeout_s,
                'estimate': self.cfg.estimate_timeout_s}[what]

    def links_ok(self, now: float, with_estimate: bool = True) -> Tuple[bool, str]:
        """Whether motion capture, telemetry (and the estimate) are fresh, else why not."""
        ok, why, _ = self._link_check(now, with_estimate)
        return ok, why

    def _link_check(self, now: float, with_estimate: bool = True) -> Tuple[bool, str, str]:
        """(ok, why, which link) for :meth:`links_ok`."""
        names = _LINKS + (('estimate',) if with_estimate else ())
        for what in names:
            if what == 'estimate' and self._estimate_lost:
                return False, ('state estimate: lost (its health says no motion-capture '
                               'correction is behind it)'), what
            age = self.age(now, what)
            if age > self._timeout(what):
                when = 'never received' if math.isinf(age) else f'none for {age:.2f} s'
                return False, (f'{_LINK_TEXT[what]}: {when} (timeout '
                               f'{self._timeout(what):.2f} s)'), what
        return True, '', ''

    def hover_altitude(self) -> float:
        """World z of the hover set point [m]."""
        return self.landing.ground_z_m + self.cfg.hover_height_m

    def load_clearance_warnings(self) -> List[str]:
        """Settings that would put the hanging load on the floor, one line each.

        The load hangs ``cable_length_m`` below the quadrotor, and the quadrotor stands at
        ``flight.ground_z_m``: below ``ground_z_m + cable_length_m`` the load touches the
        floor. The hover height, the plan's waypoints and the geofence floor are checked.
        """
        low = self.landing.ground_z_m + self.cfg.cable_length_m
        why = (f'less than the {self.cfg.cable_length_m:.2f} m cable above '
               f'flight.ground_z_m {self.landing.ground_z_m:.2f} m (load on the floor below '
               f'z {low:.2f} m)')
        out = []
        if self.hover_altitude() < low:
            out.append(f'mission.hover_height_m: the hover at z {self.hover_altitude():.2f} m '
                       f'is {why}: the load never hangs free and take-off times out')
        for i, wp in enumerate(self.plan.waypoints):
            if wp.position[2] < low:
                out.append(f'plan.waypoints_m: waypoint {i + 1} at z {wp.position[2]:.2f} m is '
                           f'{why}: the load drags on the floor')
        if self.fence.lo[2] < low:
            out.append(f'geofence.min_m: z {self.fence.lo[2]:.2f} m is {why}: a Manual goal '
                       f'there sets the load down (raise it to at least {low:.2f} m)')
        return out

    def cable_distance(self) -> Optional[float]:
        """Measured quadrotor-to-load distance [m], if both bodies were seen."""
        if 'quad' not in self._pose or 'load' not in self._pose:
            return None
        return float(np.linalg.norm(self._pose['quad'] - self._pose['load']))

    # ----------------------------------------------------------------- events
    def check(self, event: Event, now: float) -> Decision:
        """Whether ``event`` would be accepted now (changes nothing)."""
        event = Event(event)
        target = TRANSITIONS.get((self.state, event))
        if target is None:
            return self._no(self._not_allowed(event))
        if event == Event.INIT:
            ok, why = self.links_ok(now, with_estimate=False)
            if not ok:
                return self._no(f'init refused: {why}')
            if self._drone_link is False:
                return self._no('init refused: drone/status reports the link down')
            why = self._ground_mismatch() or self._battery_too_low()
            if why:
                return self._no(f'init refused: {why}')
        elif event == Event.TAKEOFF:
            if self.phase == Phase.LANDING:
                return self._no("takeoff refused: still landing; wait for phase 'landed'")
            ok, why = self.links_ok(now)
            if not ok:
                return self._no(f'takeoff refused: {why}')
            why = self._battery_too_low()
            if why:
                return self._no(f'takeoff refused: {why}')
        elif event in (Event.MANUAL, Event.AUTOMATIC):
            if self.state == MissionState.HOVER and self.phase != Phase.HOVERING:
                return self._no(f'{event.value} refused: take-off not complete (phase '
                                f"{self.phase}); wait for phase 'hovering'")
            ok, why = self.links_ok(now)
            if not ok:
                return self._no(f'{event.value} refused: {why}')
            why = self.load_refusal() if event == Event.AUTOMATIC else ''
            if why:
                return self._no(f'automatic refused: {why}')
        return Decision(True, f'{self.state.value} -> {target.value}', self.state, self.phase)

    def _not_allowed(self, event: Event) -> str:
        s = self.state
        if event == Event.LAND and s == MissionState.IDLE:
            if self.phase != Phase.LANDING:
                return 'land refused: already on the ground (Idle)'
            # Say why: a script that asked to land may not know the mission landed on its own.
            why = self.counters.last_landing_reason if self._landing_automatic else ''
            return 'land refused: already landing' + (f' ({why})' if why else '')
        if event == Event.LAND and s == MissionState.OFF:
            return 'land refused: motors are off (Off)'
        allowed = [k[0].value for k in TRANSITIONS if k[1] == event]
        return f'{event.value} refused: not allowed in {s.value} (only from {", ".join(allowed)})'

    def refuse(self, reason: str) -> Decision:
        """Record a refusal decided outside the state machine (e.g. the drone said no)."""
        self.counters.refused_events += 1
        self.counters.last_refusal = reason
        return self._no(reason)

    def _no(self, reason: str) -> Decision:
        return Decision(False, reason, self.state, self.phase)

    def request(self, event: Event, now: float) -> Decision:
        """Apply ``event`` if its guard passes; a refusal changes nothing but the counters."""
        event = Event(event)
        d = self.check(event, now)
        if not d.accepted:
            return self.refuse(d.reason)
        old = self.state
        if event == Event.KILL:
            self._to_off()
        elif event == Event.INIT:
            self.state = MissionState.IDLE
            self.phase = Phase.IDLE
        elif event == Event.TAKEOFF:
            snap = self.snapshot
            self.takeoff_point = snap.position[0:2].copy()
            self.reference = np.array([snap.position[0], snap.position[1],
                                       self.hover_altitude()])
            self.state = MissionState.HOVER
            self.phase = Phase.TAKING_OFF
            self._t_takeoff = now
            self._free_since = None
        elif event == Event.AUTOMATIC:
            self.progress.restart()
            self.reference = self.progress.target.copy()
            self.state = MissionState.AUTO
            self.phase = self.progress.phase
        elif event == Event.MANUAL:
            self.state = MissionState.MANUAL
            self.phase = Phase.MANUAL
        elif event == Event.LAND:
            self._begin_landing(now)
        self.counters.accepted_events += 1
        return Decision(True, f'{old.value} -> {self.state.value} ({self.phase})', self.state,
                        self.phase)

    def set_goal(self, now: float, point: Sequence[float], frame_id: str = 'map') -> Decision:
        """A Manual-mode set point: accepted only in Manual, in the world frame, in the fence."""
        if self.state != MissionState.MANUAL:
            return self._refuse_goal(f'goal refused: goals are taken in Manual only, mission '
                                     f'is {self.state.value}')
        if frame_id != self.world_frame:
            return self._refuse_goal(f"goal refused: frame_id {frame_id!r}, expected "
                                     f"{self.world_frame!r}")
        ok, why = self.fence.check(point)
        if not ok:
            return self._refuse_goal(f'goal refused: outside the geofence: {why}')
        self.reference = np.asarray(point, dtype=float).copy()
        self.counters.accepted_goals += 1
        return Decision(True, f'goal {np.round(self.reference, 3).tolist()} accepted',
                        self.state, self.phase)

    def _refuse_goal(self, reason: str) -> Decision:
        self.counters.refused_goals += 1
        self.counters.last_refusal = reason
        return self._no(reason)

    def _to_off(self, reason: str = '') -> None:
        """Off; ``reason`` is given when the mission went there on its own."""
        self.state = MissionState.OFF
        self.phase = Phase.OFF
        if reason:
            self.counters.last_off_reason = reason

    def _begin_landing(self, now: float, automatic: bool = False) -> None:
        snap = self.snapshot
        self.state = MissionState.IDLE
        self.phase = Phase.LANDING
        self._landing_automatic = automatic
        self._detector.reset()
        self._touched_at = None
        self._land_t0 = now
        if snap is not None:
            self._land_z0 = float(snap.position[2])
            self.reference = np.array([snap.position[0], snap.position[1],
                                       self.landing.ground_z_m])
        else:
            self._land_z0 = self.hover_altitude()

    def _hand_over(self, reason: str) -> Notice:
        """Give the vehicle to the autopilot's land mode and go Off (nothing to close a
        landing law's loop on)."""
        old = self.state
        self._to_off(f'{reason} (in {old.value}): the autopilot lands')
        self.counters.autopilot_handovers += 1
        self.counters.last_landing_reason = reason
        return Notice('error', f'{reason}: the autopilot lands on its own (drone/land); '
                               f'{old.value} -> Off, nothing is commanded until mission/init',
                      action=AUTOPILOT_LAND)

    def _auto_land(self, now: float, reason: str) -> Notice:
        old = self.state
        self._begin_landing(now, automatic=True)
        self.counters.automatic_landings += 1
        self.counters.last_landing_reason = reason
        return Notice('warn', f'landing ({old.value} -> Idle): {reason}')

    # ----------------------------------------------------------------- periodic
    def update(self, now: float) -> List[Notice]:
        """Advance phases and apply the automatic landings; returns what happened.

        Called periodically (mission.update_hz). A gap since the previous call means the
        mission itself did not run (the ground station stalled, not a link): longer than
        ``station_stall_s`` while flying it lands and says so; longer than half the shortest
        link timeout the link ages restart at ``now`` (see :meth:`age`).
        """
        notices: List[Notice] = []
        cfg = self.cfg
        gap = self._clock.update(now)
        if gap > self._clock.resume_gap_s:
            self.counters.station_stalls = self._clock.stalls
            if self.state in FLYING and gap >= cfg.station_stall_s:
                return [self._auto_land(now, f'ground station stalled: the mission did not '
                                             f'run for {gap:.2f} s (limit '
                                             f'{cfg.station_stall_s:.2f} s)')]
            if self.state in FLYING:
                notices.append(Notice('warn', f'the mission did not run for {gap:.2f} s '
                                              '(ground station stall): link timeouts count '
                                              'from now'))
        return notices + self._update_states(now)

    def _update_states(self, now: float) -> List[Notice]:
        if self.state not in FLYING:
            self._battery_low_since = None
        if self._disarm_unconfirmed and self._drone_armed is False and self._on_floor(now):
            self._disarm_unconfirmed = False
            old = self.state
            self._to_off(f'drone reports disarmed in {old.value} (confirmed: on the floor)')
            return [Notice('warn', f'drone reports disarmed, now on the floor: {old.value} -> '
                                   'Off')]
        if self._in_air():
            ok, why, what = self._link_check(now)
            if not ok and what in MEASUREMENT_CHAIN:
                return [self._hand_over(f'measurement chain lost: {why}')]
        if self.state in FLYING:
            ok, why = self.links_ok(now)
            if not ok:
                return [self._auto_land(now, f'link loss: {why}')]
            snap = self.snapshot
            if self.phase != Phase.TAKING_OFF:
                inside, why = self.fence.check(snap.position, self.cfg.breach_margin_m)
                if not inside:
                    return [self._auto_land(now, f'geofence breach: {why}')]
            why = self._battery_empty(now)
            if why:
                return [self._auto_land(now, why)]
        if self.state == MissionState.HOVER and self.phase == Phase.TAKING_OFF:
            return self._update_takeoff(now)
        if self.state == MissionState.AUTO:
            return self._update_plan(now)
        if self.state == MissionState.IDLE and self.phase == Phase.LANDING:
            return self._update_landing(now)
        return []

    def _update_takeoff(self, now: float) -> List[Notice]:
        snap = self.snapshot
        cfg = self.cfg
        dist = self.cable_distance()
        free = (abs(snap.position[2] - self.hover_altitude()) <= cfg.altitude_tolerance_m
                and cable_angle(snap.theta_l, snap.phi_l) <= cfg.free_swing_rad
                and dist is not None and dist >= cfg.cable_taut_ratio * self.cable_length())
        if free:
            if self._free_since is None:
                self._free_since = now
            if now - self._free_since >= cfg.free_hold_s:
                self.phase = Phase.HOVERING
                return [Notice('info', f'take-off complete after {now - self._t_takeoff:.1f} s:'
                                       f' load hangs free at z {snap.position[2]:.2f} m')]
        else:
            self._free_since = None
        if now - self._t_takeoff > cfg.takeoff_timeout_s:
            d = 'unknown' if dist is None else (
                f'{dist:.2f} m, taut from {cfg.cable_taut_ratio:.2f} x '
                f'{self.cable_length():.2f} m {self.cable_source()}')
            return [self._auto_land(now, f'take-off not complete after '
                                         f'{cfg.takeoff_timeout_s:.0f} s (z '
                                         f'{snap.position[2]:.2f} m, cable distance {d}, swing '
                                         f'{cable_angle(snap.theta_l, snap.phi_l):.3f} rad)')]
        return []

    def _update_plan(self, now: float) -> List[Notice]:
        snap = self.snapshot
        before = self.progress.phase
        if not self.progress.update(now, snap.position, snap.theta_l, snap.phi_l):
            return []
        self.reference = self.progress.target.copy()
        self.phase = self.progress.phase
        notices = [Notice('info', f'{before} reached and settled; now {self.phase}')]
        if self.progress.done and self.plan.land_at_end:
            notices.append(self._auto_land(now, 'flight plan complete'))
        return notices

    def _update_landing(self, now: float) -> List[Notice]:
        # The measurement chain is checked before (a lost one hands over): here the estimate
        # is fresh. Only a measured one may declare a touchdown: a prediction that has run
        # into the floor is no proof the vehicle has.
        snap = self.snapshot
        if snap is None or snap.health != MEASURED:
            return []
        z_sp = self._land_z0 - self.landing.rate_mps * (now - self._land_t0)
        if self._detector.update(now, snap.position[2], snap.velocity[2], z_sp):
            # 'landed' means the motors idle on the floor: kill is safe from then on. The
            # controller spools down from touchdown (landing.spool_down_s); a kill during
            # the ramp would drop the vehicle the last centimetres after all.
            if self._touched_at is None:
                self._touched_at = now
            if now - self._touched_at >= self.landing.spool_down_s:
                self.phase = Phase.LANDED
                return [Notice('info', f'landed: {self._detector.reason}, spooled down '
                                       f'over {self.landing.spool_down_s:.2f} s')]
        return []
