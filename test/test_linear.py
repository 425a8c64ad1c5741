"""Linear model at hover (Sec. 2-4): thesis eigenvalues, ZOH vs Euler."""

import numpy as np
import pytest

from slungload_ros.core.linear import discretise, linearise

THESIS = [0, 0, 0, 0, 0, 0, 3.1024j, -3.1024j, 3.1024j, -3.1024j,
          -1.6965 + 2.9155j, -1.6965 - 2.9155j, -0.9668 + 2.5378j, -0.9668 - 2.5378j]


def test_eigenvalues_match_thesis_within_0p2_percent(vehicle):
    eig = list(linearise(vehicle).eigenvalues)
    assert len(eig) == 14
    for target in THESIS:
        best = min(eig, key=lambda z: abs(z - target))
        if target == 0:
            assert abs(best) < 1e-6
        else:
            assert abs(best - target) / abs(target) < 2e-3
        eig.remove(best)


def test_pendulum_pair(vehicle):
    eig = linearise(vehicle).eigenvalues
    imag = sorted(abs(z.imag) for z in eig if abs(z.real) < 1e-9 and abs(z.imag) > 1)
    assert imag[0] == pytest.approx(vehicle.pendulum_frequency, rel=1e-6)


def test_output_matrix_shape_and_attitude_rows(vehicle):
    C = linearise(vehicle).C
    assert C.shape == (7, 14)
    assert np.allclose(C[5, 10:12], vehicle.roll.C) and np.allclose(C[6, 12:14], vehicle.pitch.C)


def test_zoh_is_exact_and_euler_is_not(vehicle):
    cont = linearise(vehicle)
    zoh = discretise(cont, 0.01, 'zoh')
    eul = discretise(cont, 0.01, 'euler')
    # Exact ZOH maps s to exp(s Ts): undamped swing stays on the unit circle.
    assert np.max(np.abs(zoh.eigenvalues)) == pytest.approx(1.0, abs=1e-9)
    # Euler pushes the undamped pair outside it: |1 + j w Ts| > 1.
    w = vehicle.pendulum_frequency
    assert np.max(np.abs(eul.eigenvalues)) == pytest.approx(np.hypot(1.0, w * 0.01), rel=1e-6)
    # ZOH agrees with simulating the continuous model over one held step.
    from scipy.integrate import solve_ivp
    x0 = np.linspace(-0.1, 0.1, 14)
    u = np.array([0.1, 0.01, -0.02])
    sol = solve_ivp(lambda t, x: cont.A @ x + cont.B @ u, (0, 0.01), x0, rtol=1e-12,
                    atol=1e-14)
    assert np.allclose(zoh.A @ x0 + zoh.B @ u, sol.y[:, -1], atol=1e-10)
