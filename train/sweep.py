"""``python -m train sweep``: grids and searches of training runs as Ray Tune trials.

    python -m train sweep --config SWEEP.yml [--out DIR] [--address ADDR] [--resume]

Each trial is one ordinary training run (``train.run.train``, the ``python -m train`` run folder
with its checkpoints), followed by an evaluation of its final model on the paper's tracks
(``evaluate.compare.evaluate_one``). The sweep file names the run every trial starts from and
what varies::

    name: lr-seeds
    base:                              # training keys (as python -m train; see below)
      algo: ppo
      env_id: quad_env/RandomTrack-v0
      timesteps: 2000000
    grid:                              # every combination (Tune grid_search)
      seed: [0, 1, 2]
      hp.learning_rate: [3.0e-4, 1.0e-4]
    search:                            # sampled, num_samples times per grid combination
      hp.ent_coef: {loguniform: [1.0e-4, 1.0e-2]}   # or uniform, randint: [lo, hi], choice: [...]
    num_samples: 1
    search_alg: random                 # or optuna (Tune's OptunaSearch; no grid then)
    scheduler: {asha: {grace_period: 200000, max_t: 2000000, reduction_factor: 2}}
    metric: train_hover_pos_mse        # what Optuna and ASHA minimize (mode: min)
    cpus_per_trial: 1
    evaluate: {tracks: [hover, helix, figure8], conditions: [nominal, uncertain, randomized],
               episodes: 10}

Training keys: the fields of ``train.config.TrainConfig`` (``algo``, ``env_id`` (or ``env``),
``residual``, ``config_file`` (or ``config``), ``timesteps``, ``n_envs``, ``seed``,
``residual_scale``, ``eval_tracks``, ...); ``hp.NAME`` (or ``hyperparams.NAME``) is an algorithm
hyperparameter, ``env_kwargs.A.B`` (and ``eval_env_kwargs.A.B``) a training env keyword, merged
into the hyperparameter file's entry. ``algo``, ``env_id`` and ``residual`` pick that entry
(``train/configs/<algo>.yml``, or ``config_file``), exactly as on the command line.

Output folder (``--out``, default ``runs/sweeps/<name>``)::

    sweep.yml                  the sweep file (``--resume`` reads it back)
    hyperparams.yml            a copy of ``base.config_file``, if the sweep names one
    runs/<trial>/              each trial's run folder (python -m train's layout) plus
                               sweep_trial.json (its parameters) and sweep_result.json (its
                               evaluation, written atomically when the trial is done)
    tune/                      Ray Tune's experiment (state, per-trial result.json, progress.csv)
    trials.csv                 one row per trial: parameters, status, metrics
    summary.md, summary.csv    per configuration (the parameters other than the seed): mean +-
                               std over seeds of every evaluation metric
    summary.png                MSE per configuration and evaluation case, seeds as dots

Resuming: ``--resume`` (``--config`` may be left out) restores the Tune experiment, skips the
trials that are done and restarts the others, each continuing its run folder's latest
checkpoint (a trial whose run folder is complete is not trained again, even if Tune's own
record had not caught up when the driver died). Metrics reported to Tune while training:
``num_timesteps`` and ``train_<track>_{pos_mse,mean_reward,crash_rate}`` after each training-time
evaluation; at the end ``eval_<track>_<condition>_{mse,crash_rate,final_error}``.

Threads: every trial gets ``cpus_per_trial`` CPUs from Ray, and numba and torch use that many
threads inside it. Where the trials run (a local Ray or a cluster) and what is shipped:
``evaluate.cluster`` and docs/SWEEPS.md.
"""

from __future__ import annotations

import argparse
import copy
import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

__all__ = ["SweepSpec", "load_spec", "canonical_key", "trial_key", "build_trial_config", "run_trial",
           "collect_trials", "summarize_trials", "write_summary", "main", "DEFAULT_EVALUATE"]

