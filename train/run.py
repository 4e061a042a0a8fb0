"""One training run: build the envs, the model and the callbacks, learn, save.

Output folder (``--out``)::

    train.lock            held while a run writes here (train.lock: pid, host, start time)
    config.yml            the resolved configuration (re-read by --resume)
    policy.safetensors    final policy, code-free (+ policy.json: architecture, normalization)
    model.zip             final SB3 model        vecnormalize.pkl   its normalization statistics
    manifest.json         size and SHA-256 of the files above
    best/                 best model on the first eval track (the same files)
    checkpoints/          every K steps and on SIGINT/SIGTERM (see train.checkpoint)
    eval.csv              evaluation history (training curve: steps, wall time, MSE, reward)
    eval/<track>/         SB3 EvalCallback's evaluations.npz
    tb/                   TensorBoard logs
    run.json              command, versions, step count, wall time, throughput, final evaluation
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from train.checkpoint import save_model_dir, write_json_atomic
from train.config import TrainConfig, parse_kwargs, resolve_schedule

__all__ = ["train", "ALGOS", "algo_class", "is_on_policy", "write_config", "read_config"]

ALGOS = ("ppo", "sac")

_SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")


def algo_class(name: str):
    import stable_baselines3 as sb3

    try:
        return {"ppo": sb3.PPO, "sac": sb3.SAC}[name.lower()]
    except KeyError:
        raise ValueError(f"unknown algorithm {name!r}; known: {', '.join(ALGOS)}") from None


def is_on_policy(name: str) -> bool:
    """Whether the algorithm ``name`` collects a rollout, then updates on it (PPO): the two
    phases that ``--threads 0`` gives their own thread counts. Off-policy ones (SAC)
    interleave them step by step."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    return issubclass(algo_class(name), OnPolicyAlgorithm)


def _algo_kwargs(cfg: TrainConfig) -> dict:
    kw: dict[str, Any] = {}
    for k, v in cfg.hyperparams.items():
        if k in _SCHEDULE_KEYS:
            kw[k] = resolve_schedule(v)
        elif k == "policy_kwargs":
            kw[k] = parse_kwargs(v)
        elif k == "train_freq" and isinstance(v, list):
            kw[k] = tuple(v)
        elif k in ("buffer_size", "learning_starts", "n_steps", "batch_size", "n_epochs",
                   "gradient_steps"):
            kw[k] = int(float(v))
        else:
            kw[k] = v
    return kw


def write_config(cfg: TrainConfig, out: Path) -> None:
    import yaml

    from quad_env.atomic import write_text

    write_text(out / "config.yml", yaml.safe_dump(cfg.to_dict(), sort_keys=True))


def read_config(out: str | os.PathLike) -> TrainConfig:
    """The ``TrainConfig`` saved in run folder ``out``, with ``out`` as its folder (a run
    folder that was moved or copied resumes where it is now, not where it was written)."""
    import yaml

    with open(Path(out) / "config.yml", encoding="utf-8") as fh:
        cfg = TrainConfig.from_dict(yaml.safe_load(fh))
    cfg.out = str(out)
    return cfg


def _write_history(out: Path, history: list[dict]) -> None:
    from quad_env.atomic import write_text

    if not history:
        return
    keys = list(history[0])
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore")
    w.writeheader()
    for row in history:
        w.writerow(row)
    write_text(out / "eval.csv", buf.getvalue())


def _versions() -> dict:
    import gymnasium
    import numpy
    import stable_baselines3
    import torch

    return {"python": platform.python_version(), "torch": torch.__version__,
            "stable_baselines3": stable_baselines3.__version__, "gymnasium": gymnasium.__version__,
            "numpy": numpy.__version__, "cpus": os.cpu_count()}


#: ``eval_tracks`` entry of the held-out validation set (``_eval_spec``)
VALIDATION = "validation"


