"""QuadrotorVectorEnv: equivalence with the single env, autoreset, masks, NaN rows, soak."""

from __future__ import annotations

import math
import time

import gymnasium as gym
import numba as nb
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode

import quad_env  # noqa: F401  (registers the ids)
from quad_env.envs import QuadrotorEnv, QuadrotorVectorEnv
from quad_env import threads


def hover_actions(venv) -> np.ndarray:
    u = venv.unwrapped
    n = u.num_envs
    return u.wrench_to_action(np.full(n, u.nominal_params.weight), np.zeros((n, 3)))


def action_stream(n, steps, seed=0, wild_rows=()):
    """Near-hover actions, plus full-range random actions in ``wild_rows`` (these end their
    episodes quickly, so autoresets happen)."""
    rng = np.random.default_rng(seed)
    base = np.array([-0.05, 0.0, 0.0, 0.0], np.float32)
    for _ in range(steps):
        a = base + 0.05 * rng.standard_normal((n, 4)).astype(np.float32)
        for r in wild_rows:
            a[r] = rng.uniform(-1, 1, 4)
        yield np.clip(a, -1, 1).astype(np.float32)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_matches_sync_vector_env_of_single_envs(mode):
    """The native env equals gymnasium's SyncVectorEnv over QuadrotorEnv instances exactly:
    observations, rewards, flags and the whole info dict (``_key`` masks, ``final_obs`` ...),
    with the IMU, randomization and events on, through terminations and truncations."""
    kw = dict(max_episode_steps=60)
    nat = gym.make_vec("quad_env/RandomTrack-v0", num_envs=3, autoreset_mode=mode, **kw)
    syn = gym.make_vec("quad_env/RandomTrack-v0", num_envs=3, vectorization_mode="sync",
                       vector_kwargs={"autoreset_mode": mode}, **kw)
    assert isinstance(nat.unwrapped, QuadrotorVectorEnv)
    assert nat.metadata["autoreset_mode"] is mode
    assert nat.single_observation_space == syn.single_observation_space
    assert nat.action_space == syn.action_space
    assert data_equivalence(nat.reset(seed=5), syn.reset(seed=5), exact=True)
    ends = 0
    for k, a in enumerate(action_stream(3, 200, wild_rows=(0,))):
        r1 = nat.step(a)
        r2 = syn.step(a)
        assert data_equivalence(r1, r2, exact=True), f"step {k}"
        ends += int(r1[2].sum() + r1[3].sum())
        if mode is AutoresetMode.SAME_STEP and (r1[2] | r1[3]).any():
            assert "final_obs" in r1[4] and "final_info" in r1[4]
    assert ends >= 4
    # a reset in the middle, seeded per sub-env
    assert data_equivalence(nat.reset(seed=[3, None, 8]), syn.reset(seed=[3, None, 8]),
                            exact=True)


def test_parallel_kernel_matches_single_env():
    """Sub-env i of a large (multi-threaded) vector env equals a single env seeded seed + i,
    and a vector env of one sub-env seeded the same way, including autoresets."""
    n = 2 * threads.MIN_VEHICLES_PER_THREAD + 3  # the parallel kernel on 2 threads
    assert n >= threads.PARALLEL_MIN_VEHICLES
    kw = dict(scenario="random-track", max_episode_steps=80)
    venv = QuadrotorVectorEnv(n, **kw)
    picks = (0, 77, n - 1)
    singles = {i: gym.make("quad_env/RandomTrack-v0", max_episode_steps=80) for i in picks}
    smalls = {i: QuadrotorVectorEnv(1, **kw) for i in picks}
    obs, info = venv.reset(seed=40)
    for i in picks:
        o, inf = singles[i].reset(seed=40 + i)
        assert np.array_equal(o, obs[i])
        assert inf["true_mass"] == info["true_mass"][i]
        o2, _ = smalls[i].reset(seed=40 + i)
        assert np.array_equal(o2[0], obs[i])
    pending = {i: False for i in picks}
    for a in action_stream(n, 200, seed=3, wild_rows=(77,)):
        obs, rew, term, trunc, info = venv.step(a)
        for i in picks:
            if pending[i]:
                o, inf = singles[i].reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, inf = singles[i].step(a[i])
            pending[i] = te or tr
            assert np.array_equal(o, obs[i])
            assert r == rew[i] and te == term[i] and tr == trunc[i]
            assert inf["termination"] == info["termination"][i]
            assert np.array_equal(inf["state"]["rotation"], info["state"]["rotation"][i])
            o2, r2, *_ = smalls[i].step(a[i:i + 1])
            assert np.array_equal(o2[0], obs[i]) and r2[0] == rew[i]


