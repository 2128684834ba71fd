import numpy as np
import pytest

from codrive_cli.planning.admm.dynamics import jacobians
from codrive_cli.core.bicycle import step_state


def _step(z, u, dt=0.1, b=2.8):
    return np.array(step_state(*z, *u, dt, b))


@pytest.mark.parametrize("z,u", [([1.0, -2.0, 0.3, 10.0], [0.2, 1.0]), ([0.0, 0.0, -2.5, 3.0], [-0.55, -4.0]),
                                 ([5.0, 5.0, 3.1, 0.0], [0.4, 0.0]), ([0.0, 0.0, 1.0, -2.0], [0.1, 2.0])])
def test_jacobians_match_central_differences(z, u):
    z = np.array(z)
    u = np.array(u)
    A, B = jacobians(z, u, 0.1, 2.8)
    eps = 1e-6
    for j in range(4):
        e = np.zeros(4)
        e[j] = eps
        np.testing.assert_allclose(A[:, j], (_step(z + e, u) - _step(z - e, u)) / (2 * eps), atol=1e-8)
    for j in range(2):
        e = np.zeros(2)
        e[j] = eps
        np.testing.assert_allclose(B[:, j], (_step(z, u + e) - _step(z, u - e)) / (2 * eps), atol=1e-8)


def test_straight_step_jacobian_is_the_double_integrator_along_heading():
    A, B = jacobians(np.array([0.0, 0.0, 0.0, 10.0]), np.zeros(2), 0.1, 2.8)
    np.testing.assert_allclose(A[0, 3], 0.1)     # dx/dv = dt
    np.testing.assert_allclose(A[1, 2], 1.0)     # dy/dtheta = f = v dt
    np.testing.assert_allclose(B[2, 0], 10.0 * 0.1 / 2.8)  # dtheta/ddelta = v dt / b
    np.testing.assert_allclose(B[3, 1], 0.1)