def _eval_spec(cfg: TrainConfig, spec) -> tuple[str, str, dict, float, int, float, int, int]:
    """``(label, env_id, kwargs, t_start, episodes, crash_mse, seed, n_envs)`` of one
    ``eval_tracks`` entry (``n_envs``: how many of its episodes fly side by side).

    ``"validation"``: the training env and distribution (``env_kwargs``, at the env's full
    aggressiveness, whatever the curriculum does to the training envs) on
    ``validation_episodes`` seeds of their own (``20_000 + seed + i``: neither the training envs'
    nor the other evaluations'), the same episodes at every evaluation; a crashed episode scores
    ``max_position_error^2`` (a run that stayed at the termination bound), so that a model is
    still ranked where the base itself crashes on some draws. Selecting ``best/`` on it keeps the
    paper's tracks out of training. The paper's tracks (``train.tracks.track``): one episode,
    ``eval_episodes`` on the randomized ones; a crash there scores infinity.
    """
    if spec == VALIDATION:
        from quad_env.envs.options import EnvOptions

        kwargs = dict(cfg.env_kwargs)
        bound = float(kwargs.get("max_position_error", EnvOptions.max_position_error))
        episodes = cfg.validation_episodes
        return (VALIDATION, cfg.env_id, kwargs, 0.0, episodes, bound * bound, 20_000 + cfg.seed,
                max(1, min(episodes, 64)))
    from train.tracks import track

    label, env_id, kwargs, t_start = track(spec) if not isinstance(spec, dict) else (
        spec["label"], spec["env_id"], spec.get("kwargs", {}), float(spec.get("t_start", 0.0)))
    # nominal tracks are deterministic (one episode says it all); randomized ones get
    # eval_episodes seeds, flown side by side
    episodes = cfg.eval_episodes if "random" in label else 1
    return (label, env_id, kwargs, t_start, episodes, math.inf, 10_000 + cfg.seed,
            max(1, min(episodes, 8)))


