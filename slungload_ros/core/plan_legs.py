"""Which set point the LTV MPC tracks on each leg in the graph: its plan, a hold, or shaping.

ROS-free; :class:`~.flight_supervisor.FlightLawSupervisor` calls :class:`PlanLegs` on each
tracking step. The plans come from a client (in the graph ``io/plan_worker.py``, a process of
its own: planning and condensing in the controller's process stalled its loop) with two
calls that never block: ``request(start, goal, vehicle, params, A, B)`` returns a sequence
number or a failed reply at once, and ``poll()`` returns a reply or None. A reply has ``seq``,
``ok``, ``tables`` (:class:`~.ltv_mpc.PlanTables`), ``reason``, and the cost figures
``take_ms``, ``take_cpu_ms``, ``wait_ms``. A client may also have ``prepare(vehicle,
params)``, called when the LTV MPC is rebuilt for an identified load.

On a new target at least ``min_distance_m`` from the set point the set point holds where it
is and a plan is requested from where the vehicle is (at rest there: the planner plans from
rest) to the target. When the plan comes, the LTV MPC tracks it from that step
(``set_plan(tables, t_start=est.stamp)``); the reported set point is the plan's position.
When the request fails (the client's reason: worker dead, timed out, the planner raised or
returned its minimum-jerk fallback instead of an optimal plan),
the leg goes on the minimum-jerk shaped set point from the hold, as without a planner, and
the reason is logged and kept. A shorter move is shaped at once.

Planning ahead (``plan_ahead``): the caller names the next leg of the mission's plan
(:meth:`PlanLegs.plan_ahead`, from rest at its start to its goal) while the vehicle hovers or
dwells at a waypoint, and the client plans it while nothing else is asked of it (one request
at a time: a request supersedes the one before, so a leg's own request always wins). When
that leg's target comes and the vehicle is within ``ahead_max_offset_m`` of the plan's start,
the leg flies the plan at once; a plan made ahead that is still being made is waited for
rather than asked again. Planned from the target's own start, not from where the vehicle
will be, the plan starts that far off: the arrival radius of the mission bounds it. A
rebuilt LTV MPC (an identified load) drops the plans made for the old one, unless its masses
and cable are within ``ahead_keep_mass_ratio`` and ``ahead_keep_cable_m`` of theirs. A request
the client cannot take (its process is starting) is asked again a second later; a plan that
failed is not asked again, and its leg is planned when it starts.
"""

from dataclasses import dataclass
import math
from typing import Callable, List, Optional, Tuple

import numpy as np

from ..params.config import schema_defaults, schema_values
from .estimator import StateEstimate
from .reference_shaping import ReferenceShaper

__all__ = ['PlanLegParams', 'PlanLegs', 'HOLD', 'PLANNED', 'SHAPED']

HOLD, PLANNED, SHAPED = 'hold', 'planned', 'shaped'
#: Plans made ahead kept at once: the next leg's, and the one after it when the mission's
#: phase comes before its reference.
_READY_MAX = 2
#: A request to plan ahead that the client did not take is asked again after this [s].
_AHEAD_RETRY_S = 1.0
#: (start, goal) [m] of a leg planned ahead, as plain tuples: the same leg comes at every
#: control step, and comparing tuples costs a fraction of comparing arrays.
Leg = Tuple[Tuple[float, ...], Tuple[float, ...]]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.allclose(a, b, atol=1e-9, rtol=0.0))


def _rounded(point) -> list:
    return [round(float(v), 3) for v in point]


@dataclass(frozen=True)
@schema_defaults('controller.plan_worker.')
class PlanLegParams:
    """``controller.plan_worker.*``.

    Attributes:
        timeout_s: A plan not come this long after its request fails the leg [s].
        nice: Niceness increment of the planning process [1].
        min_distance_m: Shorter moves are shaped, not planned [m].
        path_period_s: Pose spacing of the published path [s].
        plan_ahead: Plan the next leg before it starts (:meth:`PlanLegs.plan_ahead`).
        ahead_max_offset_m: A plan made ahead flies only from this close to its start [m].
        ahead_keep_mass_ratio: A rebuilt LTV MPC keeps the plans made ahead if its masses
            differ by less than this fraction [1] ...
        ahead_keep_cable_m: ... and its cable by less than this [m].
    """

    timeout_s: float
    nice: int
    min_distance_m: float
    path_period_s: float
    plan_ahead: bool
    ahead_max_offset_m: float
    ahead_keep_mass_ratio: float
    ahead_keep_cable_m: float

    @classmethod
    def from_params(cls, p: dict) -> 'PlanLegParams':
        """From flat parameters (schema ranges; missing keys take the defaults)."""
        return cls(**schema_values(cls, p))


