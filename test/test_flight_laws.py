"""Hover, landing and idle laws on the core nonlinear model (offline, no ROS)."""

import math
import os

import numpy as np
import pytest

from slungload_ros.core.commands import Reference
from slungload_ros.core.errors import ParameterError
from slungload_ros.core.estimator import StateEstimate
from slungload_ros.core.factory import build_controller
from slungload_ros.core.flight_laws import (HoverController, HoverGains, IdleLaw,
                                            LandingController, LandingParams,
                                            TouchdownDetector, bumpless_start)
from slungload_ros.core.metrics import cable_angle
from slungload_ros.core.model import SlungLoadModel, hover_state
from slungload_ros.core.params import ControllerParams, VehicleParams, load_param_files

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
FILES = [os.path.join(CONFIG, f) for f in ('vehicle.yaml', 'controller.yaml', 'mission.yaml')]
TS = 0.01


@pytest.fixture(scope='module')
def params():
    return load_param_files(FILES)


@pytest.fixture(scope='module')
def vehicle(params):
    return VehicleParams.from_params(params)


def est(t, x):
    return StateEstimate(t, np.array(x, dtype=float), None, np.zeros(3), np.zeros(14))


def fly(model, law, x, t0, duration, ref=None, sub=5):
    """Closed loop on the true state: law(est) -> Command, RK4 at TS / sub."""
    log = []
    t = t0
    for _ in range(int(round(duration / TS))):
        cmd = law(est(t, x)) if ref is None else law(est(t, x), ref)
        log.append((t, x.copy(), cmd))
        for _ in range(sub):
            x = model.step(x, cmd.u, TS / sub)
        t += TS
    return x, log


def test_gains_and_landing_params_come_from_mission_yaml(params):
    g = HoverGains.from_params(params)
    lp = LandingParams.from_params(params)
    assert g.kp_z == params['hover_law.kp_z'] and g.ki_z == params['hover_law.ki_z']
    assert g.climb_rate_mps == params['flight.takeoff_rate_mps']
    assert lp.rate_mps == params['flight.landing_rate_mps']
    assert lp.open_loop_max_s == params['landing.open_loop_max_s']


@pytest.mark.parametrize('key,value', [('hover_law.kp_z', 0.0), ('hover_law.kd_z', -1.0),
                                       ('flight.takeoff_rate_mps', 0.0),
                                       ('hover_law.ki_z', 'fast')])
def test_bad_hover_gains_raise(params, key, value):
    with pytest.raises(ParameterError, match=key.replace('.', r'\.')):
        HoverGains.from_params({**params, key: value})


@pytest.mark.parametrize('value', [0.0, 1.0, 1.2])
def test_open_loop_ratio_must_descend(params, value):
    with pytest.raises(ParameterError, match='open_loop_thrust_ratio'):
        LandingParams.from_params({**params, 'landing.open_loop_thrust_ratio': value})


def test_hover_law_takes_off_to_hover_height_and_settles_the_swing(params, vehicle):
    """From z = 0 (no ground in the model) with the load swinging 0.18 rad and the quad off
    the take-off point: climbs at the configured rate, holds 1.0 m and damps the swing."""
    gains = HoverGains.from_params(params)
    model = SlungLoadModel(vehicle)
    law = HoverController(vehicle, gains, TS)
    x0 = hover_state([0.1, -0.05, 0.0], 0.15, -0.1)
    law.reset(est(0.0, x0))
    ref = Reference(np.array([0.0, 0.0, 1.0]))
    x, log = fly(model, law.compute, x0, 0.0, 25.0, ref)
    u = np.array([c.u for _, _, c in log])
    assert np.all(u[:, 0] >= vehicle.f_min - 1e-12) and np.all(u[:, 0] <= vehicle.f_max + 1e-12)
    assert np.all(np.abs(u[:, 1:]) <= vehicle.angle_max + 1e-12)
    vz = np.array([s[7] for _, s, _ in log])
    assert vz.max() <= 1.3 * gains.climb_rate_mps
    z = np.array([s[2] for _, s, _ in log])
    # Half-way up while the ramp runs: the set point moves at the climb rate.
    t_half = np.argmax(z >= 0.5) * TS
    assert abs(t_half - 0.5 / gains.climb_rate_mps) < 0.6
    assert abs(x[2] - 1.0) < 0.01
    assert np.linalg.norm(x[0:2]) < 0.01
    swing = [cable_angle(s[3], s[4]) for _, s, _ in log]
    assert swing[0] > 0.15
    assert max(swing[-500:]) < 0.01


