"""The one mixer: both priorities give rotor thrusts inside the limits and the wrench they
produce; a feasible wrench passes unchanged."""

import numpy as np
import pytest

from quad_env.mixer import PRIORITY_THRUST, PRIORITY_YAW, mix_into
from quad_env.params import QuadrotorParams

P = QuadrotorParams.mambo()
A = P.allocation_matrix
AINV = np.ascontiguousarray(P.allocation_inverse.ravel())
FMIN, FMAX = P.rotor_thrust_min, P.rotor_thrust_max


def _mix(w, priority):
    thrusts, out, work = np.empty(4), np.empty(4), np.empty(12)
    sat = mix_into(AINV, 0, FMIN, FMAX, *map(float, w), priority, thrusts, out, work)
    return sat, thrusts, out


@pytest.mark.parametrize("priority", [PRIORITY_YAW, PRIORITY_THRUST])
def test_feasible_wrench_passes_unchanged(priority):
    w = np.array([P.weight, 1e-3, -1e-3, 2e-4])
    sat, thrusts, out = _mix(w, priority)
    assert not sat
    np.testing.assert_allclose(A @ thrusts, w, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(out, w)


@pytest.mark.parametrize("priority", [PRIORITY_YAW, PRIORITY_THRUST])
def test_infeasible_wrench_is_made_feasible(priority):
    rng = np.random.default_rng(0)
    for _ in range(500):
        w = np.array([rng.uniform(-0.5, 2.0) * P.max_thrust,
                      *(rng.uniform(-3, 3, 3) * np.asarray(P.max_torque))])
        sat, thrusts, out = _mix(w, priority)
        assert np.all(thrusts >= FMIN - 1e-12) and np.all(thrusts <= FMAX + 1e-12)
        np.testing.assert_allclose(A @ thrusts, out, rtol=1e-9, atol=1e-12)
        # roll/pitch keep their direction, yaw its sign
        if np.hypot(out[1], out[2]) > 0:
            assert np.dot(out[1:3], w[1:3]) > 0
        assert out[3] * w[3] >= 0


def test_the_priorities_differ_on_yaw_against_thrust():
    """A large yaw demand at a thrust near the top: the plant keeps yaw and gives up thrust,
    the output stage keeps thrust and gives up yaw."""
    w = np.array([0.95 * P.max_thrust, 0.0, 0.0, 0.9 * P.max_torque[2]])
    _, _, plant = _mix(w, PRIORITY_YAW)
    _, _, stage = _mix(w, PRIORITY_THRUST)
    assert plant[3] == pytest.approx(w[3]) and plant[0] < w[0]
    assert stage[0] == pytest.approx(w[0]) and stage[3] < w[3]
