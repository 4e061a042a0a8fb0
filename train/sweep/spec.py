"""The sweep file of ``python -m train sweep``: ``SweepSpec`` and ``load_spec`` (keys, grid,
search distributions, evaluation), and the dotted training keys (``canonical_key``)."""

from __future__ import annotations

import copy
import dataclasses
import os
from dataclasses import dataclass, field
from typing import Any

#: Training keys with a nested mapping (``hp.NAME``, ``env_kwargs.A.B``).
_DICT_FIELDS = ("hyperparams", "env_kwargs", "eval_env_kwargs")
_ALIASES = {"env": "env_id", "config": "config_file", "hp": "hyperparams"}
#: Training keys that are not ``TrainConfig`` fields: ``entry`` (the hyperparameter file's key, as
#: ``python -m train --entry``) and ``variant`` (a mapping of training keys set together, so that
#: a grid over variants pairs keys instead of crossing them, e.g. an entry with its ``residual``).
_EXTRA_KEYS = ("entry", "variant")
#: TrainConfig fields a sweep does not set (the sweep decides them).
_NOT_SWEPT = ("out", "progress_bar")
#: Fields that may differ between a run folder's config and the trial's (they do not change results).
_RUNTIME_FIELDS = ("progress_bar", "verbose", "threads", "numba_threads", "update_threads", "device",
                   "max_wall_time", "config_file", "out")
_INT_FIELDS = ("timesteps", "n_envs", "seed", "eval_freq", "checkpoint_freq", "eval_episodes",
               "validation_episodes", "normalize_freeze", "threads", "numba_threads",
               "update_threads")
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
    if head in _EXTRA_KEYS:
        if len(parts) > 1:
            raise ValueError(f"training key {key!r}: {head} takes no dotted sub-key")
        return (head,)
    fields = ({f.name for f in dataclasses.fields(TrainConfig)} - set(_NOT_SWEPT)) | set(_EXTRA_KEYS)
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
        if path == ("variant",):
            if not (isinstance(v, dict) and v) or any(canonical_key(x) == ("variant",) for x in v):
                raise ValueError(f"variant expects a non-empty mapping of training keys (no variant "
                                 f"inside), got {v!r}")
            out = _deep_merge(out, _nested(v))
        elif len(path) == 1 and path[0] in _DICT_FIELDS:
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
        for v in values:
            _nested({k: v})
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

