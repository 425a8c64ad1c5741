"""The controller's flight-law supervisor: which law flies, and when nothing is commanded.

ROS-free; ``nodes/controller_node.py`` turns messages into calls of
:class:`FlightLawSupervisor` and its :class:`LawOutput` back into messages.

Off -> nothing. Idle -> idle thrust, zero tilt, reached from a landing by the spool-down it
began; Idle with phase 'landing' -> the landing law. Hover -> the hover law. Auto and Manual ->
the configured tracking law (LQI, MPC-I, MPC-du), started bumplessly from the last applied
command toward a set point shaped along a minimum-jerk path, with the integral held while the
set point moves; on a solver error (or MPC-du without u_hat) it falls back to the hover law
until the mission leaves Auto/Manual. The LTV MPC with a plan source
(:meth:`FlightLawSupervisor.attach_planner`) flies each leg's plan instead of the shaped set
point, holding until it comes and shaped when it does not (:mod:`.plan_legs`). The watchdog
(:mod:`.upstream_watch`) stops commanding on a silent mission or a lost estimate in flight, or
flies the open-loop descent (``landing.on_estimate_loss: open_loop``); in Idle without an
estimate it keeps idle thrust.
"""

from dataclasses import dataclass
import math
import threading
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from .commands import Command, Reference
from .errors import SlungLoadError
from .estimator import LOST, StateEstimate
from .factory import build_controller, build_model
from .flight_laws import (LAW_HOVER, LAW_IDLE, LAW_LAND, LAW_TRACK, HoverController,
                          HoverGains, IdleLaw, LandingController, LandingParams, bumpless_start)
from .flight_plan import waypoint_index
from .integral_hold import IntegralHold, IntegralHoldParams
from .params import ControllerParams, VehicleParams
from .plan_legs import PlanLegParams, PlanLegs
from .reference_shaping import ReferenceShaper, ShapingParams
from .upstream_watch import UpstreamWatch, WatchLimits

__all__ = ['FlightLawSupervisor', 'LawOutput', 'PHASES', 'PENDING', 'AIRBORNE', 'NO_SET_POINT',
           'mode_for']

#: The set point reported under every law but tracking (read only, never modified).
NO_SET_POINT = np.full(3, np.nan)
#: Laws under which the vehicle flies (a lost estimate there is the measurement chain's loss).
AIRBORNE = ('hover', 'track', 'track_fallback', 'land', 'open_loop')
#: Phases the mission publishes with each state (mission/state and mission/phase are two
#: topics, so for a moment after a change the controller can hold a new state with an old phase).
PHASES = {'Idle': ('idle', 'landing', 'landed'), 'Hover': ('taking_off', 'hovering'),
          'Auto': ('holding',), 'Manual': ('manual',)}
PENDING = 'pending'


def mode_for(state: Optional[str], phase: Optional[str]) -> Optional[str]:
    """The flight law for a mission state and phase: None (publish nothing), 'idle', 'land',
    'hover', 'track', or PENDING while the phase does not belong to the state yet."""
    if state not in PHASES:
        return None  # Off (at once, whatever the phase), or no state yet
    if phase not in PHASES[state] and not (state == 'Auto' and str(phase).startswith('waypoint')):
        return PENDING
    if state == 'Idle':
        return 'land' if phase == 'landing' else 'idle'
    if state == 'Hover':
        return 'hover'
    return 'track'


@dataclass(frozen=True)
class LawOutput:
    """One command to publish.

    Attributes:
        command: The law's command (thrust [N], attitude references [rad], solver figures).
        law: Law code (core.flight_laws LAW_*), as control/solver reports it.
        set_point: Position set point of the tracking law, world frame [m]; nan otherwise.
    """

    command: Command
    law: int
    set_point: np.ndarray


