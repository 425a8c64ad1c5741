"""FlightLawSupervisor (core/flight_supervisor.py) without rclpy: modes, fallback, watchdog."""

import math
import os

import numpy as np
import pytest

from slungload_ros.core.errors import SlungLoadError
from slungload_ros.core.estimator import LOST, MEASURED, StateEstimate
from slungload_ros.core.flight_laws import LAW_HOVER, LAW_IDLE, LAW_LAND, LAW_TRACK
from slungload_ros.core.flight_supervisor import PENDING, FlightLawSupervisor, mode_for
from slungload_ros.core.params import load_param_files

CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config')
TS = 0.01


def _number(v):
    # The nodes read '1.0e4' (a YAML string) as a double; so does this.
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    return v


def controller_params(**over):
    p = {}
    for name in ('vehicle.yaml', 'controller.yaml', 'mission.yaml'):
        p.update(load_param_files([os.path.join(CONFIG, name)], node='controller'))
    p = {k: _number(v) for k, v in p.items()}
    p.update(over)
    return p


def estimate(t, pos=(0.0, 0.0, 1.0), health=MEASURED, u_hat=True):
    xi = np.zeros(14)
    xi[0:3] = pos
    return StateEstimate(t, xi, np.zeros(3) if u_hat else None, np.zeros(3), np.zeros(14),
                         mocap_age_s=0.0, health=health)


class Flight:
    """A supervisor with a mission that keeps its heartbeat, and a 100 Hz clock."""

    def __init__(self, **over):
        self.logs = []
        self.sup = FlightLawSupervisor(controller_params(**over),
                                       lambda lv, text: self.logs.append((lv, text)))
        self.t = 100.0

    def mission(self, state, phase, ref=None):
        self.sup.set_mission_state(state)
        self.sup.set_mission_phase(phase)
        if ref is not None:
            self.sup.set_reference(np.array(ref, dtype=float))

    def step(self, n=1, pos=(0.0, 0.0, 1.0), **kw):
        out = None
        for _ in range(n):
            self.t += TS
            self.sup.mission_heartbeat(self.t)
            out = self.sup.on_estimate(estimate(self.t, pos, **kw), self.t)
            assert self.sup.on_watchdog(self.t) is None or self.sup.mode == 'open_loop'
        return out

    def silent(self, seconds, heartbeat=True):
        """Watchdog ticks only (no estimate); returns the outputs."""
        outs = []
        for _ in range(int(round(seconds / TS))):
            self.t += TS
            if heartbeat:
                self.sup.mission_heartbeat(self.t)
            outs.append(self.sup.on_watchdog(self.t))
        return outs


def test_mode_for_every_state_and_a_lagging_phase():
    assert mode_for(None, None) is None and mode_for('Off', 'hovering') is None
    assert mode_for('Idle', 'idle') == 'idle' and mode_for('Idle', 'landing') == 'land'
    assert mode_for('Hover', 'taking_off') == 'hover'
    assert mode_for('Auto', 'waypoint_2') == 'track' and mode_for('Manual', 'manual') == 'track'
    assert mode_for('Auto', 'hovering') == PENDING


def test_every_mode_in_turn_with_bumpless_tracking():
    f = Flight(**{'controller.type': 'lqi'})
    assert f.step() is None and f.sup.mode is None  # no mission state yet: nothing
    f.mission('Idle', 'idle')
    out = f.step()
    assert out.law == LAW_IDLE and f.sup.mode == 'idle'
    assert np.all(np.isnan(out.set_point))
    f.mission('Hover', 'taking_off', ref=(0.0, 0.0, 1.0))
    out = f.step(5)
    assert out.law == LAW_HOVER and f.sup.mode == 'hover'
    # Auto with the old phase still: the last law flies on.
    f.sup.set_mission_state('Auto')
    assert f.step().law == LAW_HOVER and f.sup.mode == 'hover'
    f.mission('Auto', 'holding', ref=(0.5, 0.0, 1.0))
    out = f.step()
    assert out.law == LAW_TRACK and f.sup.mode == 'track'
    # The shaped set point starts at the vehicle, and moves toward the reference.
    assert out.set_point[0] == pytest.approx(0.0, abs=1e-3)
    out = f.step(100)
    assert 0.0 < out.set_point[0] <= 0.5 and f.sup.shaper.moving
    assert f.sup.solves >= 101 and len(f.sup.take_solve_times()) >= 101
    assert f.sup.take_solve_times() == []
    f.mission('Idle', 'landing')
    out = f.step()
    assert out.law == LAW_LAND and f.sup.mode == 'land'
    f.mission('Off', 'idle')
    assert f.step() is None and f.sup.mode is None
    assert ('info', 'flight law hover -> track') in f.logs


