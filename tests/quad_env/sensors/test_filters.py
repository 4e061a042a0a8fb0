"""Tests of quad_env.sensors.filters: the complementary attitude filter and the pose-corrected
filter."""

from __future__ import annotations

import math

import numpy as np

from quad_env import so3
from quad_env import sensors as S
from quad_env.sensors import ComplementaryFilter, Imu, ImuConfig, PoseSensor, PoseSensorConfig
from tests.quad_env.sensors.helpers import (E3, G, TS, _attitude_error, _perturb, _random_rotations,
                                          _rest_specific_force, _tilt_error)


# =================================================================================================
# Complementary filter
# =================================================================================================
def _run_static(cf, imu, R, steps, heading=None, pose=None, seeds=None, avg_last=0):
    n = R.shape[0]
    seeds = np.arange(n, dtype=np.uint64) + 500 if seeds is None else seeds
    sf = _rest_specific_force(R)
    z = np.zeros((n, 3))
    dsum = np.zeros((n, 3))
    wsum = np.zeros(n)
    bsum = np.zeros((n, 3))
    for k in range(steps):
        a, g = imu.measure(sf, z, seeds, 0, k)
        h = None
        if heading:
            h = R if pose is None else pose.measure(z, z, R, seeds, 0, k)[2]
        cf.update(g, a, h)
        if k >= steps - avg_last:
            dsum += cf.rotation[:, 2, :]
            wsum += cf.accel_weight
            bsum += cf.gyro_bias
    if avg_last:
        return dsum / avg_last, wsum / avg_last, bsum / avg_last
    return None


def test_filter_static_converges_to_predicted_tilt_without_bias_estimate():
    """20 deg initial error, vehicle at rest, paper IMU (biased, noisy accel; biased gyro), no
    heading, no bias estimate. The estimated down vector settles (small angles) at
    ``d_m + d_m x b_g / (k_a w)``: ``d_m`` the direction of the biased accelerometer,
    ``b_g x ...`` the offset that balances the uncorrected gyro bias. Documented bound for the
    paper's IMU and k_a = 1 rad/s: below 1.6 deg."""
    n = 12
    R = _random_rotations(n, 30, 5)
    cfg = ImuConfig.paper()
    imu = Imu(n, cfg, TS)
    cf = ComplementaryFilter(n, TS, accel_gain=1.0)
    cf.reset(rotation=_perturb(R, 20.0, 6))
    assert np.allclose(np.degrees(_attitude_error(cf.rotation, R)), 20.0)
    d_avg, w_avg, _ = _run_static(cf, imu, R, steps=6000, avg_last=2000)  # 30 s
    d = R[:, 2, :]
    a_meas = -G * d + cfg.accel_bias
    d_m = -a_meas / np.linalg.norm(a_meas, axis=1, keepdims=True)
    b = cfg.gyro_bias
    d_pred = d_m + np.cross(d_m, b - np.einsum("ni,i->n", d_m, b)[:, None] * d_m) / w_avg[:, None]
    d_avg /= np.linalg.norm(d_avg, axis=1, keepdims=True)
    miss = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", d_avg, d_pred / np.linalg.norm(
        d_pred, axis=1, keepdims=True)), -1, 1)))
    assert miss.max() < 0.1, miss
    tilt = np.degrees(_tilt_error(cf.rotation, R))
    assert tilt.max() < 1.6, tilt
    assert np.all((w_avg > 0.7) & (w_avg < 0.95))  # |a| ~ g - 0.34 m/s^2 and noise


def _heading_bias_case(cfg, pose_cfg, steps):
    n = 8
    R = _random_rotations(n, 30, 7)
    imu = Imu(n, cfg, TS)
    pose = PoseSensor(n, pose_cfg)
    cf = ComplementaryFilter(n, TS, accel_gain=2.0, heading_gain=2.0, bias_gain=0.5)
    cf.reset(rotation=_perturb(R, 20.0, 8))
    d_avg, _, b_avg = _run_static(cf, imu, R, steps=steps, heading=True, pose=pose,
                                  avg_last=2000)
    d = R[:, 2, :]
    a_meas = -G * d + cfg.accel_bias
    d_m = -a_meas / np.linalg.norm(a_meas, axis=1, keepdims=True)
    expected_tilt = np.arccos(np.einsum("ni,ni->n", d_m, d))
    d_avg /= np.linalg.norm(d_avg, axis=1, keepdims=True)
    tilt = np.arccos(np.clip(np.einsum("ni,ni->n", d_avg, d), -1, 1))
    return cf, R, tilt, expected_tilt, b_avg