#: Training keys with a nested mapping (``hp.NAME``, ``env_kwargs.A.B``).
_DICT_FIELDS = ("hyperparams", "env_kwargs", "eval_env_kwargs")
_ALIASES = {"env": "env_id", "config": "config_file", "hp": "hyperparams"}
#: TrainConfig fields a sweep does not set (the sweep decides them).
_NOT_SWEPT = ("out", "progress_bar")
#: Fields that may differ between a run folder's config and the trial's (they do not change results).
_RUNTIME_FIELDS = ("progress_bar", "verbose", "threads", "device", "max_wall_time", "config_file", "out")
_INT_FIELDS = ("timesteps", "n_envs", "seed", "eval_freq", "checkpoint_freq", "eval_episodes", "threads")
_DISTRIBUTIONS = ("uniform", "loguniform", "randint", "choice")

DEFAULT_EVALUATE = {"tracks": ["hover", "helix", "figure8"],
                    "conditions": ["nominal", "uncertain", "randomized"],
                    "episodes": 10, "seed": 0, "duration": None, "best": False}


# --------------------------------------------------------------------------------------------
# the sweep file
# --------------------------------------------------------------------------------------------
@dataclass
class SweepSpec:
    """A sweep: the run every trial starts from, what varies, how trials are chosen and judged."""

    name: str = "sweep"  # experiment name (default output folder runs/sweeps/<name>)
    base: dict = field(default_factory=dict)  # training keys every trial starts from
    grid: dict = field(default_factory=dict)  # training key -> list of values: every combination
    search: dict = field(default_factory=dict)  # training key -> {uniform|loguniform|randint: [lo, hi]} or {choice: [...]}
    num_samples: int = 1  # samples of `search` per grid combination (Tune's num_samples)
    search_alg: str = "random"  # "random" (Tune's variant generator) or "optuna" (OptunaSearch)
    search_seed: int = 0  # seed of the sampler, so that a sweep draws the same trials
    scheduler: dict | None = None  # {"asha": {grace_period, max_t (default: timesteps), reduction_factor}} in env steps, or None
    metric: str | None = None  # metric that Optuna and ASHA optimize (e.g. train_hover_pos_mse)
    mode: str = "min"  # "min" or "max" for `metric`
    cpus_per_trial: int = 1  # CPUs Ray reserves per trial; numba and torch threads inside it
    max_concurrent: int | None = None  # at most this many trials at once (default: as CPUs allow)
    max_failures: int = 0  # Tune retries of a failing trial (each continues its checkpoint)
    evaluate: dict = field(default_factory=dict)  # final evaluation: tracks, conditions, episodes, seed, duration (s), best

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def evaluation(self) -> dict:
        return {**DEFAULT_EVALUATE, **self.evaluate}


def canonical_key(key: str) -> tuple[str, ...]:
    """``"hp.learning_rate"`` -> ``("hyperparams", "learning_rate")``; ``"env"`` -> ``("env_id",)``.
    Raises ``ValueError`` naming the key when it is not a training key."""
    from train.config import TrainConfig

    parts = tuple(p for p in str(key).split("."))
    if not parts or any(not p for p in parts):
        raise ValueError(f"bad training key {key!r}")
    head = _ALIASES.get(parts[0], parts[0])
    fields = {f.name for f in dataclasses.fields(TrainConfig)} - set(_NOT_SWEPT)
    if head not in fields:
        raise ValueError(f"unknown training key {key!r}; known: {', '.join(sorted(fields))} "
                         f"(hp.NAME for a hyperparameter, env_kwargs.NAME for an env keyword)")
    if len(parts) > 1 and head not in _DICT_FIELDS:
        raise ValueError(f"training key {key!r}: only {', '.join(_DICT_FIELDS)} take a dotted sub-key")
    return (head, *parts[1:])


def _set_path(d: dict, path: tuple[str, ...], value: Any) -> None:
    for p in path[:-1]:
        if not isinstance(d.get(p), dict):
            d[p] = {}
        d = d[p]
    d[path[-1]] = value


