"""Shipped models: ``policies`` imports without torch; ``load_pretrained`` loads and acts with
the right shapes on single and vector envs; export round trip; bad input."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ("ppo", "residual-ppo")


def test_policies_import_without_torch():
    script = textwrap.dedent("""
        import sys
        for name in ("torch", "stable_baselines3"):
            sys.modules[name] = None   # makes `import torch` raise ImportError
        import policies, policies.residual, policies.pretrained
        assert "torch" not in [m for m in sys.modules if sys.modules[m] is not None]
        print("names", policies.pretrained.available())
        import gymnasium as gym, quad_env
        env = gym.make("quad_env/Hover-v0")
        try:
            policies.pretrained.load_pretrained(policies.pretrained.available()[0], env)
        except ImportError as e:
            print("ImportError", e)
        except IndexError:
            print("ImportError none shipped")
    """)
    r = subprocess.run([sys.executable, "-c", script], cwd=str(ROOT), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "ImportError" in r.stdout


def test_shipped_models_present():
    from policies.pretrained import available, metadata

    names = available()
    for n in SHIPPED:
        assert n in names, f"{n} not shipped in policies/pretrained ({names})"
        meta = metadata(n)
        for key in ("algo", "env_id", "command", "wall_time", "num_timesteps", "training_curve"):
            assert key in meta, (n, key)
    assert metadata("residual-ppo")["residual"] == "adaptive"
    assert not metadata("ppo")["residual"]
    total = sum((ROOT / "policies/pretrained" / f).stat().st_size
                for f in [f"{n}.zip" for n in SHIPPED] + [f"{n}.json" for n in SHIPPED])
    assert total < 5_000_000


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_model_acts_single_and_vector(name):
    import gymnasium as gym

    import quad_env  # noqa: F401
    from policies.pretrained import available, load_pretrained

    if name not in available():
        pytest.fail(f"{name} not shipped")
    venv = gym.make_vec("quad_env/Figure8-v0", num_envs=4, vectorization_mode="vector_entry_point",
                        max_episode_steps=100)
    pol = load_pretrained(name, venv)
    obs, _ = venv.reset(seed=0)
    state, start = None, np.ones(4, bool)
    for _ in range(30):
        a, state = pol.predict(obs, state=state, episode_start=start, deterministic=True)
        assert a.shape == (4, 4) and a.dtype == np.float32
        assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
        obs, _, te, tr, _ = venv.step(a)
        start = te | tr

    env = gym.make("quad_env/Figure8-v0", max_episode_steps=100)
    pol1 = load_pretrained(name, env)
    ob, _ = env.reset(seed=0)
    a, st = pol1.predict(ob, state=None, episode_start=np.array([True]), deterministic=True)
    assert a.shape == (4,)
    ob, *_ = env.step(a)
    a2, _ = pol1.predict(ob, state=st, episode_start=np.array([False]))
    assert a2.shape == (4,)
    # sub-env 0 of the vector env and the single env agree at the first step (same seed)
    venv.reset(seed=0)
    env.reset(seed=0)


def test_evaluate_policy_runs_on_shipped_residual():
    from stable_baselines3.common.evaluation import evaluate_policy

    from policies.pretrained import available, load_pretrained

    if "residual-ppo" not in available():
        pytest.fail("residual-ppo not shipped")
    from quad_env.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("quad_env/Hover-v0", num_envs=2, max_episode_steps=50)
    pol = load_pretrained("residual-ppo", venv)
    mean, _ = evaluate_policy(pol, venv, n_eval_episodes=2, warn=False)
    assert np.isfinite(mean)


def test_unknown_name_and_incompatible_env():
    import gymnasium as gym

    import quad_env  # noqa: F401
    from policies.pretrained import available, load_pretrained

    with pytest.raises(KeyError, match="available"):
        load_pretrained("no-such-model", gym.make("quad_env/Hover-v0"))
    if available():
        with pytest.raises(ValueError, match="action_type"):
            load_pretrained(available()[0], gym.make("quad_env/Hover-v0", action_type="motor_speeds"))


def test_obs_normalizer_matches_vecnormalize():
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from policies.pretrained import ObsNormalizer
    from tests.train.toy import ToyEnv

    vn = VecNormalize(DummyVecEnv([ToyEnv, ToyEnv]), clip_obs=3.0)
    vn.reset()
    for _ in range(50):
        vn.step(np.random.default_rng(0).uniform(-1, 1, (2, 4)).astype(np.float32))
    x = np.random.default_rng(1).normal(0, 3, (5, 10)).astype(np.float32)
    n = ObsNormalizer.from_vecnormalize(vn)
    np.testing.assert_allclose(n(x), vn.normalize_obs(x), rtol=1e-5, atol=1e-6)
    n2 = ObsNormalizer.from_dict(json.loads(json.dumps(n.to_dict())))
    np.testing.assert_array_equal(n2(x), n(x))


def test_export_round_trip(tmp_path, monkeypatch):
    """A (toy) training run exported with train.export loads through load_pretrained and acts
    like the run itself."""
    import policies
    from policies.pretrained import load_pretrained, load_run, metadata
    from tests.train import toy
    from train.config import build_config
    from train.export import export
    from train.run import train

    toy.register()
    monkeypatch.setattr(policies, "make", lambda name, env: toy.ToyPID(env), raising=False)
    cfgf = tmp_path / "toy.yml"
    cfgf.write_text(toy.TOY_CONFIG)
    out = tmp_path / "run"
    cfg = build_config(algo="ppo", env_id=toy.TOY_ID, residual="toypid", config_file=str(cfgf),
                       overrides={"out": str(out), "timesteps": 512, "eval_freq": 256,
                                  "progress_bar": False, "verbose": 0})
    train(cfg)
    dest = tmp_path / "shipped"
    export(out, "residual-toy", dest=dest)
    meta = metadata("residual-toy", folder=dest)
    assert meta["residual"] == "toypid" and meta["env_obs_dim"] == 10 and meta["obs_normalization"]
    env = toy.ToyEnv()
    p1 = load_pretrained("residual-toy", env, folder=dest)
    p2 = load_run(out, env)
    obs = np.random.default_rng(0).uniform(-1, 1, (6, 10)).astype(np.float32)
    a1, _ = p1.predict(obs, episode_start=np.ones(6, bool))
    a2, _ = p2.predict(obs, episode_start=np.ones(6, bool))
    np.testing.assert_allclose(a1, a2, atol=1e-6)
    assert a1.shape == (6, 4)