def test_hover_integral_removes_a_mass_error_and_cannot_wind_up(params, vehicle):
    gains = HoverGains.from_params(params)
    law = HoverController(vehicle, gains, TS)
    # A vehicle held on the ground (estimate frozen at z = 0) for a minute.
    stuck = hover_state([0.0, 0.0, 0.0])
    law.reset(est(0.0, stuck))
    ref = Reference(np.array([0.0, 0.0, 1.0]))
    for k in range(6000):
        cmd = law.compute(est(k * TS, stuck), ref)
    lo, hi = law.alt.limits
    assert (lo, hi) == (vehicle.f_min - vehicle.f_eq, vehicle.f_max - vehicle.f_eq)
    assert lo - 1e-12 <= law.alt.integral <= hi + 1e-12
    assert cmd.thrust_n <= vehicle.f_max
    # 10 % heavier quadrotor than the law assumes: the integral takes the difference.
    heavy = SlungLoadModel(vehicle.with_masses(m_q=vehicle.m_q * 1.1))
    law.reset(est(0.0, hover_state([0.0, 0.0, 1.0])))
    x, log = fly(heavy, law.compute, hover_state([0.0, 0.0, 1.0]), 0.0, 30.0, ref)
    assert abs(x[2] - 1.0) < 0.01
    assert law.alt.integral == pytest.approx(0.1 * vehicle.m_q * vehicle.g, rel=0.05)


def test_hover_integral_carries_a_load_heavier_than_configured(params, vehicle):
    # 30 % heavier quadrotor and a 0.15 kg load where 0.045 kg is configured: 2.4 N more
    # than hover thrust, which a fixed 1 N clamp could not give (the 0.66 m).
    gains = HoverGains.from_params(params)
    law = HoverController(vehicle, gains, TS)
    plant = SlungLoadModel(vehicle.with_masses(m_q=vehicle.m_q * 1.3, m_l=0.15))
    need = (vehicle.m_q * 0.3 + 0.15 - vehicle.m_l) * vehicle.g
    assert need > 2.0
    law.reset(est(0.0, hover_state([0.0, 0.0, 1.0])))
    ref = Reference(np.array([0.0, 0.0, 1.0]))
    x, _ = fly(plant, law.compute, hover_state([0.0, 0.0, 1.0]), 0.0, 40.0, ref)
    assert abs(x[2] - 1.0) < 0.01
    assert law.alt.integral == pytest.approx(need, rel=0.05)


