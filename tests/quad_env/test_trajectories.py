"""Tests of quad_env.trajectories: layout, analytic derivatives, the paper's references,
the flip's attitude segment, random training tracks and the batched kernels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quad_env import rng, so3
from quad_env import trajectories as tr

# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
ALL_KINDS = {
    "hover": tr.Hover(),
    "helix": tr.EllipticalHelix(),
    "figure8": tr.Figure8(),
    "flip": tr.Flip(),
    "random": tr.RandomSmooth.sample(7, 3),
    "random_yaw_start": tr.RandomSmooth.sample(11, 0, yaw0=0.4, start_time=2.0),
}

# times away from every segment switch (helix/figure-8 start at 10 s, flip 15..15.5 s,
# the random track with start_time=2 s)
FD_TIMES = {
    "hover": [0.5, 3.0, 30.0],
    "helix": [3.0, 10.7, 13.1, 25.4, 47.9],
    "figure8": [4.0, 10.5, 17.3, 28.8, 44.4],
    "flip": [5.0, 15.1, 15.37, 20.0],
    "random": [0.3, 1.7, 9.2, 33.3],
    "random_yaw_start": [0.5, 2.4, 7.7, 21.1],
}


def _fd(traj, t, h):
    """Fourth-order central differences of every field at t."""
    ts = np.array([t - 2 * h, t - h, t + h, t + 2 * h])
    s = traj.evaluate(ts)

    def d(x):
        return (x[0] - 8 * x[1] + 8 * x[2] - x[3]) / (12 * h)

    return s, d


# --------------------------------------------------------------------------------------------
# layout and encoding
# --------------------------------------------------------------------------------------------
def test_layout_constants_cover_the_sample_exactly():
    assert tr.TRAJ_OUT == 34
    parts = [tr.REF_POS, tr.REF_VEL, tr.REF_ACC, tr.REF_JERK, tr.REF_SNAP, tr.REF_YAW,
             tr.REF_YAW_RATE, tr.REF_YAW_ACC, tr.REF_ATT_MODE, tr.REF_RD, tr.REF_WD,
             tr.REF_WD_DOT]
    idx = []
    for p in parts:
        idx.extend(range(*p.indices(tr.TRAJ_OUT)) if isinstance(p, slice) else [p])
    assert idx == list(range(34))
    assert (tr.REF_YAW, tr.REF_YAW_RATE, tr.REF_YAW_ACC, tr.REF_ATT_MODE) == (15, 16, 17, 18)
    assert tr.REF_RD == slice(19, 28) and tr.REF_WD == slice(28, 31)
    assert tr.REF_WD_DOT == slice(31, 34)


@pytest.mark.parametrize("name", list(ALL_KINDS))
def test_encode_shape_dtype_and_decode_round_trip(name):
    traj = ALL_KINDS[name]
    code, coeffs = traj.encode()
    assert isinstance(code, int)
    assert coeffs.dtype == np.float64 and coeffs.shape == (tr.TRAJ_PARAMS,)
    back = tr.decode(code, coeffs)
    assert back == traj
    code2, coeffs2 = back.encode()
    assert code2 == code and np.array_equal(coeffs2, coeffs)


def test_start_time_of_is_when_the_reference_leaves_its_start():
    """``start_time_of(code, coeffs)``: the helix's and figure-8's velocity step, the end of a
    random track's hold; NaN for the kinds without one."""
    for name in ("helix", "figure8", "random", "random_yaw_start"):
        traj = ALL_KINDS[name]
        assert tr.start_time_of(*traj.encode()) == traj.start_time
    assert tr.EllipticalHelix().start_time == 10.0 and ALL_KINDS["random_yaw_start"].start_time == 2.0
    for name in ("hover", "flip"):
        assert math.isnan(tr.start_time_of(*ALL_KINDS[name].encode()))


def test_codes_are_distinct_and_zero_is_invalid():
    codes = {type(t).code for t in ALL_KINDS.values()}
    assert len(codes) == 5 and 0 not in codes
    out = np.zeros(tr.TRAJ_OUT)
    tr.eval_traj_into(0, np.zeros(tr.TRAJ_PARAMS), 1.0, out)
    assert np.all(np.isnan(out))
    with pytest.raises(ValueError, match="unknown trajectory code"):
        tr.decode(99, np.zeros(tr.TRAJ_PARAMS))


