"""``python -m train sweep`` (train/sweep/): the sweep file, trial configurations and folders,
the summary, and a 2 x 2 sweep on a local Ray that is killed mid-sweep and resumed."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from train.sweep import (build_trial_config, canonical_key, config_label, load_spec, summarize_trials,
                         trial_key)

ROOT = Path(__file__).resolve().parents[2]


# ---- the sweep file ------------------------------------------------------------------------------
def test_shipped_sweep_files_load():
    spec = load_spec(ROOT / "train" / "configs" / "sweeps" / "shipped.yml")
    assert spec.grid == {"residual": [None, "adaptive"], "seed": [0, 1, 2]}
    load_spec(ROOT / "train" / "configs" / "sweeps" / "example.yml")


@pytest.mark.parametrize("bad, match", [
    ({"grid": {"sede": [0, 1]}}, "unknown training key 'sede'"),
    ({"grid": {"seed": []}}, "grid.seed must be a non-empty list"),
    ({"grid": {"seed": 3}}, "grid.seed must be a non-empty list"),
    ({"search": {"hp.learning_rate": {"loguniform": [0, 1e-3]}}}, "low > 0"),
    ({"search": {"hp.learning_rate": {"normal": [0, 1]}}}, "search.hp.learning_rate must be one of"),
    ({"search_alg": "optuna", "grid": {"seed": [0]}, "search": {"hp.gamma": {"uniform": [0.9, 0.99]}},
      "metric": "m"}, "move the grid keys"),
    ({"scheduler": {"asha": {"grace_period": 10}}}, "needs `metric`"),
    ({"scheduler": {"hyperband": {}}}, "scheduler must be"),
    ({"seeds": [0, 1]}, "unknown sweep fields seeds"),
    ({"base": {"timesteps.x": 3}}, "only hyperparams, env_kwargs, eval_env_kwargs take a dotted"),
    ({"evaluate": {"tracks": ["flip"]}}, "learned policies do not fly the flip"),
    ({"evaluate": {"conditions": ["windy"]}}, "unknown condition 'windy'"),
    ({"grid": {"seed": [0]}, "search": {"seed": {"randint": [0, 9]}}}, "both in grid and search"),
])
def test_sweep_file_errors_name_the_culprit(bad, match):
    with pytest.raises(ValueError, match=match):
        load_spec(bad)


def test_canonical_keys_and_aliases():
    assert canonical_key("hp.learning_rate") == ("hyperparams", "learning_rate")
    assert canonical_key("env") == ("env_id",)
    assert canonical_key("env_kwargs.randomize.velocity_offset") == ("env_kwargs", "randomize", "velocity_offset")


# ---- trials --------------------------------------------------------------------------------------
def test_trial_config_is_the_training_run_with_the_keys_applied(tmp_path):
    base = {"algo": "ppo", "env": "quad_env/RandomTrack-v0", "timesteps": 4096.0,
            "hp.n_epochs": 2, "env_kwargs": {"randomize": {"velocity_offset": 1.0}}}
    params = {"residual": "adaptive", "seed": 2, "hp.learning_rate": 1e-3,
              "env_kwargs.randomize.position_offset": 0.5}
    cfg = build_trial_config(base, params, tmp_path / "run")
    # the residual entry of train/configs/ppo.yml, as `python -m train --residual adaptive` picks it
    assert cfg.residual == "adaptive" and cfg.residual_scale == 0.3 and cfg.residual_gate == [0.5, 1.0]
    assert cfg.timesteps == 4096 and isinstance(cfg.timesteps, int) and cfg.seed == 2
    assert cfg.hyperparams["learning_rate"] == 1e-3 and cfg.hyperparams["n_epochs"] == 2
    assert cfg.hyperparams["gamma"] == 0.998  # the rest of the entry stays
    # nested env keywords merge into the entry's (its motor_time_constant range stays)
    assert cfg.env_kwargs["randomize"] == {"motor_time_constant": [0.005, 0.04], "velocity_offset": 1.0,
                                           "position_offset": 0.5}
    assert cfg.out == str(tmp_path / "run") and cfg.progress_bar is False
    scratch = build_trial_config(base, {"residual": None, "seed": 0}, tmp_path / "s")
    assert scratch.residual is None and scratch.hyperparams["gamma"] == 0.995


def test_a_grid_of_variants_pairs_keys_instead_of_crossing_them(tmp_path):
    """The shipped learning sweep: two entries, each with its own residual setting, x 3 seeds."""
    spec = load_spec(ROOT / "train" / "configs" / "sweeps" / "learning.yml")
    variants = spec.grid["variant"]
    assert len(variants) == 2 and spec.grid["seed"] == [0, 1, 2]
    scratch, residual = (build_trial_config(spec.base, {"variant": v, "seed": 1}, tmp_path / str(i))
                         for i, v in enumerate(variants))
    # each picks its entry of train/configs/ppo.yml, as `python -m train --entry KEY` does
    assert scratch.residual is None and scratch.env_kwargs["action_type"] == "ctbr"
    assert scratch.env_kwargs["action_repeat"] == 4 and scratch.policy == "AsymmetricMlpPolicy"
    assert residual.residual == "adaptive" and residual.residual_level == "command"
    assert residual.residual_smoothing == 0.05 and "action_type" not in residual.env_kwargs
    assert scratch.seed == residual.seed == 1 and scratch.max_wall_time == 1800
    # names and labels show the variant's keys, not the mapping
    key = trial_key({"variant": variants[1], "seed": 2})
    assert key.startswith("entry=quad_env_RandomTrack-v0_residual-command,residual=adaptive,seed=2-")
    assert config_label({"variant": variants[0], "seed": 0}) == "entry=quad_env/RandomTrack-v0:scratch-ctbr50"
    # the equivalent python -m train command (a key without a flag: none)
    from train.sweep.trial import train_command

    assert train_command(spec.base, {"variant": variants[1], "seed": 2}) == (
        "python -m train --algo ppo --env quad_env/RandomTrack-v0 --entry "
        "quad_env/RandomTrack-v0:residual-command --residual adaptive --seed 2 --timesteps 100000000 "
        "--max-wall-time 1800 --threads 1 --numba-threads 1")
    # a trial's threads: the trial's CPUs (run_trial's _fix_threads); PPO on more than one CPU
    # splits its phases with the updates' count fixed to them
    assert train_command(spec.base, {"seed": 2}, cpus=2).endswith(
        "--threads 0 --update-threads 2 --numba-threads 2")
    assert train_command(spec.base, {"env_kwargs.randomize.velocity_offset": 1.0}) is None
    assert train_command({**spec.base, "config_file": "my.yml"}, {"seed": 0}).startswith(
        "python -m train --config my.yml --algo ppo")
    # an entry without residual settings refuses a residual (and the reverse), as on the command line
    with pytest.raises(ValueError, match="drop --residual"):
        build_trial_config(spec.base, {"variant": {**variants[0], "residual": "adaptive"}}, tmp_path / "x")
    for bad in ({"variant": [3]}, {"variant": [{}]}, {"variant": [{"variant": {"seed": 1}}]},
                {"variant": [{"nonsense": 1}]}):
        with pytest.raises(ValueError, match="variant|unknown training key"):
            load_spec({"grid": bad})


def test_a_run_folder_with_its_steps_rounded_up_is_the_same_configuration(tmp_path):
    """``train`` stores the step count rounded up to whole rollouts; resuming a sweep compares
    the run folder's configuration with the trial's, and that rounding is no difference."""
    import copy

    from train.sweep.trial import _config_differences

    base = {"algo": "ppo", "env": "quad_env/RandomTrack-v0", "timesteps": 1000, "n_envs": 8,
            "hp.n_steps": 64}
    cfg = build_trial_config(base, {"seed": 0}, tmp_path / "run")
    stored = copy.deepcopy(cfg)
    stored.timesteps = 1024  # 2 rollouts of 8 x 64
    assert _config_differences(stored, cfg) == []
    stored.timesteps = 1536  # a third rollout: another run
    assert _config_differences(stored, cfg) == ["timesteps"]


def test_trial_keys_are_stable_readable_and_distinct():
    a = trial_key({"seed": 0, "hp.learning_rate": 3e-4})
    assert a == trial_key({"hp.learning_rate": 3e-4, "seed": 0})
    assert a.startswith("hp.learning_rate=0.0003,seed=0-")
    keys = {trial_key({"seed": s, "hp.learning_rate": lr}) for s in (0, 1) for lr in (3e-4, 1e-3)}
    assert len(keys) == 4
    assert trial_key({"residual": None, "env_kwargs.randomize": {"a": [1, 2]}}) != trial_key({"residual": None})
    assert config_label({"seed": 4, "hp.gamma": 0.99}) == "hp.gamma=0.99"
    assert config_label({"seed": 4}) == "base"


def test_summary_is_mean_and_sample_std_over_seeds():
    def trial(lr, seed, mse, status="done"):
        p = {"hp.learning_rate": lr, "seed": seed}
        return {"key": trial_key(p), "params": p, "config": config_label(p), "status": status,
                "metrics": {"eval_hover_nominal_mse": mse, "num_timesteps": 100} if status == "done" else {}}

    trials = [trial(1e-3, 0, 1.0), trial(1e-3, 1, 2.0), trial(1e-3, 2, 4.0), trial(3e-4, 0, 0.5),
              trial(3e-4, 1, 0.0, status="stopped")]
    rows = summarize_trials(trials)
    assert [r["config"] for r in rows] == ["hp.learning_rate=0.001", "hp.learning_rate=0.0003"]
    a, b = rows
    assert a["n_seeds"] == 3 and a["seeds"] == [0, 1, 2] and a["n_not_done"] == 0
    assert a["eval_hover_nominal_mse_mean"] == pytest.approx(7 / 3)
    assert a["eval_hover_nominal_mse_std"] == pytest.approx(np.std([1.0, 2.0, 4.0], ddof=1))
    assert b["n_seeds"] == 1 and b["n_not_done"] == 1 and b["eval_hover_nominal_mse_mean"] == 0.5
    assert math.isnan(b["eval_hover_nominal_mse_std"])


# ---- a 2 x 2 sweep on a local Ray, killed mid-sweep and resumed -----------------------------------
SWEEP_2X2 = """
name: test-2x2
base:
  algo: ppo
  env_id: quad_env/RandomTrack-v0
  timesteps: 8192
  n_envs: 8
  checkpoint_freq: 512
  eval_freq: 2048
  eval_episodes: 1
  eval_tracks: [hover]
  eval_env_kwargs: {max_episode_steps: 100}
  verbose: 0
  hp.n_steps: 64
  hp.batch_size: 256
  hp.n_epochs: 2
  hp.policy_kwargs: "dict(net_arch=[32, 32])"