def test_filter_static_with_heading_and_bias_estimate_converges():
    """Same start, plus a noisy heading (pose sensor, 0.01 rad) and the integral bias estimate:
    the whole attitude converges, the gyro bias estimate reaches the true bias (to its noise,
    std ~3e-4 rad/s for these gains by the linearized loop's Lyapunov equation) and the
    remaining tilt error is the accelerometer bias's, angle(d_m, d) (0.6-0.9 deg here)."""
    cfg = ImuConfig.paper()
    cf, R, tilt, expected_tilt, b_avg = _heading_bias_case(
        cfg, PoseSensorConfig(attitude_noise_std=0.01), steps=8000)  # 40 s
    np.testing.assert_allclose(np.degrees(tilt), np.degrees(expected_tilt), atol=0.1)
    np.testing.assert_allclose(b_avg, np.broadcast_to(cfg.gyro_bias, b_avg.shape), atol=1e-3)
    err = np.degrees(_attitude_error(cf.rotation, R))
    assert err.max() < 1.5, err


def test_filter_bias_estimate_equilibrium_is_exact_without_noise():
    """Paper biases, no white noise, exact heading: the equilibrium is b_hat = b_gyro and
    R_hat^T e3 = the biased accelerometer's down direction, reached to 1e-7."""
    cfg = ImuConfig.paper(accel_noise_psd=0.0)
    cf, R, tilt, expected_tilt, b_avg = _heading_bias_case(cfg, PoseSensorConfig(), 12000)
    np.testing.assert_allclose(tilt, expected_tilt, atol=1e-7)
    np.testing.assert_allclose(cf.gyro_bias, np.broadcast_to(cfg.gyro_bias, b_avg.shape),
                               atol=1e-7)


def test_filter_heading_corrects_yaw_only_about_vertical():
    """Level-tilt-correct estimate with a pure yaw error: the heading term removes it and never
    disturbs the tilt (ideal IMU, accelerometer gain 0)."""
    n = 6
    R = _random_rotations(n, 40, 9)
    yaw_err = np.radians(np.array([20.0, -20.0, 90.0, -120.0, 170.0, 5.0]))
    Rz = so3.exp(yaw_err[:, None] * E3)
    R_hat0 = Rz @ R  # rotation about the inertial vertical: same tilt
    imu = Imu(n, ImuConfig.ideal(), TS)
    cf = ComplementaryFilter(n, TS, accel_gain=0.0, heading_gain=1.0)
    cf.reset(rotation=R_hat0)
    sf = _rest_specific_force(R)
    z = np.zeros((n, 3))
    for k in range(3000):  # 15 s = 15 time constants
        a, g = imu.measure(sf, z, 0, 0, k)
        cf.update(g, a, R)
        assert _tilt_error(cf.rotation, R).max() < 1e-9
    assert np.degrees(_attitude_error(cf.rotation, R)).max() < 1e-3


def test_filter_tracks_rotating_vehicle_exactly_with_perfect_gyro():
    """R(t) = R0 exp(hat(w) t) with constant body rates: perfect gyro and accelerometer, the
    estimate started at the truth stays on it to rounding, with every correction on."""
    n = 5
    gen = np.random.default_rng(12)
    R0 = _random_rotations(n, 60, 13)
    w = gen.uniform(-3.0, 3.0, (n, 3))
    cf = ComplementaryFilter(n, TS, accel_gain=2.0, heading_gain=1.0, bias_gain=0.5,
                             accel_gate=math.inf)
    cf.reset(rotation=R0)
    for k in range(2000):
        R = R0 @ so3.exp(w * (k * TS))
        cf.update(w, _rest_specific_force(R), R)  # samples at t_k -> estimate at t_k
        if k == 0:  # first update after a reset: no gyro step, nothing to correct
            np.testing.assert_allclose(cf.rotation, R0, rtol=0, atol=1e-15)
    assert _attitude_error(cf.rotation, R).max() < 1e-9
    assert np.abs(cf.gyro_bias).max() < 1e-9
    # without the heading and accelerometer it is pure gyro integration, still exact
    cf = ComplementaryFilter(n, TS, accel_gain=0.0)
    cf.reset(rotation=R0)
    for k in range(400):
        cf.update(w, np.zeros((n, 3)), None)
    R = R0 @ so3.exp(w * (399 * TS))
    assert _attitude_error(cf.rotation, R).max() < 1e-11