def _deep_merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def _nested(keys: dict) -> dict:
    """Training keys (dotted or nested) -> one nested mapping with canonical names."""
    out: dict = {}
    for k, v in keys.items():
        path = canonical_key(k)
        if len(path) == 1 and path[0] in _DICT_FIELDS:
            if not isinstance(v, dict):
                raise ValueError(f"training key {k!r} expects a mapping, got {v!r}")
            _set_path(out, path, _deep_merge(_get(out, path) or {}, v))
        else:
            _set_path(out, path, copy.deepcopy(v))
    return out


def _get(d: dict, path: tuple[str, ...]):
    for p in path:
        if not isinstance(d, dict) or p not in d:
            return None
        d = d[p]
    return d


def load_spec(source: str | os.PathLike | dict) -> SweepSpec:
    """A ``SweepSpec`` from a YAML file (or a mapping), checked: unknown fields, keys that are not
    training keys, empty grids, malformed distributions, a missing metric all raise ``ValueError``
    naming the culprit."""
    import yaml

    if isinstance(source, dict):
        data = copy.deepcopy(source)
        where = "sweep"
    else:
        with open(source, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        where = str(source)
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping at the top level")
    names = {f.name for f in dataclasses.fields(SweepSpec)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"{where}: unknown sweep fields {', '.join(sorted(unknown))}; known: {', '.join(sorted(names))}")
    spec = SweepSpec(**data)
    for fname in ("base", "grid", "search", "evaluate"):
        if not isinstance(getattr(spec, fname), dict):
            raise ValueError(f"{where}: {fname} must be a mapping")
    _nested(spec.base)
    for k, values in spec.grid.items():
        canonical_key(k)
        if not isinstance(values, list) or not values:
            raise ValueError(f"{where}: grid.{k} must be a non-empty list of values, got {values!r}")
    for k, dist in spec.search.items():
        canonical_key(k)
        if not (isinstance(dist, dict) and len(dist) == 1 and next(iter(dist)) in _DISTRIBUTIONS):
            raise ValueError(f"{where}: search.{k} must be one of {{{'|'.join(_DISTRIBUTIONS)}: ...}}, got {dist!r}")
        kind, arg = next(iter(dist.items()))
        if kind == "choice" and not (isinstance(arg, list) and arg):
            raise ValueError(f"{where}: search.{k}.choice must be a non-empty list")
        if kind != "choice" and not (isinstance(arg, list) and len(arg) == 2 and arg[0] < arg[1]):
            raise ValueError(f"{where}: search.{k}.{kind} must be [low, high] with low < high, got {arg!r}")
        if kind == "loguniform" and arg[0] <= 0:
            raise ValueError(f"{where}: search.{k}.loguniform needs low > 0, got {arg!r}")
    overlap = set(map(canonical_key, spec.grid)) & set(map(canonical_key, spec.search))
    if overlap:
        raise ValueError(f"{where}: keys both in grid and search: {sorted('.'.join(p) for p in overlap)}")
    if spec.search_alg not in ("random", "optuna"):
        raise ValueError(f"{where}: search_alg must be random or optuna, got {spec.search_alg!r}")
    if spec.search_alg == "optuna":
        if spec.grid:
            raise ValueError(f"{where}: search_alg optuna samples every key; move the grid keys "
                             f"({', '.join(spec.grid)}) to search as {{choice: [...]}}")
        if not spec.search:
            raise ValueError(f"{where}: search_alg optuna needs a search section")
    if spec.mode not in ("min", "max"):
        raise ValueError(f"{where}: mode must be min or max, got {spec.mode!r}")
    if spec.scheduler is not None:
        if not (isinstance(spec.scheduler, dict) and set(spec.scheduler) == {"asha"}
                and isinstance(spec.scheduler["asha"] or {}, dict)):
            raise ValueError(f"{where}: scheduler must be {{asha: {{grace_period, max_t, reduction_factor}}}}")
        bad = set(spec.scheduler["asha"] or {}) - {"grace_period", "max_t", "reduction_factor", "brackets"}
        if bad:
            raise ValueError(f"{where}: unknown scheduler.asha keys {', '.join(sorted(bad))}")
    if (spec.scheduler or spec.search_alg == "optuna") and not spec.metric:
        raise ValueError(f"{where}: a scheduler or the optuna search needs `metric` (e.g. train_hover_pos_mse)")
    if int(spec.num_samples) < 1 or int(spec.cpus_per_trial) < 1:
        raise ValueError(f"{where}: num_samples and cpus_per_trial must be >= 1")
    ev = spec.evaluation()
    bad = set(spec.evaluate) - set(DEFAULT_EVALUATE)
    if bad:
        raise ValueError(f"{where}: unknown evaluate keys {', '.join(sorted(bad))}; known: {', '.join(DEFAULT_EVALUATE)}")
    from train.tracks import CONDITIONS, TRACKS

    for t in ev["tracks"]:
        if t not in TRACKS or t == "flip":
            raise ValueError(f"{where}: evaluate.tracks: unknown track {t!r}; known: "
                             f"{', '.join(x for x in TRACKS if x != 'flip')} (learned policies do not fly the flip)")
    for c in ev["conditions"]:
        if c not in CONDITIONS:
            raise ValueError(f"{where}: evaluate.conditions: unknown condition {c!r}; known: {', '.join(CONDITIONS)}")
    return spec


# --------------------------------------------------------------------------------------------
# one trial
# --------------------------------------------------------------------------------------------
def _value_text(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True, separators=(",", ":"))
    return str(v)


def trial_key(params: dict) -> str:
    """The folder name of a trial: its parameters (sorted, readable, shortened) and a hash of
    them, so that the same parameters always map to the same run folder."""
    digest = hashlib.sha1(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:8]
    text = ",".join(f"{k}={_value_text(params[k])}" for k in sorted(params)) or "base"
    text = re.sub(r"[^A-Za-z0-9._=,+-]", "_", text)[:80]
    return f"{text}-{digest}"


def config_label(params: dict) -> str:
    """The configuration a trial belongs to: its parameters other than the seed."""
    rest = {k: v for k, v in params.items() if canonical_key(k) != ("seed",)}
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
    merged.pop("config_file", None)
    hp = merged.pop("hyperparams", None)
    extra = {k: merged.pop(k) for k in ("env_kwargs", "eval_env_kwargs") if k in merged}
    for k in _INT_FIELDS:
        if merged.get(k) is not None:
            merged[k] = int(float(merged[k]))
    cfg = build_config(algo=algo, env_id=env_id, residual=residual, config_file=config_file,
                       overrides={**merged, "hyperparams": hp or None, "out": str(out),
                                  "progress_bar": False})
    for k, v in extra.items():
        setattr(cfg, k, _deep_merge(getattr(cfg, k) or {}, v))
    return cfg


def _normalized(d: dict) -> dict:
    import yaml

    return yaml.safe_load(yaml.safe_dump(d, sort_keys=True))


def _config_differences(a, b) -> list[str]:
    da, db = _normalized(a.to_dict()), _normalized(b.to_dict())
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

    ev = {**DEFAULT_EVALUATE, **evaluation}
    run_dir = str(run_dir)

    def factory(env):
        return load_run(run_dir, env, best=bool(ev["best"]))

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
    cfg.threads = threads.get("torch_threads", cfg.threads)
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
            cfg.threads, cfg.progress_bar = threads.get("torch_threads", cfg.threads), False
        reporter = _make_reporter(report, {"trial": key, **threads})
        summary = train(cfg, resume=resume, callbacks=[reporter], command=f"python -m train sweep ({key})")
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


# --------------------------------------------------------------------------------------------
# summary
# --------------------------------------------------------------------------------------------
def collect_trials(out: str | os.PathLike) -> list[dict]:
    """Every trial of the sweep folder (from the run folders, so trials of earlier sessions
    count): ``{"key", "params", "config", "status", "metrics"}``, sorted by key. Status:
    ``done`` (evaluated), ``trained`` (trained, not evaluated), ``stopped`` (a checkpoint, not
    finished: stopped early by the scheduler, or unfinished), ``started``."""
    trials = []
    for d in sorted((Path(out) / "runs").glob("*")):
        tj = d / "sweep_trial.json"
        if not tj.exists():
            continue
        info = json.loads(tj.read_text(encoding="utf-8"))
        rp = d / "sweep_result.json"
        if rp.exists():
            res = json.loads(rp.read_text(encoding="utf-8"))
            status, metrics = "done", res["metrics"]
        else:
            state = _run_state(d)
            status = {"trained": "trained", "resumable": "stopped", "new": "started"}[state]
            metrics = {}
            if (d / "run.json").exists():
                metrics = {k: v for k, v in _trial_summary(d).items() if k != "status"}
            else:
                from train.checkpoint import latest_checkpoint

                ck = latest_checkpoint(d)
                if ck is not None:
                    st = json.loads((ck / "state.json").read_text(encoding="utf-8"))
                    metrics = {"num_timesteps": int(st["num_timesteps"])}
                    for row in st.get("history", []):
                        for k in ("pos_mse", "mean_reward", "crash_rate"):
                            metrics[f"train_{row['track']}_{k}"] = float(row[k])
        trials.append({"key": info["key"], "params": info["params"], "config": config_label(info["params"]),
                       "status": status, "metrics": metrics})
    return trials


_SUMMARY_SKIP = ("numba_threads", "torch_threads", "trained_this_session", "resumed_from_step", "wall_time")


def summarize_trials(trials: list[dict]) -> list[dict]:
    """Per configuration (in order of first appearance): the seeds, and for every metric of the
    done trials the mean and the sample standard deviation (ddof 1; NaN with one seed) over
    them. Trials that are not done are counted (``n_not_done``), not averaged."""
    import numpy as np

    groups: dict[str, list[dict]] = {}
    for t in trials:
        groups.setdefault(t["config"], []).append(t)
    out = []
    for label, ts in groups.items():
        done = [t for t in ts if t["status"] == "done"]
        row: dict[str, Any] = {"config": label, "n_seeds": len(done), "n_not_done": len(ts) - len(done),
                               "seeds": [t["params"].get("seed", None) for t in done],
                               "params": {k: v for k, v in ts[0]["params"].items() if canonical_key(k) != ("seed",)}}
        names = []
        for t in done:
            for k in t["metrics"]:
                if k not in names and k not in _SUMMARY_SKIP and isinstance(t["metrics"][k], (int, float)):
                    names.append(k)
        for k in names:
            x = np.array([float(t["metrics"].get(k, math.nan)) for t in done], dtype=np.float64)
            row[f"{k}_mean"] = float(np.mean(x))
            row[f"{k}_std"] = float(np.std(x, ddof=1)) if x.size > 1 else math.nan
            row[f"{k}_values"] = [float(v) for v in x]
        out.append(row)
    return out


def _fmt(v: Any, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-" if v is None or math.isnan(v) else str(v)
    return format(v, spec)


def _cases(summary: list[dict]) -> list[tuple[str, str]]:
    cases = []
    for row in summary:
        for k in row:
            m = re.fullmatch(r"eval_([a-z0-9]+)_([a-z]+)_mse_mean", k)
            if m and (m.group(1), m.group(2)) not in cases:
                cases.append((m.group(1), m.group(2)))
    return cases


def format_summary_markdown(name: str, trials: list[dict], summary: list[dict], evaluation: dict) -> str:
    ev = {**DEFAULT_EVALUATE, **evaluation}
    n_done = sum(t["status"] == "done" for t in trials)
    duration = "" if ev["duration"] is None else f" ({ev['duration']} s episodes)"
    lines = [f"# Sweep {name}", "",
             f"{len(trials)} trials ({n_done} done) in {len(summary)} configurations. Each trial's final "
             f"model flown on {ev['episodes']} evaluation seeds per track and condition"
             f"{duration}"
             f" (python -m evaluate compare's metrics: position MSE summed over the axes, m^2, over "
             f"the tracking phase, mean over the episodes that did not crash; crash rate). Per "
             f"configuration: mean +- sample standard deviation over the training seeds.", ""]
    for track, cond in _cases(summary):
        lines += [f"## {track}, {cond}", "",
                  "| configuration | seeds | MSE (m^2) | crash rate | final error (m) | MSE per seed |",
                  "|---|---|---|---|---|---|"]
        for r in summary:
            p = f"eval_{track}_{cond}"
            if f"{p}_mse_mean" not in r:
                continue
            per_seed = ", ".join(f"s{s}: {_fmt(v)}" for s, v in zip(r["seeds"], r[f"{p}_mse_values"]))
            lines.append(f"| {r['config']} | {r['n_seeds']} | {_fmt(r[p + '_mse_mean'])} +- "
                         f"{_fmt(r[p + '_mse_std'], '.2g')} | {_fmt(r[p + '_crash_rate_mean'], '.2f')} | "
                         f"{_fmt(r[p + '_final_error_mean'])} | {per_seed} |")
        lines.append("")
    lines += ["## Training", "", "| configuration | seeds | not done | env steps | last training-time evaluation |",
              "|---|---|---|---|---|"]
    for r in summary:
        train_keys = [k[:-5] for k in r if k.startswith("train_") and k.endswith("_mean")]
        last = "; ".join(f"{k[6:]} {_fmt(r[k + '_mean'])}" for k in train_keys) or "-"
        lines.append(f"| {r['config']} | {r['n_seeds']} | {r['n_not_done']} | "
                     f"{_fmt(r.get('num_timesteps_mean'), '.0f')} | {last} |")
    lines += ["", "## Trials", "", "| trial | status | env steps |", "|---|---|---|"]
    for t in trials:
        lines.append(f"| {t['key']} | {t['status']} | {t['metrics'].get('num_timesteps', '-')} |")
    return "\n".join(lines) + "\n"


def _csv_text(rows: list[dict], first: list[str]) -> str:
    keys = list(first)
    for r in rows:
        for k in r:
            if k not in keys and not k.endswith("_values"):
                keys.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in r.items()})
    return buf.getvalue()


