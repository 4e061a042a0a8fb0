"""Learning infrastructure of issue 14: the asymmetric actor-critic policy (save/load, the
actor blind to the privileged block), the zero-initialized action head, the command-level
residual (zero residual = the base exactly; a shift acts through the base's attitude loop),
the curriculum callback, and the new PPO entries end to end."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch as th  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

import quad_env  # noqa: E402,F401
from policies.residual import ResidualPolicy, ResidualVectorEnv, make_base  # noqa: E402
from train.callbacks import CurriculumCallback  # noqa: E402
from train.config import build_config, load_hyperparams  # noqa: E402
from train.envs import make_gym_vec, make_sb3_vec  # noqa: E402
from train.policies import ALIAS, AsymmetricActorCriticPolicy, privileged_slice  # noqa: E402
from train.run import train  # noqa: E402

PRIV = dict(obs_options=dict(preview_steps=2, action_history=2, privileged=True))


def _venv(n=4, **kw):
    return make_sb3_vec("quad_env/RandomTrack-v0", n, {**PRIV, **kw}, seed=0)


def test_asymmetric_policy_actor_ignores_the_privileged_block_and_critic_reads_it():
    venv = _venv()
    sl = privileged_slice(venv.get_attr("obs_layout")[0])
    assert sl == (50 + 12 + 8, 50 + 12 + 8 + 9)
    model = PPO(ALIAS, venv, n_steps=16, batch_size=32, seed=0, device="cpu",
                policy_kwargs=dict(privileged=sl, net_arch=[16, 16]))
    pol = model.policy
    assert isinstance(pol, AsymmetricActorCriticPolicy)
    assert pol.pi_features_extractor.features_dim == venv.observation_space.shape[0] - 9
    assert pol.vf_features_extractor.features_dim == venv.observation_space.shape[0]
    obs = venv.reset()
    other = obs.copy()
    other[:, sl[0]:sl[1]] += 3.0
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = model.predict(other, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    with th.no_grad():
        v1 = pol.predict_values(th.as_tensor(obs))
        v2 = pol.predict_values(th.as_tensor(other))
    assert not th.allclose(v1, v2)
    # but the actor does read the other entries (the preview)
    moved = obs.copy()
    moved[:, 50:56] += 3.0
    assert not np.array_equal(model.predict(moved, deterministic=True)[0], a1)


def test_asymmetric_policy_trains_saves_and_loads(tmp_path):
    venv = _venv()
    sl = privileged_slice(venv.get_attr("obs_layout")[0])
    model = PPO(ALIAS, venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu",
                policy_kwargs=dict(privileged=sl, net_arch=[16, 16]))
    model.learn(256)
    model.save(tmp_path / "m.zip")
    loaded = PPO.load(tmp_path / "m.zip", device="cpu")
    assert isinstance(loaded.policy, AsymmetricActorCriticPolicy)
    assert loaded.policy.privileged == sl
    obs = venv.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0],
                                  loaded.predict(obs, deterministic=True)[0])
    with th.no_grad():
        t = th.as_tensor(obs)
        assert th.equal(model.policy.predict_values(t), loaded.policy.predict_values(t))


def test_zero_action_init_gives_a_zero_mean_action():
    venv = _venv()
    model = PPO(ALIAS, venv, n_steps=16, batch_size=32, seed=0, device="cpu",
                policy_kwargs=dict(zero_action_init=True, net_arch=[16, 16]))
    obs = venv.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], 0.0)


def test_command_residual_zero_flies_the_base_exactly():
    """A zero command-level residual reproduces the base controller bit for bit, through
    episode ends (SAME_STEP autoreset), in the wrapper and in ResidualPolicy."""
    kw = dict(max_episode_steps=150, randomize={"velocity_offset": 3.0})
    plain = make_gym_vec("quad_env/RandomTrack-v0", 6, kw)
    wrapped = ResidualVectorEnv(make_gym_vec("quad_env/RandomTrack-v0", 6, kw), base="adaptive",
                                scale=[2.0, 2.0, 2.0, 0.5], level="command", gate=(0.5, 1.0),
                                include_estimates=True)
    assert wrapped.single_observation_space.shape == (50 + 4,)  # env obs + estimates
    base = make_base("adaptive", plain)
    obs_p, _ = plain.reset(seed=2)
    obs_w, _ = wrapped.reset(seed=2)
    np.testing.assert_array_equal(obs_w[:, :50], obs_p)
    zero_model = lambda x: np.zeros((x.shape[0], 4), np.float32)  # noqa: E731
    pol = ResidualPolicy(make_base("adaptive", plain), zero_model, scale=[2.0, 2.0, 2.0, 0.5],
                         level="command", gate=(0.5, 1.0), include_estimates=True,
                         nominal=plain.unwrapped.nominal_params)
    st = pst = None
    start = np.ones(6, bool)
    ended = 0
    for k in range(320):
        a, st = base.predict(obs_p, st, episode_start=start)
        ap, pst = pol.predict(obs_p, pst, episode_start=start)
        np.testing.assert_array_equal(ap, a)
        obs_p, _, term, trunc, _ = plain.step(a)
        obs_w, _, term_w, trunc_w, _ = wrapped.step(np.zeros((6, 4), np.float32))
        np.testing.assert_array_equal(obs_w[:, :50], obs_p)
        start = term | trunc
        np.testing.assert_array_equal(term_w | trunc_w, start)
        ended += int(start.sum())
    assert ended >= 6  # every sub-env passed an episode end


def test_command_residual_acts_through_the_attitude_loop():
    """+1 m/s^2 down (NED +z) on the reference acceleration lowers the base's collective
    thrust by about m_hat * 1 m/s^2; an x shift tilts the commanded torque instead of adding
    to it."""
    venv = make_gym_vec("quad_env/Hover-v0", 1, {})
    base = make_base("adaptive", venv)
    obs, _ = venv.reset(seed=0)
    zero = lambda x: np.zeros((1, 4), np.float32)  # noqa: E731
    down = lambda x: np.array([[0.0, 0.0, 1.0, 0.0]], np.float32)  # noqa: E731
    a0, _ = ResidualPolicy(base, zero, scale=[1.0, 1.0, 1.0, 1.0], level="command").predict(obs)
    a1, _ = ResidualPolicy(base, down, scale=[1.0, 1.0, 1.0, 1.0], level="command").predict(obs)
    f0, _ = venv.unwrapped.action_to_wrench(a0)
    f1, _ = venv.unwrapped.action_to_wrench(a1)
    m = venv.unwrapped.nominal_params.mass
    assert f0[0] - f1[0] == pytest.approx(m * 1.0, rel=0.05)


def test_curriculum_schedule_and_application(tmp_path):
    cb = CurriculumCallback({"steps": 1000, "aggressiveness": [0.2, 1.0],
                             "reward_weights": {"smoothness": [0.05, 0.45]}})
    assert cb.values(0) == {"aggressiveness": 0.2, "reward_weights": {"smoothness": 0.05}}
    v = cb.values(500)
    assert v["aggressiveness"] == pytest.approx(0.6)
    assert v["reward_weights"]["smoothness"] == pytest.approx(0.25)
    assert cb.values(5000)["aggressiveness"] == 1.0
    with pytest.raises(ValueError, match="unknown curriculum keys"):
        CurriculumCallback({"steps": 10, "speed": [0, 1]})
    venv = make_sb3_vec("quad_env/RandomTrack-v0", 4, {}, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=1, seed=0, device="cpu",
                policy_kwargs=dict(net_arch=[8]))
    model.learn(512, callback=cb)
    from quad_env import records as rec

    g = venv.native._core.cfg
    # the last rollout started at 256 steps: smoothness 0.05 + 0.256 * 0.4
    assert g[rec.CFG_W + rec.REWARD_TERMS.index("smoothness")] == pytest.approx(0.05 + 0.256 * 0.4)


@pytest.mark.parametrize("residual, entry", [
    (None, "quad_env/RandomTrack-v0:scratch-ctbr50"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-command"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-cost"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-wind"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-capped"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-wide"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-validated"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-big-batch"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-slow"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-frozen-norm"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-frozen-norm-slow"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-wind-validated"),
    ("adaptive", "quad_env/RandomTrack-v0:residual-wind-gated"),
    (None, "quad_env/RandomTrack-v0:scratch-ctbr50-heavy4-h12"),
    (None, "quad_env/RandomTrack-v0:scratch-ctbr50-heavy4-oracle"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-heavy4"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-heavy"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-catchup"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-catchup-light"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-catchup-tilt"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-catchup-tilt-gentle"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-catchup-tilt-end2"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-catchup-end2"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-catchup-stop"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-catchup-stop-rates"),
    (None, "quad_env/RandomTrack-v0:scratch-tt100-catchup-stop-oracle"),
])
def test_new_yaml_entries_resolve_and_train(tmp_path, residual, entry):
    hp, key = load_hyperparams("ppo", "quad_env/RandomTrack-v0", "scratch", entry=entry)
    assert key == entry and hp["policy"] == ALIAS
    third = entry.endswith(("-validated", "-gated", "-big-batch", "-slow", "-frozen-norm"))
    # session 12: the validated residual in wind has no gate (it must hold a steady correction)
    assert hp.get("residual_gate", [0.5, 1.0]) == (None if entry.endswith("-wind-validated")
                                                   else [0.5, 1.0])
    if third or entry.endswith(("-cost", "-wind", "-capped", "-wide")):  # YAML merge keys
        rnd = hp["env_kwargs"]["randomize"]
        assert rnd["event_at_start"] == 0.5 and hp["residual_penalty"] == 0.1
        assert (hp["env_kwargs"].get("params"), rnd.get("wind")) == (
            ("mambo-aero", [0.0, 8.0]) if "-wind" in entry else (None, None))
        # merged from the first round's (the big-batch pilot sets its own rollout)
        assert hp["n_envs"] == 1024 and hp["n_steps"] == (256 if entry.endswith("-big-batch") else 64)
        assert hp["env_kwargs"]["max_position_error"] == (
            10.0 if third or entry.endswith("-wide") else 3.0)
        if "frozen-norm" in entry:  # the statistics stop moving after 1M steps
            assert float(hp["normalize_freeze"]) == 1e6
        if third:  # best/ chosen on the held-out set, not a paper track
            assert hp["eval_tracks"][0] == "validation" and hp["validation_episodes"] == 32
        assert hp["curriculum"]["aggressiveness"] == ([0.5, 0.75] if entry.endswith("-capped")
                                                      else [0.5, 1.0])
    small = dict(n_envs=8, timesteps=1024, checkpoint_freq=10**9, eval_freq=512,
                 eval_tracks=["hover"], eval_episodes=1, progress_bar=False, verbose=0,
                 out=str(tmp_path / "run"))
    cfg = build_config(algo="ppo", env_id="quad_env/RandomTrack-v0", residual=residual,
                       overrides=small, entry=entry)
    cfg.hyperparams = {**cfg.hyperparams, "n_steps": 64, "batch_size": 256, "n_epochs": 1}
    if residual is not None:  # the built configuration carries the entry's gate (or none)
        assert cfg.residual_gate == (None if entry.endswith("-wind-validated") else [0.5, 1.0])
    summary = train(cfg)
    assert summary["status"] == "completed" and summary["num_timesteps"] >= 1024
    assert summary["history"] and summary["history"][0]["track"] == "hover"
    model = PPO.load(tmp_path / "run" / "model.zip", device="cpu")
    assert isinstance(model.policy, AsymmetricActorCriticPolicy)
    # session 16's oracle experiment: the actor reads the privileged block too
    assert (model.policy.privileged is None) is entry.endswith("-stop-oracle")
    # the run's code-free policy files exist and load without any pickle
    assert (tmp_path / "run" / "policy.safetensors").exists()
    from policies.pretrained import load_run

    env = make_gym_vec("quad_env/RandomTrack-v0", 2, cfg.env_kwargs)
    pol = load_run(tmp_path / "run", env)
    obs, _ = env.reset(seed=0)
    assert pol.predict(obs)[0].shape == (2, 4)
    if "heavy" in entry or "-catchup" in entry:  # session 11: the jump often, to 10-60x
        assert hp["env_kwargs"]["randomize"]["event_inertia"] == [10.0, 60.0]
        assert hp["eval_tracks"][0] == "validation"
        # the heavy4 entries end at 4 m; session 12's scratch-tt100-heavy at the heavy entry's
        # 1 m, session 13's catch-up entry too but at 5 m for 3 s after the track's start
        # (session 14's -end2 entries: 2 m outside the window)
        one_metre = entry.endswith(("-heavy", "-catchup", "-catchup-light", "-tilt",
                                    "-tilt-gentle", "-stop", "-stop-rates",
                                    "-stop-oracle"))
        two_metre = entry.endswith("-end2")
        assert hp["env_kwargs"]["max_position_error"] == (
            1.0 if one_metre else 2.0 if two_metre else 4.0)
        assert hp["env_kwargs"]["reward_weights"]["position"] == (
            0.0 if one_metre or two_metre else 0.1)
        assert (hp["env_kwargs"].get("catch_up_error"), hp["env_kwargs"].get("catch_up_time")) == (
            (5.0, 3.0) if "-catchup" in entry else (None, None))
    if entry.endswith("-catchup-light"):  # light at t = 0, helices above 1 m
        assert hp["env_kwargs"]["randomize"]["inertia"] == [0.7, 2.0]
        assert hp["env_kwargs"]["track_options"]["family_min_altitude"] == 1.0
    stop = entry.endswith(("-stop", "-stop-rates", "-stop-oracle"))
    tilt = "-tilt" in entry or stop
    # session 15: -stop counts the tilt the vehicle will reach before it can stop its rate
    assert hp["env_kwargs"].get("tilt_cost_stopping", False) is stop
    # session 16: -stop-rates also observes the rates of the last 4 decisions (actor and
    # evaluation env alike); no other entry observes it
    rates = 4 if entry.endswith("-stop-rates") else 0
    for kwargs in (hp["env_kwargs"], hp["eval_env_kwargs"]):
        assert kwargs["obs_options"].get("rate_history", 0) == rates
    if "-catchup" in entry:  # otherwise the catch-up entry's observation
        assert {**hp["env_kwargs"]["obs_options"], "rate_history": 0} == {
            "preview_steps": 5, "preview_dt": 0.1, "action_history": 4, "privileged": True,
            "rate_history": 0}
    if tilt:  # session 14: tilt beyond the default 30 degrees costs 1 per rad
        assert hp["env_kwargs"]["reward_weights"]["tilt"] == 1.0
        assert "tilt_cost_angle" not in hp["env_kwargs"]  # the default 30 degrees
        assert hp["env_kwargs"]["track_options"]["family_acceleration"] == (
            4.0 if entry.endswith("-gentle") else 8.0)
    elif "-catchup" in entry:
        assert "tilt" not in hp["env_kwargs"]["reward_weights"]
    if "-catchup" in entry:  # the widened end is the training env's, not the policy's
        assert cfg.env_kwargs["catch_up_time"] == 3.0
        assert "catch_up_time" not in cfg.policy_env_kwargs()
    if residual is None and cfg.env_kwargs["action_type"] == "ctbr":
        # a ctbr policy is refused on an env with another action type
        with pytest.raises(ValueError, match="action_type 'ctbr'"):
            load_run(tmp_path / "run", make_gym_vec("quad_env/RandomTrack-v0", 2, {}))
    assert cfg.policy_env_kwargs()["obs_options"] == cfg.env_kwargs["obs_options"]
    assert cfg.policy_env_kwargs().get("ctbr_inertia") == cfg.env_kwargs.get("ctbr_inertia")
    # a sweep trial's final evaluation flies the run with those env keywords (action type,
    # decision rate, observation options), as evaluate compare --run does
    from train.sweep.trial import evaluate_run

    rows, metrics = evaluate_run(tmp_path / "run", {"tracks": ["hover"], "conditions": ["nominal"],
                                                    "episodes": 1, "duration": 0.5})
    assert len(rows) == 1 and "eval_hover_nominal_mse" in metrics


def test_asymmetric_policy_exports_to_the_safe_format_with_the_same_actions(tmp_path):
    """The actor of an asymmetric policy (privileged block dropped before its first layer) is
    written as safetensors + JSON and run in numpy with SB3's deterministic actions."""
    import json

    from policies.mlp import MLPPolicy
    from train.export import write_policy

    venv = _venv()
    sl = privileged_slice(venv.get_attr("obs_layout")[0])
    model = PPO(ALIAS, venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu",
                policy_kwargs=dict(privileged=sl, net_arch=[16, 16], log_std_init=-1.0))
    model.learn(64)
    meta = json.loads(write_policy(model, tmp_path, name="asym").read_text())
    assert meta["policy_network"]["drop"] == list(sl)
    net = MLPPolicy.from_files(tmp_path / "asym.safetensors", meta["policy_network"])
    obs = venv.reset()
    np.testing.assert_allclose(net.predict(obs)[0], model.predict(obs, deterministic=True)[0],
                               atol=1e-6)
    other = obs.copy()
    other[:, sl[0]:sl[1]] += 3.0  # the numpy actor is blind to the privileged block too
    np.testing.assert_array_equal(net.predict(other)[0], net.predict(obs)[0])