def test_filter_converges_on_rotating_vehicle():
    """A vehicle rotating in place (ideal IMU) with a 20 deg initial error: tilt and heading
    converge while it rotates."""
    n = 4
    R0 = _random_rotations(n, 20, 14)
    w = np.array([[0.5, -0.3, 1.0], [0.0, 0.0, 2.0], [1.0, 0.2, 0.0], [-0.4, 0.4, -0.8]])
    cf = ComplementaryFilter(n, TS, accel_gain=1.0, heading_gain=1.0, accel_gate=math.inf)
    cf.reset(rotation=_perturb(R0, 20.0, 15))
    for k in range(4000):
        R = R0 @ so3.exp(w * (k * TS))
        cf.update(w, _rest_specific_force(R), R)
    assert np.degrees(_attitude_error(cf.rotation, R)).max() < 1e-3


def test_accelerometer_correction_sign():
    """Flipping the sign of the accelerometer correction (a negative gain, set behind the
    validation) makes the 20 deg tilt error grow instead of converging."""
    n = 6
    R = _random_rotations(n, 30, 16)
    results = {}
    for sign in (1.0, -1.0):
        cf = ComplementaryFilter(n, TS, accel_gain=1.0, accel_gate=math.inf)
        cf.params[S.CF_ACCEL_GAIN] = sign * 1.0
        cf.reset(rotation=_perturb(R, 20.0, 17))
        imu = Imu(n, ImuConfig.ideal(), TS)
        _run_static(cf, imu, R, steps=2000)
        results[sign] = np.degrees(_tilt_error(cf.rotation, R))
    assert results[1.0].max() < 0.01
    assert results[-1.0].min() > 90.0


def test_accelerometer_weight_fades_with_specific_force_magnitude():
    """|accel| = g: full weight; | |accel| - g | >= gate: no correction (pure gyro integration)."""
    n = 4
    R = _random_rotations(n, 30, 18)
    R_hat0 = _perturb(R, 10.0, 19)
    cf = ComplementaryFilter(n, TS, accel_gain=1.0, accel_gate=2.0)
    scale = np.array([1.0, 1.1, 0.85, 2.0])  # |a| = g, 1.1 g, 0.85 g, 2 g
    a = _rest_specific_force(R) * scale[:, None]
    cf.reset(rotation=R_hat0)
    cf.update(np.zeros((n, 3)), a, None)
    expected = np.maximum(0.0, 1.0 - np.abs(scale * G - G) / 2.0)
    np.testing.assert_allclose(cf.accel_weight, expected, atol=1e-12)
    assert cf.accel_weight[3] == 0.0
    # vehicle 3: zero weight and zero gyro -> estimate unchanged (to rounding)
    assert _attitude_error(cf.rotation[3:], R_hat0[3:])[0] < 1e-12
    # the others moved toward the truth
    assert np.all(_tilt_error(cf.rotation[:3], R[:3]) < _tilt_error(R_hat0[:3], R[:3]))
    # zero specific force (free fall): no correction, no NaN
    cf.update(np.zeros((n, 3)), np.zeros((n, 3)), None)
    assert np.all(np.isfinite(cf.rotation)) and np.all(cf.accel_weight == 0.0)


