"""Residual wrappers and ResidualPolicy: bookkeeping (on a toy task with Gymnasium's own vector
envs, every autoreset mode) and the quadrotor env (zero residual == base controller, env
checkers)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from policies.residual import (ESTIMATE_DIM, ResidualEnv, ResidualPolicy, ResidualVectorEnv,
                               residual_observation_space)
from tests.train.toy import ToyEnv, ToyPID

N = 3


def _toy_vec(mode, max_steps=25):
    return SyncVectorEnv([lambda: ToyEnv(max_steps) for _ in range(N)], autoreset_mode=mode)


class LinearModel:
    """Deterministic stand-in for a trained residual: ``tanh(W x)``."""

    def __init__(self, dim, act_dim=4, seed=0):
        self.W = np.random.default_rng(seed).normal(0, 0.3, (act_dim, dim))

    def predict(self, obs, deterministic=True):
        return np.tanh(np.asarray(obs, dtype=np.float64) @ self.W.T).astype(np.float32), None


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_zero_residual_reproduces_base_toy(mode):
    ref = _toy_vec(mode)
    res = ResidualVectorEnv(_toy_vec(mode), base=ToyPID(), include_estimates=True)
    base = ToyPID()
    o1, _ = ref.reset(seed=3)
    o2, _ = res.reset(seed=3)
    state, start, prev_done = None, np.ones(N, bool), np.zeros(N, bool)
    ended = 0
    for _ in range(80):
        a, state = base.predict(o1, state, start)
        o1, r1, te1, tr1, i1 = ref.step(a)
        o2, r2, te2, tr2, i2 = res.step(np.zeros((N, 4), np.float32))
        np.testing.assert_array_equal(o1, o2[:, :10])
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(te1, te2)
        np.testing.assert_array_equal(tr1, tr2)
        done = te1 | tr1
        ended += int(done.sum())
        if mode == AutoresetMode.SAME_STEP:
            start = done
            for i in np.flatnonzero(done):
                assert i2["final_obs"][i].shape == (10 + 4 + ESTIMATE_DIM,)
                np.testing.assert_array_equal(i2["final_obs"][i][:10], i1["final_obs"][i])
        else:
            start, prev_done = prev_done, done
    assert ended >= N  # episodes ended and restarted during the comparison


def test_zero_residual_reproduces_base_single_toy():
    env, ref, base = ResidualEnv(ToyEnv(), base=ToyPID()), ToyEnv(), ToyPID()
    o2, _ = env.reset(seed=5)
    o1, _ = ref.reset(seed=5)
    state, start = None, True
    for _ in range(60):
        a, state = base.predict(o1, state, np.array([start]))
        start = False
        o1, r1, t1, tr1, _ = ref.step(a)
        o2, r2, t2, tr2, info = env.step(np.zeros(4, np.float32))
        np.testing.assert_array_equal(o1, o2[:10])
        np.testing.assert_array_equal(info["applied_action"], a)
        assert r1 == r2 and t1 == t2 and tr1 == tr2
        if t1 or tr1:
            break


def _gate(obs, gate):
    """The gate of the residual module, written out: min(1, |p_err|/r_p + |v_err|/r_v)."""
    if gate is None:
        return np.ones((obs.shape[0], 1))
    o = np.asarray(obs, dtype=np.float64)
    return np.minimum(1.0, np.linalg.norm(o[:, :3], axis=1) / gate[0]
                      + np.linalg.norm(o[:, 3:6], axis=1) / gate[1])[:, None]


@pytest.mark.parametrize("gate", [None, (0.5, 1.0)])
def test_residual_policy_matches_wrapper_toy(gate):
    """The composed ResidualPolicy acting on raw observations applies exactly the actions the
    wrapper applies for the same residual model (with and without a gate)."""
    mode = AutoresetMode.SAME_STEP
    venv = ResidualVectorEnv(_toy_vec(mode), base=ToyPID(), scale=0.3, include_estimates=True,
                             gate=gate)
    model = LinearModel(venv.single_observation_space.shape[0])
    norm = lambda x: x * 0.5  # noqa: E731  (a stand-in for observation normalization)
    pol = ResidualPolicy(ToyPID(), model, scale=0.3, include_estimates=True,
                         nominal=ToyEnv.nominal_params, normalize=norm, gate=gate)
    raw = _toy_vec(mode)
    obs_w, _ = venv.reset(seed=1)
    obs_r, _ = raw.reset(seed=1)
    state, start = None, np.ones(N, bool)
    for _ in range(70):
        res, _ = model.predict(norm(obs_w))
        applied_p, state = pol.predict(obs_r, state, start)
        expected = np.clip(np.clip(obs_w[:, 10:14], -1, 1) + _gate(obs_r, gate) * 0.3 * res,
                           -1, 1)
        np.testing.assert_allclose(applied_p, expected, rtol=0, atol=1e-6)
        obs_w, _, te, tr, _ = venv.step(res)
        obs_r, _, te2, tr2, _ = raw.step(applied_p)
        np.testing.assert_array_equal(obs_w[:, :10], obs_r)
        start = te | tr


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_residual_spaces_and_checkers_toy():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = ResidualEnv(ToyEnv(), base=ToyPID(), include_estimates=True)
    assert env.observation_space.shape == (10 + 4 + ESTIMATE_DIM,)
    assert env.action_space == gym.spaces.Box(-1, 1, (4,), np.float32)
    check_env(env, skip_render_check=True)
    sb3_check_env(ResidualEnv(ToyEnv(), base=ToyPID()), warn=True)


def test_bad_inputs_toy():
    env = ResidualEnv(ToyEnv(), base=ToyPID())
    with pytest.raises(RuntimeError):
        env.step(np.zeros(4, np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0, 0, 0], np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="scale"):
        ResidualEnv(ToyEnv(), base=ToyPID(), scale=-1.0)
    with pytest.raises(TypeError):
        ResidualEnv(ToyEnv(), base=object())
    with pytest.raises(TypeError):
        residual_observation_space(gym.spaces.Discrete(3), 4)


def test_residual_is_scaled_and_clipped_toy():
    env = ResidualEnv(ToyEnv(), base=ToyPID(), scale=[0.5, 0.0, 0.25, 1.0])
    obs, _ = env.reset(seed=2)
    base = obs[10:14].copy()
    _, _, _, _, info = env.step(np.array([1.0, 1.0, -1.0, 3.0], np.float32))
    want = np.clip(base + np.array([0.5, 0.0, -0.25, 1.0]), -1, 1)
    np.testing.assert_allclose(info["applied_action"], want, atol=1e-7)
    np.testing.assert_allclose(info["base_action"], base, atol=1e-7)


def test_gate_fades_the_residual_out_near_the_reference_toy():
    gate = (4.0, 8.0)
    env = ResidualEnv(ToyEnv(), base=ToyPID(), scale=1.0, gate=gate)
    obs, _ = env.reset(seed=4)
    seen = []
    for k in range(40):
        g = float(_gate(obs[None], gate)[0, 0])
        seen.append(g)
        base = obs[10:14].copy()
        res = np.array([1.0, -1.0, 0.5, 0.0], np.float32) * (0.2 if k % 2 else 1.0)
        obs, _, te, tr, info = env.step(res)
        np.testing.assert_allclose(info["applied_action"], np.clip(base + g * res, -1, 1),
                                   atol=1e-6)
        if te or tr:
            break
    assert 0.0 < min(seen) < max(seen) < 1.0  # the residual is scaled by the error size
    # on the reference the residual has no effect at all, whatever its value
    env.reset(seed=0)
    toy = env.unwrapped
    toy.p, toy.v = np.zeros(3), np.zeros(3)
    env._observe(toy._obs(), False)
    _, _, _, _, info = env.step(np.ones(4, np.float32))
    np.testing.assert_array_equal(info["applied_action"], info["base_action"])


@pytest.mark.parametrize("gate", [(0.0, 1.0), (1.0, -2.0), (1.0,), (np.nan, 1.0), "wide", (1.0, 1.0, 0.5),
                                  (1.0, 1.0, 1.0, 1.0)])
def test_bad_gate_is_rejected(gate):
    with pytest.raises(ValueError, match="gate"):
        ResidualEnv(ToyEnv(), base=ToyPID(), gate=gate)


def test_residual_cost_is_paid_on_the_raw_output_even_where_the_gate_is_closed_toy():
    """``penalty = w``: the reward is the unpenalized one minus ``w |clip(a_res)|^2``, on the
    learner's output before the gate, so an output that the closed gate hides still costs
    (that is what keeps it from drifting there); the applied actions are unchanged."""
    w, gate = 0.3, (4.0, 8.0)
    plain = ResidualEnv(ToyEnv(), base=ToyPID(), scale=1.0, gate=gate)
    paid = ResidualEnv(ToyEnv(), base=ToyPID(), scale=1.0, gate=gate, penalty=w)
    plain.reset(seed=4)
    paid.reset(seed=4)
    res = np.array([2.0, -0.5, 0.25, 0.0], np.float32)  # clipped to [1, -0.5, 0.25, 0]
    cost = w * (1.0 + 0.25 + 0.0625)
    for _ in range(10):
        _, r1, *_, i1 = plain.step(res)
        _, r2, *_, i2 = paid.step(res)
        np.testing.assert_array_equal(i1["applied_action"], i2["applied_action"])
        assert r2 == pytest.approx(r1 - cost, abs=1e-12)
    for env in (plain, paid):  # on the reference: the gate is closed, the residual has no effect
        toy = env.unwrapped
        toy.p, toy.v = np.zeros(3), np.zeros(3)
        env._observe(toy._obs(), False)
    _, r1, *_, i1 = plain.step(res)
    _, r2, *_, i2 = paid.step(res)
    np.testing.assert_array_equal(i2["applied_action"], i2["base_action"])
    assert r2 == pytest.approx(r1 - cost, abs=1e-12)


def test_residual_cost_vector_matches_single_toy():
    w = 0.2
    venv = ResidualVectorEnv(_toy_vec(AutoresetMode.SAME_STEP), base=ToyPID(), penalty=w)
    ref = ResidualVectorEnv(_toy_vec(AutoresetMode.SAME_STEP), base=ToyPID())
    venv.reset(seed=1)
    ref.reset(seed=1)
    res = np.random.default_rng(0).uniform(-1.5, 1.5, (30, N, 4)).astype(np.float32)
    for k in range(30):
        _, r1, *_ = ref.step(res[k])
        _, r2, *_ = venv.step(res[k])
        want = r1 - w * np.sum(np.clip(res[k].astype(np.float64), -1, 1) ** 2, axis=1)
        np.testing.assert_allclose(r2, want, rtol=0, atol=1e-6)


@pytest.mark.parametrize("penalty", [-0.1, np.nan, np.inf, "high"])
def test_bad_residual_penalty_is_rejected(penalty):
    with pytest.raises(ValueError, match="penalty"):
        ResidualEnv(ToyEnv(), base=ToyPID(), penalty=penalty)
    with pytest.raises(ValueError, match="penalty"):
        ResidualVectorEnv(_toy_vec(AutoresetMode.SAME_STEP), base=ToyPID(), penalty=penalty)


# ---- the quadrotor env ------------------------------------------------------------------------
def _policies_make():
    import policies

    if not hasattr(policies, "make"):
        pytest.skip("policies.make (controllers) not available")
    return policies.make


def test_preview_gate_opens_before_the_reference_leaves():
    """The figure-8 holds its start point until 10 s, then leaves with a 5.6 m/s step. The plain
    gate stays closed until the step; the preview gate (5 points 0.1 s apart) opens once the
    step is inside the preview, 0.5 s earlier. A zero residual is the base either way."""
    import quad_env  # noqa: F401

    def wrapped(gate):
        venv = gym.make_vec("quad_env/Figure8-v0", num_envs=1, vectorization_mode="vector_entry_point",
                            obs_options={"preview_steps": 5, "preview_dt": 0.1}, max_episode_steps=2020)
        return ResidualVectorEnv(venv, "adaptive", scale=[3.0, 3.0, 3.0, 1.0], gate=gate, level="command",
                                 smoothing=0.05)

    plain, ahead = wrapped((0.5, 1.0)), wrapped((0.5, 1.0, 1))
    plain.reset(seed=0)
    ahead.reset(seed=0)
    g_plain, g_ahead = [], []
    for _ in range(2010):
        o1, *_ = plain.step(np.zeros((1, 4), np.float32))
        o2, *_ = ahead.step(np.zeros((1, 4), np.float32))
        np.testing.assert_array_equal(o1, o2)
        g_plain.append(float(plain._gate_now[0, 0]))
        g_ahead.append(float(ahead._gate_now[0, 0]))
    t = 0.005 * (np.arange(2010) + 1)  # the gate held for the step after time t
    before = (t > 9.0) & (t < 9.45)
    lead = (t > 9.55) & (t < 9.95)
    assert max(np.max(np.array(g_plain)[before | lead]), np.max(np.array(g_ahead)[before])) < 1e-6
    assert np.min(np.array(g_ahead)[lead]) == 1.0
    assert g_plain[-1] == g_ahead[-1] == 1.0
    with pytest.raises(ValueError, match="preview"):
        ResidualVectorEnv(gym.make_vec("quad_env/Figure8-v0", num_envs=1,
                                       vectorization_mode="vector_entry_point"),
                          "adaptive", gate=(0.5, 1.0, 1), level="command")


@pytest.mark.parametrize("env_id", ["quad_env/Figure8-v0", "quad_env/RandomTrack-v0"])
def test_zero_residual_reproduces_adaptive_vector(env_id):
    make = _policies_make()
    import quad_env  # noqa: F401

    kw = dict(num_envs=4, vectorization_mode="vector_entry_point",
              autoreset_mode=AutoresetMode.SAME_STEP, max_episode_steps=150)
    if env_id.endswith("Figure8-v0"):
        kw["scenario"] = "figure8-uncertain"
    ref = gym.make_vec(env_id, **kw)
    res = ResidualVectorEnv(gym.make_vec(env_id, **kw), base="adaptive", include_estimates=True)
    base = make("adaptive", ref)
    o1, _ = ref.reset(seed=11)
    o2, _ = res.reset(seed=11)
    state, start = None, np.ones(4, bool)
    for _ in range(400):  # crosses episode ends (150 steps) twice
        a, state = base.predict(o1, state=state, episode_start=start, deterministic=True)
        o1, r1, te1, tr1, _ = ref.step(a)
        o2, r2, te2, tr2, _ = res.step(np.zeros((4, 4), np.float32))
        np.testing.assert_array_equal(o1, o2[:, :50])
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(te1 | tr1, te2 | tr2)
        start = te1 | tr1
    assert res.single_observation_space.shape == (50 + 4 + ESTIMATE_DIM,)


def test_residual_cost_is_a_reward_term_of_the_quadrotor_env():
    """With ``penalty`` the vector env's ``info["reward_terms"]`` gains ``residual``
    (``-w |a_res|^2`` per env) and the terms still sum to the reward."""
    _policies_make()
    import quad_env  # noqa: F401

    venv = ResidualVectorEnv(gym.make_vec("quad_env/Helix-v0", num_envs=3,
                                          vectorization_mode="vector_entry_point"),
                             "adaptive", scale=[1.0, 1.0, 1.0, 0.5], level="command",
                             penalty=0.5)
    venv.reset(seed=0)
    res = np.array([[0.0, 0.0, 0.0, 0.0], [0.2, 0.0, -0.4, 0.0], [1.0, 1.0, 1.0, 1.0]], np.float32)
    _, r, _, _, info = venv.step(res)
    terms = info["reward_terms"]
    np.testing.assert_allclose(terms["residual"], -0.5 * np.array([0.0, 0.2, 4.0]), rtol=1e-6)
    assert terms["_residual"].all()  # gymnasium's vector-info mask beside each entry
    np.testing.assert_allclose(sum(np.asarray(v, np.float64) for k, v in terms.items()
                                   if not k.startswith("_")), r, rtol=0, atol=1e-5)


def test_zero_residual_reproduces_adaptive_single():
    make = _policies_make()
    import quad_env  # noqa: F401

    ref = gym.make("quad_env/Helix-v0", uncertainty="mJ", max_episode_steps=300)
    env = ResidualEnv(gym.make("quad_env/Helix-v0", uncertainty="mJ", max_episode_steps=300))
    base = make("adaptive", ref)
    o1, _ = ref.reset(seed=0)
    o2, _ = env.reset(seed=0)
    state = None
    for k in range(300):
        a, state = base.predict(o1, state=state, episode_start=np.array([k == 0]), deterministic=True)
        o1, r1, t1, tr1, _ = ref.step(np.asarray(a).reshape(4))
        o2, r2, t2, tr2, _ = env.step(np.zeros(4, np.float32))
        np.testing.assert_array_equal(o1, o2[:50])
        assert r1 == r2
        if t1 or tr1:
            break


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
@pytest.mark.parametrize("include_estimates", [False, True])
def test_check_env_residual_quadrotor(include_estimates):
    _policies_make()
    import quad_env  # noqa: F401
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = ResidualEnv(gym.make("quad_env/RandomTrack-v0").unwrapped, include_estimates=include_estimates)
    check_env(env, skip_render_check=True)
    sb3_check_env(ResidualEnv(gym.make("quad_env/RandomTrack-v0").unwrapped,
                              include_estimates=include_estimates), warn=True)
