"""One trial of ``python -m train sweep``: its key and label, its training configuration
(``build_trial_config``), the training run with a reporter to Ray Tune and the evaluation of its
final model (``run_trial``)."""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
from pathlib import Path
from typing import Any, Callable

from train.sweep.spec import (_INT_FIELDS, _RUNTIME_FIELDS, DEFAULT_EVALUATE, _deep_merge,
                              _nested, canonical_key)


def _value_text(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True, separators=(",", ":"))
    return str(v)


def flat_params(params: dict) -> dict:
    """The trial's parameters with a ``variant``'s keys in place of it (for names and labels)."""
    out = {k: v for k, v in params.items() if canonical_key(k) != ("variant",)}
    for k, v in params.items():
        if canonical_key(k) == ("variant",):
            out.update(v)
    return out


def trial_key(params: dict) -> str:
    """The folder name of a trial: its parameters (sorted, readable, shortened) and a hash of
    them, so that the same parameters always map to the same run folder."""
    digest = hashlib.sha1(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:8]
    flat = flat_params(params)
    text = ",".join(f"{k}={_value_text(flat[k])}" for k in sorted(flat)) or "base"
    text = re.sub(r"[^A-Za-z0-9._=,+-]", "_", text)[:80]
    return f"{text}-{digest}"


#: training keys -> the ``python -m train`` flag that sets them
_FLAGS = {"algo": "--algo", "env_id": "--env", "entry": "--entry", "residual": "--residual",
          "seed": "--seed", "timesteps": "--timesteps", "n_envs": "--n-envs",
          "max_wall_time": "--max-wall-time", "eval_freq": "--eval-freq",
          "checkpoint_freq": "--checkpoint-freq"}


def train_command(base: dict, params: dict, cpus: int = 1) -> str | None:
    """The ``python -m train`` command that trains the trial ``params`` of a sweep with ``base``
    (the same configuration: the test builds both) on the trial's ``cpus`` threads (torch and
    the env kernels, split by phase for PPO on more than one CPU, as ``run_trial`` fixes them),
    or None when a key has no flag."""
    import shlex

    merged = _deep_merge(_nested(base), _nested(params))
    algo = merged.get("algo") or "ppo"
    args = ["python", "-m", "train"]
    if merged.get("config_file"):
        args += ["--config", str(merged["config_file"])]
    merged.pop("config_file", None)
    hp = merged.pop("hyperparams", None) or {}
    for key, flag in _FLAGS.items():
        v = merged.pop(key, None)
        if v is not None:
            args += [flag, _value_text(int(float(v)) if key in _INT_FIELDS else v)]
    for k in sorted(hp):
        args += ["--hp", f"{k}={_value_text(hp[k])}"]
    if merged:  # env_kwargs and the like: no flag that sets them whole
        return None
    threads = (f" --threads 0 --update-threads {cpus}" if _splits_phases(algo, cpus)
               else f" --threads {cpus}")
    return " ".join(shlex.quote(a) for a in args) + threads + f" --numba-threads {cpus}"


def config_label(params: dict) -> str:
    """The configuration a trial belongs to: its parameters other than the seed."""
    rest = {k: v for k, v in flat_params(params).items() if canonical_key(k) != ("seed",)}
    return ", ".join(f"{k}={_value_text(rest[k])}" for k in sorted(rest)) or "base"


def build_trial_config(base: dict, params: dict, out: str | os.PathLike,
                       config_file: str | None = None):
    """The ``TrainConfig`` of a trial: ``base`` with ``params`` on top (both training keys),
    resolved through the hyperparameter file exactly like ``python -m train``."""
    from train.config import build_config

    merged = _deep_merge(_nested(base), _nested(params))
    algo = merged.pop("algo", None) or "ppo"
    env_id = merged.pop("env_id", None) or "quad_env/RandomTrack-v0"
    residual = merged.pop("residual", None)
    entry = merged.pop("entry", None)
    merged.pop("config_file", None)
    hp = merged.pop("hyperparams", None)
    extra = {k: merged.pop(k) for k in ("env_kwargs", "eval_env_kwargs") if k in merged}
    for k in _INT_FIELDS:
        if merged.get(k) is not None:
            merged[k] = int(float(merged[k]))
    cfg = build_config(algo=algo, env_id=env_id, residual=residual, config_file=config_file,
                       overrides={**merged, "hyperparams": hp or None, "out": str(out),
                                  "progress_bar": False}, entry=entry)
    for k, v in extra.items():
        setattr(cfg, k, _deep_merge(getattr(cfg, k) or {}, v))
    return cfg