def test_determinism_500_steps_and_seed_dependence():
    def trace(seed):
        venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=8)
        out = [venv.reset(seed=seed)]
        for a in action_stream(8, 500, seed=1, wild_rows=(3,)):
            out.append(venv.step(a))
        return out

    a, b, c = trace(2), trace(2), trace(3)
    assert data_equivalence(a, b, exact=True)
    assert not np.array_equal(a[0][1]["true_mass"], c[0][1]["true_mass"])
    assert not np.array_equal(a[-1][0], c[-1][0])


def _twins(n: int, seed: int, steps: int, stream_seed: int, flown: int):
    """Two vector envs on random tracks flown alike for ``flown`` steps of one action stream:
    (env, twin, stream, the env's last step)."""
    env = QuadrotorVectorEnv(n, "random-track")
    twin = QuadrotorVectorEnv(n, "random-track")
    env.reset(seed=seed)
    twin.reset(seed=seed)
    stream = list(action_stream(n, steps, seed=stream_seed))
    for a in stream[:flown]:
        last = env.step(a)
        twin.step(a)
    return env, twin, stream, last


def test_masked_reset():
    n = 4
    env, twin, stream, last = _twins(n, seed=0, steps=60, stream_seed=2, flown=30)
    mask = np.array([False, True, False, True])
    obs, info = env.reset(options={"reset_mask": mask})
    assert np.array_equal(obs[~mask], last[0][~mask])  # untouched rows: current observation
    assert np.array_equal(info["_time"], mask) and np.array_equal(info["_reward_terms"], mask)
    assert np.all(info["time"][mask] == 0.0)
    # the reset rows start their second episode, as a single env reset twice
    for i in np.flatnonzero(mask):
        single = QuadrotorEnv("random-track")
        single.reset(seed=i)
        o, inf = single.reset()
        assert np.array_equal(o, obs[i]) and inf["true_mass"] == info["true_mass"][i]
    for a in stream[30:]:
        r1 = env.step(a)
        r2 = twin.step(a)
        assert np.array_equal(r1[0][~mask], r2[0][~mask])
        assert np.array_equal(r1[1][~mask], r2[1][~mask])
    # a seeded masked reset
    obs, info = env.reset(seed=100, options={"reset_mask": mask})
    single = QuadrotorEnv("random-track")
    o, _ = single.reset(seed=101)
    assert np.array_equal(o, obs[1])
    with pytest.raises(ValueError):
        env.reset(options={"reset_mask": np.zeros(n, bool)})
    with pytest.raises(ValueError):
        env.reset(options={"reset_mask": np.ones(n, int)})
    with pytest.raises(ValueError):
        QuadrotorVectorEnv(2).reset(options={"reset_mask": np.array([True, False])})


def test_next_step_autoreset_semantics():
    venv = QuadrotorVectorEnv(2, "hover", max_episode_steps=5)
    venv.reset(seed=0)
    h = hover_actions(venv)
    for k in range(5):
        obs, rew, term, trunc, info = venv.step(h)
    assert trunc.all() and not term.any() and info["time"][0] == pytest.approx(0.025)
    obs, rew, term, trunc, info = venv.step(h)  # the reset step
    assert np.all(rew == 0.0) and not (term | trunc).any() and np.all(info["time"] == 0.0)
    single = QuadrotorEnv("hover")
    single.reset(seed=0)
    o, _ = single.reset()
    assert np.array_equal(o, obs[0])
    obs, rew, term, trunc, info = venv.step(h)
    assert np.all(info["time"] == pytest.approx(0.005)) and np.all(rew > 0)


def test_same_step_autoreset_semantics():
    venv = gym.make_vec("quad_env/Hover-v0", num_envs=3, autoreset_mode="SameStep",
                        max_episode_steps=4)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    venv.reset(seed=0)
    h = hover_actions(venv)
    a = h.copy()
    a[1] = [-1, 0, 0, 0]
    for k in range(4):
        obs, rew, term, trunc, info = venv.step(a)
    assert trunc.all()
    assert np.array_equal(info["_final_obs"], [True, True, True])
    assert all(fo.shape == (50,) for fo in info["final_obs"])
    assert np.allclose(info["final_info"]["time"], 0.02)
    assert np.all(info["time"] == 0.0)  # the returned info is the new episode's
    assert np.all(rew > 0.0)  # the reward of the last transition
    single = QuadrotorEnv("hover")
    single.reset(seed=1)
    o, _ = single.reset()
    assert np.array_equal(o, obs[1])
    obs, rew, term, trunc, info = venv.step(h)
    assert "final_obs" not in info


