"""The policy interface: SB3 PolicyPredictor protocol, registry, action types, diagnostics,
evaluate_policy on single and vector environments, bad input, closed-loop soak."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import quad_env  # noqa: F401  (registers the environments)
import policies
from policies import core, records
from policies.gains import GeometricGains
from policies.geometric import DEFAULT_OBS_LAYOUT
from evaluate.rollout import fly, tracking_mse

QuadrotorEnv = pytest.importorskip("quad_env.envs").QuadrotorEnv


def hover_obs(n=1):
    obs = np.zeros((n, 50), dtype=np.float32)
    obs[:, DEFAULT_OBS_LAYOUT["rotation"]] = np.eye(3).ravel()
    obs[:, DEFAULT_OBS_LAYOUT["att_ref_rotation"]] = np.eye(3).ravel()
    return obs


# ---- registry and construction ----------------------------------------------------------------
def test_registry():
    assert policies.names() == ["adaptive", "lee", "lee-adaptive", "logmap"]
    env = QuadrotorEnv("hover")
    for name in policies.names():
        pol = policies.make(name, env)
        assert isinstance(pol, policies.REGISTRY[name])
        assert pol.obs_dim == 50 and pol.ctrl_dt == env.ctrl_dt
    with pytest.raises(ValueError, match="unknown controller"):
        policies.make("pid", env)


def test_no_torch_at_import():
    code = "import sys, policies, evaluate.rollout; assert 'torch' not in sys.modules, 'torch'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_for_env_reads_the_env():
    env = QuadrotorEnv("hover", action_type="motor_speeds", ctrl_freq=250.0)
    pol = policies.AdaptiveGeometricPolicy.for_env(env, gamma_m=0.01)
    assert pol.action_type == "motor_speeds"
    assert pol.ctrl_dt == pytest.approx(0.004)
    assert pol.gains.gamma_m == 0.01
    assert pol.nominal_params == env.nominal_params


# ---- predict ------------------------------------------------------------------------------------
def test_predict_shapes_and_state():
    pol = policies.AdaptiveGeometricPolicy()
    a, st = pol.predict(hover_obs(3))
    assert a.shape == (3, 4) and a.dtype == np.float32 and st.shape == (3, core.ST_DIM)
    a1, st1 = pol.predict(hover_obs(1)[0])
    assert a1.shape == (4,) and st1.shape == (1, core.ST_DIM)
    # hover: thrust action maps back to m g, no torque
    f = (a1[0] + 1) / 2 * pol.nominal_params.max_thrust
    assert f == pytest.approx(0.063 * 9.8, rel=1e-5)
    np.testing.assert_allclose(a1[1:], 0.0, atol=1e-7)


def test_episode_start_resets_rows_and_leaves_input_alone():
    pol = policies.AdaptiveGeometricPolicy()
    obs = hover_obs(2)
    obs[:, 2] = 0.5  # 0.5 m low: the mass estimate moves
    _, st = pol.predict(obs)
    for _ in range(50):
        _, st = pol.predict(obs, st)
    assert np.all(st[:, core.ST_MHAT] != 0.063)
    keep = st.copy()
    _, st2 = pol.predict(obs, st, episode_start=np.array([True, False]))
    np.testing.assert_array_equal(st, keep)
    fresh = pol.predict(obs[:1])[1]
    np.testing.assert_array_equal(st2[0], fresh[0])
    assert st2[1, core.ST_STEPS] == keep[1, core.ST_STEPS] + 1


def test_batch_rows_are_independent():
    pol = policies.AdaptiveGeometricPolicy()
    rng = np.random.default_rng(0)
    obs = hover_obs(300)
    obs[:, :6] = rng.normal(size=(300, 6)).astype(np.float32)
    a_all, _ = pol.predict(obs)  # parallel path (N >= 256)
    a_one = np.stack([pol.predict(o)[0] for o in obs[:20]])
    np.testing.assert_array_equal(a_all[:20], a_one)


@pytest.mark.parametrize("bad", ["width", "nan", "inf_state", "state_shape", "start_shape"])
def test_bad_input_raises(bad):
    pol = policies.AdaptiveGeometricPolicy()
    obs = hover_obs(2)
    _, st = pol.predict(obs)
    with pytest.raises(ValueError):
        if bad == "width":
            pol.predict(np.zeros((2, 49), np.float32))
        elif bad == "nan":
            obs[1, 4] = np.nan
            pol.predict(obs, st)
        elif bad == "inf_state":
            st[0, core.ST_MHAT] = np.inf
            pol.predict(obs, st)
        elif bad == "state_shape":
            pol.predict(obs, st[:1])
        else:
            pol.predict(obs, st, episode_start=np.array([True, False, True]))


@pytest.mark.parametrize("n", [3, core.PARALLEL_MIN_VEHICLES + 5])
def test_non_finite_rows_are_named_serial_and_parallel(n):
    """The first non-finite observation or state row is named, whether the batch is flown by the
    serial or the parallel kernel (which checks each row inside its blocks)."""
    pol = policies.AdaptiveGeometricPolicy()
    obs = hover_obs(n)
    _, st = pol.predict(obs)
    bad = obs.copy()
    bad[n - 1, 2] = np.nan
    bad[1, 7] = np.inf
    with pytest.raises(ValueError, match="non-finite observation in row 1"):
        pol.predict(bad, st)
    bst = st.copy()
    bst[n - 2, core.ST_MHAT] = np.nan
    with pytest.raises(ValueError, match=f"non-finite state in row {n - 2}"):
        pol.predict(obs, bst)


def test_ctbr_needs_rates():
    with pytest.raises(ValueError, match="ctbr_max_rates"):
        policies.AdaptiveGeometricPolicy(action_type="ctbr")
    with pytest.raises(ValueError, match="action_type"):
        policies.AdaptiveGeometricPolicy(action_type="velocity")


def test_diagnostics():
    pol = policies.LeeAdaptivePolicy()
    _, st = pol.predict(hover_obs(4))
    d = pol.diagnostics(st)
    assert d["m_hat"].shape == (4,) and d["J_hat"].shape == (4, 3, 3)
    assert d["R_d"].shape == (4, 3, 3) and d["r_err"].shape == (4, 3)
    assert d["thrust"].shape == (4,) and d["torque"].shape == (4, 3)
    for k in ("clamp_count_mass", "clamp_count_inertia", "projection_active_mass",
              "projection_active_inertia"):
        assert np.all(d[k] == 0)
    np.testing.assert_allclose(d["R_d"], np.eye(3)[None].repeat(4, 0))


# ---- through the environments ---------------------------------------------------------------
def _run_env(env, pol, steps, seed=0):
    obs, _ = env.reset(seed=seed)
    st = None
    errs = []
    for _ in range(steps):
        a, st = pol.predict(obs, st)
        obs, _, term, trunc, info = env.step(a)
        errs.append(info["position_error"])
        assert not term, info["termination"]
    return np.array(errs), st


def test_action_to_wrench_matches_the_law():
    env = QuadrotorEnv("hover")
    env.reset(seed=0)
    pol = policies.make("adaptive", env)
    obs = hover_obs(1)
    obs[0, 0:3] = [0.05, -0.03, 0.02]
    a, st = pol.predict(obs)
    f, tau = env.action_to_wrench(a[0])
    w_law, _ = pol.compute_wrench(obs)
    assert f == pytest.approx(w_law[0, 0], rel=1e-5)
    np.testing.assert_allclose(tau, w_law[0, 1:], rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("action_type", ["thrust_torque", "motor_speeds", "ctbr"])
def test_action_types_hold_hover_after_a_push(action_type):
    env = QuadrotorEnv("hover", action_type=action_type)
    pol = policies.make("adaptive", env)
    obs, _ = env.reset(seed=1, options={"initial_state": {"position": [0.5, -0.5, -3.5]}})
    st = None
    for k in range(1200):  # 6 s
        a, st = pol.predict(obs, st)
        obs, _, term, _, info = env.step(a)
        assert not term, info["termination"]
    assert np.linalg.norm(info["position_error"]) < 0.05


def test_env_helix_matches_the_simulator():
    """The single env and evaluate.rollout.fly (the vector env core) are one closed loop."""
    env = QuadrotorEnv("helix-nominal")
    pol = policies.make("adaptive", env)
    errs, _ = _run_env(env, pol, 12000)
    t = np.arange(1, 12001) * env.ctrl_dt
    mse_env = np.mean(errs[t >= 10.0] ** 2, axis=0)
    mse_fly = tracking_mse(fly("helix-nominal", "adaptive"))[0]
    assert np.all(mse_env < 2e-3)
    np.testing.assert_allclose(mse_env, mse_fly, rtol=1e-9, atol=0.0)


def test_projection_through_the_env_with_noise():
    """As test_paper's projection test, through the fused env kernel (IMU + complementary
    filter), checking the estimates at every step."""
    env = QuadrotorEnv("hover", imu=True, estimator="complementary")
    g0 = GeometricGains.mambo()
    pol = policies.AdaptiveGeometricPolicy.for_env(env, gamma_m=10 * g0.gamma_m,
                                                   gamma_J=10 * g0.gamma_J)
    G = pol.packed_gains
    obs, _ = env.reset(seed=0)
    st = None
    for _ in range(12000):  # 60 s
        a, st = pol.predict(obs, st)
        obs, _, term, _, info = env.step(a)
        assert not term
        assert abs(st[0, core.ST_MHAT] - G[records.GAIN_MC]) <= (G[records.GAIN_MR] + G[records.GAIN_MEPS]) * (1 + 1e-9)
    d = pol.diagnostics(st)
    J = d["J_hat"][0]
    for j in range(3):
        assert np.linalg.norm(J[:, j] - G[records.GAIN_JC + j:records.GAIN_JC + j + 9:3]) <= \
            (G[records.GAIN_JR + j] + G[records.GAIN_JEPS + j]) * (1 + 1e-9)
    assert d["h_max_mass"][0] > 0 and d["h_max_inertia"][0] > 0
    assert d["h_max_mass"][0] <= 1 and d["h_max_inertia"][0] <= 1
    assert d["clamp_count_mass"][0] == 0 and d["clamp_count_inertia"][0] == 0


@pytest.mark.filterwarnings("ignore:Evaluation environment is not wrapped")
@pytest.mark.parametrize("name", ["adaptive", "lee", "lee-adaptive", "logmap"])
def test_evaluate_policy_single_and_vector(name):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from quad_env.sb3 import make_sb3_vec_env

    env = Monitor(gym.make("quad_env/Hover-v0"))
    pol = policies.make(name, env)
    mean, _ = evaluate_policy(pol, env, n_eval_episodes=1)
    steps = env.unwrapped.scenario.duration / env.unwrapped.ctrl_dt
    assert mean > 0.95 * steps  # reward ~1 per step while holding the hover point
    venv = make_sb3_vec_env("quad_env/Hover-v0", num_envs=8)
    vpol = policies.make(name, venv)
    rewards, lengths = evaluate_policy(vpol, venv, n_eval_episodes=8, return_episode_rewards=True)
    assert len(rewards) == 8 and min(lengths) == steps
    assert min(rewards) > 0.95 * steps


@pytest.mark.slow
def test_closed_loop_soak_random_tracks():
    """The adaptive controller on RandomTrack-v0 (random smooth tracks, randomized airframes,
    the IMU, mid-flight parameter changes) for 1e6 vehicle-steps: every command finite."""
    from gymnasium.vector import AutoresetMode

    n = 200
    venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=n,
                        autoreset_mode=AutoresetMode.SAME_STEP)
    pol = policies.make("adaptive", venv)
    obs, _ = venv.reset(seed=0)
    st = None
    starts = np.ones(n, dtype=bool)
    episodes = 0
    reasons: dict = {}
    for _ in range(1_000_000 // n):
        a, st = pol.predict(obs, st, episode_start=starts)
        assert np.all(np.isfinite(a))
        obs, _, term, trunc, info = venv.step(a)
        starts = term | trunc
        episodes += int(starts.sum())
        for i in np.flatnonzero(term):
            why = str(info["final_info"]["termination"][i])
            reasons[why] = reasons.get(why, 0) + 1
    early = sum(reasons.values())
    print(f"\nsoak: 1e6 vehicle-steps, {episodes} episodes ended, {early} early terminations "
          f"(rate {early / max(episodes, 1):.3f}): {reasons}")
    assert np.all(np.isfinite(st))
    assert early / max(episodes, 1) < 0.2


def test_for_env_gives_one_configuration_per_airframe():
    """Issue 12: the controller does not depend on the env's scenario, track or uncertainty."""
    import gymnasium as gym

    import quad_env  # noqa: F401

    kws = [("quad_env/Helix-v0", {}), ("quad_env/Figure8-v0", dict(uncertainty="mJ")),
           ("quad_env/Figure8-v0", dict(scenario="figure8-uncertain")),
           ("quad_env/Hover-v0", dict(uncertainty="J")), ("quad_env/RandomTrack-v0", {})]
    packed = []
    for env_id, kw in kws:
        env = gym.make(env_id, **kw)
        packed.append(policies.make("adaptive", env).packed_gains)
        env.close()
    for g in packed[1:]:
        np.testing.assert_array_equal(g, packed[0])
    ref = GeometricGains.for_airframe(quad_env.params.QuadrotorParams.mambo()).pack(
        core.LAW_ADAPTIVE, 0.005)
    np.testing.assert_array_equal(packed[0], ref)
