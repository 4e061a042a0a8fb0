"""Tests of quad_env.sensors.imu (and the sensors' config and input validation): the IMU noise
model, its statistics, determinism and batch independence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quad_env import rng
from quad_env import sensors as S
from quad_env.sensors import ComplementaryFilter, Imu, ImuConfig, PoseSensor, PoseSensorConfig
from tests.quad_env.sensors.helpers import G, TS, _check_moments, _walk_config


# =================================================================================================
# ImuConfig / PoseSensorConfig validation
# =================================================================================================
def test_paper_and_ideal_configs():
    c = ImuConfig.paper()
    np.testing.assert_array_equal(c.accel_bias, [0.0900, -0.0600, 0.3370])
    np.testing.assert_array_equal(c.gyro_bias, [-0.0095, -0.0075, 0.0015])
    np.testing.assert_allclose(c.accel_noise_psd, 1e-3 * np.array([0.2183, 0.1864, 0.3725]))
    np.testing.assert_array_equal(c.gyro_noise_psd, 0.0)
    np.testing.assert_array_equal(c.accel_bias_walk_psd, 0.0)
    assert c.accel_range == pytest.approx(156.9, abs=0.01)
    assert c.gyro_range == pytest.approx(math.radians(2000.0))
    # equations.md s. 9: about 0.21 m/s^2 at 200 Hz on x
    assert c.accel_noise_std(0.005)[0] == pytest.approx(0.209, abs=0.001)
    i = ImuConfig.ideal()
    for f in ("accel_bias", "gyro_bias", "accel_noise_psd", "gyro_noise_psd",
              "accel_bias_walk_psd", "gyro_bias_walk_psd"):
        np.testing.assert_array_equal(getattr(i, f), 0.0)
    assert math.isinf(i.accel_range) and math.isinf(i.gyro_range)
    assert ImuConfig.paper() == ImuConfig.paper() and ImuConfig.paper() != i
    assert c.replace(gyro_bias=0.0).gyro_bias.tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError):  # read-only arrays
        c.accel_bias[0] = 1.0


@pytest.mark.parametrize(
    "field, value",
    [
        ("accel_bias", (1.0, 2.0)),
        ("accel_bias", (0.0, math.nan, 0.0)),
        ("gyro_bias", (0.0, math.inf, 0.0)),
        ("gyro_bias", "abc"),
        ("accel_noise_psd", (-1e-3, 0.0, 0.0)),
        ("gyro_noise_psd", -1.0),
        ("accel_bias_walk_psd", (0.0, 0.0, -1.0)),
        ("gyro_bias_walk_psd", math.nan),
        ("accel_range", 0.0),
        ("accel_range", -5.0),
        ("accel_range", math.nan),
        ("gyro_range", 0.0),
        ("gyro_range", "big"),
    ],
)
def test_imu_config_validation_names_field(field, value):
    with pytest.raises(ValueError, match=field):
        ImuConfig(**{field: value})


@pytest.mark.parametrize("field", ["position_noise_std", "velocity_noise_std",
                                   "attitude_noise_std"])
@pytest.mark.parametrize("value", [-0.1, math.nan, (0.1, 0.2)])
def test_pose_config_validation_names_field(field, value):
    with pytest.raises(ValueError, match=field):
        PoseSensorConfig(**{field: value})


def test_constructor_and_input_validation():
    with pytest.raises(ValueError, match="num_vehicles"):
        Imu(0, ImuConfig.paper(), TS)
    with pytest.raises(ValueError, match="sample_time"):
        Imu(2, ImuConfig.paper(), 0.0)
    with pytest.raises(ValueError, match="config"):
        Imu(2, [ImuConfig.paper()], TS)  # wrong length
    imu = Imu(2, ImuConfig.paper(), TS)
    z = np.zeros((2, 3))
    with pytest.raises(ValueError, match="specific_force"):
        imu.measure(np.zeros((3, 3)), z, 0, 0, 0)
    with pytest.raises(ValueError, match="body_rates"):
        imu.measure(z, np.zeros(3), 0, 0, 0)
    with pytest.raises(ValueError, match="seeds"):
        imu.measure(z, z, [1, 2, 3], 0, 0)
    with pytest.raises(ValueError, match="steps"):
        imu.measure(z, z, 0, 0, -1)
    with pytest.raises(ValueError, match="mask"):
        imu.reset(np.array([1, 0]))
    ps = PoseSensor(2)
    with pytest.raises(ValueError, match="rotation"):
        ps.measure(z, z, np.zeros((2, 3)), 0, 0, 0)
    for field, value in [("dt", 0.0), ("accel_gain", -1.0), ("heading_gain", math.nan),
                         ("bias_gain", -0.1), ("accel_gate", 0.0), ("gravity", 0.0),
                         ("bias_limit", -1.0)]:
        kwargs = dict(dt=TS)
        kwargs[field] = value
        with pytest.raises(ValueError, match=field):
            ComplementaryFilter(2, **kwargs)
    cf = ComplementaryFilter(2, TS)
    with pytest.raises(ValueError, match="rotation"):
        cf.reset(rotation=2.0 * np.eye(3))
    with pytest.raises(ValueError, match="heading_rotation"):
        cf.update(z, z, np.zeros((3, 3)))


# =================================================================================================
# IMU statistics
# =================================================================================================
def _sample_imu(config, n_vehicles, n_steps, sf, w, sample_time=TS, seed0=1000):
    imu = Imu(n_vehicles, config, sample_time)
    seeds = np.arange(seed0, seed0 + n_vehicles, dtype=np.uint64)
    A = np.empty((n_steps, n_vehicles, 3))
    W = np.empty((n_steps, n_vehicles, 3))
    sf = np.broadcast_to(sf, (n_vehicles, 3))
    w = np.broadcast_to(w, (n_vehicles, 3))
    for k in range(n_steps):
        A[k], W[k] = imu.measure(sf, w, seeds, 3, k)
    return A.reshape(-1, 3), W.reshape(-1, 3)


def test_accel_noise_mean_is_bias_and_std_is_sqrt_psd_over_ts():
    cfg = ImuConfig.paper()
    sf = np.array([0.3, -0.2, -G])
    A, _ = _sample_imu(cfg, 2000, 100, sf, np.zeros(3))  # 200k samples per axis
    std = np.sqrt(cfg.accel_noise_psd / TS)
    _check_moments(A, sf + cfg.accel_bias, std)
    # axes are uncorrelated
    c = np.corrcoef(A.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 5.0 / math.sqrt(A.shape[0]))


def test_gyro_noise_mean_and_std_with_other_sample_time():
    ts = 0.002
    cfg = ImuConfig(gyro_bias=(0.01, -0.02, 0.03), gyro_noise_psd=(1e-5, 4e-5, 9e-6))
    w = np.array([1.0, -2.0, 0.5])
    _, W = _sample_imu(cfg, 1000, 200, np.zeros(3), w, sample_time=ts)
    _check_moments(W, w + cfg.gyro_bias, np.sqrt(cfg.gyro_noise_psd / ts))


def test_zero_psd_gyro_is_exactly_rate_plus_bias():
    cfg = ImuConfig.paper()
    gen = np.random.default_rng(3)
    n = 64
    imu = Imu(n, cfg, TS)
    for k in range(5):
        sf = gen.normal(size=(n, 3))
        w = gen.normal(size=(n, 3))
        a, g = imu.measure(sf, w, np.arange(n), 0, k)
        np.testing.assert_array_equal(g, w + cfg.gyro_bias)
        assert not np.any(a == sf + cfg.accel_bias)  # accelerometer is noisy


def test_ideal_imu_is_exact_and_never_saturates():
    n = 5
    imu = Imu(n, ImuConfig.ideal(), TS)
    sf = np.full((n, 3), 1e6)
    w = np.full((n, 3), -1e4)
    a, g = imu.measure(sf, w, 1, 2, 3)
    np.testing.assert_array_equal(a, sf)
    np.testing.assert_array_equal(g, w)


def test_saturation_clips_at_range():
    cfg = ImuConfig.paper()
    imu = Imu(1, cfg, TS)
    sf = np.array([[200.0, -300.0, -G]])
    w = np.array([[50.0, -40.0, 1.0]])
    a, g = imu.measure(sf, w, 0, 0, 0)
    ra, rg = 16.0 * S.STANDARD_GRAVITY, math.radians(2000.0)
    assert a[0, 0] == ra and a[0, 1] == -ra and abs(a[0, 2] + G) < 2.0
    assert g[0, 0] == rg and g[0, 1] == -rg and g[0, 2] == 1.0 + cfg.gyro_bias[2]
    custom = Imu(1, ImuConfig(accel_range=5.0, gyro_range=0.5), TS)
    a, g = custom.measure(np.array([[4.9, 5.1, -7.0]]), np.array([[0.4, -0.6, 0.0]]), 0, 0, 0)
    np.testing.assert_array_equal(a, [[4.9, 5.0, -5.0]])
    np.testing.assert_array_equal(g, [[0.4, -0.5, 0.0]])


def test_bias_random_walk_variance_grows_linearly():
    ts = 0.01
    pa = np.array([4e-3, 1e-3, 2e-3])
    pg = np.array([1e-4, 3e-4, 2e-5])
    cfg = ImuConfig(accel_bias=(0.1, 0.2, 0.3), gyro_bias=(-0.1, 0.0, 0.1),
                    accel_bias_walk_psd=pa, gyro_bias_walk_psd=pg)
    n, steps = 20000, 101
    imu = Imu(n, cfg, ts)
    seeds = np.arange(n, dtype=np.uint64)
    z = np.zeros((n, 3))
    for k in range(steps):
        walk = imu.walk_state.copy()
        a, g = imu.measure(z, z, seeds, 0, k)
        # the sample is bias + the walk state before the call; then the state steps by
        # sqrt(PSD Ts) * rng.normal(seed, episode, step, STREAM_IMU + IMU_K_*_WALK + axis)
        np.testing.assert_array_equal(a, cfg.accel_bias + walk[:, :3])
        np.testing.assert_array_equal(g, cfg.gyro_bias + walk[:, 3:])
        if k % 50 == 7:
            na = rng.normal_array(seeds[9], 0, k, rng.STREAM_IMU + S.IMU_K_ACCEL_WALK, 3)
            ng = rng.normal_array(seeds[9], 0, k, rng.STREAM_IMU + S.IMU_K_GYRO_WALK, 3)
            np.testing.assert_allclose(imu.walk_state[9] - walk[9],
                                       np.sqrt(np.r_[pa, pg] * ts) * np.r_[na, ng],
                                       rtol=0, atol=1e-15)
        if k == 0:  # the first sample uses the reset (zero) walk: exactly the bias
            np.testing.assert_array_equal(a, np.broadcast_to(cfg.accel_bias, (n, 3)))
            np.testing.assert_array_equal(g, np.broadcast_to(cfg.gyro_bias, (n, 3)))
        if k in (10, 100):  # after k increments, Var = PSD Ts k
            for x, b, p in ((a, cfg.accel_bias, pa), (g, cfg.gyro_bias, pg)):
                var = p * ts * k
                dev = x - b
                assert np.all(np.abs(dev.mean(axis=0)) <= 5.0 * np.sqrt(var / n))
                v = dev.var(axis=0, ddof=1)
                assert np.all(np.abs(v - var) <= 5.0 * var * math.sqrt(2.0 / (n - 1))), (v, var)
    # the walk state holds the accumulated offsets; reset(mask) zeroes only the masked rows
    assert np.all(imu.walk_state != 0.0)
    mask = np.zeros(n, dtype=bool)
    mask[::2] = True
    kept = imu.walk_state[~mask].copy()
    imu.reset(mask)
    assert np.all(imu.walk_state[mask] == 0.0)
    np.testing.assert_array_equal(imu.walk_state[~mask], kept)


def test_imu_draws_use_the_documented_streams():
    """accel = sf + b + sqrt(PSD/Ts) * rng.normal(seed, ep, step, STREAM_IMU + axis)."""
    cfg = ImuConfig(accel_bias=(0.1, 0.2, 0.3), accel_noise_psd=(1e-3, 2e-3, 3e-3),
                    gyro_noise_psd=(1e-5, 2e-5, 3e-5))
    imu = Imu(1, cfg, TS)
    sf = np.array([[1.0, 2.0, -G]])
    w = np.array([[0.1, 0.2, 0.3]])
    seed, ep, step = 12345, 6, 789
    a, g = imu.measure(sf, w, seed, ep, step)
    na = rng.normal_array(seed, ep, step, rng.STREAM_IMU + S.IMU_K_ACCEL_NOISE, 3)
    ng = rng.normal_array(seed, ep, step, rng.STREAM_IMU + S.IMU_K_GYRO_NOISE, 3)
    np.testing.assert_allclose(a[0], sf[0] + cfg.accel_bias + cfg.accel_noise_std(TS) * na,
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(g[0], w[0] + cfg.gyro_noise_std(TS) * ng, rtol=0, atol=1e-15)


# =================================================================================================
# Determinism and batch independence
# =================================================================================================
def test_same_seed_identical_different_seed_episode_step_differ():
    cfg = _walk_config()
    n = 16
    z = np.zeros((n, 3))
    seeds = np.arange(n, dtype=np.uint64) + 77
    a1, g1 = Imu(n, cfg, TS).measure(z, z, seeds, 2, 5)
    a2, g2 = Imu(n, cfg, TS).measure(z, z, seeds, 2, 5)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(g1, g2)
    for args in ((seeds + 1, 2, 5), (seeds, 3, 5), (seeds, 2, 6)):
        a3, g3 = Imu(n, cfg, TS).measure(z, z, *args)
        assert np.all(a3 != a1) and np.all(g3 != g1)
    # vehicles with different seeds draw different noise
    assert len(np.unique(a1[:, 0])) == n


def test_batch_equals_single_vehicle():
    cfg = _walk_config()
    n = 7
    gen = np.random.default_rng(11)
    seeds = gen.integers(0, 2**63, n).astype(np.uint64)
    episodes = gen.integers(0, 50, n).astype(np.uint64)
    steps0 = gen.integers(0, 1000, n).astype(np.uint64)
    batch = Imu(n, cfg, TS)
    singles = [Imu(1, cfg, TS) for _ in range(n)]
    for k in range(6):
        sf = gen.normal(size=(n, 3))
        w = gen.normal(size=(n, 3))
        a, g = batch.measure(sf, w, seeds, episodes, steps0 + np.uint64(k))
        for i in range(n):
            ai, gi = singles[i].measure(sf[i:i + 1], w[i:i + 1], seeds[i:i + 1],
                                        episodes[i:i + 1], steps0[i:i + 1] + np.uint64(k))
            np.testing.assert_array_equal(a[i], ai[0])
            np.testing.assert_array_equal(g[i], gi[0])
    np.testing.assert_array_equal(batch.walk_state[3], singles[3].walk_state[0])


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 9), i=st.integers(0, 8), seed=st.integers(0, 2**64 - 1),
       episode=st.integers(0, 2**32), step=st.integers(0, 2**40))
def test_batch_member_equals_single_property(n, i, seed, episode, step):
    i = i % n
    cfg = _walk_config()
    seeds = np.arange(n, dtype=np.uint64)
    seeds[i] = np.uint64(seed)
    sf = np.tile([0.5, -0.1, -G], (n, 1))
    w = np.tile([0.2, 0.0, -0.3], (n, 1))
    a, g = Imu(n, cfg, TS).measure(sf, w, seeds, episode, step)
    a1, g1 = Imu(1, cfg, TS).measure(sf[:1], w[:1], seed, episode, step)
    np.testing.assert_array_equal(a[i], a1[0])
    np.testing.assert_array_equal(g[i], g1[0])


def test_per_vehicle_configs_and_out_buffers():
    cfgs = [ImuConfig.ideal(), ImuConfig.paper(), ImuConfig(gyro_bias=0.5)]
    imu = Imu(3, cfgs, TS)
    z = np.zeros((3, 3))
    out = (np.empty((3, 3)), np.empty((3, 3)))
    a, g = imu.measure(z, z, 0, 0, 0, out=out)
    assert a is out[0] and g is out[1]
    np.testing.assert_array_equal(g, [[0, 0, 0], cfgs[1].gyro_bias, [0.5, 0.5, 0.5]])
    np.testing.assert_array_equal(a[0], 0.0)
    imu.set_config(ImuConfig.ideal(), mask=np.array([False, True, False]))
    a, g = imu.measure(z, z, 0, 0, 0)
    np.testing.assert_array_equal(g[1], 0.0)
    np.testing.assert_array_equal(g[2], 0.5)
