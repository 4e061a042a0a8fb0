"""Training pipeline: configs, PPO and residual PPO end to end on the native vector env,
checkpoint/resume (model, normalization, step count, SAC replay buffer), signals, CLI."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from tests.train import toy  # noqa: E402
from train.checkpoint import latest_checkpoint  # noqa: E402
from train.config import build_config, load_hyperparams, parse_kwargs, resolve_schedule  # noqa: E402
from train.run import read_config, train  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


class RaiseAt(BaseCallback):
    """Interrupts training (as Ctrl-C would) once ``num_timesteps >= at``."""

    def __init__(self, at: int, exc=KeyboardInterrupt):
        super().__init__()
        self.at, self.exc = at, exc

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise self.exc("interrupted by test")
        return True


def _quad_ready():
    import policies

    if not hasattr(policies, "make"):
        pytest.skip("policies.make (controllers) not available")
    try:
        import quad_env.sb3  # noqa: F401
    except ImportError:
        pytest.skip("quad_env.sb3 (SB3 VecEnv adapter) not available")


@pytest.fixture
def toy_base(monkeypatch):
    import policies

    monkeypatch.setattr(policies, "make", lambda name, env: toy.ToyPID(env), raising=False)


QUAD_SMALL = dict(n_envs=8, timesteps=2048, checkpoint_freq=1024, eval_freq=1024, eval_episodes=1,
                  eval_tracks=["hover"], eval_env_kwargs={"max_episode_steps": 100},
                  progress_bar=False, verbose=0,
                  hyperparams={"n_steps": 128, "batch_size": 256, "n_epochs": 2,
                               "policy_kwargs": "dict(net_arch=[32, 32])"})


# ---- configuration ---------------------------------------------------------------------------
def test_hyperparameter_files_resolve():
    for algo in ("ppo", "sac"):
        hp, key = load_hyperparams(algo, "quad_env/RandomTrack-v0", "scratch")
        assert key == "quad_env/RandomTrack-v0" and "n_envs" in hp
        _, key = load_hyperparams(algo, "quad_env/Figure8-v0", "residual")
        assert key == "default:residual"
    hp, key = load_hyperparams("ppo", "quad_env/RandomTrack-v0", "residual")
    assert key == "quad_env/RandomTrack-v0:residual" and "residual_scale" in hp
    cfg = build_config(algo="ppo", env_id="quad_env/RandomTrack-v0", residual="adaptive",
                       overrides={"timesteps": 123, "seed": 4, "hyperparams": {"n_epochs": 3}})
    assert cfg.timesteps == 123 and cfg.seed == 4 and cfg.hyperparams["n_epochs"] == 3
    assert cfg.out == str(Path("runs") / "ppo-randomtrack-residual-adaptive-s4")
    sched = resolve_schedule("lin_3e-4")
    assert sched(1.0) == pytest.approx(3e-4) and sched(0.5) == pytest.approx(1.5e-4)
    import torch.nn as nn

    kw = parse_kwargs("dict(net_arch=[8, 8], activation_fn=nn.Tanh)")
    assert kw == {"net_arch": [8, 8], "activation_fn": nn.Tanh}

def test_missing_hyperparameters_name_the_keys(tmp_path):
    p = tmp_path / "h.yml"
    p.write_text("other/Env-v0: {n_envs: 1}\n")
    with pytest.raises(KeyError, match="other/Env-v0"):
        load_hyperparams("ppo", "x/Y-v0", "scratch", path=str(p))


# ---- quadrotor env end to end ------------------------------------------------------------------
def _validation_run(tmp_path, name, env_kwargs):
    cfg = build_config(algo="ppo", env_id="quad_env/RandomTrack-v0", overrides={
        **QUAD_SMALL, "out": str(tmp_path / name), "timesteps": 3072, "eval_freq": 1024,
        "eval_tracks": ["validation", "hover"], "validation_episodes": 3,
        "env_kwargs": {"max_episode_steps": 120, **env_kwargs}})
    cfg.normalize = None  # the eval env's statistics would follow the training env's
    cfg.hyperparams = {**cfg.hyperparams, "learning_rate": 0.0}  # the model stays the same
    s = train(cfg)
    rows = [r for r in s["history"] if r["track"] == "validation"]
    return tmp_path / name, rows


def test_validation_flies_the_same_held_out_episodes_at_every_evaluation_and_selects_best(tmp_path):
    _quad_ready()
    out, rows = _validation_run(tmp_path, "val", {})
    assert len(rows) == 3
    # an unchanged model on the same episodes (draws and sensor noise): the same score
    assert len({r["pos_mse"] for r in rows}) == 1 and np.isfinite(rows[0]["pos_mse"])
    # best/ is chosen on the first eval track, the validation set
    best = json.loads((out / "best" / "state.json").read_text())
    assert best["track"] == "validation" and best["pos_mse"] == rows[0]["pos_mse"]


def test_the_base_scores_on_the_validation_set_what_a_zero_residual_scores_there(tmp_path):
    _quad_ready()
    from train.validation import base_validation_score

    cfg = build_config(algo="ppo", env_id="quad_env/RandomTrack-v0", residual="adaptive",
                       overrides={**QUAD_SMALL, "out": str(tmp_path / "res"), "timesteps": 2048,
                                  "eval_freq": 1024, "eval_tracks": ["validation"],
                                  "validation_episodes": 3,
                                  "env_kwargs": {"max_episode_steps": 120}})
    cfg.policy = "AsymmetricMlpPolicy"  # its action head starts at exactly zero, and lr 0 keeps it
    cfg.hyperparams = {**cfg.hyperparams, "learning_rate": 0.0,
                       "policy_kwargs": "dict(net_arch=[32, 32], zero_action_init=True)"}
    rows = [r for r in train(cfg)["history"] if r["track"] == "validation"]
    base = base_validation_score(str(tmp_path / "res"))
    assert base["episodes"] == 3 and rows
    assert all(r["pos_mse"] == base["score"] for r in rows)  # the same episodes, bit for bit


def test_a_run_from_scratch_has_no_base_validation_score(tmp_path):
    _quad_ready()
    from train.validation import base_validation_score

    out, _ = _validation_run(tmp_path, "scratch", {})
    with pytest.raises(ValueError, match="from scratch"):
        base_validation_score(str(out))


def test_a_resumed_run_keeps_a_better_best_model_it_already_has(tmp_path):
    _quad_ready()
    out, rows = _validation_run(tmp_path, "val", {})
    state = out / "best" / "state.json"
    better = {**json.loads(state.read_text()), "pos_mse": rows[0]["pos_mse"] / 2}  # as if earlier
    state.write_text(json.dumps(better))
    cfg = read_config(out)
    cfg.timesteps = 5120
    s = train(cfg, resume=True)
    assert s["status"] == "completed"
    assert json.loads(state.read_text()) == better  # not replaced by the (worse) later models


def test_a_crash_on_the_validation_set_scores_the_termination_bound_squared(tmp_path):
    _quad_ready()
    # at 1 mm of allowed error every validation episode ends early (a crash) ...
    _, rows = _validation_run(tmp_path, "crash", {"max_position_error": 1e-3})
    assert rows and all(r["crash_rate"] == 1.0 for r in rows)
    # ... and scores 1e-6 m^2, finite, so that models are still ranked
    assert all(r["pos_mse"] == pytest.approx(1e-6) for r in rows)


@pytest.mark.parametrize("freeze", [0, 1024])
def test_normalization_statistics_stop_updating_after_normalize_freeze_steps(tmp_path, freeze):
    _quad_ready()
    cfg = build_config(algo="ppo", env_id="quad_env/RandomTrack-v0", overrides={
        **QUAD_SMALL, "out": str(tmp_path / "run"), "timesteps": 3072, "eval_freq": 0})
    cfg.normalize_freeze = freeze
    train(cfg)
    last = tmp_path / "run" / "checkpoints" / "step-000000003072" / "vecnormalize.json"
    count = json.loads(last.read_text())["obs_rms"]["count"]
    # 8 envs: one count per env step, plus the first reset's 8
    assert count == pytest.approx((1024 if freeze else 3072) + 8, abs=1.0)


def test_ppo_end_to_end_vector_env(tmp_path):
    _quad_ready()
    from policies.pretrained import load_run

    cfg = build_config(algo="ppo", env_id="quad_env/RandomTrack-v0",
                       overrides={**QUAD_SMALL, "out": str(tmp_path / "ppo")})
    s = train(cfg)
    assert s["status"] == "completed" and s["num_timesteps"] >= 2048
    out = tmp_path / "ppo"
    for f in ("model.zip", "vecnormalize.pkl", "config.yml", "run.json", "eval.csv", "best/model.zip"):
        assert (out / f).exists(), f
    assert list((out / "tb").iterdir())
    assert s["history"] and s["history"][-1]["track"] == "hover"
    _act_on_vector_env(load_run(out, _vec("quad_env/Hover-v0")), 50)


def test_residual_ppo_end_to_end_vector_env(tmp_path):
    _quad_ready()
    from policies.pretrained import load_run
    from policies.residual import ResidualPolicy

    cfg = build_config(algo="ppo", env_id="quad_env/RandomTrack-v0", residual="adaptive",
                       overrides={**QUAD_SMALL, "out": str(tmp_path / "res"), "include_estimates": True})
    s = train(cfg)
    assert s["status"] == "completed" and s["num_timesteps"] >= 2048
    assert s["obs_dim"] == 50 + 4 + 4
    pol = load_run(tmp_path / "res", _vec("quad_env/Figure8-v0"))
    assert isinstance(pol, ResidualPolicy)
    _act_on_vector_env(pol, 50)


def test_resume_continues_step_count_quadrotor(tmp_path):
    _quad_ready()
    out = tmp_path / "resume"
    cfg = build_config(algo="ppo", env_id="quad_env/RandomTrack-v0", residual="adaptive",
                       overrides={**QUAD_SMALL, "out": str(out), "timesteps": 3072,
                                  "checkpoint_freq": 10**9, "eval_freq": 0})
    with pytest.raises(KeyboardInterrupt):
        train(cfg, callbacks=[RaiseAt(1500)])
    ck = latest_checkpoint(out)
    state = json.loads((ck / "state.json").read_text())
    assert state["num_timesteps"] == 1504  # the first multiple of n_envs past 1500
    assert state["reason"] == "exception KeyboardInterrupt"
    s = train(read_config(out), resume=True)
    assert s["status"] == "completed"
    assert s["num_timesteps"] >= 3072
    assert s["num_timesteps"] - s["steps_this_session"] == 1504
    assert len(list((out / "tb").iterdir())) == 1  # the same TensorBoard run continues


# ---- toy env: resume details, SAC, signals, CLI --------------------------------------------------
def test_resume_restores_normalization_toy(tmp_path, toy_cfg, toy_base):
    import pickle

    out = tmp_path / "r"
    cfg = build_config(algo="ppo", env_id=toy.TOY_ID, residual="toypid", config_file=str(toy_cfg),
                       overrides={"out": str(out), "eval_freq": 0, "progress_bar": False, "verbose": 0,
                                  "checkpoint_freq": 512, "timesteps": 1536})
    with pytest.raises(RuntimeError):
        train(cfg, callbacks=[RaiseAt(700, RuntimeError)])
    ck = latest_checkpoint(out)
    with open(ck / "vecnormalize.pkl", "rb") as fh:
        count_at_ckpt = pickle.load(fh).obs_rms.count
    assert json.loads((ck / "state.json").read_text())["num_timesteps"] == 700
    s = train(read_config(out), resume=True)
    assert s["num_timesteps"] >= 1536 and s["num_timesteps"] - s["steps_this_session"] == 700
    with open(out / "vecnormalize.pkl", "rb") as fh:
        count_final = pickle.load(fh).obs_rms.count
    # the statistics continued from the checkpoint's (not restarted from zero)
    assert count_final >= count_at_ckpt + s["steps_this_session"] - 4


def test_sac_resume_restores_replay_buffer_toy(tmp_path):
    toy.register()
    cfgf = tmp_path / "sac.yml"
    cfgf.write_text(toy.TOY_SAC_CONFIG)
    out = tmp_path / "sac"
    cfg = build_config(algo="sac", env_id=toy.TOY_ID, config_file=str(cfgf),
                       overrides={"out": str(out), "eval_freq": 0, "progress_bar": False,
                                  "verbose": 0, "checkpoint_freq": 10**9})
    with pytest.raises(KeyboardInterrupt):
        train(cfg, callbacks=[RaiseAt(200)])
    ck = latest_checkpoint(out)
    assert (ck / "replay_buffer.pkl").exists()

    seen = {}

    class Peek(BaseCallback):
        def _on_training_start(self):
            seen["buffer"] = self.model.replay_buffer.size() * self.model.n_envs
            seen["steps"] = self.model.num_timesteps

        def _on_step(self):
            return True

    # the replay buffer is a pickle: read with the explicit opt-in only
    keep = out.parent / "sac-copy"
    shutil.copytree(out, keep)
    s = train(read_config(out), resume=True, callbacks=[Peek()], unsafe_allow_pickle=True)
    # the transition of the interrupted step itself is not stored (SB3 calls the callback first)
    assert seen["steps"] == 200 and seen["buffer"] == 200 - 2
    assert s["num_timesteps"] == 400
    train(read_config(keep), resume=True, callbacks=[Peek()])
    assert seen["steps"] == 200 and seen["buffer"] == 0


def test_sigterm_checkpoints_and_stops(tmp_path, toy_cfg):
    out = tmp_path / "sig"
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        from tests.train import toy
        toy.register()
        from train.__main__ import main
        sys.exit(main(["--algo", "ppo", "--env", toy.TOY_ID, "--config", {str(toy_cfg)!r},
                       "--out", {str(out)!r}, "--timesteps", "100000000", "--checkpoint-freq", "256",
                       "--eval-freq", "0", "--no-progress", "--verbose", "0"]))
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=str(tmp_path),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while latest_checkpoint(out) is None:
            assert proc.poll() is None, proc.stdout.read().decode()
            assert time.monotonic() < deadline, "no checkpoint within 120 s"
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = proc.stdout.read().decode()
    assert rc == 143, log
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert latest["reason"] == "signal SIGTERM"
    run = json.loads((out / "run.json").read_text())
    assert run["num_timesteps"] == latest["num_timesteps"] and "SIGTERM" in run["status"]


def test_cli_train_and_resume_toy(tmp_path, toy_cfg):
    from train.__main__ import main

    out = tmp_path / "cli"
    rc = main(["--algo", "ppo", "--env", toy.TOY_ID, "--config", str(toy_cfg), "--out", str(out),
               "--timesteps", "512", "--seed", "3", "--n-envs", "2", "--no-progress", "--verbose", "0",
               "--hp", "n_epochs=1", "--eval-freq", "256"])
    assert rc == 0
    run = json.loads((out / "run.json").read_text())
    assert run["config"]["seed"] == 3 and run["config"]["n_envs"] == 2
    assert run["config"]["hyperparams"]["n_epochs"] == 1 and run["num_timesteps"] == 512
    assert "--timesteps 512" in run["command"]
    rc = main(["--out", str(out), "--resume", "--timesteps", "768", "--no-progress"])
    assert rc == 0
    assert json.loads((out / "run.json").read_text())["num_timesteps"] == 768


def test_checkpoint_ignores_partial_writes(tmp_path):
    root = tmp_path / "checkpoints"
    (root / ".step-000000000100.tmp").mkdir(parents=True)
    (root / "step-000000000200").mkdir()  # no state.json: incomplete
    assert latest_checkpoint(tmp_path) is None


def test_bench_quick():
    _quad_ready()
    from train.bench import bench

    rows = bench("quad_env/Hover-v0", n_envs=(4,), steps=512, log=lambda s: None)
    assert {r["vec_env"] for r in rows} == {"native", "DummyVecEnv"}
    assert all(r["step_rate"] > 0 and r["ppo_rate"] > 0 for r in rows)


# ---- helpers ------------------------------------------------------------------------------------
def _vec(env_id, n=3):
    import gymnasium as gym

    import quad_env  # noqa: F401

    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=60)


def _act_on_vector_env(policy, steps):
    import gymnasium as gym

    venv = _vec("quad_env/Figure8-v0")
    obs, _ = venv.reset(seed=0)
    state, start = None, np.ones(3, bool)
    for _ in range(steps):
        a, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        assert a.shape == (3, 4) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
        obs, _, te, tr, _ = venv.step(a)
        start = te | tr
    a1, _ = policy.predict(obs[0], state=None, episode_start=np.array([True]), deterministic=True)
    assert a1.shape == (4,)
    assert isinstance(venv, gym.vector.VectorEnv)
