"""SO(3) tools: identities near 0 and near pi (equations.md section 3)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from quad_env import so3


def random_rotvecs(rng, n, angles):
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return axes * np.asarray(angles).reshape(-1, 1)


@pytest.mark.parametrize(
    "angle",
    [0.0, 1e-12, 1e-8, 1e-6, 1e-3, 0.5, 1.0, np.pi / 2, 2.5, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9],
)
def test_exp_log_round_trip(angle):
    rng = np.random.default_rng(1)
    phi = random_rotvecs(rng, 200, np.full(200, angle))
    R = so3.exp(phi)
    back = so3.log(R)
    # the rotation is reproduced exactly, whatever the representation
    assert np.abs(so3.exp(back) - R).max() < 1e-12
    if angle < np.pi - 1e-3:  # below pi the rotation vector is unique
        assert np.abs(back - phi).max() < 1e-11
    assert np.all(np.linalg.norm(back, axis=1) <= np.pi + 1e-12)


def test_log_at_exactly_pi_recovers_axis():
    for axis in np.eye(3):
        R = so3.exp(np.pi * axis)
        phi = so3.log(R)
        assert np.isclose(np.linalg.norm(phi), np.pi)
        assert np.isclose(abs(phi @ axis), np.pi)
        assert np.abs(so3.exp(phi) - R).max() < 1e-14


def test_exp_gives_rotations():
    rng = np.random.default_rng(2)
    phi = random_rotvecs(rng, 1000, rng.uniform(0, 3 * np.pi, 1000))
    R = so3.exp(phi)
    assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-14
    assert np.allclose(np.linalg.det(R), 1.0, atol=1e-14)


def test_hat_vee():
    rng = np.random.default_rng(3)
    w = rng.normal(size=(50, 3))
    x = rng.normal(size=(50, 3))
    W = so3.hat(w)
    assert np.allclose(np.einsum("nij,nj->ni", W, x), np.cross(w, x))
    assert np.allclose(so3.vee(W), w)
    assert so3.hat(np.ones(3)).shape == (3, 3)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 1e-2 - 1e-9, 1e-2 + 1e-9, 0.7, 2.0, 3.1, np.pi - 1e-7])
def test_left_jacobian_inverse_identities(angle):
    rng = np.random.default_rng(4)
    phi = random_rotvecs(rng, 100, np.full(100, angle))
    J = so3.left_jacobian(phi)
    Ji = so3.left_jacobian_inv(phi)
    assert np.abs(J @ Ji - np.eye(3)).max() < 1e-12
    # J_l phi = phi and J_l^-1 phi = phi
    assert np.abs(np.einsum("nij,nj->ni", J, phi) - phi).max() < 1e-14
    assert np.abs(np.einsum("nij,nj->ni", Ji, phi) - phi).max() < 1e-13


def test_left_jacobian_is_derivative_of_exp():
    # exp(phi + d) ~ exp(J_l(phi) d) exp(phi)
    rng = np.random.default_rng(5)
    phi = random_rotvecs(rng, 20, rng.uniform(0.1, 3.0, 20))
    d = 1e-6 * rng.normal(size=(20, 3))
    lhs = so3.exp(phi + d)
    rhs = so3.exp(np.einsum("nij,nj->ni", so3.left_jacobian(phi), d)) @ so3.exp(phi)
    assert np.abs(lhs - rhs).max() < 1e-11


def test_series_matches_closed_form_at_the_switch():
    t = 1e-2
    a = np.array([[0.3, -0.5, 0.81]])
    a /= np.linalg.norm(a)
    for f in (so3.left_jacobian, so3.left_jacobian_inv, so3.exp):
        below = f(a * (t * (1 - 1e-9)))
        above = f(a * (t * (1 + 1e-9)))
        assert np.abs(below - above).max() < 1e-10


def test_jl_inv_norm_bound_is_pi_over_two():
    rng = np.random.default_rng(6)
    phi = random_rotvecs(rng, 2000, rng.uniform(0, np.pi, 2000))
    norms = np.linalg.norm(so3.left_jacobian_inv(phi), ord=2, axis=(1, 2))
    assert norms.max() <= np.pi / 2 + 1e-9
    theta = np.linalg.norm(phi, axis=1)
    expected = np.maximum(1.0, (theta / 2) / np.sin(np.maximum(theta, 1e-12) / 2))
    assert np.allclose(norms, expected, rtol=1e-9)


def test_project_to_so3():
    rng = np.random.default_rng(7)
    R = so3.exp(random_rotvecs(rng, 10, rng.uniform(0, 3, 10)))
    noisy = R + 1e-3 * rng.normal(size=R.shape)
    P = so3.project_to_so3(noisy)
    assert np.abs(np.einsum("nji,njk->nik", P, P) - np.eye(3)).max() < 1e-13
    assert np.allclose(np.linalg.det(P), 1)
    assert np.abs(P - R).max() < 1e-2
    assert np.allclose(so3.project_to_so3(R), R, atol=1e-13)


def test_euler_round_trip():
    rng = np.random.default_rng(8)
    rpy = np.column_stack([rng.uniform(-3, 3, 100), rng.uniform(-1.5, 1.5, 100), rng.uniform(-3, 3, 100)])
    assert np.allclose(so3.rotation_to_euler321(so3.euler321_to_rotation(rpy)), rpy, atol=1e-12)
    # yaw about the down axis: x (north) turns toward y (east)
    R = so3.euler321_to_rotation(np.array([0.0, 0.0, np.pi / 2]))
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0])


def test_shape_errors_name_the_argument():
    with pytest.raises(ValueError, match="phi"):
        so3.exp(np.zeros(4))
    with pytest.raises(ValueError, match="R"):
        so3.log(np.zeros((3, 4)))


@settings(deadline=None, derandomize=True, max_examples=200)
@given(
    st.lists(st.floats(-1, 1, allow_nan=False), min_size=3, max_size=3).filter(
        lambda v: np.linalg.norm(v) > 1e-3
    ),
    st.floats(0.0, np.pi),
)
def test_round_trip_hypothesis(axis, angle):
    a = np.asarray(axis) / np.linalg.norm(axis)
    R = so3.exp(a * angle)
    assert np.abs(so3.exp(so3.log(R)) - R).max() < 1e-12