def test_nan_row_is_isolated():
    n = 4
    env, twin, stream, prev = _twins(n, seed=9, steps=25, stream_seed=4, flown=20)
    bad = stream[20].copy()
    bad[2, 1] = np.nan
    r1 = env.step(bad)
    r2 = twin.step(stream[20])
    keep = np.array([True, True, False, True])
    for x, y in zip(r1[:4], r2[:4]):
        assert np.array_equal(x[keep], y[keep])
    assert r1[2][2] and not r1[3][2]
    assert r1[4]["termination"][2] == "invalid_action"
    assert list(r1[4]["termination"][keep]) == [None, None, None]
    assert np.array_equal(r1[0][2], prev[0][2])  # state not advanced
    assert np.isfinite(r1[1]).all() and np.isfinite(r1[0]).all()
    assert r1[4]["time"][2] == prev[4]["time"][2]
    # next step: that row autoresets (NEXT_STEP), the others go on
    r1 = env.step(stream[21])
    r2 = twin.step(stream[21])
    assert r1[1][2] == 0.0 and r1[4]["time"][2] == 0.0
    assert np.array_equal(r1[0][keep], r2[0][keep])
    # wrong shapes raise
    with pytest.raises(ValueError):
        env.step(np.zeros((n, 3), np.float32))
    with pytest.raises(ValueError):
        env.step(np.zeros((n + 1, 4), np.float32))


def test_vector_truncation_and_registration():
    venv = gym.make_vec("quad_env/Hover-v0", num_envs=2)
    assert venv.unwrapped.max_episode_steps == 2000
    venv.reset(seed=0)
    h = hover_actions(venv)
    for k in range(1, 2001):
        _, _, term, trunc, _ = venv.step(h)
        assert not term.any()
        assert trunc.all() == (k == 2000) and trunc.any() == (k == 2000)
    assert gym.make_vec("quad_env/Helix-v0", num_envs=1).unwrapped.max_episode_steps == 12000
    assert gym.make_vec("quad_env/Hover-v0", num_envs=1,
                        max_episode_steps=9).unwrapped.max_episode_steps == 9
    v = QuadrotorVectorEnv(1, max_episode_steps=-1)
    assert v.max_episode_steps is None


def test_vector_contract_and_bad_input():
    venv = gym.make_vec("quad_env/Figure8-v0", num_envs=5, action_type="ctbr")
    u = venv.unwrapped
    assert u.obs_layout == QuadrotorEnv().obs_layout and u.action_type == "ctbr"
    assert u.ctrl_dt == 0.005 and u.num_envs == 5
    assert venv.observation_space.shape == (5, 50) and venv.action_space.shape == (5, 4)
    venv.reset(seed=0)
    a = np.random.default_rng(0).uniform(-0.5, 0.5, (5, 4)).astype(np.float32)
    f, tau = u.action_to_wrench(a)
    assert f.shape == (5,) and tau.shape == (5, 3)
    assert np.allclose(u.wrench_to_action(f, tau), a, atol=1e-5)
    with pytest.raises(ValueError):
        QuadrotorVectorEnv(0)
    with pytest.raises(ValueError):
        QuadrotorVectorEnv(2, autoreset_mode="Sometimes")
    with pytest.raises(ValueError):
        QuadrotorVectorEnv(2, max_episode_steps=0)
    with pytest.raises(ValueError):
        QuadrotorVectorEnv(2, "no-such-scenario")
    with pytest.raises(ValueError):
        QuadrotorVectorEnv(2).reset(seed=[1])
    with pytest.raises(gym.error.ResetNeeded):
        QuadrotorVectorEnv(2).step(np.zeros((2, 4), np.float32))


def test_vector_render():
    venv = gym.make_vec("quad_env/Helix-v0", num_envs=3, render_mode="rgb_array",
                        render_indices=(0, 2))
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and all(f.dtype == np.uint8 and f.ndim == 3 for f in frames)
    venv.close()