grid:
  seed: [0, 1]
  hp.learning_rate: [3.0e-4, 1.0e-3]
cpus_per_trial: 1
evaluate: {tracks: [hover], conditions: [nominal], episodes: 2, duration: 0.5}
"""


def _session_pids(sid: int) -> list[int]:
    """Processes of the session ``sid`` (the driver started with start_new_session: itself and
    the local Ray it started)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[3]) == sid and fields[0] != "Z":
            pids.append(int(d.name))
    return pids


def _kill_session(sid: int) -> None:
    for pid in _session_pids(sid):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _driver(args: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "RAY_DEDUP_LOGS": "0"}
    env.pop("RAY_ADDRESS", None)
    return subprocess.Popen([sys.executable, "-m", "train", "sweep", *args], cwd=str(ROOT), env=env,
                            stdout=open(log, "wb"), stderr=subprocess.STDOUT, start_new_session=True)


def _steps(checkpoint: Path) -> int | None:
    """The checkpoint's step count; None when a trial pruned it while we looked."""
    try:
        return json.loads((checkpoint / "state.json").read_text())["num_timesteps"]
    except FileNotFoundError:
        return None


def _trial_dirs(out: Path) -> dict[str, Path]:
    return {d.name: d for d in (out / "runs").glob("*") if d.is_dir()}