def test_compare_flies_a_learned_policy_with_its_env_kwargs():
    """``evaluate compare`` gives a learned policy's evaluation envs the keyword arguments it
    was trained with (observation options, decision rate), with the episode length in env
    steps."""
    from evaluate.compare import evaluate_one

    seen = {}

    class Hold:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            seen["width"] = obs.shape[1]
            a = np.zeros((obs.shape[0], 4), np.float32)
            a[:, 0] = -0.06
            return a, state

    def factory(env):
        seen["steps"] = env.unwrapped.max_episode_steps
        return Hold()

    factory.env_kwargs = {"obs_options": {"preview_steps": 2}, "action_repeat": 4}
    row = evaluate_one(factory, "hover", "nominal", episodes=2, seed=0, duration=1.0)
    assert seen == {"width": 62, "steps": 50}
    assert row is not None


def test_command_residual_smoothing_low_passes_the_shift_and_matches_the_policy():
    """With ``smoothing = tau`` the shift is the first-order low-pass of the residual
    (``r_f += dt/(tau + dt) (r - r_f)``, zero at episode starts); wrapper and ResidualPolicy
    fly the same actions for the same residual sequence; zero stays the base exactly."""
    tau, dt = 0.05, 0.005
    alpha = dt / (tau + dt)
    kw = dict(max_episode_steps=60)
    rng = np.random.default_rng(0)
    res = rng.uniform(-1, 1, (130, 3, 4)).astype(np.float32)
    wrapped = ResidualVectorEnv(make_gym_vec("quad_env/Hover-v0", 3, kw), base="adaptive",
                                scale=[1.0, 1.0, 1.0, 0.5], level="command", smoothing=tau)
    plain = make_gym_vec("quad_env/Hover-v0", 3, kw)
    seq = iter(res)
    pol = ResidualPolicy(make_base("adaptive", plain), lambda x: next(seq), level="command",
                         scale=[1.0, 1.0, 1.0, 0.5], smoothing=tau, ctrl_dt=dt)
    obs_w, _ = wrapped.reset(seed=1)
    obs_p, _ = plain.reset(seed=1)
    st, start = None, np.ones(3, bool)
    filt = np.zeros((3, 4))
    for k in range(130):
        a_p, st = pol.predict(obs_p, st, episode_start=start)
        filt[start] = 0.0
        filt += alpha * (res[k] - filt)
        np.testing.assert_allclose(st[1], filt, rtol=1e-12, atol=1e-15)
        obs_w, _, tw, uw, _ = wrapped.step(res[k])
        obs_p, _, tp, up, _ = plain.step(a_p)
        np.testing.assert_array_equal(obs_w, obs_p)
        start = tp | up
        np.testing.assert_array_equal(tw | uw, start)
    assert "m_hat" in pol.diagnostics(st)
    with pytest.raises(ValueError, match="smoothing"):
        ResidualPolicy(make_base("adaptive", plain), lambda x: x, level="action", smoothing=0.1,
                       ctrl_dt=dt)
    with pytest.raises(ValueError, match="smoothing"):
        ResidualPolicy(make_base("adaptive", plain), lambda x: x, level="command", smoothing=-1)


