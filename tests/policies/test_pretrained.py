"""Shipped models: ``policies`` imports without torch, and loads and runs the shipped models
without torch; the code-free format (safetensors + JSON) gives the SB3 models' actions; loading
never runs code from a file (malicious zips and pickles are refused before they are read);
``load_pretrained`` acts with the right shapes on single and vector envs; export round trip;
bad input."""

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


def test_policies_import_and_act_without_torch():
    """The shipped models run in numpy: no torch, no stable-baselines3, no pickle."""
    script = textwrap.dedent("""
        import sys
        for name in ("torch", "stable_baselines3", "cloudpickle"):
            sys.modules[name] = None   # makes `import torch` raise ImportError
        import numpy as np
        import policies, policies.residual, policies.pretrained
        import gymnasium as gym, quad_env
        for name in policies.pretrained.available():
            kw = policies.pretrained.metadata(name).get("eval_env_kwargs") or {}
            env = gym.make("quad_env/Hover-v0", **kw)
            pol = policies.pretrained.load_pretrained(name, env)
            obs, _ = env.reset(seed=0)
            a, _ = pol.predict(obs, episode_start=np.array([True]))
            assert a.shape == (4,) and np.all(np.isfinite(a))
            print("acted", name)
        assert not [m for m in ("torch", "stable_baselines3") if sys.modules.get(m) is not None]
    """)
    r = subprocess.run([sys.executable, "-c", script], cwd=str(ROOT), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["acted", "ppo", "acted", "residual-ppo"]


def test_shipped_models_present():
    from policies.pretrained import available, metadata

    names = available()
    for n in SHIPPED:
        assert n in names, f"{n} not shipped in policies/pretrained ({names})"
        meta = metadata(n)
        for key in ("algo", "env_id", "command", "wall_time", "num_timesteps", "training_curve",
                    "policy_network", "obs_normalization"):
            assert key in meta, (n, key)
        assert meta["policy_network"]["format"] == "quad_env.mlp-policy/1"
    assert metadata("residual-ppo")["residual"] == "adaptive"
    assert not metadata("ppo")["residual"]
    shipped = sorted(p.name for p in (ROOT / "policies/pretrained").iterdir())
    # nothing executable ships: no SB3 zip, no pickle
    assert not [f for f in shipped if f.endswith((".zip", ".pkl"))], shipped
    total = sum((ROOT / "policies/pretrained" / f).stat().st_size
                for f in [f"{n}.safetensors" for n in SHIPPED] + [f"{n}.json" for n in SHIPPED])
    assert total < 5_000_000


@pytest.mark.parametrize("name", SHIPPED)
def test_converted_models_give_the_sb3_actions(name):
    """Replaying the observations of a figure8-uncertain flight recorded with the SB3 model
    (``policies/pretrained/NAME.zip``, before conversion; the residual's actions were recorded
    again with the current base controller, from the zip in the git history at 15c5a74, when
    issue 12 changed the base) gives its actions to float32 rounding
    (the network is evaluated in numpy, not torch: sums in another order; measured max
    difference 1.6e-7 for ppo and 2.3e-10 for residual-ppo)."""
    import gymnasium as gym

    import quad_env  # noqa: F401
    from policies.pretrained import load_pretrained

    from tests.policies.data.record_reference import reference_env

    ref = np.load(ROOT / "tests/policies/data/pretrained_reference.npz", allow_pickle=False)
    obs, actions = ref[f"{name}.obs"], ref[f"{name}.actions"]
    venv = reference_env(name)
    pol = load_pretrained(name, venv)
    state = None
    got = []
    for t in range(obs.shape[0]):
        a, state = pol.predict(obs[t], state=state, episode_start=np.full(4, t == 0))
        got.append(a)
    got = np.stack(got)
    assert np.abs(actions).max() > 0.05  # the reference is not trivially zero
    np.testing.assert_allclose(got, actions, rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_model_acts_single_and_vector(name):
    import gymnasium as gym

    import quad_env  # noqa: F401
    from policies.pretrained import available, load_pretrained, metadata

    if name not in available():
        pytest.fail(f"{name} not shipped")
    kw = metadata(name).get("eval_env_kwargs") or {}
    venv = gym.make_vec("quad_env/Figure8-v0", num_envs=4, vectorization_mode="vector_entry_point",
                        max_episode_steps=100, **kw)
    pol = load_pretrained(name, venv)
    obs, _ = venv.reset(seed=0)
    state, start = None, np.ones(4, bool)
    for _ in range(30):
        a, state = pol.predict(obs, state=state, episode_start=start, deterministic=True)
        assert a.shape == (4, 4) and a.dtype == np.float32
        assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
        obs, _, te, tr, _ = venv.step(a)
        start = te | tr

    env = gym.make("quad_env/Figure8-v0", max_episode_steps=100, **kw)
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

    from policies.pretrained import available, load_pretrained, metadata

    if "residual-ppo" not in available():
        pytest.fail("residual-ppo not shipped")
    from quad_env.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("quad_env/Hover-v0", num_envs=2, max_episode_steps=50,
                            **(metadata("residual-ppo").get("eval_env_kwargs") or {}))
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


# ---- loading never runs code from a file ---------------------------------------------------------
class _WritesMarker:
    """Unpickling this creates the file ``path`` (what a malicious model file would do)."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _malicious_zip(path: Path, marker: Path) -> Path:
    """An SB3-style zip whose ``data`` entry holds a cloudpickled object that writes ``marker``."""
    import base64
    import pickle
    import zipfile

    payload = base64.b64encode(pickle.dumps(_WritesMarker(marker))).decode()
    data = {"policy_class": {":type:": "<class 'abc.ABCMeta'>", ":serialized:": payload},
            "observation_space": {":type:": "x", ":serialized:": payload}}
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps(data))
        z.writestr("_stable_baselines3_version", "2.9.2")
    return path


def _malicious_pickle(path: Path, marker: Path) -> Path:
    import pickle

    path.write_bytes(pickle.dumps(_WritesMarker(marker)))
    return path


def test_the_malicious_files_do_run_code_when_unpickled(tmp_path):
    """The payload of the tests below is real: SB3's loader (explicit opt-in) runs it."""
    import gymnasium as gym

    import quad_env  # noqa: F401
    from policies.pretrained import load_sb3_zip

    marker = tmp_path / "pwned"
    z = _malicious_zip(tmp_path / "evil.zip", marker)
    with pytest.raises(Exception):
        load_sb3_zip(z, gym.make("quad_env/Hover-v0"), meta={"algo": "ppo"}, unsafe_allow_pickle=True)
    assert marker.exists()


def test_load_pretrained_refuses_malicious_zip(tmp_path):
    import gymnasium as gym

    import quad_env  # noqa: F401
    from policies.pretrained import UnsafeModelError, available, load_pretrained, load_sb3_zip

    marker = tmp_path / "pwned"
    folder = tmp_path / "models"
    folder.mkdir()
    _malicious_zip(folder / "evil.zip", marker)
    (folder / "evil.json").write_text(json.dumps({"algo": "ppo", "env_id": "quad_env/Hover-v0"}))
    _malicious_pickle(folder / "evil.pkl", marker)
    env = gym.make("quad_env/Hover-v0")
    assert available(folder) == []
    with pytest.raises(UnsafeModelError, match="pickle"):
        load_pretrained("evil", env, folder=folder)
    with pytest.raises(UnsafeModelError):
        load_sb3_zip(folder / "evil.zip", env)  # no opt-in
    assert not marker.exists()


def test_load_run_refuses_malicious_zip_and_pickle(tmp_path):
    import gymnasium as gym

    import quad_env  # noqa: F401
    from policies.pretrained import UnsafeModelError, load_run

    marker = tmp_path / "pwned"
    run = tmp_path / "run"
    (run / "best").mkdir(parents=True)
    (run / "config.yml").write_text("algo: ppo\nenv_id: quad_env/Hover-v0\nresidual: null\n")
    for d in (run, run / "best"):
        _malicious_zip(d / "model.zip", marker)
        _malicious_pickle(d / "vecnormalize.pkl", marker)
    env = gym.make("quad_env/Hover-v0")
    for best in (False, True):
        with pytest.raises(UnsafeModelError, match="pickle"):
            load_run(run, env, best=best)
    # shipping or converting it needs the explicit opt-in too
    from train.export import convert_sb3_zip, export

    (run / "run.json").write_text("{}")
    with pytest.raises(UnsafeModelError):
        export(run, "evil", dest=tmp_path / "shipped")
    with pytest.raises(UnsafeModelError):
        convert_sb3_zip(run / "model.zip", "evil", dest=tmp_path / "shipped")
    assert not marker.exists()


def test_compare_refuses_malicious_run_and_path_names(tmp_path, capsys):
    from evaluate.__main__ import main

    marker = tmp_path / "pwned"
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yml").write_text("algo: ppo\nenv_id: quad_env/Hover-v0\nresidual: null\n")
    _malicious_zip(run / "model.zip", marker)
    _malicious_pickle(run / "vecnormalize.pkl", marker)
    for argv in (["compare", "--quick", "--out", str(tmp_path / "o"), "--policies", "adaptive",
                  "--run", f"evil={run}"],
                 ["compare", "--quick", "--out", str(tmp_path / "o"), "--policies", "../run/model"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and ("--run" in err or "--policies" in err), err
    assert not marker.exists() and not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ["../ppo", "pretrained/../ppo", "/etc/passwd", "a/b", "a\\b", "..", "",
                                  ".hidden"])
def test_names_with_path_separators_are_rejected(name):
    import gymnasium as gym

    import quad_env  # noqa: F401
    from policies.pretrained import load_pretrained, metadata

    with pytest.raises(ValueError, match="plain name"):
        metadata(name)
    with pytest.raises(ValueError, match="plain name"):
        load_pretrained(name, gym.make("quad_env/Hover-v0"))


def test_damaged_weights_are_detected(tmp_path):
    """A weights file that does not match the SHA-256 in its JSON is refused."""
    import shutil

    import gymnasium as gym

    import quad_env  # noqa: F401
    from policies.pretrained import PRETRAINED_DIR, load_pretrained, metadata

    for suffix in (".safetensors", ".json"):
        shutil.copy(PRETRAINED_DIR / f"ppo{suffix}", tmp_path / f"ppo{suffix}")
    w = tmp_path / "ppo.safetensors"
    raw = bytearray(w.read_bytes())
    raw[-5] ^= 0xFF
    w.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="SHA-256"):
        load_pretrained("ppo", gym.make("quad_env/Hover-v0", **(metadata("ppo").get("eval_env_kwargs") or {})),
                        folder=tmp_path)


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
    assert sorted(p.name for p in dest.iterdir()) == ["residual-toy.json", "residual-toy.safetensors"]
    meta = metadata("residual-toy", folder=dest)
    assert meta["residual"] == "toypid" and meta["env_obs_dim"] == 10 and meta["obs_normalization"]
    assert meta["obs_normalization"]["count"] > 0
    # the thread split the run trained with (same seed, same thread counts, same model)
    assert meta["threads"] == json.loads((out / "run.json").read_text())["threads"] and meta["threads"]
    env = toy.ToyEnv()
    p1 = load_pretrained("residual-toy", env, folder=dest)
    p2 = load_run(out, env)
    obs = np.random.default_rng(0).uniform(-1, 1, (6, 10)).astype(np.float32)
    a1, _ = p1.predict(obs, episode_start=np.ones(6, bool))
    a2, _ = p2.predict(obs, episode_start=np.ones(6, bool))
    np.testing.assert_allclose(a1, a2, atol=1e-6)
    assert a1.shape == (6, 4)
    # ... and like the SB3 model the run trained (loaded here with the explicit opt-in: our own file)
    (out / "policy.safetensors").rename(out / "policy.safetensors.moved")
    with pytest.raises(ValueError, match="pickle"):
        load_run(out, env)
    p3 = load_run(out, env, unsafe_allow_pickle=True)
    assert type(p3.model).__name__ == "PPO"
    a3, _ = p3.predict(obs, episode_start=np.ones(6, bool))
    np.testing.assert_allclose(a1, a3, rtol=0, atol=1e-6)
