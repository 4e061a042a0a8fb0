"""Tests of quad_env.sensors.pose: the pose sensor."""

from __future__ import annotations

import numpy as np

from quad_env import rng, so3
from quad_env import sensors as S
from quad_env.sensors import Imu, ImuConfig, PoseSensor, PoseSensorConfig
from tests.quad_env.sensors.helpers import TS, _check_moments, _random_rotations


# =================================================================================================
# Pose sensor
# =================================================================================================
def test_pose_sensor_exact_by_default():
    n = 4
    R = _random_rotations(n, 60, 1)
    p = np.random.default_rng(2).normal(size=(n, 3))
    v = np.random.default_rng(3).normal(size=(n, 3))
    po, vo, Ro = PoseSensor(n).measure(p, v, R, 1, 2, 3)
    np.testing.assert_array_equal(po, p)
    np.testing.assert_array_equal(vo, v)
    np.testing.assert_array_equal(Ro, R)


def test_pose_sensor_noise_statistics_and_streams():
    cfg = PoseSensorConfig(position_noise_std=(0.01, 0.02, 0.03), velocity_noise_std=0.05,
                           attitude_noise_std=(0.01, 0.02, 0.005))
    n = 100000
    R = np.broadcast_to(so3.euler321_to_rotation(np.array([0.3, -0.2, 1.0])), (n, 3, 3))
    p = np.tile([1.0, 2.0, -3.0], (n, 1))
    v = np.tile([0.5, 0.0, -0.1], (n, 1))
    seeds = np.arange(n, dtype=np.uint64)
    po, vo, Ro = PoseSensor(n, cfg).measure(p, v, R, seeds, 4, 9)
    _check_moments(po, p[0], cfg.position_noise_std)
    _check_moments(vo, v[0], cfg.velocity_noise_std)
    # attitude noise is exp(hat(n)) R: log(R_meas R^T) recovers n (inertial axes)
    phi = so3.log(np.einsum("nij,nkj->nik", Ro, R))
    _check_moments(phi, np.zeros(3), cfg.attitude_noise_std)
    assert np.abs(np.einsum("nki,nkj->nij", Ro, Ro) - np.eye(3)).max() < 1e-14
    # documented streams
    i = 17
    for k, std, out, true in ((S.POSE_K_POSITION, cfg.position_noise_std, po, p),
                              (S.POSE_K_VELOCITY, cfg.velocity_noise_std, vo, v)):
        nrm = rng.normal_array(i, 4, 9, rng.STREAM_POSE + k, 3)
        np.testing.assert_allclose(out[i], true[i] + std * nrm, rtol=0, atol=1e-15)
    nrm = rng.normal_array(i, 4, 9, rng.STREAM_POSE + S.POSE_K_ATTITUDE, 3)
    np.testing.assert_allclose(phi[i], cfg.attitude_noise_std * nrm, rtol=0, atol=1e-14)
    # batch member equals single vehicle
    p1, v1, R1 = PoseSensor(1, cfg).measure(p[:1], v[:1], R[:1], i, 4, 9)
    np.testing.assert_array_equal(po[i], p1[0])
    np.testing.assert_array_equal(vo[i], v1[0])
    np.testing.assert_array_equal(Ro[i], R1[0])


def test_imu_and_pose_streams_are_distinct():
    cfg = ImuConfig(accel_noise_psd=TS)  # std 1
    a, _ = Imu(1, cfg, TS).measure(np.zeros((1, 3)), np.zeros((1, 3)), 5, 0, 0)
    po, _, _ = PoseSensor(1, PoseSensorConfig(position_noise_std=1.0)).measure(
        np.zeros((1, 3)), np.zeros((1, 3)), np.eye(3)[None], 5, 0, 0)
    assert np.all(a != po)