def test_sweep_2x2_killed_mid_sweep_resumes_without_retraining(tmp_path):
    pytest.importorskip("ray.tune")
    pytest.importorskip("stable_baselines3")
    from train.checkpoint import latest_checkpoint

    spec = tmp_path / "sweep.yml"
    spec.write_text(SWEEP_2X2)
    out = tmp_path / "out"
    ray_tmp = Path(tempfile.mkdtemp(prefix="qe-ray-", dir="/tmp"))  # short: Unix socket paths
    common = ["--out", str(out), "--num-cpus", "2", "--ray-temp-dir", str(ray_tmp), "--no-plot"]
    sids = []
    try:
        # 1. start the sweep; kill the driver (SIGKILL) once one trial is done and another has
        # a checkpoint but is not done
        proc = _driver(["--config", str(spec), *common], tmp_path / "first.log")
        sids.append(proc.pid)
        deadline = time.monotonic() + 150
        while True:
            dirs = _trial_dirs(out) if (out / "runs").exists() else {}
            done = {k for k, d in dirs.items() if (d / "sweep_result.json").exists()}
            # (a checkpoint with at least 4096 of the 8192 steps still to go, so that the trial
            # cannot finish before the kill lands)
            partial = {k: latest_checkpoint(d) for k, d in dirs.items() if k not in done}
            partial = {k: c for k, c in partial.items() if c is not None and (_steps(c) or 1e9) <= 4096}
            if done and partial:
                break
            assert proc.poll() is None, (tmp_path / "first.log").read_text()[-3000:]
            assert time.monotonic() < deadline, "no trial done within 150 s"
            time.sleep(0.1)
        proc.kill()
        proc.wait(timeout=30)
        _kill_session(proc.pid)  # the local Ray's processes die with their driver; make sure
        before = {k: ((dirs[k] / "run.json").read_bytes(), (dirs[k] / "sweep_result.json").read_bytes())
                  for k in done}
        # (read the latest checkpoint again: between the poll and the kill the trial may have
        # written a newer one and pruned the one seen above)
        ckpt_steps = {}
        for k in partial:
            c = latest_checkpoint(dirs[k])
            assert c is not None and not (dirs[k] / "sweep_result.json").exists(), k
            ckpt_steps[k] = json.loads((c / "state.json").read_text())["num_timesteps"]
        assert all(0 < s < 8192 for s in ckpt_steps.values()), ckpt_steps

        # 2. rerun with --resume (the sweep file is read back from the folder)
        proc = _driver(["--resume", *common], tmp_path / "resume.log")
        sids.append(proc.pid)
        rc = proc.wait(timeout=240)
        log = (tmp_path / "resume.log").read_text()
        assert rc == 0, log[-4000:]
        assert "[sweep] resuming" in log or "starting the trials again" in log, log[-3000:]
    finally:
        for sid in sids:
            _kill_session(sid)
        shutil.rmtree(ray_tmp, ignore_errors=True)

    dirs = _trial_dirs(out)
    assert len(dirs) == 4
    results = {k: json.loads((d / "sweep_result.json").read_text()) for k, d in dirs.items()}
    for k, r in results.items():
        assert r["metrics"]["num_timesteps"] == 8192, k
        # each trial ran with the CPUs it declared: one numba and one torch thread
        assert r["metrics"]["numba_threads"] == 1 and r["metrics"]["torch_threads"] == 1
    for k in done:  # finished before the kill: not trained again (run and result records untouched)
        assert (dirs[k] / "run.json").read_bytes() == before[k][0], k
        assert (dirs[k] / "sweep_result.json").read_bytes() == before[k][1], k
    for k, steps in ckpt_steps.items():  # unfinished at the kill: continued its checkpoint
        run = json.loads((dirs[k] / "run.json").read_text())
        start = run["num_timesteps"] - run["steps_this_session"]
        assert start >= steps, (k, start, steps)
        assert results[k]["metrics"]["resumed_from_step"] == start

    # the summary: 2 configurations x 2 seeds, mean and std of the trials' own metrics
    rows = {r["config"]: r for r in csv.DictReader(open(out / "summary.csv"))}
    assert set(rows) == {"hp.learning_rate=0.0003", "hp.learning_rate=0.001"}
    for label, row in rows.items():
        vals = [r["metrics"]["eval_hover_nominal_mse"] for r in results.values()
                if config_label(r["params"]) == label]
        assert int(row["n_seeds"]) == 2 and len(vals) == 2
        assert float(row["eval_hover_nominal_mse_mean"]) == pytest.approx(np.mean(vals), rel=1e-12)
        assert float(row["eval_hover_nominal_mse_std"]) == pytest.approx(np.std(vals, ddof=1), rel=1e-12)
    md = (out / "summary.md").read_text()
    assert "## hover, nominal" in md and "| hp.learning_rate=0.001 | 2 |" in md
    assert len(list(csv.DictReader(open(out / "trials.csv")))) == 4