class PlanLegs:
    """The leg state of the module docstring, for one LTV MPC.

    Args:
        client: The plan source (see the module docstring).
        tracker: The :class:`~.ltv_mpc.LTVMPCController` (its vehicle, params and model
            go with each request; ``set_plan`` takes the tables).
        shaper: The supervisor's set-point shaper, used for the shaped legs.
        params: Settings.
        log: ``log(level, text)`` as the supervisor's.
    """

    def __init__(self, client, tracker, shaper: ReferenceShaper, params: PlanLegParams,
                 log: Callable[[str, str], None]):
        self.client = client
        self.tracker = tracker
        self.shaper = shaper
        self.params = params
        self._log = log
        #: HOLD, PLANNED, SHAPED, or None before the first target.
        self.mode: Optional[str] = None
        self.target: Optional[np.ndarray] = None
        self.hold = np.zeros(3)
        self._seq: Optional[int] = None
        self.tables = None
        self.t_start = 0.0
        #: Plans flown, legs shaped because their plan failed, and why the last one failed.
        self.planned = 0
        self.failed = 0
        self.last_failure = ''
        #: Controller-side cost of each plan taken: wall [ms], thread CPU [ms], and the wait
        #: from request to plan [ms].
        self.take_ms: List[float] = []
        self.take_cpu_ms: List[float] = []
        self.wait_ms: List[float] = []
        #: A plan taken since the node last published one (the node clears it), or
        #: False for a failed leg (the node clears the published path).
        self.new_path = None
        #: Legs flown on a plan made ahead, and plans made ahead that failed.
        self.ahead_flown = 0
        self.ahead_failed = 0
        self._ahead_seq: Optional[int] = None
        self._ahead_leg: Optional[Leg] = None
        #: The leg whose plan ahead failed or was not taken, and when to ask again (None:
        #: never, a failed plan).
        self._ahead_refused: Optional[Tuple[Leg, Optional[float]]] = None
        #: (leg, reply) of plans made ahead, oldest first.
        self._ready: List[Tuple[Leg, object]] = []
        self._seq_ahead = False

    def set_tracker(self, tracker) -> None:
        """A rebuilt LTV MPC (an identified load): the client builds its planner for the new
        vehicle now, if it can, rather than within the next leg's timeout."""
        old, self.tracker = self.tracker.vehicle, tracker
        if self._same_load(old, tracker.vehicle):
            if self._ready or self._ahead_leg is not None:
                self._log('info', 'plans made ahead kept: the identified load is within '
                                  f'{self.params.ahead_keep_mass_ratio:.0%} of the masses and '
                                  f'{self.params.ahead_keep_cable_m:g} m of the cable they '
                                  f'were made for')
        else:
            self._ready.clear()
            self._ahead_seq = self._ahead_leg = self._ahead_refused = None
        prepare = getattr(self.client, 'prepare', None)
        if prepare is not None:
            prepare(tracker.vehicle, tracker.params)

    def reset(self, position) -> None:
        """Tracking starts: the set point is at rest at ``position`` [m], no target yet."""
        self.mode, self.target, self._seq = None, None, None
        self.hold = np.asarray(position, dtype=float).copy()
        self.shaper.reset(self.hold)
        self.tracker.set_plan(None, 0.0)
        self.tables = None

    def _same_load(self, a, b) -> bool:
        """Whether plans for vehicle ``a`` fly ``b`` (masses and cable within the keep
        tolerances: closer than an identification's own spread)."""
        r = self.params.ahead_keep_mass_ratio
        return (abs(b.m_q - a.m_q) <= r * a.m_q and abs(b.m_l - a.m_l) <= r * a.m_l
                and abs(b.l - a.l) <= self.params.ahead_keep_cable_m)

    def plan_ahead(self, start, goal, now: float) -> None:
        """Have the leg from rest at ``start`` to ``goal`` [m] planned now, for when it starts.

        Idempotent: call it at every step with the mission's next leg and the time ``now``
        [s]. Nothing is asked while the current leg waits for its plan, for a leg already
        planned, being planned or failed, or for the leg being flown.
        """
        self._poll_ahead()
        if not self.params.plan_ahead or self._seq is not None:
            return
        leg = (tuple(float(v) for v in start), tuple(float(v) for v in goal))
        if leg == self._ahead_leg or any(leg == done for done, _ in self._ready):
            return
        if math.dist(*leg) < self.params.min_distance_m:
            return
        if self.target is not None and leg[1] == tuple(self.target.tolist()):
            return
        refused = self._ahead_refused is not None and self._ahead_refused[0] == leg
        if refused and (self._ahead_refused[1] is None or now < self._ahead_refused[1]):
            return
        tr = self.tracker
        out = self.client.request(np.array(leg[0]), np.array(leg[1]), tr.vehicle, tr.params,
                                  tr.model.A, tr.model.B)
        if isinstance(out, int):
            self._ahead_seq, self._ahead_leg = out, leg
            self._log('info', f'leg from {_rounded(leg[0])} to {_rounded(leg[1])}: planned '
                              f'ahead (request {out})')
            return
        # Not taken (the planning process is starting or was restarted): again in a second;
        # said once per leg.
        self._ahead_refused = (leg, now + _AHEAD_RETRY_S)
        if not refused:
            self._log('info', f'leg to {_rounded(leg[1])}: plan ahead not taken yet '
                              f'({out.reason}); asking again every {_AHEAD_RETRY_S:g} s')

    def _refuse_ahead(self, leg: Leg, reason: str) -> None:
        self.ahead_failed += 1
        self._ahead_refused = (leg, None)
        self._log('warning', f'leg to {_rounded(leg[1])}: no plan ahead ({reason}): it is '
                             f'planned when it starts')

    def _poll_ahead(self) -> None:
        """Take the reply to a plan made ahead, if it has come (never the leg's own)."""
        if self._ahead_seq is None or self._seq is not None:
            return
        r = self.client.poll()
        if r is None or r.seq != self._ahead_seq:
            return
        leg, self._ahead_seq, self._ahead_leg = self._ahead_leg, None, None
        why = self._unusable(r, np.array(leg[1]))
        if why:
            self._refuse_ahead(leg, why)
            return
        self._ready = (self._ready + [(leg, r)])[-_READY_MAX:]
        self._log('info', f'leg to {_rounded(leg[1])}: plan made ahead is ready '
                          f'({r.tables.plan.duration_s:.2f} s, came after {r.wait_ms:.0f} ms)')

    @staticmethod
    def _unusable(r, goal: np.ndarray) -> str:
        """Why reply ``r`` cannot be flown to ``goal``, or ''."""
        if not r.ok:
            return r.reason
        if not r.tables.plan.optimal:
            # The planner's own fallback (a failed or slow Ipopt solve) is a minimum-jerk path
            # with quasi-static states, which the nonlinear model does not follow: tracked
            # through its tables, the LTV MPC saturated (thrust at its minimum, the tilt at
            # its bound, measured). The shaped set point flies that path with feedback.
            return f'planner fell back ({r.tables.plan.status})'
        end = r.tables.plan.x[-1, 0:3]
        if not _same(end, goal):
            return f'plan ends at {end.tolist()}, not at the target'
        return ''

    def set_point(self, est: StateEstimate, target: np.ndarray):
        """(set point to report [m], reference position for the LTV MPC [m]) at this step."""
        self._poll_ahead()
        if self.target is None or not np.array_equal(target, self.target):
            self._new_target(est, target)
        if self.mode == HOLD:
            self._poll(est)
        if self.mode == HOLD:
            return self.hold.copy(), self.hold
        if self.mode == PLANNED:
            plan = self.tables.plan
            k = plan.index(est.stamp - self.t_start)
            return plan.x[k, 0:3].copy(), self.target
        sp = self.shaper.update(est.stamp, self.target)
        return sp, sp

    def _current(self, est: StateEstimate) -> np.ndarray:
        """The set point now (before the new target)."""
        if self.mode == PLANNED:
            plan = self.tables.plan
            return plan.x[plan.index(est.stamp - self.t_start), 0:3].copy()
        if self.mode == SHAPED:
            return self.shaper.update(est.stamp, self.target)
        return self.hold.copy()

    def _new_target(self, est: StateEstimate, target: np.ndarray) -> None:
        now = self._current(est)
        # A request of the leg before is superseded by this one's (or dropped if unread).
        self._seq = None
        self.target = np.asarray(target, dtype=float).copy()
        self.tracker.set_plan(None, 0.0)
        self.tables = None
        self.hold = now
        self.shaper.reset(now)
        if float(np.linalg.norm(self.target - now)) < self.params.min_distance_m:
            self.mode = SHAPED
            return
        here = est.xi[0:3]
        near = self.params.ahead_max_offset_m
        goal = tuple(self.target.tolist())
        for i, ((start, end), r) in enumerate(self._ready):
            away = math.dist(here, start)
            if end == goal and away <= near:
                del self._ready[i]
                self.ahead_flown += 1
                self._fly(est, r, f'made ahead from {away:.3f} m away')
                return
        leg = self._ahead_leg
        if leg is not None and leg[1] == goal and math.dist(here, leg[0]) <= near:
            # Being planned ahead: wait for it rather than ask again.
            self._seq, self._ahead_seq, self._ahead_leg = self._ahead_seq, None, None
            self._seq_ahead = True
            self.mode = HOLD
            self._log('info', f'leg to {np.round(self.target, 3).tolist()}: waiting for its '
                              f'plan made ahead (request {self._seq}), holding the set point')
            return
        tr = self.tracker
        out = self.client.request(here.copy(), self.target, tr.vehicle, tr.params,
                                  tr.model.A, tr.model.B)
        self._ahead_seq = self._ahead_leg = None
        self._seq_ahead = False
        self.mode = HOLD
        if isinstance(out, int):
            self._seq = out
            self._log('info', f'leg to {np.round(self.target, 3).tolist()}: plan requested '
                              f'(request {out}), holding the set point')
        else:
            self._fail(est, out.reason)

    def _poll(self, est: StateEstimate) -> None:
        r = self.client.poll()
        if r is None or r.seq != self._seq:
            return
        self.wait_ms.append(r.wait_ms)
        why = self._unusable(r, self.target)
        if why:
            self._fail(est, why)
            return
        if self._seq_ahead:
            self.ahead_flown += 1
        self._fly(est, r, f'came after {r.wait_ms:.0f} ms')

    def _fly(self, est: StateEstimate, r, how: str) -> None:
        """Fly the plan of reply ``r`` from this step."""
        self._seq = None
        self.take_ms.append(r.take_ms)
        self.take_cpu_ms.append(r.take_cpu_ms)
        self.tables, self.t_start = r.tables, float(est.stamp)
        self.tracker.set_plan(r.tables, self.t_start)
        self.mode = PLANNED
        self.planned += 1
        self.new_path = r.tables.plan
        plan = r.tables.plan
        self._log('info', f'leg to {np.round(self.target, 3).tolist()}: flying the plan '
                          f'({plan.duration_s:.2f} s, {plan.status}, planned in '
                          f'{plan.planner_time_ms:.0f} ms, condensed in '
                          f'{r.tables.prepare_ms:.0f} ms, {how}, taken in {r.take_ms:.2f} ms)')

    def _fail(self, est: StateEstimate, reason: str) -> None:
        self.failed += 1
        self.last_failure = reason
        self.mode = SHAPED
        self._seq = None
        self.new_path = False
        # The shaped path starts at rest from the hold (reset there in _new_target).
        self._log('warning', f'leg to {np.round(self.target, 3).tolist()}: no plan ({reason}): '
                             f'flying the minimum-jerk shaped set point')