def plot_summary(summary: list[dict], path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from quad_env.atomic import save_figure

    cases = _cases(summary)
    if not cases:
        return None
    ncol = min(3, len(cases))
    nrow = -(-len(cases) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
    colors = plt.get_cmap("tab10").colors
    for ax, (track, cond) in zip(axes.flat, cases):
        p = f"eval_{track}_{cond}_mse"
        for j, r in enumerate(summary):
            if f"{p}_mean" not in r:
                continue
            vals = np.array(r[f"{p}_values"], dtype=float)
            mean, sd = r[f"{p}_mean"], r[f"{p}_std"]
            ax.bar(j, mean if math.isfinite(mean) else 0.0, color=colors[j % len(colors)], alpha=0.6,
                   yerr=sd if math.isfinite(sd) else 0.0, capsize=3)
            ax.plot(np.full(vals.size, j), vals, "k.", ms=5)
        finite = [v for r in summary for v in r.get(f"{p}_values", []) if math.isfinite(v) and v > 0]
        if finite and max(finite) / min(finite) > 30:
            ax.set_yscale("log")
        ax.set_title(f"{track}, {cond}", fontsize=9)
        ax.set_xticks(range(len(summary)))
        ax.set_xticklabels([f"c{j}" for j in range(len(summary))], fontsize=8)
        ax.set_ylabel("position MSE (m^2)", fontsize=8)
    for ax in list(axes.flat)[len(cases):]:
        ax.axis("off")
    fig.suptitle("; ".join(f"c{j}: {r['config']}" for j, r in enumerate(summary))[:300], fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def write_summary(out: str | os.PathLike, spec: SweepSpec, plot: bool = True) -> dict:
    """``trials.csv``, ``summary.{md,csv,json,png}`` in ``out`` from its run folders (each file
    written atomically). Returns ``{"trials", "summary"}``."""
    from quad_env.atomic import write_json, write_text

    out = Path(out)
    trials = collect_trials(out)
    summary = summarize_trials(trials)
    flat_trials = [{"key": t["key"], "config": t["config"], "status": t["status"],
                    **{f"param:{k}": v for k, v in t["params"].items()}, **t["metrics"]} for t in trials]
    write_text(out / "trials.csv", _csv_text(flat_trials, ["key", "config", "status"]))
    write_text(out / "summary.csv", _csv_text(summary, ["config", "n_seeds", "n_not_done", "seeds"]))
    write_json(out / "summary.json", {"name": spec.name, "trials": trials, "summary": summary})
    write_text(out / "summary.md", format_summary_markdown(spec.name, trials, summary, spec.evaluate))
    if plot:
        plot_summary(summary, out / "summary.png")
    return {"trials": trials, "summary": summary}


# --------------------------------------------------------------------------------------------
# the driver
# --------------------------------------------------------------------------------------------
def _search_space(spec: SweepSpec) -> dict:
    from ray import tune

    space: dict[str, Any] = {k: tune.grid_search(list(v)) for k, v in spec.grid.items()}
    for k, dist in spec.search.items():
        kind, arg = next(iter(dist.items()))
        if kind == "choice":
            space[k] = tune.choice(list(arg))
        elif kind == "uniform":
            space[k] = tune.uniform(float(arg[0]), float(arg[1]))
        elif kind == "loguniform":
            space[k] = tune.loguniform(float(arg[0]), float(arg[1]))
        else:  # randint: both ends included
            space[k] = tune.randint(int(arg[0]), int(arg[1]) + 1)
    return space


def _tune_config(spec: SweepSpec, config_file: str | None = None):
    from ray import tune

    kw: dict[str, Any] = {"num_samples": int(spec.num_samples), "reuse_actors": True}
    if spec.max_concurrent:
        kw["max_concurrent_trials"] = int(spec.max_concurrent)
    if spec.metric:
        kw.update(metric=spec.metric, mode=spec.mode)
    if spec.search_alg == "optuna":
        try:
            from ray.tune.search.optuna import OptunaSearch
        except ImportError:
            raise SystemExit('search_alg optuna needs optuna: pip install -e ".[sweep]"') from None
        kw["search_alg"] = OptunaSearch(seed=int(spec.search_seed))
    else:
        from ray.tune.search.basic_variant import BasicVariantGenerator

        kw["search_alg"] = BasicVariantGenerator(random_state=int(spec.search_seed))
    if spec.scheduler:
        from ray.tune.schedulers import ASHAScheduler

        a = {k: int(float(v)) if k != "reduction_factor" else float(v)
             for k, v in (spec.scheduler["asha"] or {}).items()}
        a.setdefault("max_t", int(build_trial_config(spec.base, {}, "unused", config_file).timesteps))
        # ASHA's rungs in env steps; a trial that reaches max_t is not stopped there by ASHA
        # (stop_last_trials False): it ends by itself, after its final evaluation
        kw["scheduler"] = ASHAScheduler(time_attr="num_timesteps", stop_last_trials=False, **a)
    return tune.TuneConfig(**kw)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m train sweep", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="See train/sweep.py and docs/SWEEPS.md for the sweep file.")
    p.add_argument("--config", default=None, help="sweep YAML file (with --resume: default the folder's sweep.yml)")
    p.add_argument("--out", default=None, help="sweep folder (default runs/sweeps/<name>)")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="join the Ray cluster at ADDR (HOST:6379 of `ray start --head`, or auto); "
                        "default: a local Ray started for this command")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out: done trials are skipped, the others continue their checkpoints")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    p.add_argument("--ray-temp-dir", default=None, help="session folder of the local Ray (default /tmp/ray)")
    p.add_argument("--no-ship", action="store_true",
                   help="with --address: do not ship the project folder (every node has this checkout at the same path)")
    p.add_argument("--no-plot", action="store_true", help="skip summary.png")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import yaml

    from quad_env.atomic import write_text

    if args.config is None and not (args.resume and args.out):
        raise SystemExit("--config SWEEP.yml is needed (or --out DIR --resume to continue a sweep)")
    stored_path = Path(args.out) / "sweep.yml" if args.out else None
    if args.config is None:
        if not stored_path.exists():
            raise SystemExit(f"--resume: no sweep in {args.out} (no sweep.yml)")
        spec = load_spec(stored_path)
    else:
        spec = load_spec(args.config)
    out = Path(args.out or Path("runs") / "sweeps" / spec.name).resolve()
    stored_path = out / "sweep.yml"
    exp_dir = out / "tune"
    if stored_path.exists() and args.config is not None:
        stored = load_spec(stored_path).to_dict()
        if stored != spec.to_dict():
            diff = sorted(k for k in stored if stored[k] != spec.to_dict()[k])
            raise SystemExit(f"{out} holds another sweep ({', '.join(diff)} differ); use another --out")
    if not args.resume and ((out / "runs").exists() and any((out / "runs").iterdir())):
        raise SystemExit(f"{out} already holds this sweep's trials: pass --resume to continue it, "
                         f"or choose another --out")
    if args.resume and not stored_path.exists() and args.config is None:
        raise SystemExit(f"--resume: nothing to resume in {out}")

    config_text, config_path = None, None
    cf = _nested(spec.base).get("config_file")
    out.mkdir(parents=True, exist_ok=True)
    if cf is not None:  # relative to the working directory, else to the sweep file; kept in --out
        cfp = Path(cf)
        if not cfp.exists() and args.config is not None and (Path(args.config).parent / cf).exists():
            cfp = Path(args.config).parent / cf
        if args.resume and (out / "hyperparams.yml").exists():  # the file the sweep started with
            cfp = out / "hyperparams.yml"
        if not cfp.exists():
            raise SystemExit(f"base.config_file {cf!r} not found")
        config_text, config_path = cfp.read_text(encoding="utf-8"), str(out / "hyperparams.yml")
        write_text(out / "hyperparams.yml", config_text)
    write_text(stored_path, yaml.safe_dump(spec.to_dict(), sort_keys=False))

    from evaluate import cluster

    cluster.require_ray()
    # Metrics arrive in stages (training-time evaluations, then the final one): Tune must not
    # reject a result for lacking the metric that only a later stage reports.
    os.environ.setdefault("TUNE_DISABLE_STRICT_METRIC_CHECKING", "1")
    from ray import tune

    cpus = int(spec.cpus_per_trial)
    cluster.init_ray(args.address, num_cpus=args.num_cpus, temp_dir=args.ray_temp_dir,
                     ship=False if args.no_ship else None,
                     worker_env={"NUMBA_NUM_THREADS": str(cpus), "OMP_NUM_THREADS": str(cpus)})
    try:
        static = {"out": str(out), "base": spec.base, "config_text": config_text,
                  "evaluate": spec.evaluation(), "cpus_per_trial": cpus}
        trainable = tune.with_resources(tune.with_parameters(run_trial, sweep=static), {"cpu": cpus})
        tuner = None
        if args.resume and tune.Tuner.can_restore(str(exp_dir)):
            print(f"[sweep] resuming {exp_dir}", flush=True)
            try:
                tuner = tune.Tuner.restore(str(exp_dir), trainable, resume_unfinished=True,
                                           resume_errored=True)
            except Exception as e:  # noqa: BLE001 - e.g. a state file cut short by a kill
                print(f"[sweep] cannot restore Tune's state ({type(e).__name__}: {e})", flush=True)
        if tuner is None:
            if args.resume:
                print(f"[sweep] no usable Tune state in {exp_dir}: starting the trials again "
                      f"(each continues its run folder)", flush=True)
            tuner = tune.Tuner(trainable, param_space=_search_space(spec), tune_config=_tune_config(spec, config_path),
                               run_config=tune.RunConfig(
                                   name=exp_dir.name, storage_path=str(out),
                                   failure_config=tune.FailureConfig(max_failures=int(spec.max_failures)),
                                   verbose=1))
        grid = tuner.fit()
        errors = [r.error for r in grid if r.error is not None]
    finally:
        cluster.shutdown()
    res = write_summary(out, spec, plot=not args.no_plot)
    n_done = sum(t["status"] == "done" for t in res["trials"])
    print(f"[sweep] {n_done}/{len(res['trials'])} trials done; wrote {out}/summary.{{md,csv,json"
          f"{'' if args.no_plot else ',png'}}} and trials.csv", flush=True)
    for e in errors:
        print(f"[sweep] trial error: {e}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