def _normalized(d: dict) -> dict:
    import yaml

    return yaml.safe_load(yaml.safe_dump(d, sort_keys=True))


def _config_differences(a, b) -> list[str]:
    """Training keys on which the configurations ``a`` (a run folder's) and ``b`` differ. A run
    stores its step count rounded up to whole rollouts (``train.run``), so ``a.timesteps`` is
    the same as ``b``'s when it is ``b``'s rounded up (PPO: rollouts of ``n_envs x n_steps``)."""
    from train.run import round_timesteps

    da, db = _normalized(a.to_dict()), _normalized(b.to_dict())
    if da.get("timesteps") != db.get("timesteps") and da.get("timesteps") and db.get("timesteps"):
        n_steps = (b.hyperparams or {}).get("n_steps") if b.algo == "ppo" else 1
        if int(da["timesteps"]) == round_timesteps(db["timesteps"], 0, int(b.n_envs) * int(n_steps or 1)):
            da["timesteps"] = db["timesteps"]
    return sorted(k for k in set(da) | set(db) if k not in _RUNTIME_FIELDS and da.get(k) != db.get(k))


def _run_state(run_dir: Path) -> str:
    """``"new"``, ``"resumable"`` (a checkpoint, not finished) or ``"trained"`` (run.json says
    the run reached its end: completed, or its wall-clock budget spent)."""
    from train.checkpoint import latest_checkpoint

    rj = run_dir / "run.json"
    if rj.exists():
        try:
            status = json.loads(rj.read_text(encoding="utf-8")).get("status", "")
        except (OSError, ValueError):
            status = ""
        if status == "completed" or status.startswith("stopped (wall-clock"):
            return "trained"
    if (run_dir / "config.yml").exists() and latest_checkpoint(run_dir) is not None:
        return "resumable"
    return "new"