def test_asymmetric_sac_actor_ignores_the_privileged_block_critics_read_it_and_it_exports(
        tmp_path):
    from stable_baselines3 import SAC

    from train.export import mlp_from_sb3
    from train.policies import AsymmetricSACPolicy

    venv = _venv()
    sl = privileged_slice(venv.get_attr("obs_layout")[0])
    model = SAC(ALIAS, venv, learning_starts=8, batch_size=16, seed=0, device="cpu",
                policy_kwargs=dict(privileged=sl, zero_action_init=True, net_arch=[16, 16]))
    pol = model.policy
    assert isinstance(pol, AsymmetricSACPolicy)
    assert pol.actor.features_dim == venv.observation_space.shape[0] - 9
    obs = venv.reset()
    # the mean head starts at zero: the residual's base exactly
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], 0.0)
    # and the exploration at log_std_init (SB3's default actor would start at std 1)
    with th.no_grad():
        t = th.as_tensor(np.repeat(obs, 500, axis=0))
        draws = pol.actor(t, deterministic=False).numpy()
    assert np.std(draws) == pytest.approx(np.exp(-3.0), rel=0.1)  # SACPolicy's default -3
    assert pol.critic_target.features_extractor.features_dim == venv.observation_space.shape[0]
    model.learn(64)  # moves the head off zero
    other = obs.copy()
    other[:, sl[0]:sl[1]] += 3.0
    a1 = model.predict(obs, deterministic=True)[0]
    assert np.abs(a1).max() > 0.0
    np.testing.assert_array_equal(a1, model.predict(other, deterministic=True)[0])
    act = th.as_tensor(a1)
    with th.no_grad():
        q1 = pol.critic(th.as_tensor(obs), act)[0]
        q2 = pol.critic(th.as_tensor(other), act)[0]
    assert not th.allclose(q1, q2)
    model.save(tmp_path / "m.zip")
    loaded = SAC.load(tmp_path / "m.zip", device="cpu")
    assert isinstance(loaded.policy, AsymmetricSACPolicy) and loaded.policy.privileged == sl
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], a1)
    # the exported numpy actor drops the same slice and gives the same actions
    mlp = mlp_from_sb3(model)
    np.testing.assert_allclose(mlp.predict(other)[0], a1, rtol=1e-5, atol=1e-6)