def test_landing_law_descends_at_the_configured_rate_and_touches_down(params, vehicle):
    gains = HoverGains.from_params(params)
    lp = LandingParams.from_params(params)
    model = SlungLoadModel(vehicle)
    law = LandingController(vehicle, gains, lp, TS)
    x = hover_state([0.3, 0.2, 1.0])
    trim = np.array([vehicle.f_eq + 0.1, 0.0, 0.0])
    law.reset(est(100.0, x), trim)
    # The hover trim carries over; the thrust dips by kd * rate to start the descent.
    assert law.alt.integral == pytest.approx(0.1)
    first = law.compute(est(100.0, x))
    assert first.thrust_n == pytest.approx(trim[0] - gains.kd_z * lp.rate_mps, abs=1e-6)
    law.reset(est(100.0, x), vehicle.u_eq)
    x, log = fly(model, lambda e: law.compute(e), x, 100.0, 10.0)
    z = np.array([s[2] for _, s, _ in log])
    t = np.array([tt for tt, _, _ in log])
    i0, i1 = np.argmax(z <= 0.8), np.argmax(z <= 0.3)
    rate = (z[i0] - z[i1]) / (t[i1] - t[i0])
    assert rate == pytest.approx(lp.rate_mps, rel=0.1)
    assert law.touched_down and 'ground height' in law.detector.reason
    landed = [c for _, _, c in log if c.status == 'landed']
    assert landed and all(c.phi_ref == 0.0 and c.theta_ref == 0.0 for c in landed)
    k = next(i for i, (_, _, c) in enumerate(log) if c.status == 'landed')
    # Spool-down: from the last descent thrust at the rate (f_eq - f_min) / spool_down_s, then
    # idle thrust.
    f_last = log[k - 1][2].thrust_n
    rate = (vehicle.f_eq - vehicle.f_min) / lp.spool_down_s
    for j, c in enumerate(landed):
        assert c.thrust_n == pytest.approx(max(vehicle.f_min, f_last - rate * j * TS))
    assert landed[-1].thrust_n == vehicle.f_min
    assert log[k][1][2] - lp.ground_z_m <= lp.touchdown_height_m + 1e-9
    xy = np.array([s[0:2] for _, s, _ in log])
    assert np.max(np.linalg.norm(xy - [0.3, 0.2], axis=1)) < 0.02


def test_touchdown_on_ground_higher_than_configured(params):
    """The ground at z = 0.5 (ground_z_m says 0): the stalled descent is the touchdown."""
    lp = LandingParams.from_params(params)
    det = TouchdownDetector(lp)
    z0, t = 0.5, 0.0
    z_sp = lambda t: 1.0 - lp.rate_mps * t  # noqa: E731
    t_stall = (1.0 - z0 + lp.stall_error_m) / lp.rate_mps
    while t < t_stall - 0.05:
        assert not det.update(t, z0, 0.0, z_sp(t))
        t += TS
    while t < t_stall + lp.touchdown_hold_s - 0.05:
        assert not det.update(t, z0, 0.0, z_sp(t))
        t += TS
    hit = [det.update(t + k * TS, z0, 0.0, z_sp(t + k * TS)) for k in range(15)]
    assert hit[-1] and 'descent stopped' in det.reason
    # Moving vehicles are not stalled, however far the set point is.
    det.reset()
    assert not any(det.update(k * TS, z0, -0.3, z0 - 1.0) for k in range(200))


def test_open_loop_descent_outlasts_the_fall_and_never_cuts_thrust(params, vehicle):
    lp = LandingParams.from_params(params)
    gains = HoverGains.from_params(params)
    law = LandingController(vehicle, gains, lp, TS)
    model = SlungLoadModel(vehicle)
    x = hover_state([0.0, 0.0, 1.0])
    duration = lp.open_loop_duration(1.0, vehicle.g)
    assert duration == pytest.approx(
        math.sqrt(2.0 / (vehicle.g * (1 - lp.open_loop_thrust_ratio))) + lp.open_loop_margin_s)
    cmds = []
    for k in range(int((duration + 2.0) / TS)):
        c = law.open_loop(50.0 + k * TS, 1.0)
        cmds.append(c)
        for _ in range(5):
            x = model.step(x, c.u, TS / 5)
    flying = [c for c in cmds if c.status == 'landing_open_loop']
    assert len(flying) == pytest.approx(duration / TS, abs=1)
    # Nothing proves a touchdown without an estimate: after the expected time the thrust is
    # held, never cut, and the law does not claim to have landed.
    assert all(c.thrust_n == pytest.approx(lp.open_loop_thrust_ratio * vehicle.f_eq)
               and c.phi_ref == 0.0 and c.theta_ref == 0.0 for c in cmds)
    assert cmds[-1].status == 'landing_open_loop_hold' and not law.touched_down
    assert lp.open_loop_duration(1e6, vehicle.g) == lp.open_loop_max_s
    assert lp.open_loop_duration(math.inf, vehicle.g) == lp.open_loop_max_s