def _make_reporter(report: Callable[[dict], None], initial: dict):
    """An SB3 callback that reports the training-time evaluations to Tune as they happen
    (``train.run.train`` hands it the evaluation history through ``attach_history``)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class TuneReporter(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.history: list = []
            self.seen = 0
            self.last = dict(initial)

        def attach_history(self, history: list) -> None:
            self.history, self.seen = history, len(history)

        def _on_step(self) -> bool:
            if len(self.history) > self.seen:
                for row in self.history[self.seen:]:
                    for k in ("pos_mse", "mean_reward", "crash_rate"):
                        self.last[f"train_{row['track']}_{k}"] = float(row[k])
                self.seen = len(self.history)
                self.last["num_timesteps"] = int(self.num_timesteps)
                report(dict(self.last))
            return True

    return TuneReporter()


def evaluate_run(run_dir: str | os.PathLike, evaluation: dict, name: str = "trial") -> tuple[list[dict], dict]:
    """Fly the run's final model (``best``: its best/ one) on every (track, condition) of
    ``evaluation``; return the rows (as ``evaluate compare``'s) and the flat metrics
    ``eval_<track>_<condition>_{mse,crash_rate,final_error}``."""
    from evaluate.compare import evaluate_cell
    from policies.pretrained import load_run
    from train.run import read_config

    ev = {**DEFAULT_EVALUATE, **evaluation}
    run_dir = str(run_dir)

    def factory(env):
        return load_run(run_dir, env, best=bool(ev["best"]))

    # the env keywords the policy was trained with (action type, decision rate, observation
    # options), on top of each track's, as evaluate compare --run flies a run
    factory.env_kwargs = read_config(run_dir).policy_env_kwargs()

    rows, metrics = [], {}
    for t in ev["tracks"]:
        for c in ev["conditions"]:
            row = evaluate_cell(factory, name, t, c, int(ev["episodes"]), int(ev["seed"]), ev["duration"])
            if "error" in row:
                raise RuntimeError(f"evaluation of {run_dir} on {t}, {c} failed: {row['error']}")
            rows.append(row)
            for m in ("mse", "crash_rate", "final_error"):
                metrics[f"eval_{t}_{c}_{m}"] = float(row[m])
    return rows, metrics


def _trial_summary(run_dir: Path) -> dict:
    run = json.loads((run_dir / "run.json").read_text(encoding="utf-8"))
    last: dict = {}
    for row in run.get("history", []):
        for k in ("pos_mse", "mean_reward", "crash_rate"):
            last[f"train_{row['track']}_{k}"] = float(row[k])
    return {"num_timesteps": int(run["num_timesteps"]), "wall_time": float(run["wall_time"]),
            "status": run["status"], **last}


def _fix_threads(cfg, threads: dict) -> None:
    """A trial trains on the threads its worker was given (``set_worker_threads``: the trial's
    CPUs): trials share the machine. With one CPU, torch and the env kernels run on it in both
    phases. With more, a PPO trial splits its phases as ``python -m train`` does (torch on one
    thread in rollouts and on the trial's CPUs in the updates, the env kernels on the trial's
    CPUs): ``threads = 0`` with ``update_threads`` fixed to the trial's CPUs, not to the
    machine's cores or load (the same trial trains the same policy anywhere)."""
    torch_threads = threads.get("torch_threads", cfg.threads)
    cfg.numba_threads = threads.get("numba_threads", cfg.numba_threads)
    if _splits_phases(cfg.algo, torch_threads):
        cfg.threads = 0
        cfg.update_threads = int(torch_threads)
    else:
        cfg.threads = torch_threads


def _splits_phases(algo: str, cpus) -> bool:
    """Whether a trial of ``algo`` on ``cpus`` threads splits rollouts and updates (an
    on-policy algorithm with more than one CPU; off-policy ones interleave the two)."""
    if cpus is None or int(cpus) <= 1:
        return False
    from train.run import is_on_policy

    return is_on_policy(algo)


def run_trial(params: dict, sweep: dict, report: Callable[[dict], None] | None = None) -> dict:
    """One trial (the Ray Tune function trainable; also callable without Ray, with ``report``).

    ``params``: the trial's training keys (Tune's config); ``sweep``: ``out`` (the sweep folder,
    absolute), ``base``, ``config_text`` (the hyperparameter file's text, or None for the
    default file), ``evaluate``, ``cpus_per_trial``. Trains, or continues the run folder's
    latest checkpoint, or (run folder complete) skips training; evaluates; writes
    ``sweep_result.json`` atomically; reports the final metrics. Returns them."""
    from evaluate.cluster import set_worker_threads
    from quad_env.atomic import write_json, write_text
    from train.run import read_config, train

    if report is None:
        from ray import tune

        report = tune.report
    threads = set_worker_threads(int(sweep["cpus_per_trial"]))
    key = trial_key(params)
    run_dir = Path(sweep["out"]) / "runs" / key
    result_path = run_dir / "sweep_result.json"
    if result_path.exists():  # done in an earlier session: report again, train nothing
        done = json.loads(result_path.read_text(encoding="utf-8"))
        metrics = {**done["metrics"], "trained_this_session": 0}
        report(metrics)
        return metrics
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json(run_dir / "sweep_trial.json", {"key": key, "params": params})
    config_file = None
    if sweep.get("config_text") is not None:
        config_file = run_dir / "hyperparams.yml"
        if not config_file.exists():
            write_text(config_file, sweep["config_text"])
        config_file = str(config_file)
    cfg = build_trial_config(sweep["base"], params, run_dir, config_file)
    _fix_threads(cfg, threads)
    state = _run_state(run_dir)
    if state != "new":
        stored = read_config(run_dir)
        diff = _config_differences(stored, cfg)
        if diff:
            raise ValueError(f"{run_dir} holds a run with another configuration ({', '.join(diff)} "
                             f"differ); delete it or sweep into another --out")
    t0 = time.monotonic()
    steps_before = 0
    if state != "trained":
        resume = state == "resumable"
        if resume:
            cfg = read_config(run_dir)
            _fix_threads(cfg, threads)
            cfg.progress_bar = False
        reporter = _make_reporter(report, {"trial": key, **threads})
        command = (train_command(sweep["base"], params, int(sweep["cpus_per_trial"]))
                   or f"python -m train sweep ({key})")
        summary = train(cfg, resume=resume, callbacks=[reporter], command=command)
        steps_before = summary["num_timesteps"] - summary["steps_this_session"]
        if not (summary["status"] == "completed" or summary["status"].startswith("stopped (wall-clock")):
            raise RuntimeError(f"trial {key}: training ended with status {summary['status']!r}")
    trained = _trial_summary(run_dir)
    rows, metrics = evaluate_run(run_dir, sweep["evaluate"], name=key)
    metrics = {**{k: v for k, v in trained.items() if k != "status"}, **metrics, **threads,
               "trained_this_session": int(state != "trained"), "resumed_from_step": int(steps_before)}
    write_json(result_path, {"key": key, "params": params, "metrics": metrics, "evaluation": rows,
                             "training_status": trained["status"],
                             "session_wall_time": time.monotonic() - t0})
    report(metrics)
    return metrics