def test_evaluate_shapes_scalar_and_vector():
    s = tr.Figure8().evaluate(12.0)
    assert s.position.shape == (1, 3) and s.yaw.shape == (1,) and s.R_d.shape == (1, 3, 3)
    s = tr.Figure8().evaluate(np.linspace(0, 20, 7))
    for name in ("position", "velocity", "acceleration", "jerk", "snap", "w_d", "w_d_dot"):
        assert getattr(s, name).shape == (7, 3), name
    for name in ("yaw", "yaw_rate", "yaw_acc", "attitude_mode"):
        assert getattr(s, name).shape == (7,), name
    assert s.R_d.shape == (7, 3, 3)
    with pytest.raises(ValueError):
        tr.Figure8().evaluate(np.zeros((2, 2)))


def test_outside_attitude_segments_rd_is_identity_and_rates_zero():
    t = np.linspace(0.0, 40.0, 401)
    for name in ("hover", "helix", "figure8", "random"):
        s = ALL_KINDS[name].evaluate(t)
        assert np.all(s.attitude_mode == 0.0)
        assert np.array_equal(s.R_d, np.broadcast_to(np.eye(3), s.R_d.shape))
        assert not s.w_d.any() and not s.w_d_dot.any()


# --------------------------------------------------------------------------------------------
# analytic derivatives
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(ALL_KINDS))
def test_analytic_derivatives_match_finite_differences(name):
    traj = ALL_KINDS[name]
    h = 1e-3
    for t in FD_TIMES[name]:
        s, d = _fd(traj, t, h)
        c = traj.evaluate(t)
        pairs = [
            ("position", "velocity"),
            ("velocity", "acceleration"),
            ("acceleration", "jerk"),
            ("jerk", "snap"),
            ("yaw", "yaw_rate"),
            ("yaw_rate", "yaw_acc"),
        ]
        for f, df in pairs:
            fd = d(getattr(s, f))
            an = getattr(c, df)[0]
            scale = 1.0 + np.max(np.abs(an))
            np.testing.assert_allclose(an, fd, rtol=0, atol=1e-8 * scale,
                                       err_msg=f"{name} d/dt {f} != {df} at t={t}")


def test_finite_difference_check_can_fail():
    """The derivative test has teeth: a wrong derivative (helix y with the wrong frequency)
    is detected at the same tolerance."""
    good = tr.EllipticalHelix()
    s, d = _fd(good, 13.1, 1e-3)
    wrong_vel = tr.EllipticalHelix(angular_frequency=good.angular_frequency * 1.001)
    an = wrong_vel.evaluate(13.1).velocity[0]
    assert np.max(np.abs(an - d(s.position))) > 1e-6


# --------------------------------------------------------------------------------------------
# the paper's references (equations.md section 10)
# --------------------------------------------------------------------------------------------
def test_hover_default_is_4m_above_origin():
    s = tr.Hover().evaluate([0.0, 100.0])
    assert np.array_equal(s.position, [[0, 0, -4.0]] * 2)
    assert not s.velocity.any() and not s.yaw.any()


def test_helix_matches_paper_formula():
    traj = tr.EllipticalHelix()
    for t in (10.0, 11.3, 17.0, 24.5, 59.9):
        s = t - 10.0
        c = traj.evaluate(t)
        expect = [s, math.sin(math.pi * s / 7), -4 - math.cos(math.pi * s / 7)]
        np.testing.assert_allclose(c.position[0], expect, rtol=0, atol=1e-12)
        assert c.yaw[0] == pytest.approx(math.sin(0.3 * s), abs=1e-12)
        assert c.yaw_rate[0] == pytest.approx(0.3 * math.cos(0.3 * s), abs=1e-12)


def test_helix_holds_first_point_before_start():
    s = tr.EllipticalHelix().evaluate(np.linspace(0.0, 9.999, 50))
    assert np.array_equal(s.position, np.tile([0.0, 0.0, -5.0], (50, 1)))
    for f in ("velocity", "acceleration", "jerk", "snap"):
        assert not getattr(s, f).any()
    assert not s.yaw.any() and not s.yaw_rate.any() and not s.yaw_acc.any()


def test_helix_continuous_position_at_start():
    traj = tr.EllipticalHelix()
    before = traj.evaluate(np.nextafter(10.0, 0.0)).position[0]
    at = traj.evaluate(10.0).position[0]
    np.testing.assert_allclose(at, before, atol=1e-15)
    np.testing.assert_allclose(traj.evaluate(10.0).velocity[0], [1.0, math.pi / 7, 0.0],
                               atol=1e-15)


