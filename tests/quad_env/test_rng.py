"""Counter-based random numbers: a pure function of (seed, episode, step, index)."""

import numpy as np

from quad_env import rng


def test_uniform_and_normal_statistics():
    u = rng.uniform_array(1, 0, 0, 0, 200_000)
    assert u.min() > 0 and u.max() <= 1
    assert abs(u.mean() - 0.5) < 5 * np.sqrt(1 / 12 / u.size)
    x = rng.normal_array(1, 0, 0, 0, 200_000)
    assert abs(x.mean()) < 5 / np.sqrt(x.size)
    assert abs(x.std() - 1) < 5 / np.sqrt(2 * x.size)


def test_every_field_changes_the_draw():
    base = rng.uniform_array(7, 3, 11, 100, 4)
    assert np.array_equal(base, rng.uniform_array(7, 3, 11, 100, 4))
    for args in [(8, 3, 11, 100), (7, 4, 11, 100), (7, 3, 12, 100), (7, 3, 11, 101)]:
        assert not np.any(rng.uniform_array(*args, 4) == base)


def test_normal_draws_share_no_numbers_with_uniform_draws():
    # normal(i) must not be built from uniform(j) for any j in the ordinary index range
    n = rng.normal_array(5, 0, 0, rng.STREAM_IMU, 64)
    u = rng.uniform_array(5, 0, 0, rng.STREAM_POSE, 256)
    from_uniform = np.sqrt(-2 * np.log(u[0::2])) * np.cos(2 * np.pi * u[1::2])
    assert not np.any(np.isclose(n[:, None], from_uniform[None, :], rtol=0, atol=1e-15))


def test_seed_to_key():
    assert rng.seed_to_key(5) == 5
    assert rng.seed_to_key(-1) == 2**64 - 1
    g = np.random.default_rng(0)
    assert 0 <= rng.seed_to_key(None, g) < 2**63