def test_a_solver_error_falls_back_to_the_hover_law_until_auto_ends():
    f = Flight(**{'controller.type': 'lqi'})
    f.mission('Auto', 'holding', ref=(0.0, 0.0, 1.0))
    assert f.step().law == LAW_TRACK

    def broken(est, ref):
        raise SlungLoadError('solver broke')
    f.sup.tracker.compute = broken
    out = f.step()
    assert out.law == LAW_HOVER and out.command.fallback
    assert out.command.status == 'fallback:error' and f.sup.mode == 'track_fallback'
    del f.sup.tracker.compute  # the solver is fine again, but the fallback holds
    out = f.step()
    assert out.command.status == 'fallback:held' and f.sup.fallbacks_total == 2
    f.mission('Hover', 'hovering')
    assert f.step().law == LAW_HOVER and f.sup.mode == 'hover'
    f.mission('Auto', 'holding')
    assert f.step().law == LAW_TRACK


def test_mpc_du_without_u_hat_holds_with_the_hover_law():
    f = Flight(**{'controller.type': 'mpc_du'})
    f.mission('Auto', 'holding', ref=(0.0, 0.0, 1.0))
    out = f.step(3, u_hat=False)
    assert out.law == LAW_HOVER and out.command.status == 'fallback:held'
    assert sum(1 for lv, m in f.logs if lv == 'error' and 'no u_hat' in m) == 1


def test_a_lost_estimate_in_flight_stops_commanding():
    f = Flight(**{'controller.type': 'lqi'})
    f.mission('Hover', 'hovering', ref=(0.0, 0.0, 1.0))
    assert f.step(3).law == LAW_HOVER
    assert f.step(health=LOST) is None
    assert f.sup.mode == 'stopped' and 'estimate lost' in f.sup.stop_reason
    assert f.step() is None  # stopped stays stopped while the watchdog says so...
    f.silent(0.05)
    # ...and a fresh estimate with the mission alive resumes.
    f.step(2)
    assert f.sup.stop_reason == '' and f.step().law == LAW_HOVER


def test_no_estimate_in_flight_stops_after_the_timeout():
    f = Flight(**{'controller.type': 'lqi'})
    f.mission('Hover', 'hovering', ref=(0.0, 0.0, 1.0))
    f.step(3)
    timeout = f.sup.est_timeout_s
    assert all(o is None for o in f.silent(timeout + 0.05))
    assert f.sup.mode == 'stopped' and 'no estimate for' in f.sup.stop_reason


def test_a_silent_mission_stops_commanding_in_any_state_but_off():
    f = Flight(**{'controller.type': 'lqi'})
    f.mission('Auto', 'holding', ref=(0.0, 0.0, 1.0))
    f.step(3)
    limit = f.sup.watch.limits.mission_timeout_s
    for _ in range(int((limit + 0.1) / TS)):
        f.t += TS
        f.sup.on_estimate(estimate(f.t), f.t)
        f.sup.on_watchdog(f.t)
    assert f.sup.mode == 'stopped' and 'mission silent' in f.sup.stop_reason
    assert f.sup.on_estimate(estimate(f.t + TS), f.t + TS) is None
    assert np.all(np.isnan(f.sup.set_point))


def test_open_loop_descent_when_configured_and_idle_on_the_ground():
    f = Flight(**{'controller.type': 'lqi', 'landing.on_estimate_loss': 'open_loop'})
    f.mission('Hover', 'hovering', ref=(0.0, 0.0, 1.0))
    f.step(3)
    outs = f.silent(f.sup.est_timeout_s + 0.05)
    held = [o for o in outs if o is not None]
    assert held and all(o.law == LAW_LAND for o in held)
    assert f.sup.mode == 'open_loop'
    assert held[0].command.thrust_n < f.sup.vehicle.f_eq  # descending
    assert any(lv == 'error' and 'open-loop descent' in m for lv, m in f.logs)
    # On the ground (Idle) without an estimate, idle thrust keeps streaming.
    g = Flight(**{'controller.type': 'lqi'})
    g.mission('Idle', 'idle')
    outs = g.silent(g.sup.est_timeout_s + 0.05)
    idle = [o for o in outs if o is not None]
    assert idle and all(o.law == LAW_IDLE for o in idle) and g.sup.mode == 'idle'
    assert math.isclose(idle[-1].command.phi_ref, 0.0)