def test_figure8_matches_paper_formula():
    traj = tr.Figure8()
    for t in (10.0, 12.0, 21.7, 49.0):
        s = t - 10.0
        c = traj.evaluate(t)
        np.testing.assert_allclose(
            c.position[0], [8 * math.cos(0.35 * s), 8 * math.sin(0.7 * s), -4.0], atol=1e-12)
        assert c.yaw[0] == 0.0
    s = traj.evaluate(np.linspace(0.0, 9.99, 20))
    assert np.array_equal(s.position, np.tile([8.0, 0.0, -4.0], (20, 1)))
    assert not s.velocity.any()


def test_figure8_peak_speed_acceleration_and_start_step():
    traj = tr.Figure8()
    t = np.linspace(10.0, 10.0 + 2 * math.pi / 0.35, 200001)
    s = traj.evaluate(t)
    speed = np.linalg.norm(s.velocity, axis=1)
    acc = np.linalg.norm(s.acceleration, axis=1)
    assert round(speed.max(), 2) == 6.26
    assert round(acc.max(), 2) == 3.98
    # tilt of the thrust direction at the peak acceleration (equations.md: about 22 degrees)
    tilt = np.degrees(np.arctan2(acc.max(), 9.8))
    assert 21.0 < tilt < 23.0
    v_before = traj.evaluate(np.nextafter(10.0, 0.0)).velocity[0]
    v_at = traj.evaluate(10.0).velocity[0]
    assert np.array_equal(v_before, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(v_at - v_before, [0.0, 5.6, 0.0], atol=1e-12)
    assert traj.duration_hint == pytest.approx(10.0 + 2 * math.pi / 0.35)


# --------------------------------------------------------------------------------------------
# flip
# --------------------------------------------------------------------------------------------
def test_flip_segment_mode_and_position_references():
    f = tr.Flip()
    t = np.array([0.0, 14.999, 15.0, 15.25, np.nextafter(15.5, 0.0), 15.5, 16.0, 22.0])
    s = f.evaluate(t)
    assert s.attitude_mode.tolist() == [0, 0, 1, 1, 1, 0, 0, 0]
    hover, final = [0.0, 0.0, -4.0], [0.0, 0.0, -2.0]
    np.testing.assert_array_equal(s.position, [hover] * 5 + [final] * 3)
    assert not s.velocity.any() and not s.acceleration.any()
    assert f.flip_end == 15.5 and f.duration_hint == 15.5
    outside = s.attitude_mode == 0
    assert np.array_equal(s.R_d[outside], np.broadcast_to(np.eye(3), (5, 3, 3)))
    assert not s.w_d[outside].any() and not s.w_d_dot.any()


def test_flip_rd_is_a_rotation_with_constant_rate():
    f = tr.Flip()
    t = np.linspace(15.0, 15.5, 1001)[:-1]
    s = f.evaluate(t)
    RtR = np.einsum("tji,tjk->tik", s.R_d, s.R_d)
    np.testing.assert_allclose(RtR, np.broadcast_to(np.eye(3), RtR.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(s.R_d), 1.0, atol=1e-14)
    np.testing.assert_allclose(s.w_d, np.tile([0.0, 4 * math.pi, 0.0], (t.size, 1)), atol=0)
    assert f.rate == pytest.approx(4 * math.pi)
    # matches equations.md's formula with the absolute time t (sin(4 pi t), t = 15 + t')
    for tt, R in zip(t[::97], s.R_d[::97]):
        a = np.array([0.0, 1.0, 0.0])
        th = 4 * math.pi * (tt - 15.0)
        expect = (np.eye(3) + math.sin(th) * so3.hat(a)
                  + (1 - math.cos(th)) * (np.outer(a, a) - np.eye(3)))
        np.testing.assert_allclose(R, expect, atol=1e-12)


def test_flip_completes_one_full_turn():
    f = tr.Flip()
    half = f.evaluate(15.25).R_d[0]
    np.testing.assert_allclose(half, np.diag([-1.0, 1.0, -1.0]), atol=1e-12)
    quarter = f.evaluate(15.125).R_d[0]
    # a quarter turn about +y maps body x to inertial -z (pitch up by 90 degrees)
    np.testing.assert_allclose(quarter @ [1.0, 0.0, 0.0], [0.0, 0.0, -1.0], atol=1e-12)
    end = f.evaluate(np.nextafter(15.5, 0.0)).R_d[0]
    np.testing.assert_allclose(end, np.eye(3), atol=1e-9)
    # the accumulated angle over the segment is 2 pi
    t = np.linspace(15.0, 15.5, 2001)
    R = f.evaluate(t).R_d
    R[-1] = np.eye(3)
    steps = so3.angle(np.einsum("tji,tjk->tik", R[:-1], R[1:]))
    assert steps.sum() == pytest.approx(2 * math.pi, rel=1e-10)


def test_flip_wd_consistent_with_log_of_relative_rotation():
    for f in (tr.Flip(), tr.Flip(axis=(1.0, -2.0, 0.5), flip_duration=0.8, yaw=0.7)):
        dt = 1e-6
        t = np.linspace(f.flip_start + 0.01, f.flip_end - 0.01, 17)
        R0 = f.evaluate(t).R_d
        R1 = f.evaluate(t + dt).R_d
        w_fd = so3.log(np.einsum("tji,tjk->tik", R0, R1)) / dt
        np.testing.assert_allclose(w_fd, f.evaluate(t).w_d, rtol=0, atol=1e-6)


def test_flip_axis_normalized_and_yaw_premultiplies():
    f = tr.Flip(axis=(0.0, 3.0, 0.0))
    assert f.axis == (0.0, 1.0, 0.0)
    g = tr.Flip(yaw=0.5)
    Rz = so3.euler321_to_rotation(np.array([0.0, 0.0, 0.5]))
    np.testing.assert_allclose(g.evaluate(15.0).R_d[0], Rz, atol=1e-15)
    np.testing.assert_allclose(g.evaluate(15.2).R_d[0], Rz @ tr.Flip().evaluate(15.2).R_d[0],
                               atol=1e-14)
    with pytest.raises(ValueError, match="axis"):
        tr.Flip(axis=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="flip_duration"):
        tr.Flip(flip_duration=0.0)
    with pytest.raises(ValueError, match="flip_start"):
        tr.Flip(flip_start=-1.0)


# --------------------------------------------------------------------------------------------
# random training tracks
# --------------------------------------------------------------------------------------------
def _bounds_check(traj, v_max, a_max, p0, extent, yaw0, yaw_max, yaw_rate_max, t):
    s = traj.evaluate(t)
    tol = 1e-12
    speed = np.linalg.norm(s.velocity, axis=1)
    acc = np.linalg.norm(s.acceleration, axis=1)
    assert speed.max() <= v_max * (1 + tol)
    assert acc.max() <= a_max * (1 + tol)
    assert np.all(np.abs(s.position - p0) <= np.asarray(extent) * (1 + tol) + tol)
    assert np.all(np.abs(s.yaw - yaw0) <= yaw_max * (1 + tol) + tol)
    assert np.all(np.abs(s.yaw_rate) <= yaw_rate_max * (1 + tol) + tol)
    return speed.max(), acc.max()


def test_random_smooth_bounds_on_dense_grid_many_seeds():
    t = np.arange(0.0, 120.0, 0.02)
    peaks_v = []
    for seed in range(60):
        for episode in (0, 5):
            traj = tr.RandomSmooth.sample(seed, episode)
            v, a = _bounds_check(traj, 2.0, 3.0, [0, 0, -4], tr.DEFAULT_EXTENT, 0.0,
                                 tr.DEFAULT_YAW_MAX, tr.DEFAULT_YAW_RATE_MAX, t)
            peaks_v.append(v)
    # the tracks are not trivially small
    assert np.median(peaks_v) > 0.2


def test_random_smooth_bounds_with_custom_limits():
    t = np.arange(0.0, 80.0, 0.02)
    kw = dict(extent=(10.0, 10.0, 5.0), yaw_max=3.0, yaw_rate_max=2.0, omega_max=3.0)
    hit_a = 0
    for seed in range(40):
        traj = tr.RandomSmooth.sample(seed, 1, v_max=4.0, a_max=1.5, p0=(1.0, 2.0, -6.0), **kw)
        v, a = _bounds_check(traj, 4.0, 1.5, [1.0, 2.0, -6.0], kw["extent"], 0.0, 3.0, 2.0, t)
        hit_a += a > 0.3 * 1.5
    assert hit_a > 10


def test_random_smooth_starts_at_rest_at_p0():
    for seed in range(30):
        p0 = (0.5 * seed, -1.0, -3.0 - 0.1 * seed)
        traj = tr.RandomSmooth.sample(seed, 2, p0=p0, yaw0=0.3)
        s = traj.evaluate(0.0)
        assert np.array_equal(s.position[0], p0)
        assert np.array_equal(s.velocity[0], np.zeros(3))
        assert np.array_equal(s.jerk[0], np.zeros(3))
        np.testing.assert_allclose(s.acceleration[0], 0.0, atol=1e-15)
        assert s.yaw[0] == 0.3 and s.yaw_rate[0] == 0.0
        assert abs(s.yaw_acc[0]) < 1e-15
        # hold before the start
        b = traj.evaluate(np.array([-5.0, -1e-9]))
        assert np.array_equal(b.position, [p0, p0]) and not b.velocity.any()


def test_random_smooth_delayed_start():
    traj = tr.RandomSmooth.sample(4, 0, start_time=3.0)
    s = traj.evaluate(np.array([0.0, 2.9, 3.0]))
    assert np.array_equal(s.position, np.tile([0.0, 0.0, -4.0], (3, 1)))
    assert traj.evaluate(6.0).velocity.any()


def test_random_smooth_deterministic_and_seed_sensitive():
    a = tr.RandomSmooth.sample(123, 4).encode()[1]
    b = tr.RandomSmooth.sample(123, 4).encode()[1]
    assert np.array_equal(a, b)
    for other in (tr.RandomSmooth.sample(124, 4), tr.RandomSmooth.sample(123, 5)):
        c = other.encode()[1]
        assert not np.array_equal(a, c)
        # every random coefficient differs (not only some)
        assert np.all(a[5:23] != c[5:23])
    # python ints beyond 64 bits reduce as rng.seed_to_key does
    big = tr.RandomSmooth.sample(2**64 + 123, 4).encode()[1]
    assert np.array_equal(big, a)


def test_random_smooth_uses_track_stream():
    """The first frequency is the documented function of rng.uniform on STREAM_TRACK."""
    traj = tr.RandomSmooth.sample(9, 2)
    u = rng.uniform(np.uint64(9), np.uint64(2), 0, rng.STREAM_TRACK + 0)
    bw = (tr.DEFAULT_OMEGA_MAX - tr.DEFAULT_OMEGA_MIN) / 3
    assert traj.frequencies[0][0] == tr.DEFAULT_OMEGA_MIN + bw * u


def test_random_smooth_zero_yaw_max_disables_yaw():
    traj = tr.RandomSmooth.sample(3, 0, yaw_max=0.0)
    assert traj.yaw_amplitudes == (0.0, 0.0)
    assert not traj.evaluate(np.linspace(0, 30, 100)).yaw.any()


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(v_max=0.0), "v_max"),
        (dict(a_max=-1.0), "a_max"),
        (dict(extent=(1.0, -1.0, 1.0)), "extent"),
        (dict(omega_min=1.0, omega_max=0.5), "omega"),
        (dict(yaw_max=-0.1), "yaw_max"),
        (dict(intensity_min=1.5), "intensity_min"),
        (dict(p0=(0.0, 0.0)), "p0"),
    ],
)
def test_random_smooth_invalid_config(kw, field):
    with pytest.raises(ValueError, match=field):
        tr.RandomSmooth.sample(0, 0, **kw)