def test_filter_batch_equals_single_and_reset_mask():
    n = 5
    R = _random_rotations(n, 30, 20)
    R_hat0 = _perturb(R, 20.0, 21)
    cfg = ImuConfig.paper()
    seeds = np.arange(n, dtype=np.uint64) * 31 + 3
    batch = ComplementaryFilter(n, TS, bias_gain=0.1)
    batch.reset(rotation=R_hat0)
    _run_static(batch, Imu(n, cfg, TS), R, steps=200, heading=True, seeds=seeds)
    for i in (0, 3):
        single = ComplementaryFilter(1, TS, bias_gain=0.1)
        single.reset(rotation=R_hat0[i])
        _run_static(single, Imu(1, cfg, TS), R[i:i + 1], steps=200, heading=True,
                    seeds=seeds[i:i + 1])
        np.testing.assert_array_equal(batch.rotation[i], single.rotation[0])
        np.testing.assert_array_equal(batch.gyro_bias[i], single.gyro_bias[0])
    mask = np.array([True, False, True, False, False])
    kept = batch.rotation[~mask].copy()
    assert not batch.fresh.any()
    batch.reset(mask, rotation=R, gyro_bias=(0.1, 0.2, 0.3))
    np.testing.assert_array_equal(batch.fresh, mask)
    np.testing.assert_array_equal(batch.rotation[mask], R[mask])
    np.testing.assert_array_equal(batch.rotation[~mask], kept)
    np.testing.assert_array_equal(batch.gyro_bias[mask], [[0.1, 0.2, 0.3]] * 2)
    # the estimate stays a rotation
    Rh = batch.rotation
    assert np.abs(np.einsum("nki,nkj->nij", Rh, Rh) - np.eye(3)).max() < 1e-14


def test_bias_limit_clamps_estimate():
    n = 2
    cf = ComplementaryFilter(n, TS, accel_gain=1.0, bias_gain=5.0, bias_limit=0.01)
    R = _random_rotations(n, 30, 22)
    cf.reset(rotation=_perturb(R, 30.0, 23))
    imu = Imu(n, ImuConfig(gyro_bias=0.3), TS)
    _run_static(cf, imu, R, steps=400)
    assert np.abs(cf.gyro_bias).max() <= 0.01



# ---- pose-corrected complementary filter (estimator="pose", issue 12) -------------------------
def test_pose_filter_converges_and_estimates_the_gyro_bias():
    """A vehicle turning at constant rates, a biased gyro, a 0.5 rad initial attitude error: the
    estimate converges to the true attitude and the bias estimate to the bias (k_p = 5 rad/s,
    k_i = k_p^2/4)."""
    from quad_env.sensors import (CF_BIAS_GAIN, CF_BIAS_LIMIT, CF_DT, CF_HEADING_GAIN,
                                  CF_NPARAM, pose_cf_update_into)
    from quad_env.so3 import exp_into

    dt = 0.005
    prm = np.zeros(CF_NPARAM)
    prm[CF_DT], prm[CF_HEADING_GAIN], prm[CF_BIAS_GAIN], prm[CF_BIAS_LIMIT] = dt, 5.0, 6.25, 0.5
    w = np.array([0.3, -0.2, 0.5])
    b = np.array([-0.0095, -0.0075, 0.0015])  # the paper's gyro bias
    step = np.empty((3, 3))
    exp_into(*(w * dt), step)
    R = np.eye(3)
    Rh = np.empty((3, 3))
    exp_into(0.3, -0.4, 0.1, Rh)
    bh = np.zeros(3)
    work = np.empty((3, 3))
    for k in range(4000):  # 20 s
        R = R @ step
        pose_cf_update_into(Rh, bh, w + b, R, k > 0, prm, work)
    E = Rh.T @ R
    ang = np.arccos(np.clip((np.trace(E) - 1) / 2, -1, 1))
    assert ang < 1e-5
    np.testing.assert_allclose(bh, b, atol=1e-5)


def test_env_pose_estimator_removes_the_gyro_bias():
    """Through the env: with the paper's IMU and estimator="pose", the observed attitude and
    body rates match the true ones after a few seconds of hover."""
    from quad_env.envs.quadrotor_env import QuadrotorEnv

    env = QuadrotorEnv("hover", imu=True, estimator="pose")
    obs, info = env.reset(seed=0)
    L = env.obs_layout
    a = np.zeros(4, dtype=np.float32)
    a[0] = 2.0 * env.nominal_params.weight / env.nominal_params.max_thrust - 1.0
    for _ in range(1000):  # 5 s, open loop at the hover thrust
        obs, _, term, _, info = env.step(a)
        assert not term
    R_obs = obs[L["rotation"]].reshape(3, 3).astype(np.float64)
    R = info["state"]["rotation"]
    assert np.abs(R_obs - R).max() < 1e-4
    assert np.abs(obs[L["body_rates"]] - info["state"]["body_rates"]).max() < 1e-4
