"""Helpers shared by the sensor tests: rest specific force, attitude errors, random rotations."""

from __future__ import annotations

import math

import numpy as np

from quad_env import so3
from quad_env.sensors import ImuConfig

G = 9.8
E3 = np.array([0.0, 0.0, 1.0])
TS = 0.005


def _rest_specific_force(R: np.ndarray, g: float = G) -> np.ndarray:
    """Specific force of a vehicle at rest, ``-g R^T e3`` (N, 3)."""
    return -g * R[:, 2, :]  # row 2 of R = (R^T e3)^T


def _tilt_error(R_hat: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Angle (rad) between the estimated and true body-frame down vectors (roll/pitch error)."""
    a, b = R_hat[:, 2, :], R[:, 2, :]
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ni,ni->n", a, b))


def _attitude_error(R_hat: np.ndarray, R: np.ndarray) -> np.ndarray:
    return so3.angle(np.einsum("nki,nkj->nij", R, R_hat))


def _random_rotations(n: int, max_tilt_deg: float, seed: int) -> np.ndarray:
    gen = np.random.default_rng(seed)
    rpy = np.column_stack([
        np.radians(gen.uniform(-max_tilt_deg, max_tilt_deg, n)),
        np.radians(gen.uniform(-max_tilt_deg, max_tilt_deg, n)),
        gen.uniform(-math.pi, math.pi, n),
    ])
    return so3.euler321_to_rotation(rpy)


def _perturb(R: np.ndarray, angle_deg: float, seed: int) -> np.ndarray:
    """``exp(hat(phi)) R`` with |phi| = angle about a random axis per vehicle."""
    gen = np.random.default_rng(seed)
    axes = gen.normal(size=(R.shape[0], 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return so3.exp(np.radians(angle_deg) * axes) @ R


def _walk_config():
    return ImuConfig.paper(gyro_noise_psd=(1e-6, 2e-6, 3e-6), accel_bias_walk_psd=1e-3,
                           gyro_bias_walk_psd=1e-5)


def _check_moments(x, mean, std):
    """Sample mean and std of each column within 5 sigma of their sampling errors."""
    n = x.shape[0]
    m = x.mean(axis=0)
    s = x.std(axis=0, ddof=1)
    assert np.all(np.abs(m - mean) <= 5.0 * std / math.sqrt(n)), (m, mean)
    # std of the sample std of a normal: sigma / sqrt(2 (n - 1))
    assert np.all(np.abs(s - std) <= 5.0 * std / math.sqrt(2.0 * (n - 1))), (s, std)