def test_search_and_scheduler_go_to_optuna_and_asha():
    pytest.importorskip("ray.tune")
    pytest.importorskip("optuna")
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.optuna import OptunaSearch

    from train.sweep.tune import _search_space, _tune_config

    spec = load_spec({"base": {"timesteps": 8192}, "num_samples": 6, "search_alg": "optuna",
                      "search": {"hp.learning_rate": {"loguniform": [1e-4, 3e-3]}, "seed": {"randint": [0, 9]}},
                      "scheduler": {"asha": {"grace_period": 2048, "reduction_factor": 2}},
                      "metric": "train_hover_pos_mse"})
    tc = _tune_config(spec)
    assert isinstance(tc.search_alg, OptunaSearch) and isinstance(tc.scheduler, ASHAScheduler)
    assert tc.num_samples == 6 and tc.metric == "train_hover_pos_mse" and tc.mode == "min"
    assert tc.scheduler._time_attr == "num_timesteps" and tc.scheduler._max_t == 8192  # the run's length
    space = _search_space(spec)
    assert space["seed"].lower == 0 and space["seed"].upper == 10  # randint: both ends included


def test_only_the_sweep_commands_import_ray():
    code = ("import sys, train.__main__, train.sweep, train.run, evaluate.__main__, evaluate.compare, "
            "evaluate.cluster; sys.exit(int('ray' in sys.modules or 'optuna' in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], cwd=str(ROOT), capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr


def test_sweep_command_errors_without_a_sweep_file(tmp_path):
    from train.__main__ import main

    with pytest.raises(SystemExit, match="--config SWEEP.yml is needed"):
        main(["sweep"])
    with pytest.raises(SystemExit, match="no sweep in"):
        main(["sweep", "--out", str(tmp_path / "nothing"), "--resume"])


def test_sweep_command_refuses_to_mix_sweeps(tmp_path):
    from train.__main__ import main

    example = str(ROOT / "train" / "configs" / "sweeps" / "example.yml")
    out = tmp_path / "out"
    (out / "runs" / "some-trial").mkdir(parents=True)
    with pytest.raises(SystemExit, match="pass --resume to continue it"):
        main(["sweep", "--config", example, "--out", str(out)])
    (out / "sweep.yml").write_text("name: other\ngrid: {seed: [0, 1]}\n")
    with pytest.raises(SystemExit, match=r"holds another sweep \(base, evaluate, grid, name differ\)"):
        main(["sweep", "--config", example, "--out", str(out), "--resume"])


HYPERPARAMS = """
quad_env/RandomTrack-v0:
  n_envs: 8
  n_timesteps: 1024
  normalize: true
  eval_tracks: [hover]
  eval_freq: 512
  checkpoint_freq: 512
  eval_env_kwargs: {max_episode_steps: 50}
  n_steps: 32
  batch_size: 128
  n_epochs: 1
  policy_kwargs: "dict(net_arch=[16, 16])"
"""


def test_run_trial_trains_evaluates_and_then_only_reports(tmp_path):
    """The trial function without Ray: the sweep's hyperparameter file is used, the training-time
    evaluations are reported as they come, and a second call trains nothing."""
    pytest.importorskip("stable_baselines3")
    import torch

    from train.run import read_config
    from train.sweep import run_trial

    threads = torch.get_num_threads()
    sweep = {"out": str(tmp_path), "base": {"config_file": "ignored: the text below is used", "eval_episodes": 1,
                                            "verbose": 0},
             "config_text": HYPERPARAMS, "cpus_per_trial": 1,
             "evaluate": {"tracks": ["hover"], "conditions": ["nominal"], "episodes": 2, "duration": 0.25}}
    reports: list[dict] = []
    try:
        m = run_trial({"seed": 3}, sweep, report=reports.append)
        again: list[dict] = []
        run_dir = tmp_path / "runs" / trial_key({"seed": 3})
        stamp = (run_dir / "run.json").stat().st_mtime_ns
        m2 = run_trial({"seed": 3}, sweep, report=again.append)
    finally:
        torch.set_num_threads(threads)
    cfg = read_config(run_dir)
    assert cfg.hyperparams["n_steps"] == 32 and cfg.seed == 3 and cfg.timesteps == 1024
    assert (run_dir / "hyperparams.yml").read_text() == HYPERPARAMS
    assert [r["num_timesteps"] for r in reports[:-1]] == [512, 1024]  # as each evaluation happened
    assert all("train_hover_pos_mse" in r for r in reports)
    assert reports[-1] == m and m["trained_this_session"] == 1 and m["num_timesteps"] == 1024
    assert np.isfinite(m["eval_hover_nominal_mse"]) and m["eval_hover_nominal_crash_rate"] in (0.0, 0.5, 1.0)
    assert again == [m2] and m2["trained_this_session"] == 0
    assert {k: v for k, v in m2.items() if k != "trained_this_session"} == \
        {k: v for k, v in m.items() if k != "trained_this_session"}
    assert (run_dir / "run.json").stat().st_mtime_ns == stamp


@pytest.mark.parametrize("name", ["ppo", "residual-ppo"])
def test_the_shipped_models_come_from_a_shipped_sweep_and_their_command_is_that_trial(name, monkeypatch,
                                                                                    tmp_path):
    """A shipped model records the sweep trial it was trained in (a file of
    train/configs/sweeps/) and a `python -m train` command that builds the same configuration
    as that trial."""
    import shlex

    import train.run
    from train.__main__ import main
    from train.sweep.trial import _config_differences

    meta = json.loads((ROOT / "policies" / "pretrained" / f"{name}.json").read_text())
    # a model trained before `train sweep` existed (the residual of the previous round, kept
    # because the retrained one is worse) is seed 0 of the file that reproduces it, shipped.yml
    sweep = meta.get("sweep") or {"name": "shipped", "params": {"residual": meta["residual"], "seed": 0}}
    spec = load_spec(ROOT / "train" / "configs" / "sweeps" / f"{sweep['name']}.yml")
    cfg = build_trial_config(spec.base, sweep["params"], tmp_path / "run")
    argv = shlex.split(meta["command"])[3:]  # after "python -m train"
    seen = {}
    monkeypatch.setattr(train.run, "train", lambda cfg, **kw: seen.setdefault("cfg", cfg) and {"status": "completed"})
    main(argv)
    assert _config_differences(seen["cfg"], cfg) == []
    assert cfg.max_wall_time == seen["cfg"].max_wall_time == 1800
    assert meta["seed"] == cfg.seed == 0


def test_a_multi_cpu_ppo_trial_splits_its_phases_and_its_command_builds_the_same(tmp_path,
                                                                                  monkeypatch):
    """A PPO trial with 2 CPUs: torch per phase (1 in rollouts), its updates and the env kernels on
    the 2 CPUs, and the trial's equivalent command sets the same counts; one CPU, or an
    off-policy algorithm, keeps the fixed counts."""
    import shlex

    import train.run
    from train.__main__ import main
    from train.sweep.trial import _fix_threads, train_command

    base = {"algo": "ppo", "env_id": "quad_env/RandomTrack-v0", "max_wall_time": 60}
    cfg = build_trial_config(base, {"seed": 1}, tmp_path / "run")
    _fix_threads(cfg, {"torch_threads": 2, "numba_threads": 2})
    assert (cfg.threads, cfg.update_threads, cfg.numba_threads) == (0, 2, 2)
    cmd = train_command(base, {"seed": 1}, cpus=2)
    assert cmd.endswith("--threads 0 --update-threads 2 --numba-threads 2")
    seen = {}
    monkeypatch.setattr(train.run, "train",
                        lambda cfg, **kw: seen.setdefault("cfg", cfg) and {"status": "completed"})
    main(shlex.split(cmd)[3:] + ["--out", str(tmp_path / "cli")])
    assert (seen["cfg"].threads, seen["cfg"].update_threads, seen["cfg"].numba_threads) == (0, 2, 2)
    one = build_trial_config(base, {"seed": 1}, tmp_path / "one")
    _fix_threads(one, {"torch_threads": 1, "numba_threads": 1})
    assert (one.threads, one.update_threads, one.numba_threads) == (1, 0, 1)
    sac = {**base, "algo": "sac"}
    off = build_trial_config(sac, {"seed": 1}, tmp_path / "sac")
    _fix_threads(off, {"torch_threads": 2, "numba_threads": 2})
    assert (off.threads, off.update_threads) == (2, 0)
    assert train_command(sac, {"seed": 1}, cpus=2).endswith("--threads 2 --numba-threads 2")


@pytest.mark.parametrize("best, says", [(False, "final model"), (True, "best/ (chosen during training) model")])
def test_the_summary_says_which_model_of_each_trial_was_flown(best, says):
    from train.sweep.summary import format_summary_markdown

    md = format_summary_markdown("s", [{"key": "t0", "status": "done", "metrics": {}}], [],
                                  {"best": best})
    assert f"Each trial's {says} flown on" in md


def test_the_summary_has_a_section_for_every_evaluated_cell_hyphenated_conditions_too():
    """A condition such as ``wind-storm`` gets its section (session 13: it was left out)."""
    from train.sweep.summary import _cases

    row = {"config": "c", "eval_helix_wind-storm_mse_mean": 0.1, "eval_figure8_nominal_mse_mean": 0.2,
           "eval_helix_wind-storm_crash_rate_mean": 0.0}
    assert _cases([row]) == [("helix", "wind-storm"), ("figure8", "nominal")]