class FlightLawSupervisor:
    """Mode selection, law entry, tracking with fallback, and the watchdog's decisions.

    Thread-safe for mission inputs from one thread and estimates/watchdog ticks from
    another (the node's two callback groups).

    Args:
        p: Flat parameters (vehicle.*, controller.*, rates.control_hz, landing.*, hover_law.*,
            flight.*, freshness.*).
        log: ``log(level, text)`` with level 'info', 'warning', 'warning_throttled',
            'error' or 'error_throttled' (the last two at most once a second).
    """

    def __init__(self, p: Dict[str, object], log: Callable[[str, str], None] = lambda *a: None):
        self._log = log
        self.vehicle = VehicleParams.from_params(p)
        self.cp = ControllerParams.from_params(p)
        self.ts = self.cp.ts
        self.tracker = build_controller(self.vehicle, self.cp, build_model(self.vehicle, self.cp))
        self.gains = HoverGains.from_params(p)
        self.landing_params = LandingParams.from_params(p)
        self._laws(self.vehicle)
        #: The configured vehicle: its load is the prior an identified one replaces.
        self.prior = self.vehicle
        self._offered = None
        self.shaper = ReferenceShaper(ShapingParams.from_params(p))
        self.integral_hold = IntegralHold(IntegralHoldParams.from_params(p))
        # Only LQI and MPC-I with error feedback have an integral the hold applies to.
        self._holds = (self.integral_hold.params.enabled and self.cp.kind != 'mpc_du'
                       and self.cp.feedback == 'error')
        self.watch = UpstreamWatch(WatchLimits.from_params(p))
        self.est_timeout_s = self.watch.limits.estimate_timeout_s
        #: The position set point the tracking law follows (nan outside Auto and Manual).
        self.set_point = NO_SET_POINT
        #: Why nothing is commanded now ('' while commanding).
        self.stop_reason = ''
        #: The law flying: None, 'idle', 'land', 'hover', 'track', 'track_fallback',
        #: 'open_loop' or 'stopped'.
        self.mode: Optional[str] = None
        self.mission_state: Optional[str] = None
        self.mission_phase: Optional[str] = None
        self.reference: Optional[np.ndarray] = None
        self.u_last: Optional[np.ndarray] = None
        self.fallbacks_total = 0
        self.solves = 0
        self.solve_times_ms = []  # since the diagnostics last took them
        self._lock = threading.Lock()
        self._selected: Optional[str] = None
        self._last_est: Optional[StateEstimate] = None
        self._mismatch_logged = False
        #: The LTV MPC's legs (:mod:`.plan_legs`) once a plan source is attached.
        self.legs: Optional[PlanLegs] = None
        self.leg_params = PlanLegParams.from_params(p) if self.cp.kind == 'ltv_mpc' else None
        #: The mission's waypoints (:meth:`set_route`), as (x, y, z) tuples [m].
        self.route: List[Tuple[float, ...]] = []

    def attach_planner(self, client) -> None:
        """Fly each leg of the LTV MPC on a plan from ``client`` (see :mod:`.plan_legs`).

        Raises:
            SlungLoadError: The tracking law is not the LTV MPC.
        """
        if self.cp.kind != 'ltv_mpc':
            raise SlungLoadError(f'attach_planner: controller.type is {self.cp.kind}, plans '
                                 f'are flown by ltv_mpc only')
        self.legs = PlanLegs(client, self.tracker, self.shaper, self.leg_params, self._log)

    def set_route(self, waypoints) -> None:
        """The mission's plan (mission/plan), waypoints (n, 3) in flight order [m]; checked
        finite by the caller. The LTV MPC plans its next leg ahead from it."""
        with self._lock:
            self.route = [tuple(float(v) for v in w) for w in waypoints]

    def next_leg(self, ref: Optional[np.ndarray]):
        """(start, goal) [m], as tuples, of the mission's next leg of the route, or None.

        In Hover the next leg starts at the hover reference and goes to the first waypoint;
        in Auto, on phase 'waypoint i/n' (and a route of n waypoints), from waypoint i to
        waypoint i + 1. Legs shorter than ``controller.plan_worker.min_distance_m`` are
        shaped, not planned: the next leg is then the one after.
        """
        with self._lock:
            state, phase, route = self.mission_state, self.mission_phase, self.route
        if not route or self.leg_params is None:
            return None
        if state == 'Hover' and ref is not None:
            i, start = 0, tuple(float(v) for v in ref)
        elif state == 'Auto':
            w = waypoint_index(phase or '')
            if w is None or w[1] != len(route):
                return None
            i, start = w[0] + 1, route[w[0]]
        else:
            return None
        while i < len(route):
            if math.dist(route[i], start) >= self.leg_params.min_distance_m:
                return start, route[i]
            start, i = route[i], i + 1
        return None

    def _laws(self, vehicle: VehicleParams) -> None:
        self.hover = HoverController(vehicle, self.gains, self.ts, self.landing_params.ground_z_m)
        self.landing = LandingController(vehicle, self.gains, self.landing_params, self.ts)
        self.idle = IdleLaw(vehicle, self.landing_params.spool_down_s)

    # ---- an identified load ----------------------------------------------------------------

    def offer_model(self, vehicle: VehicleParams, tracker) -> None:
        """A vehicle with an identified load and its tracking law, built off the control
        thread (io/model_rebuild.py); taken at the next estimate that is not tracking."""
        with self._lock:
            self._offered = (vehicle, tracker)

    def _take_offered(self, mode: Optional[str]) -> None:
        # Only outside tracking and landing: those laws would need a bumpless restart. The
        # hover law keeps its set point and its thrust: the integral gives up what the new
        # hover thrust now carries.
        if self._offered is None or mode in ('track', 'land') or self.mode in (
                'track', 'track_fallback', 'land', 'open_loop'):
            return
        with self._lock:
            (vehicle, tracker), self._offered = self._offered, None
        old = self.hover
        df = vehicle.f_eq - self.vehicle.f_eq
        self.vehicle, self.tracker = vehicle, tracker
        if self.legs is not None:
            self.legs.set_tracker(tracker)
        self._laws(vehicle)
        self.hover.z_sp, self.hover._last = old.z_sp, old._last
        self.hover.alt.reset(old.alt.integral - df)
        self._log('info', f'{self.cp.kind} and flight laws now on cable {vehicle.l:.3f} m, load '
                          f'{vehicle.m_l * 1e3:.1f} g (hover thrust {vehicle.f_eq:.3f} N)')

    # ---- mission inputs ------------------------------------------------------------------

    def set_mission_state(self, state: str) -> None:
        """mission/state."""
        with self._lock:
            if state != self.mission_state:
                self._log('info', f'mission state {self.mission_state} -> {state}')
            self.mission_state = state

    def set_mission_phase(self, phase: str) -> None:
        """mission/phase."""
        with self._lock:
            self.mission_phase = phase

    def mission_heartbeat(self, t: float) -> None:
        """mission/heartbeat received at ``t`` [s]."""
        with self._lock:
            self.watch.mission(t)

    def set_reference(self, point: np.ndarray) -> None:
        """mission/reference, world frame [m] (already checked finite and in frame)."""
        with self._lock:
            self.reference = np.asarray(point, dtype=float)

    def take_solve_times(self):
        """Solve times [ms] since the last call."""
        out, self.solve_times_ms = self.solve_times_ms, []
        return out

    def selected_mode(self) -> Optional[str]:
        """The law for the mission state now; while the phase lags the state, the last one."""
        with self._lock:
            state, phase = self.mission_state, self.mission_phase
        mode = mode_for(state, phase)
        if mode == PENDING:
            return self._selected
        self._selected = mode
        return mode

    # ---- estimate -> law -------------------------------------------------------------------

    def on_estimate(self, est: StateEstimate, t: float) -> Optional[LawOutput]:
        """Run the law on a new estimate (in order, already checked).

        Args:
            est: The estimate.
            t: Its arrival time on the node's clock [s] (feeds the watchdog).

        Returns:
            The command to publish (stamped with the estimate's stamp), or None.
        """
        with self._lock:
            self.watch.estimate(t, lost=est.health == LOST)
        if est.health == LOST:
            return None
        self._last_est = est
        if self.stop_reason:
            return None
        mode = self.selected_mode()
        self._take_offered(mode)
        with self._lock:
            ref = self.reference
        if mode is None:
            self.mode = None
            return None
        cmd, law = self._run(mode, est, ref)
        return self._out(cmd, law)

    def _out(self, cmd: Command, law: int) -> LawOutput:
        self.u_last = cmd.u
        return LawOutput(cmd, law, self.set_point)

    def _enter_idle(self, stamp: float) -> None:
        # From a landing (closed or open loop) the spool-down it began goes on; from anything
        # else (init) idle thrust applies at once.
        if self.mode in ('land', 'open_loop') and self.u_last is not None:
            self.idle.spool_from(stamp, float(self.u_last[0]))
        else:
            self.idle.reset()

    def _enter(self, mode: str, est: StateEstimate, ref: np.ndarray) -> None:
        if mode == 'idle':
            self._enter_idle(est.stamp)
        elif mode == 'hover':
            self.hover.reset(est)
        elif mode == 'land':
            self.landing.reset(est, self.u_last)
        elif mode == 'track':
            # The shaped set point starts where the vehicle is, so the law starts on zero
            # position error and the move to the target follows the minimum-jerk path.
            self.integral_hold.reset()
            if self.legs is not None:
                # The first target is a leg like any other: planned from here.
                self.legs.reset(est.xi[0:3])
                sp = est.xi[0:3].copy()
            else:
                self.shaper.reset(est.xi[0:3])
                sp = self.shaper.update(est.stamp, ref)
            bumpless_start(self.tracker, est, Reference(sp, self.vehicle.yaw), self.u_last)
        self._log('info', f'flight law {self.mode} -> {mode}')
        self.mode = mode

    def _run(self, mode: str, est: StateEstimate, ref: Optional[np.ndarray]):
        planning = mode in ('hover', 'track') and self.mode != 'track_fallback'
        if self.legs is not None and planning:
            ahead = self.next_leg(ref)
            if ahead is not None:
                self.legs.plan_ahead(*ahead, est.stamp)
        if ref is None:
            # No reference yet (a mission that has not taken off): hold where the vehicle is.
            ref = est.xi[0:3].copy()
        if mode != self.mode and not (mode == 'track' and self.mode == 'track_fallback'):
            self._enter(mode, est, ref)
        yaw = self.vehicle.yaw
        if mode != 'track':
            self.set_point = NO_SET_POINT
        if mode == 'idle':
            return self.idle.compute(est.stamp, yaw), LAW_IDLE
        if mode == 'land':
            return self.landing.compute(est, yaw), LAW_LAND
        if mode == 'hover':
            return self.hover.compute(est, Reference(ref, yaw)), LAW_HOVER
        return self._track(est, ref)

    def _track(self, est: StateEstimate, ref: np.ndarray):
        held = None
        if self.legs is not None and self.mode != 'track_fallback':
            # The LTV MPC's reference is the plan's goal while it flies the plan (its
            # tables hold the path), else the held or shaped set point.
            self.set_point, position = self.legs.set_point(est, ref)
            r = Reference(position, self.vehicle.yaw)
        else:
            self.set_point = self.shaper.update(est.stamp, ref)
            if self._holds:
                held = self.integral_hold.update(est.stamp, self.set_point, est.xi[0:3],
                                                 self.shaper.moving)
            r = Reference(self.set_point, self.vehicle.yaw, held)
        if self.mode == 'track_fallback':
            # Stays on the hover law until the mission leaves Auto/Manual: flipping back and
            # forth between laws would be worse than holding.
            return self._fallback(est, r, 'held')
        if self.cp.kind == 'mpc_du' and est.u_hat is None:
            if not self._mismatch_logged:
                self._log('error', 'controller.type mpc_du but estimator/state has no u_hat '
                          '(estimator runs without disturbance states; give it controller.type '
                          'mpc_du): holding with the hover law')
                self._mismatch_logged = True
            return self._fallback(est, r, 'no_u_hat')
        try:
            cmd = self.tracker.compute(est, r)
        except SlungLoadError as exc:
            self._log('error_throttled', f'{self.cp.kind} failed: {exc}')
            return self._fallback(est, r, 'error')
        self.solves += 1
        self.solve_times_ms.append(cmd.solve_time_ms)
        if cmd.fallback:
            self.fallbacks_total += 1
            self._log('warning_throttled', f'{self.cp.kind}: {cmd.status}')
        return cmd, LAW_TRACK

    def _fallback(self, est: StateEstimate, ref: Reference, why: str):
        if self.mode != 'track_fallback':
            self.hover.reset(est)
            self.mode = 'track_fallback'
            self._log('warning', f'flight law track -> hover law ({why})')
        self.fallbacks_total += 1
        self.solves += 1
        cmd = self.hover.compute(est, ref)
        cmd.fallback = True
        cmd.status = f'fallback:{why}'
        return cmd, LAW_HOVER

    # ---- watchdog --------------------------------------------------------------------------

    def on_watchdog(self, t: float) -> Optional[LawOutput]:
        """The control-rate watchdog tick at ``t`` [s] on the node's clock.

        Returns:
            A command to publish now (stamped ``t``): the open-loop descent, or idle thrust
            on the ground without an estimate; None otherwise (the estimates drive the law,
            or nothing is commanded).
        """
        with self._lock:
            gap = self.watch.clock.update(t)
            state = self.mission_state
        if gap > self.watch.clock.resume_gap_s:
            self._log('warning_throttled', f'the controller did not run for {gap:.2f} s '
                      '(station stall): input timeouts count from now')
        mode = self.selected_mode()
        with self._lock:
            verdict = self.watch.check(t, state, airborne=mode in AIRBORNE)
        if verdict.action == 'stop':
            if not self.stop_reason:
                self._log('error', f'{verdict.reason}: stopped commanding; the drone bridge '
                          "hands the vehicle to the autopilot's landing")
                self.stop_reason = verdict.reason
                self._log('info', f'flight law {self.mode} -> stopped')
                self.mode = 'stopped'
                self.set_point = NO_SET_POINT
            return None
        if self.stop_reason:
            if mode is not None:
                self._log('warning', f'inputs back after "{self.stop_reason}": commanding again')
            self.stop_reason = ''
            self.mode = None
        if mode is None:
            self.mode = None
            return None
        if verdict.action == 'open_loop':
            if self.mode != 'open_loop':
                self._log('error', f'{verdict.reason}: open-loop descent '
                          '(landing.on_estimate_loss open_loop)')
                if self.mode != 'land':
                    # A closed-loop landing in progress keeps its touchdown; anything else
                    # starts a fresh descent.
                    self.landing.reset_open_loop()
                self.mode = 'open_loop'
            last = self._last_est
            height = (math.inf if last is None
                      else float(last.xi[2]) - self.landing_params.ground_z_m)
            cmd, law = self.landing.open_loop(t, height, self.vehicle.yaw), LAW_LAND
        elif mode == 'idle' and self.watch.estimate_age(t) > self.est_timeout_s:
            # On the ground without an estimate: idle thrust keeps the vehicle armed and still.
            if self.mode != 'idle':
                self._log('info', f'flight law {self.mode} -> idle (no estimate)')
                self._enter_idle(t)
                self.mode = 'idle'
            cmd, law = self.idle.compute(t, self.vehicle.yaw), LAW_IDLE
        else:
            return None
        self.set_point = NO_SET_POINT
        return self._out(cmd, law)