def test_batched_sampler_matches_class_bit_for_bit():
    n = 257
    seeds = (np.arange(n, dtype=np.uint64) * np.uint64(2654435761)) + np.uint64(2**63 + 5)
    episodes = np.arange(n, dtype=np.uint64) % np.uint64(7)
    codes = np.zeros(n, dtype=np.int64)
    coeffs = np.full((n, tr.TRAJ_PARAMS), np.nan)
    tr.sample_random_smooth_into(seeds, episodes, 2.0, 3.0, np.array([0.0, 0.0, -4.0]),
                                 codes, coeffs)
    assert np.all(codes == tr.CODE_RANDOM_SMOOTH)
    for i in range(n):
        ref = tr.RandomSmooth.sample(int(seeds[i]), int(episodes[i]), 2.0, 3.0, (0, 0, -4))
        assert np.array_equal(coeffs[i], ref.encode()[1]), i
    # per-vehicle p0 and non-default keywords
    p0 = np.stack([np.arange(n) * 0.1, -np.arange(n) * 0.2, -4.0 - 0.01 * np.arange(n)], 1)
    kw = dict(yaw0=0.2, start_time=1.5, extent=(3.0, 1.0, 0.5), omega_min=0.3, omega_max=2.0,
              yaw_max=1.0, yaw_rate_max=0.8, intensity_min=0.5)
    tr.sample_random_smooth_into(seeds, episodes, 1.5, 2.5, p0, codes, coeffs, **kw)
    for i in range(0, n, 16):
        ref = tr.RandomSmooth.sample(int(seeds[i]), int(episodes[i]), 1.5, 2.5, p0[i], **kw)
        assert np.array_equal(coeffs[i], ref.encode()[1]), i