def _eval_callbacks(cfg: TrainConfig, out: Path, history: list, gamma: float,
                    pmeta: dict | None = None) -> list:
    from train.callbacks import TrackEvalCallback
    from train.envs import EVAL_INFO_KEYS, make_sb3_vec

    cbs = []
    if cfg.eval_freq <= 0 or not cfg.eval_tracks:
        return cbs
    for j, spec in enumerate(cfg.eval_tracks):
        label, env_id, kwargs, t_start, episodes, crash_mse, seed, n = _eval_spec(cfg, spec)
        kwargs = {**kwargs, **cfg.policy_env_kwargs()}
        env = make_sb3_vec(env_id, n, kwargs, **cfg.residual_kwargs(), seed=seed,
                           normalize=cfg.normalize, training=False, gamma=gamma,
                           info_keys=EVAL_INFO_KEYS)
        cbs.append(TrackEvalCallback(
            env, label=label, t_start=t_start, best_dir=out / "best" if j == 0 else None,
            history=history, n_eval_episodes=episodes, policy_meta=pmeta, eval_seed=seed,
            crash_mse=crash_mse,
            eval_freq=max(1, cfg.eval_freq // cfg.n_envs), log_path=str(out / "eval" / label),
            deterministic=True, verbose=cfg.verbose, warn=False))
    return cbs


def _print(message: str) -> None:
    print(message, flush=True)


def rollout_size(model) -> int:
    """Env steps (all envs together) SB3 adds per iteration of ``learn``: PPO collects whole
    rollouts of ``n_steps`` per env; SAC steps ``train_freq`` steps per env (1 for an
    episode-based ``train_freq``: it stops within the episode's steps)."""
    n_envs = int(model.n_envs)
    if hasattr(model, "n_steps") and not hasattr(model, "replay_buffer"):
        return int(model.n_steps) * n_envs
    tf = getattr(model, "train_freq", None)
    unit = getattr(getattr(tf, "unit", None), "value", "step")
    return n_envs * (int(tf.frequency) if tf is not None and unit == "step" else 1)


def round_timesteps(total: int, start: int, rollout: int) -> int:
    """The step count training actually stops at: ``start`` plus whole rollouts covering
    ``total - start`` (at least ``start``)."""
    remaining = max(0, int(total) - int(start))
    return int(start) + -(-remaining // rollout) * rollout


def train(cfg: TrainConfig, *, resume: bool = False, callbacks: list | None = None,
          command: str | None = None, log=None, unsafe_allow_pickle: bool = False) -> dict:
    """Train (or, with ``resume``, continue from ``cfg.out``'s newest intact checkpoint) and
    return the run summary written to ``run.json``. Resuming unpickles nothing (the model is
    rebuilt from the config and gets the checkpoint's tensors through torch's ``weights_only``
    loader; the normalization comes from ``vecnormalize.json``); ``unsafe_allow_pickle`` also
    reads a checkpoint's pickles (``vecnormalize.pkl`` of checkpoints older than the JSON, SAC's
    ``replay_buffer.pkl``): UNSAFE, only for run folders you wrote yourself. On any exception (a KeyboardInterrupt, an
    error in a callback) a checkpoint is written before the exception propagates.

    One writer per run folder: the run holds ``OUT/train.lock`` (``train.lock.RunLock``) from
    before its first write to the end; a second run on the same folder raises
    ``RunLockedError`` at once, and a lock left by a killed run is taken over with a message.
    Threads: ``train.callbacks.set_threads`` (per phase by default); the caller's counts are
    restored on return.
    A fresh run builds its envs and model (so that a bad env id or keyword fails) before it
    creates the folder. ``--resume`` verifies each checkpoint's manifest and falls back to the
    newest intact one, saying which it skipped and why; ``FileNotFoundError`` (one line) when
    none is intact. ``cfg.timesteps`` is rounded up to whole rollouts (said when it changes)."""
    import numba
    import torch

    import train.policies  # noqa: F401 (registers the AsymmetricMlpPolicy alias)
    from quad_env.threads import max_threads
    from train.callbacks import set_threads

    log = log or _print
    out = Path(cfg.out)
    Algo = algo_class(cfg.algo)
    on_policy = is_on_policy(cfg.algo)
    if int(cfg.threads) == 0 and on_policy and int(cfg.update_threads) == 0:
        cfg.update_threads = max_threads()  # written to config.yml: a resume keeps it
    elif resume and int(cfg.threads) == 0 and on_policy and cfg.update_threads != max_threads():
        log(f"[train] resume: PPO's updates keep the run's {cfg.update_threads} torch thread(s) "
            f"(this process may use {max_threads()} cores)")
    before = (torch.get_num_threads(), numba.get_num_threads())
    thread_cbs, threads_note = set_threads(int(cfg.threads), int(cfg.numba_threads), on_policy,
                                           int(cfg.update_threads))
    if cfg.verbose:
        log(f"[train] threads: {threads_note}")
    callbacks = [*thread_cbs, *(callbacks or [])]
    try:
        return _train(cfg, Algo, resume, callbacks, command, unsafe_allow_pickle, log, out,
                      threads_note)
    finally:  # the caller's threads as they were
        torch.set_num_threads(before[0])
        numba.set_num_threads(before[1])


def _train(cfg: TrainConfig, Algo, resume: bool, callbacks: list, command, unsafe_allow_pickle: bool,
           log, out: Path, threads_note: str) -> dict:
    from train.checkpoint import find_checkpoint
    from train.export import policy_meta
    from train.lock import RunLock

    kwargs = _algo_kwargs(cfg)
    gamma = float(kwargs.get("gamma", 0.99))

    lock = None
    ckpt = None
    prior: dict = {}
    if resume:
        if not (out / "config.yml").exists():
            raise FileNotFoundError(f"--resume: {out} is not a run folder (no config.yml)")
        lock = RunLock(out, command=command, log=log).acquire()
    try:
        if resume:
            ckpt, skipped = find_checkpoint(out)
            if ckpt is None:
                why = "; ".join(skipped) if skipped else "none written"
                raise FileNotFoundError(f"--resume: no intact checkpoint under {out / 'checkpoints'} ({why})")
            with open(ckpt / "state.json", encoding="utf-8") as fh:
                prior = json.load(fh)
            if skipped:
                log(f"[train] resume: {'; '.join(skipped)}; resuming from {ckpt.name} "
                    f"({int(prior['num_timesteps'])} steps)")
        venv, model, start_steps = _build(cfg, Algo, kwargs, gamma, ckpt, prior, out,
                                          unsafe_allow_pickle)
        if not resume:
            lock = RunLock(out, command=command, log=log).acquire()
        return _learn(cfg, model, venv, out, ckpt, prior, start_steps, gamma, callbacks, command,
                      log, policy_meta(cfg), threads_note)
    finally:
        if lock is not None:
            lock.release()


class UnsafeResumeError(RuntimeError):
    """A resume that would need to unpickle a file of the run folder, without the opt-in."""


def _build(cfg: TrainConfig, Algo, kwargs: dict, gamma: float, ckpt, prior: dict, out: Path,
           unsafe_allow_pickle: bool = False):
    from stable_baselines3.common.vec_env import VecNormalize

    from train.envs import make_sb3_vec

    venv = make_sb3_vec(cfg.env_id, cfg.n_envs, cfg.env_kwargs, **cfg.residual_kwargs(),
                        seed=cfg.seed + (int(prior.get("num_timesteps", 0)) if ckpt else 0),
                        normalize=None, gamma=gamma)
    if cfg.normalize is not None:
        if ckpt is not None and (ckpt / "vecnormalize.json").exists():
            from train.checkpoint import restore_vecnormalize

            venv = VecNormalize(venv, gamma=gamma, **cfg.normalize)
            with open(ckpt / "vecnormalize.json", encoding="utf-8") as fh:
                restore_vecnormalize(venv, json.load(fh))
        elif ckpt is not None and (ckpt / "vecnormalize.pkl").exists():
            if not unsafe_allow_pickle:
                raise UnsafeResumeError(
                    f"--resume: {ckpt.name} has its normalization only as vecnormalize.pkl (a "
                    "pickle: loading it can run code); pass --unsafe-allow-pickle if you wrote "
                    "this run yourself")
            venv = VecNormalize.load(str(ckpt / "vecnormalize.pkl"), venv)
            venv.training = True
        else:
            venv = VecNormalize(venv, gamma=gamma, **cfg.normalize)
    tb = str(out / "tb")
    if cfg.policy == "AsymmetricMlpPolicy":
        from train.policies import privileged_slice

        pk = kwargs.setdefault("policy_kwargs", {})
        if "privileged" not in pk:  # the critic-only block, from the env's layout
            pk["privileged"] = privileged_slice(venv.get_attr("obs_layout")[0])
    start_steps = int(prior.get("num_timesteps", 0)) if ckpt is not None else 0
    # a resumed run is built from its config like a fresh one (seeded past the steps flown) and
    # gets the checkpoint's tensors: SB3's set_parameters reads only the zip's .pth entries,
    # with torch's weights_only loader, never its pickled "data" entry
    model = Algo(cfg.policy, venv, seed=cfg.seed + start_steps, tensorboard_log=tb,
                 verbose=cfg.verbose, device=cfg.device, **kwargs)
    if ckpt is not None:
        model.set_parameters(str(ckpt / "model.zip"), exact_match=True, device=cfg.device)
        model.num_timesteps = start_steps
        if (ckpt / "replay_buffer.pkl").exists() and hasattr(model, "load_replay_buffer"):
            if unsafe_allow_pickle:
                model.load_replay_buffer(ckpt / "replay_buffer.pkl")
            else:
                print("[train] resume: the replay buffer (replay_buffer.pkl, a pickle) is not "
                      "loaded; SAC continues with an empty buffer (--unsafe-allow-pickle loads it)",
                      flush=True)
    from train import export

    try:  # say at the start, not after training, when the safe files cannot be written
        export.mlp_from_sb3(model)
    except ValueError as e:
        print(f"[train] warning: this policy cannot be written as policy.safetensors ({e}); "
              "evaluate compare --run, train sweep and train.export will need the run's pickles "
              "(--unsafe-allow-pickle)", flush=True)
    return venv, model, start_steps


def _learn(cfg: TrainConfig, model, venv, out: Path, ckpt, prior: dict, start_steps: int,
           gamma: float, callbacks, command, log, pmeta: dict, threads_note: str = "") -> dict:
    from stable_baselines3.common.callbacks import CallbackList

    from train.callbacks import CheckpointCallback, StopFlag, handle_signals

    out.mkdir(parents=True, exist_ok=True)
    rollout = rollout_size(model)
    target = round_timesteps(cfg.timesteps, start_steps, rollout)
    if target != int(cfg.timesteps) and int(cfg.timesteps) > start_steps:
        log(f"[train] timesteps {int(cfg.timesteps)} rounded up to {target}: {cfg.algo.upper()} "
            f"learns in whole iterations of {rollout} env steps ({model.n_envs} envs x "
            f"{rollout // model.n_envs} steps)")
        cfg.timesteps = target
    write_config(cfg, out)

    history: list[dict] = list(prior.get("history", []))
    history = [r for r in history if r.get("num_timesteps", 0) <= start_steps]
    wall_before = float(prior.get("wall_time", 0.0))
    t0 = time.monotonic()

    def extra() -> dict:
        return {"wall_time": wall_before + time.monotonic() - t0, "history": history,
                "seed": cfg.seed}

    flag = StopFlag()
    ck = CheckpointCallback(out, cfg.checkpoint_freq, stop_flag=flag, max_wall_time=(
        None if cfg.max_wall_time is None else max(0.0, cfg.max_wall_time - wall_before)),
        extra=extra, verbose=cfg.verbose, policy_meta=pmeta)
    cbs = [ck, *_eval_callbacks(cfg, out, history, gamma, pmeta), *(callbacks or [])]
    for cb in callbacks or []:  # e.g. train.sweep's reporter, which passes each evaluation on to Ray Tune
        if hasattr(cb, "attach_history"):
            cb.attach_history(history)
    if cfg.curriculum:
        from train.callbacks import CurriculumCallback

        cbs.insert(1, CurriculumCallback(cfg.curriculum, verbose=cfg.verbose))
    if cfg.normalize_freeze and cfg.normalize is not None:
        from train.callbacks import FreezeNormalizationCallback

        cbs.insert(1, FreezeNormalizationCallback(cfg.normalize_freeze, verbose=cfg.verbose))
    remaining = max(0, int(cfg.timesteps) - start_steps)
    status = "completed"
    try:
        with handle_signals(flag):
            if remaining > 0:
                model.learn(remaining, callback=CallbackList(cbs), progress_bar=cfg.progress_bar,
                            reset_num_timesteps=ckpt is None, tb_log_name="run")
    except BaseException as e:  # noqa: BLE001 (checkpoint, then re-raise)
        status = f"interrupted ({type(e).__name__})"
        try:
            ck.save(f"exception {type(e).__name__}")
        finally:
            _finish(model, cfg, out, history, status, start_steps, wall_before, t0, command, pmeta,
                    threads_note)
        raise
    if ck.stop_reason:
        status = f"stopped ({ck.stop_reason})"
    elif remaining > 0 and ck.last_saved != model.num_timesteps:
        ck.save("final")
    return _finish(model, cfg, out, history, status, start_steps, wall_before, t0, command, pmeta,
                    threads_note)


def _finish(model, cfg: TrainConfig, out: Path, history: list, status: str, start_steps: int,
            wall_before: float, t0: float, command: str | None, pmeta: dict | None = None,
            threads_note: str = "") -> dict:
    session = time.monotonic() - t0
    save_model_dir(model, out / ".final", policy_meta=pmeta)
    # the final model beside the config (each file replaced atomically; the manifest last)
    for name in ("model.zip", "vecnormalize.pkl", "state.json", "policy.safetensors", "policy.json",
                 "manifest.json"):
        src = out / ".final" / name
        if src.exists():
            os.replace(src, out / name)
    import shutil

    shutil.rmtree(out / ".final", ignore_errors=True)
    _write_history(out, history)
    steps = int(model.num_timesteps)
    summary = {
        "status": status,
        "command": command or " ".join(sys.argv),
        "config": cfg.to_dict(),
        "num_timesteps": steps,
        "steps_this_session": steps - start_steps,
        "wall_time": wall_before + session,
        "steps_per_second_this_session": (steps - start_steps) / session if session > 0 else None,
        "history": history,
        "obs_dim": int(model.observation_space.shape[0]),
        "versions": _versions(),
        "threads": threads_note,
    }
    write_json_atomic(out / "run.json", summary)
    print(f"[train] {status}: {steps} steps, {summary['wall_time']:.0f} s wall; saved {out} "
          "(policy.safetensors + policy.json; model.zip for --resume)", flush=True)
    return summary
