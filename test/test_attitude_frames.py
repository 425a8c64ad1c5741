"""ENU/FLU (thesis) <-> NED/FRD (MAVLink) attitude conversion, proved with rotation matrices."""

import itertools
import math

import numpy as np
import pytest

from slungload_ros.core.rotation import rot_x, rot_y, rot_z, rpy_to_quaternion, thesis_rotation
from slungload_ros.links.attitude_frames import (
    AttitudeError, ENU_FROM_NED, FLU_FROM_FRD, enu_rpy_to_ned_quaternion, enu_rpy_to_ned_rpy,
    frd_rates_to_flu, ned_quaternion_to_enu_rpy, ned_rpy_to_enu_rpy, quaternion_to_matrix,
    quaternion_to_ned_rpy, wrap_pi)

E3 = np.array([0.0, 0.0, 1.0])
# Roll and pitch stay inside +-80 deg so the ZYX decomposition is unique; yaw covers the circle.
ANGLES = np.deg2rad([-80.0, -45.0, -5.0, 0.0, 3.0, 30.0, 79.0])
YAWS = np.deg2rad([-179.0, -90.0, -30.0, 0.0, 45.0, 90.0, 135.0, 180.0])
GRID = list(itertools.product(ANGLES, ANGLES, YAWS))


def ang_diff(a, b):
    return abs(wrap_pi(a - b))


def test_thesis_thrust_direction_matches_the_closed_form():
    # The closed form of R e3 from the shared context (Eq. 2-1) guards the test's own R.
    for phi, theta, psi in GRID:
        expected = [
            math.cos(psi) * math.sin(theta) * math.cos(phi) + math.sin(psi) * math.sin(phi),
            math.sin(psi) * math.sin(theta) * math.cos(phi) - math.cos(psi) * math.sin(phi),
            math.cos(theta) * math.cos(phi)]
        np.testing.assert_allclose(thesis_rotation(phi, theta, psi) @ E3, expected, atol=1e-12)


def test_world_thrust_of_the_ned_quaternion_equals_thesis_r_e3():
    # Thrust acts along -z of FRD; rotated by the quaternion into NED, then swapped into ENU.
    for phi, theta, psi in GRID:
        q = enu_rpy_to_ned_quaternion(phi, theta, psi)
        thrust_ned = quaternion_to_matrix(q) @ np.array([0.0, 0.0, -1.0])
        np.testing.assert_allclose(ENU_FROM_NED @ thrust_ned,
                                   thesis_rotation(phi, theta, psi) @ E3, atol=1e-12)


def test_full_attitude_matrix_is_t_r_f():
    # Not only the thrust axis: the whole body frame must agree, R_ned = T R_enu F.
    for phi, theta, psi in GRID:
        r_ned = quaternion_to_matrix(enu_rpy_to_ned_quaternion(phi, theta, psi))
        np.testing.assert_allclose(
            r_ned, ENU_FROM_NED @ thesis_rotation(phi, theta, psi) @ FLU_FROM_FRD, atol=1e-12)


def test_euler_map_is_the_expected_closed_form():
    for phi, theta, psi in GRID:
        roll, pitch, yaw = enu_rpy_to_ned_rpy(phi, theta, psi)
        assert roll == pytest.approx(phi)
        assert pitch == pytest.approx(-theta)
        assert ang_diff(yaw, math.pi / 2 - psi) < 1e-12
        np.testing.assert_allclose(rot_z(yaw) @ rot_y(pitch) @ rot_x(roll),
                                   ENU_FROM_NED @ thesis_rotation(phi, theta, psi) @ FLU_FROM_FRD,
                                   atol=1e-12)


def test_quaternion_round_trip_recovers_enu_angles():
    for phi, theta, psi in GRID:
        back = ned_quaternion_to_enu_rpy(enu_rpy_to_ned_quaternion(phi, theta, psi))
        assert back[0] == pytest.approx(phi, abs=1e-9)
        assert back[1] == pytest.approx(theta, abs=1e-9)
        assert ang_diff(back[2], psi) < 1e-9


def test_telemetry_conversion_inverts_the_command_conversion():
    for phi, theta, psi in GRID:
        back = ned_rpy_to_enu_rpy(*enu_rpy_to_ned_rpy(phi, theta, psi))
        assert back[0] == pytest.approx(phi)
        assert back[1] == pytest.approx(theta)
        assert ang_diff(back[2], psi) < 1e-12


def test_known_attitudes():
    # Level, facing east (thesis psi = 0) is NED yaw +90 deg.
    w, x, y, z = enu_rpy_to_ned_quaternion(0.0, 0.0, 0.0)
    assert (w, x, y, z) == pytest.approx((math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)))
    # Positive thesis pitch tilts thrust towards +x (east): NED thrust gets a +y (east) part.
    thrust = quaternion_to_matrix(enu_rpy_to_ned_quaternion(0.0, 0.2, 0.0)) @ [0, 0, -1]
    assert thrust[1] > 0.19
    # Positive thesis roll accelerates -y (south): NED thrust gets a -x (north) part.
    thrust = quaternion_to_matrix(enu_rpy_to_ned_quaternion(0.2, 0.0, 0.0)) @ [0, 0, -1]
    assert thrust[0] < -0.19


def test_quaternion_is_unit_and_canonical():
    for phi, theta, psi in GRID:
        q = np.array(rpy_to_quaternion(phi, theta, psi))
        assert np.linalg.norm(q) == pytest.approx(1.0)
        assert q[0] >= 0.0
        r, p, y = quaternion_to_ned_rpy(tuple(q))
        assert (r, p) == pytest.approx((phi, theta))
        assert ang_diff(y, psi) < 1e-9


def test_rates_flip_the_y_and_z_axes():
    assert frd_rates_to_flu(0.1, 0.2, 0.3) == (0.1, -0.2, -0.3)


@pytest.mark.parametrize('q', [(0.0, 0.0, 0.0, 0.0), (float('nan'), 0.0, 0.0, 1.0)])
def test_degenerate_quaternion_is_rejected(q):
    with pytest.raises(AttitudeError):
        quaternion_to_matrix(q)