def test_batched_sampler_validates():
    n = 3
    seeds = np.zeros(n, dtype=np.uint64)
    with pytest.raises(ValueError):
        tr.sample_random_smooth_into(seeds, seeds, 2.0, 3.0, np.zeros(3),
                                     np.zeros(2, dtype=np.int64), np.zeros((n, tr.TRAJ_PARAMS)))
    with pytest.raises(ValueError, match="v_max"):
        tr.sample_random_smooth_into(seeds, seeds, -2.0, 3.0, np.zeros(3),
                                     np.zeros(n, dtype=np.int64), np.zeros((n, tr.TRAJ_PARAMS)))


# --------------------------------------------------------------------------------------------
# batched evaluation
# --------------------------------------------------------------------------------------------
def test_eval_traj_batch_equals_per_row_evaluate():
    trajs = list(ALL_KINDS.values())
    gen = np.random.default_rng(0)
    n = 500
    pick = gen.integers(0, len(trajs), n)
    t = gen.uniform(-1.0, 40.0, n)
    t[:5] = [10.0, 15.0, 15.5, 0.0, 15.25]  # segment switches too
    codes = np.empty(n, dtype=np.int64)
    coeffs = np.empty((n, tr.TRAJ_PARAMS))
    for i, k in enumerate(pick):
        codes[i], coeffs[i] = trajs[k].encode()
    out = np.full((n, tr.TRAJ_OUT), np.nan)
    tr.eval_traj_batch(codes, coeffs, t, out)
    for i, k in enumerate(pick):
        ref = trajs[k].evaluate_packed(t[i])[0]
        assert np.array_equal(out[i], ref), (i, type(trajs[k]).__name__)
    # and the packed rows split into the named fields
    s = tr.TrajectorySample.from_packed(out)
    assert np.array_equal(s.R_d[3], out[3, 19:28].reshape(3, 3))