def test_idle_law(vehicle):
    c = IdleLaw(vehicle).compute(3.0)
    assert (c.thrust_n, c.phi_ref, c.theta_ref, c.stamp) == (vehicle.f_min, 0.0, 0.0, 3.0)
    # Entered from a landing: the spool-down goes on at its rate, then idle thrust.
    law = IdleLaw(vehicle, 0.5)
    law.spool_from(10.0, vehicle.f_eq)
    rate = (vehicle.f_eq - vehicle.f_min) / 0.5
    assert law.compute(10.1).thrust_n == pytest.approx(vehicle.f_eq - 0.1 * rate)
    assert law.compute(10.6).thrust_n == vehicle.f_min
    law.spool_from(20.0, vehicle.f_eq)
    law.reset()
    assert law.compute(20.0).thrust_n == vehicle.f_min


def _land_on_the_floor(params, vehicle, spool_down_s):
    """The landing law on the simulator's hybrid plant (floor contact, slack cable), from
    1.3 m above the floor; returns the fastest descent before the quadrotor stands [m/s]."""
    import dataclasses
    from slungload_ros.sim.plant import HybridPlant, PlantConfig
    cfg = PlantConfig()
    lp = dataclasses.replace(LandingParams.from_params(params), ground_z_m=cfg.quad_rest_z,
                             spool_down_s=spool_down_s)
    law = LandingController(vehicle, HoverGains.from_params(params), lp, TS)
    plant = HybridPlant(vehicle, config=cfg)
    plant.reset_airborne([0.0, 0.0, cfg.quad_rest_z + 1.3])
    fastest, t, touched = 0.0, 0.0, None
    while t < 12.0 and not (touched is not None and t > touched + 1.0):
        s = plant.snapshot()
        xi = np.concatenate([s.quad_pos, [s.theta_l, s.phi_l], s.quad_vel,
                             [s.dtheta_l, s.dphi_l], s.attitude_states])
        e = est(t, xi)
        if t == 0.0:
            law.reset(e, vehicle.u_eq)
        cmd = law.compute(e)
        if cmd.status == 'landed' and touched is None:
            touched = t
        for _ in range(10):
            plant.step(cmd.u, TS / 10)
            if not plant.quad_on_ground:
                fastest = max(fastest, -float(plant.snapshot().quad_vel[2]))
        t += TS
    assert touched is not None and plant.quad_on_ground
    return fastest


def test_a_landing_onto_a_lying_load_does_not_slide_sideways(params, vehicle):
    """The last metre of a landing, with the load already on the floor: swing angles from
    the two positions are a slack cable's and grow towards 90 deg as the quadrotor descends
    beside the load. Damping them slid the vehicle 1 m at the tilt bound (0.02 rad of swing
    when the descent began); the damping is off with the load on the floor."""
    import dataclasses
    from slungload_ros.core import swing_angles
    from slungload_ros.sim.plant import HybridPlant, PlantConfig
    cfg = PlantConfig()
    lp = dataclasses.replace(LandingParams.from_params(params), ground_z_m=cfg.quad_rest_z)
    law = LandingController(vehicle, HoverGains.from_params(params), lp, TS)
    assert law.lat.swing_weight(cfg.quad_rest_z + vehicle.l) == 0.0
    assert law.lat.swing_weight(cfg.quad_rest_z + vehicle.l + 0.1) == 1.0
    plant = HybridPlant(vehicle, config=cfg)
    plant.reset_airborne([0.0, 0.0, cfg.quad_rest_z + 1.3], phi_l=0.02)
    t, tilt, phantom = 0.0, [], 0.0
    while t < 12.0:
        s = plant.snapshot()
        # The estimator's swing angles: from the mocap positions of the two bodies.
        th, ph = swing_angles(s.quad_pos, s.load_pos)
        xi = np.concatenate([s.quad_pos, [th, ph], s.quad_vel, [0.0, 0.0], s.attitude_states])
        e = est(t, xi)
        if t == 0.0:
            law.reset(e, vehicle.u_eq)
        cmd = law.compute(e)
        if s.load_on_ground:
            tilt.append(max(abs(cmd.phi_ref), abs(cmd.theta_ref)))
            phantom = max(phantom, abs(ph))
        for _ in range(10):
            plant.step(cmd.u, TS / 10)
        t += TS
        if cmd.status == 'landed' and plant.quad_on_ground:
            break
    assert plant.quad_on_ground and phantom > math.radians(10.0)
    assert np.linalg.norm(plant.snapshot().quad_pos[0:2]) < 0.02
    assert max(tilt) < math.radians(0.5)


