"""The floor in the estimator's prediction: no free fall, no disturbance build-up on the ground."""

import math

import numpy as np
import pytest

from slungload_ros.core import GroundContact, ParameterError, ShapeError
from slungload_ros.core.estimator import ATTITUDE, MOCAP
from slungload_ros.core.factory import build_estimator, build_model
from slungload_ros.core.params import ControllerParams, EstimatorParams

GROUND = -0.45


def test_the_floor_tops_up_idle_thrust_only_while_standing(vehicle):
    c = GroundContact(GROUND, 0.03, vehicle.f_eq)
    idle = np.array([vehicle.f_min, 0.01, -0.02])
    assert np.array_equal(c.input(idle, GROUND), [vehicle.f_eq, 0.01, -0.02])
    assert np.array_equal(c.input(idle, GROUND + 0.03), [vehicle.f_eq, 0.01, -0.02])
    # In the air, at lift-off thrust, or with contact off: as commanded.
    assert np.array_equal(c.input(idle, GROUND + 0.031), idle)
    lift = np.array([vehicle.f_eq + 0.5, 0.0, 0.0])
    assert np.array_equal(c.input(lift, GROUND), lift)
    assert np.array_equal(GroundContact(GROUND, 0.0, vehicle.f_eq).input(idle, GROUND), idle)


def test_bad_settings_and_inputs_are_refused(vehicle):
    with pytest.raises(ParameterError, match='estimator_node.ground_contact_m'):
        GroundContact(GROUND, -0.1, vehicle.f_eq)
    with pytest.raises(ParameterError, match='flight.ground_z_m'):
        GroundContact(math.nan, 0.03, vehicle.f_eq)
    with pytest.raises(ShapeError, match=r'\(2,\)'):
        GroundContact(GROUND, 0.03, vehicle.f_eq).input([1.0, 0.0], GROUND)


def _stand(params, vehicle, contact, seconds=30.0):
    """The MPC-du filter on a vehicle standing on the floor at idle thrust, mocap at 50 Hz."""
    cp = ControllerParams.from_params(params, kind='mpc_du')
    kf = build_estimator(vehicle, cp, EstimatorParams.from_params(params),
                         build_model(vehicle, cp))
    rng = np.random.default_rng(3)
    u = np.array([vehicle.f_min, 0.0, 0.0])
    worst_vz = 0.0
    for k in range(int(seconds * 100)):
        t = 0.01 * k
        if k % 2 == 0:
            kf.add_measurement(MOCAP, t, [0.0, 0.0, GROUND, 0.0, 0.0] + rng.normal(0, 1e-3, 5))
        kf.add_measurement(ATTITUDE, t, rng.normal(0, 1e-3, 2))
        e = kf.step(t, contact.input(u, kf.x[2]))
        if t > 1.0:
            worst_vz = max(worst_vz, abs(e.xi[7]))
    return worst_vz, e


def test_a_standing_vehicle_is_estimated_at_rest(params, vehicle):
    without, e0 = _stand(params, vehicle, GroundContact(GROUND, 0.0, vehicle.f_eq))
    # The floorless model: a phantom descent and a disturbance that absorbs the floor's push.
    assert without > 0.5 and e0.disturbance[0] > 3.0
    with_floor, e1 = _stand(params, vehicle, GroundContact(GROUND, 0.03, vehicle.f_eq))
    assert with_floor < 0.05 and abs(e1.disturbance[0]) < 0.1
    assert abs(e1.xi[2] - GROUND) < 0.005
