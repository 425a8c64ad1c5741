"""Parameters come from the ROS 2 YAML files, and bad values name the parameter."""

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.params import (ControllerParams, EstimatorParams, VehicleParams,
                                       load_param_files)


def test_thesis_values_from_yaml(params, vehicle):
    assert vehicle.m_q == 0.451 and vehicle.m_l == 0.045 and vehicle.l == 1.12
    assert vehicle.f_min == 0.4 and vehicle.f_max == 8.0
    assert np.isclose(np.rad2deg(vehicle.angle_max), 5.0)
    assert np.allclose(vehicle.roll.A, [[-1.909, 1.309], [-6.528, -1.484]])
    ctrl = ControllerParams.from_params(params)
    assert ctrl.horizon == 20 and np.isclose(ctrl.ts, 0.01)
    assert np.allclose(np.diag(ctrl.Q)[:5], [50, 50, 10, 100, 100])
    assert np.allclose(np.diag(ctrl.R), [1, 1e4, 1e4])
    est = EstimatorParams.from_params(params)
    assert np.allclose(np.diag(est.R), [0.1, 0.1, 0.1, 0.01, 0.01, 1e-4, 1e-4])
    assert np.allclose(np.diag(est.Q)[5:8], 100)


def test_shared_block_and_node_section(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    a: 1\n'
                 'estimator:\n  ros__parameters:\n    a: 2\n    b: {c: 3}\n'
                 'other:\n  ros__parameters:\n    d: 4\n')
    assert load_param_files([str(f)], node='estimator') == {'a': 2, 'b.c': 3}
    assert load_param_files([str(f)], node='other') == {'a': 1, 'd': 4}


@pytest.mark.parametrize('key,value,needle', [
    ('vehicle.mass_quad_kg', -0.4, 'vehicle.mass_quad_kg'),
    ('bounds.thrust_max_n', 0.2, 'inverted'),
    ('controller.q_diag', [-1.0] + [1.0] * 13, 'positive semidefinite'),
    ('controller.r_diag', [1.0, 0.0, 1.0], 'positive definite'),
    ('controller.horizon', 0, 'controller.horizon'),
    ('controller.horizon', 2.5, 'integer'),
    ('attitude.roll.a', [1.0, 2.0, 3.0], 'shape'),
    ('estimator.r_diag', [0.1] * 6, 'expected 7'),
    ('controller.type', 'pid', 'controller.type'),
])
def test_invalid_values_name_the_parameter(params, key, value, needle):
    bad = dict(params)
    bad[key] = value
    with pytest.raises(ParameterError, match=needle):
        VehicleParams.from_params(bad)
        ControllerParams.from_params(bad)
        EstimatorParams.from_params(bad)


def test_non_psd_full_matrix_rejected(params):
    bad = dict(params)
    bad['controller.qi_diag'] = [1, 2, 0, 2, 1, 0, 0, 0, 1]
    with pytest.raises(ParameterError, match='qi_diag'):
        ControllerParams.from_params(bad)


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ParameterError, match='cannot read'):
        load_param_files([str(tmp_path / 'nope.yaml')])
    f = tmp_path / 'bad.yaml'
    f.write_text('node:\n  params: 1\n')
    with pytest.raises(ParameterError, match='ros__parameters'):
        load_param_files([str(f)])


def test_mission_arena_matches_the_simulator():
    # The landing counts height from flight.ground_z_m: it must be where the simulated
    # quadrotor stands, or every simulated landing ends in the air (it once ended 0.45 m up
    # and the vehicle fell the rest at 3 m/s). And the take-off goes to the plan's height.
    import os
    from slungload_ros.core.flight_laws import LandingParams
    from slungload_ros.core.flight_plan import FlightPlan
    from slungload_ros.core.mission import MissionConfig
    from slungload_ros.sim.plant import PlantConfig
    config = os.path.join(os.path.dirname(__file__), '..', 'config')
    mission = load_param_files([os.path.join(config, 'mission.yaml')], node='mission')
    sim = load_param_files([os.path.join(config, 'sim.yaml')], node='sim')
    rest = PlantConfig(ground_z_m=sim['sim.ground_z_m'],
                       quad_rest_height_m=sim['sim.quad_rest_height_m']).quad_rest_z
    landing = LandingParams.from_params(mission)
    assert landing.ground_z_m == pytest.approx(rest)
    hover_z = landing.ground_z_m + MissionConfig.from_params(mission).hover_height_m
    assert hover_z == pytest.approx(FlightPlan.from_params(mission).waypoints[0].position[2])
    assert hover_z == pytest.approx(1.0)  # the thesis's hover height