def test_spool_down_lands_near_the_descent_rate(params, vehicle):
    """Touchdown is declared 2 cm above the floor. Cut to idle thrust there, the vehicle
    drops onto it at three times the 0.2 m/s descent; spooled down, it lands near the rate."""
    lp = LandingParams.from_params(params)
    assert lp.spool_down_s == 0.5
    cut = _land_on_the_floor(params, vehicle, 0.0)
    spooled = _land_on_the_floor(params, vehicle, lp.spool_down_s)
    assert cut > 2.5 * lp.rate_mps
    assert spooled < 1.5 * lp.rate_mps and spooled < 0.5 * cut


@pytest.mark.parametrize('kind,feedback', [('lqi', 'error'), ('lqi', 'position'),
                                           ('mpc_i', 'error'), ('mpc_i', 'position')])
def test_bumpless_start_integral_controllers(params, vehicle, kind, feedback):
    cp = ControllerParams.from_params(params, kind=kind, feedback=feedback)
    ctrl = build_controller(vehicle, cp)
    x = hover_state([0.2, -0.1, 1.05], 0.02, -0.01)
    x[5:8] = [0.05, -0.02, 0.01]
    e = est(1.0, x)
    ref = Reference(np.array([0.0, 0.0, 1.0]))
    u_last = np.array([vehicle.f_eq + 0.3, 0.01, -0.015])
    bumpless_start(ctrl, e, ref, u_last)
    cmd = ctrl.compute(e, ref)
    np.testing.assert_allclose(cmd.u, u_last, atol=1e-4)
    # A plain reset would jump.
    ctrl2 = build_controller(vehicle, cp)
    bumpless_start(ctrl2, e, ref, None)
    assert np.max(np.abs(ctrl2.compute(e, ref).u - u_last)) > 1e-3


def test_bumpless_start_mpc_du_restarts_from_the_applied_input(params, vehicle):
    cp = ControllerParams.from_params(params, kind='mpc_du')
    ctrl = build_controller(vehicle, cp)
    u_last = np.array([vehicle.f_eq + 0.2, 0.01, -0.01])
    x = hover_state([0.0, 0.0, 1.0])
    e = StateEstimate(1.0, x, u_last.copy(), np.zeros(3), np.zeros(17))
    bumpless_start(ctrl, e, Reference(np.array([0.0, 0.0, 1.0])), u_last)
    np.testing.assert_allclose(ctrl.u_app, u_last)
    cmd = ctrl.compute(e, Reference(np.array([0.0, 0.0, 1.0])))
    # One increment du from u_last, not a jump to u_eq: less than half way on every channel.
    assert np.all(np.abs(cmd.u - u_last) < 0.5 * np.abs(u_last - vehicle.u_eq))
    ctrl.reset(None)
    plain = ctrl.compute(e, Reference(np.array([0.0, 0.0, 1.0])))
    assert np.all(np.abs(plain.u - u_last) > 0.5 * np.abs(u_last - vehicle.u_eq))
