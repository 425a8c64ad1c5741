"""Tier 1: the in-flight load identification (core/load_id.py) on synthetic take-offs.

A vertical two-body take-off: the quadrotor climbs from the floor, the load lies there until
the cable is taut, then hangs and swings. The thrust is what the two bodies need (plus the
tilt of a swing-damping vehicle), motion capture has 1 mm noise (seeded), 50 Hz; thrust at
100 Hz.
"""

import math

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.load_id import (CONVERGED, FAILED, LOAD_HANGING, OUT_OF_LIMITS,
                                        VEHICLE_ALONE, WAITING, LoadIdentifier, LoadIdParams)

G = 9.81
GROUND = -0.45


def takeoff(ident, m_q, m_l, cable, seed=0, noise=1e-3, duration=14.0, swing=0.05,
            climb=0.3, hover_z=1.0, stalls=()):
    """Feed ``ident`` a take-off; returns the estimates at each mocap frame. Nothing is fed
    during the ``stalls`` ((start, end) [s]: a station that did not run)."""
    rng = np.random.default_rng(seed)
    dt = 0.01
    z, vz = GROUND, 0.0
    load_rest = GROUND - 0.05
    out = []
    for k in range(int(duration / dt)):
        t = k * dt
        # Set point climbs; a PD-like vertical acceleration with a little wobble.
        z_sp = min(GROUND + climb * max(t - 0.5, 0.0), hover_z)
        az = 4.0 * (z_sp - z) - 3.0 * vz + 0.2 * math.sin(3.0 * t)
        if t < 0.5:
            az = 0.0
        vz += az * dt
        z += vz * dt
        hanging = z - cable > load_rest
        # Swing about the hanging point (vertical share cos), the quadrotor tilts with it.
        ang = swing * math.sin(2.8 * t) if hanging else 0.0
        tilt = 0.03 * math.sin(2.8 * t + 1.0) if hanging else 0.01 * math.sin(5 * t)
        if hanging:
            lz = z - cable * math.cos(ang)
            # d2/dt2 of -l cos(ang(t)) with ang = A sin(w t)
            w = 2.8
            a_dot = swing * w * math.cos(w * t)
            a_dd = -swing * w * w * math.sin(w * t)
            alz = az + cable * (math.cos(ang) * a_dot ** 2 + math.sin(ang) * a_dd)
            fz = m_q * (G + az) + m_l * (G + alz)
            lx = cable * math.sin(ang)
        else:
            lz, lx = load_rest, 0.02
            fz = m_q * (G + az) if z > GROUND + 1e-6 or az > 0 else 0.0
        r33 = math.cos(tilt)
        if any(a <= t < b for a, b in stalls):
            continue
        ident.on_thrust(t, max(fz, 0.0) / r33, r33)
        if k % 2 == 0:
            quad = np.array([0.0, 0.0, z]) + rng.normal(0.0, noise, 3)
            load = np.array([lx, 0.0, lz]) + rng.normal(0.0, noise, 3)
            ident.on_mocap(t, quad, load)
            out.append(ident.estimate())
    return out


def params(**kw):
    return LoadIdParams(ground_z_m=GROUND, **kw)


@pytest.mark.parametrize('m_q, m_l, cable', [
    (0.451 * 1.3, 0.15, 0.8),      # heavy load, short cable, heavier quadrotor
    (0.451, 0.02, 1.3),            # light load, long cable
    (0.451 * 0.9, 0.045, 1.12),    # the thesis load, a lighter quadrotor
])
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_identifies_cable_and_mass(m_q, m_l, cable, seed):
    ident = LoadIdentifier(params(), G)
    seen = [e.status for e in takeoff(ident, m_q, m_l, cable, seed=seed)]
    est = ident.estimate()
    assert est.status == CONVERGED, est.reason
    assert est.accepted and est.reason == ''
    assert abs(est.cable_length_m - cable) < 0.01
    assert abs(est.load_mass_kg - m_l) < 0.1 * m_l
    assert abs(est.vehicle_mass_kg - m_q) < 0.03 * m_q
    assert est.cable_spread_m <= 0.01 and est.windows >= 3
    # The phases come in order, and none is skipped.
    order = [WAITING, VEHICLE_ALONE, LOAD_HANGING, CONVERGED]
    firsts = [seen.index(s) for s in order]
    assert firsts == sorted(firsts)