def test_eval_traj_batch_validates_shapes():
    with pytest.raises(ValueError):
        tr.eval_traj_batch(np.ones(3, dtype=np.int64), np.zeros((3, tr.TRAJ_PARAMS)),
                           np.zeros(2), np.zeros((3, tr.TRAJ_OUT)))


# --------------------------------------------------------------------------------------------
# registry and validation
# --------------------------------------------------------------------------------------------
def test_make_trajectory_names_and_kwargs():
    assert tr.trajectory_names() == ["hover", "helix", "figure8", "flip", "random"]
    assert isinstance(tr.make_trajectory("hover"), tr.Hover)
    assert tr.make_trajectory("helix", start_time=2.0).start_time == 2.0
    assert isinstance(tr.make_trajectory("figure8"), tr.Figure8)
    assert tr.make_trajectory("flip", flip_start=3.0).flip_start == 3.0
    r = tr.make_trajectory("random", seed=5, episode=1, v_max=1.0)
    assert r == tr.RandomSmooth.sample(5, 1, v_max=1.0)
    with pytest.raises(KeyError) as e:
        tr.make_trajectory("circle")
    msg = str(e.value)
    assert "circle" in msg
    for name in tr.trajectory_names():
        assert name in msg


@pytest.mark.parametrize(
    "factory, field",
    [
        (lambda: tr.Hover(position=(0.0, np.nan, 0.0)), "position"),
        (lambda: tr.Hover(position=(0.0, 0.0)), "position"),
        (lambda: tr.EllipticalHelix(start_time=-1.0), "start_time"),
        (lambda: tr.EllipticalHelix(amplitude_y=np.inf), "amplitude_y"),
        (lambda: tr.Figure8(frequency_x="fast"), "frequency_x"),
        (lambda: tr.RandomSmooth(amplitudes=np.zeros((2, 3))), "amplitudes"),
    ],
)
def test_constructor_validation_names_the_field(factory, field):
    with pytest.raises(ValueError, match=field):
        factory()


def test_trajectories_are_frozen_and_hashable():
    f = tr.Figure8()
    with pytest.raises(AttributeError):
        f.start_time = 3.0  # type: ignore[misc]
    assert hash(f) == hash(tr.Figure8())
    assert tr.Hover(position=[0, 0, -4]) == tr.Hover()


def test_warmup_runs():
    tr.warmup()