@nb.njit(cache=False)
def _orthogonality_error(R):
    """max over vehicles of max |R^T R - I| (R (N, 3, 3), any strides)."""
    worst = 0.0
    for n in range(R.shape[0]):
        for i in range(3):
            for k in range(3):
                g = R[n, 0, i] * R[n, 0, k] + R[n, 1, i] * R[n, 1, k] + R[n, 2, i] * R[n, 2, k]
                e = abs(g - (1.0 if i == k else 0.0))
                if not e <= worst:  # also catches NaN
                    worst = e
    return worst


@pytest.mark.slow
def test_soak_1e7_vehicle_steps():
    """1e7 vehicle-steps of RandomTrack (randomization, events, IMU) with small random actions
    around hover thrust and a little rate damping: never a non-finite observation, rotations
    stay orthonormal."""
    n = 4096
    steps = math.ceil(1e7 / n)
    venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=n)
    u = venv.unwrapped
    p = u.nominal_params
    L = u.obs_layout
    obs, info = venv.reset(seed=2024)
    rng = np.random.default_rng(0)
    noise = [0.02 * rng.standard_normal((n, 4)).astype(np.float32) for _ in range(16)]
    worst = 0.0
    ends = 0
    changes = 0
    t0 = time.perf_counter()
    mass = info["true_mass"].copy()
    for k in range(steps):
        a = np.empty((n, 4), np.float32)
        a[:, 0] = 2.0 * info["true_mass"] * p.gravity / p.max_thrust - 1.0
        a[:, 1:] = -0.02 * obs[:, L["body_rates"]]
        a += noise[k % 16]
        obs, rew, term, trunc, info = venv.step(a)
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        worst = max(worst, _orthogonality_error(info["state"]["rotation"]))
        ends += int(term.sum() + trunc.sum())
        same_episode = info["time"] > 0
        changes += int(np.count_nonzero(info["true_mass"][same_episode] != mass[same_episode]))
        mass = info["true_mass"].copy()
    dt = time.perf_counter() - t0
    print(f"\nsoak: {steps * n:.3g} vehicle-steps in {dt:.1f} s ({steps * n / dt / 1e6:.2f} M/s "
          f"with checks), {ends} episode ends, {changes} mid-flight mass changes, "
          f"max |R^T R - I| = {worst:.3g}")
    assert worst < 1e-9
    assert changes > 0


# ---- bad reset input: one rule with the single env, checked before any change (issue 16) -----
@pytest.mark.parametrize("seed", [True, -1, 2**64, 2**64 - 2, [1, -1, 2], [True, 1, 2],
                                  [0, 1, 2**64], "012", 1.0])
def test_vector_seeds_follow_the_single_env_rule(seed):
    """The vector env used to accept seed=True and lists with -1 that the single env rejects,
    and a scalar seed near 2**64 wrapped sub-envs onto seeds 0, 1, ... ."""
    venv = QuadrotorVectorEnv(3)
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=seed)
    single = QuadrotorEnv()
    for s in (seed if isinstance(seed, list) else [seed]):
        if s not in (0, 1, 2) or isinstance(s, bool):
            with pytest.raises(ValueError, match="seed"):
                single.reset(seed=s + 2 if s == 2**64 - 2 else s)
    venv.reset(seed=2**64 - 3)  # the largest seed for 3 sub-envs: 2**64 - 3 + 2 < 2**64
    venv.reset(seed=[2**64 - 1, None, 0])


@pytest.mark.parametrize("bad", [
    {"seed": 2**64},
    {"seed": [1, -1, 2]},
    {"options": {"initial_state": {"velocity": [1e200, 0.0, 0.0]}}},
    {"options": {"initial_state": {"position": np.zeros((2, 3))}}},  # 3 sub-envs reset
    {"options": {"initial_state": {"rotation": 2 * np.eye(3)}}},
    {"options": {"reset_mask": np.array([True, False, True]),
                 "initial_state": {"position": np.zeros((3, 3))}}},  # 2 masked sub-envs
])
def test_vector_failed_reset_changes_nothing(bad):
    env = QuadrotorVectorEnv(3, "random-track")
    ref = QuadrotorVectorEnv(3, "random-track")
    env.reset(seed=11)
    ref.reset(seed=11)
    with pytest.raises(ValueError):
        env.reset(**bad)
    assert data_equivalence(env.reset(), ref.reset(), exact=True)