def test_out_of_limits_is_not_accepted_and_says_why():
    ident = LoadIdentifier(params(mass_max_kg=0.1), G)
    takeoff(ident, 0.451, 0.15, 0.8)
    est = ident.estimate()
    assert est.status == OUT_OF_LIMITS and not est.accepted
    assert 'load_id.mass_min_kg..mass_max_kg' in est.reason
    assert abs(est.load_mass_kg - 0.15) < 0.015  # the value is still reported


def test_a_short_cable_that_leaves_no_time_alone_fails_with_the_reason():
    # The load lifts almost at once: no usable vehicle-alone window.
    ident = LoadIdentifier(params(min_alone_s=2.0), G)
    takeoff(ident, 0.451, 0.05, 0.35)
    est = ident.estimate()
    assert est.status == FAILED and not est.accepted
    assert 'load_id.min_alone_s' in est.reason


def test_the_next_lift_off_starts_over():
    ident = LoadIdentifier(params(), G)
    takeoff(ident, 0.451, 0.15, 0.8)
    assert ident.estimate().accepted
    # Landed: the flight's identification stays on record.
    ident.on_mocap(100.0, [0.0, 0.0, GROUND], [0.0, 0.0, GROUND - 0.05])
    assert ident.estimate().accepted
    ident.on_mocap(100.02, [0.0, 0.0, GROUND + 0.2], [0.0, 0.0, GROUND - 0.05])
    est = ident.estimate()
    assert est.status == VEHICLE_ALONE and math.isnan(est.load_mass_kg) and est.windows == 0


def test_bad_samples_are_counted_never_used():
    ident = LoadIdentifier(params(), G)
    assert not ident.on_thrust(0.0, math.nan, 1.0)
    assert not ident.on_thrust(0.0, 5.0, 0.0)
    assert not ident.on_thrust(0.0, -1.0, 1.0)
    assert not ident.on_mocap(0.0, [0.0, math.inf, 0.0], [0.0, 0.0, 0.0])
    assert not ident.on_mocap(0.0, [0.0, 0.0], [0.0, 0.0, 0.0])
    assert ident.on_mocap(1.0, [0.0, 0.0, GROUND], [0.0, 0.0, GROUND])
    assert not ident.on_mocap(0.5, [0.0, 0.0, GROUND], [0.0, 0.0, GROUND])  # out of order
    assert ident.on_thrust(1.0, 5.0, 1.0)
    assert not ident.on_thrust(0.9, 5.0, 1.0)
    assert ident.rejected == 7
    assert ident.estimate().status == WAITING


def test_airborne_without_a_floor_never_converges():
    ident = LoadIdentifier(params(), G)
    for k in range(500):
        ident.on_thrust(k * 0.02, 5.0, 1.0)
        ident.on_mocap(k * 0.02, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    est = ident.estimate()
    assert not est.accepted and 'never seen on the floor' in est.reason


def test_inconsistent_settings_are_refused():
    with pytest.raises(ParameterError, match='fit_s'):
        params(fit_s=1.0, window_s=1.5)
    with pytest.raises(ParameterError, match='cable_min_m'):
        params(cable_min_m=2.0, cable_max_m=1.0)
    with pytest.raises(ParameterError, match='load_id.windows'):
        LoadIdParams.from_params({'load_id.windows': 0})


def test_a_stalled_station_drops_the_windows_it_cut():
    # Stalls while the vehicle is alone (0.8 m cable: the load lifts near t 3 s) and while
    # the load hangs: the alone window keeps its longest clean stretch, hanging windows
    # with a gap are dropped, and the result is as good as without stalls.
    ident = LoadIdentifier(params(), G)
    takeoff(ident, 0.451 * 1.3, 0.15, 0.8, stalls=((1.6, 1.9), (6.0, 6.4)), duration=16.0)
    est = ident.estimate()
    assert est.accepted, est.reason
    assert ident.dropped >= 1
    assert abs(est.load_mass_kg - 0.15) < 0.015
    assert abs(est.vehicle_mass_kg - 0.451 * 1.3) < 0.01
