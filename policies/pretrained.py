"""Shipped trained policies: ``load_pretrained(name, env)``.

Each model in ``policies/pretrained/`` is two code-free files:

* ``NAME.safetensors``: the actor network's weights (``policies.mlp``), and
* ``NAME.json``: what it is (algorithm, training env, residual base, scale and gate), the
  network architecture with the weights' SHA-256 (``policy_network``), the observation
  normalization statistics (VecNormalize's mean, var, count, clip and epsilon), the command that
  trained it, wall time and training curve.

Loading reads JSON and safetensors only, and runs the network in numpy: it never executes code
from a model file and needs neither torch nor stable-baselines3. Training runs write the same
pair (``policy.safetensors``, ``policy.json``) into the run folder, its ``best/`` folder and
every checkpoint, which ``load_run`` reads.

A stable-baselines3 ``.zip`` (and a VecNormalize ``.pkl``) is a pickle: loading one can run
arbitrary code. ``load_sb3_zip`` loads a foreign one only with ``unsafe_allow_pickle=True``;
use it only on files you trust, and convert them once (``python -m train.export
--from-sb3-zip``).

Names: ``"ppo"`` (learned from scratch) and ``"residual-ppo"`` (a residual on the adaptive
controller); ``available()`` lists what is shipped. A name is a plain file stem (letters,
digits, ``.``, ``_``, ``-``); path separators and ``..`` are rejected.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["PRETRAINED_DIR", "available", "metadata", "load_pretrained", "LearnedPolicy",
           "ObsNormalizer", "load_run", "load_sb3_zip", "check_name", "UnsafeModelError"]

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"


class ObsNormalizer:
    """VecNormalize's observation transform, ``clip((obs - mean) / sqrt(var + eps), +-clip)``,
    from saved statistics (no environment needed)."""

    def __init__(self, mean, var, clip_obs: float = 10.0, epsilon: float = 1e-8,
                 count: float | None = None) -> None:
        self.mean = np.asarray(mean, dtype=np.float64)
        self.var = np.asarray(var, dtype=np.float64)
        if self.mean.ndim != 1 or self.mean.shape != self.var.shape:
            raise ValueError(f"normalization mean {self.mean.shape} and var {self.var.shape} must be "
                             "vectors of one length")
        if not (np.all(np.isfinite(self.mean)) and np.all(np.isfinite(self.var)) and np.all(self.var >= 0)):
            raise ValueError("normalization statistics must be finite with var >= 0")
        self.clip_obs = float(clip_obs)
        self.epsilon = float(epsilon)
        self.count = None if count is None else float(count)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = (np.asarray(obs, dtype=np.float64) - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(x, -self.clip_obs, self.clip_obs).astype(np.float32)

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "clip_obs": self.clip_obs,
                "epsilon": self.epsilon, "count": self.count}

    @classmethod
    def from_dict(cls, d: dict | None) -> "ObsNormalizer | None":
        if not d:
            return None
        return cls(d["mean"], d["var"], d.get("clip_obs", 10.0), d.get("epsilon", 1e-8), d.get("count"))

    @classmethod
    def from_vecnormalize(cls, vn) -> "ObsNormalizer | None":
        if vn is None or not getattr(vn, "norm_obs", False):
            return None
        return cls(vn.obs_rms.mean, vn.obs_rms.var, vn.clip_obs, vn.epsilon, vn.obs_rms.count)


class LearnedPolicy:
    """A policy learned from scratch, with the ``predict`` protocol (stateless: ``state`` is
    passed through). Observations are normalized with the training statistics, then
    ``model.predict`` (deterministic by default; ``model`` a ``policies.mlp.MLPPolicy`` or an
    SB3 model); actions are clipped to ``[-1, 1]``."""

    def __init__(self, model: Any, normalize=None, obs_dim: int | None = None,
                 obs_index: np.ndarray | None = None) -> None:
        self.model = model
        self.normalize = normalize
        self.obs_dim = obs_dim
        #: env observation columns the network reads (the layout it was trained on)
        self.obs_index = obs_index

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        if single:
            obs = obs[None]
        if self.obs_index is not None:
            obs = obs[:, self.obs_index]
        elif self.obs_dim is not None and obs.shape[1] != self.obs_dim:
            raise ValueError(f"observation width {obs.shape[1]} != the model's {self.obs_dim}")
        x = self.normalize(obs) if self.normalize is not None else obs
        a, _ = self.model.predict(x, deterministic=deterministic)
        a = np.clip(np.asarray(a, dtype=np.float32).reshape(obs.shape[0], -1), -1.0, 1.0)
        return (a[0] if single else a), state


class UnsafeModelError(ValueError):
    """A model file in a format that can run code when loaded (pickle), refused."""


_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")

#: the files of a model in the safe format, beside each other: NAME + these suffixes
WEIGHTS_SUFFIX = ".safetensors"
META_SUFFIX = ".json"


def check_name(name) -> str:
    """``name`` if it is a plain model name (letters, digits, ``.``, ``_``, ``-``; no path
    separator, no ``..``), else ``ValueError``."""
    if not isinstance(name, str) or not _NAME.fullmatch(name) or ".." in name:
        raise ValueError(f"model name must be a plain name (letters, digits, '.', '_', '-'; no path "
                         f"separators or '..'), got {name!r}")
    return name


def available(folder: str | Path | None = None) -> list[str]:
    """Names of the models in ``folder`` (default the shipped ones): those with both
    ``NAME.safetensors`` and ``NAME.json``."""
    d = Path(folder) if folder else PRETRAINED_DIR
    return sorted(p.name[:-len(WEIGHTS_SUFFIX)] for p in d.glob(f"*{WEIGHTS_SUFFIX}")
                  if (d / (p.name[:-len(WEIGHTS_SUFFIX)] + META_SUFFIX)).exists()
                  and _NAME.fullmatch(p.name[:-len(WEIGHTS_SUFFIX)]))


def _read_json(path: Path) -> dict:
    try:
        with open(path, encoding="utf-8") as fh:
            d = json.load(fh)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(d, dict):
        raise ValueError(f"{path}: expected a JSON object")
    return d


def _pickle_hint(path: Path) -> str:
    return (f"{path} is a stable-baselines3 zip / pickle: loading one can run code from the file, "
            "so it is refused. If you trust it, convert it once with `python -m train.export "
            "--from-sb3-zip FILE.zip NAME --unsafe-allow-pickle` (or load it with "
            "policies.pretrained.load_sb3_zip(..., unsafe_allow_pickle=True))")


def metadata(name: str, folder: str | Path | None = None) -> dict:
    """The ``NAME.json`` record of a model (the shipped ones by default)."""
    check_name(name)
    d = Path(folder) if folder else PRETRAINED_DIR
    p = d / f"{name}{META_SUFFIX}"
    if not (d / f"{name}{WEIGHTS_SUFFIX}").exists():
        if (d / f"{name}.zip").exists():
            raise UnsafeModelError(_pickle_hint(d / f"{name}.zip"))
        raise KeyError(f"no pretrained model {name!r} in {d}; available: {', '.join(available(d)) or 'none'}")
    if not p.exists():
        raise KeyError(f"pretrained model {name!r} in {d} has weights but no {name}{META_SUFFIX}")
    return _read_json(p)


def _env_attr(env, name: str):
    """``env.name`` (or ``env.unwrapped.name``), or an SB3 VecEnv's ``get_attr(name)[0]``."""
    for e in (env, getattr(env, "unwrapped", None)):
        if e is not None and hasattr(e, name):
            return getattr(e, name)
    get_attr = getattr(env, "get_attr", None)
    if get_attr is not None:
        try:
            return get_attr(name)[0]
        except Exception:  # noqa: BLE001 - attribute absent
            return None
    return None


def _single_obs_dim(env) -> int | None:
    space = getattr(env, "single_observation_space", None) or getattr(env, "observation_space", None)
    return None if space is None else int(space.shape[-1])


def trained_layout(meta: dict) -> list[tuple[str, int]] | None:
    """(name, size) of the observation entries a model was trained on: its record
    (``obs_layout``), or for a model that predates it and read the base record (its width)
    that record; None when unknown."""
    from quad_env import records

    if meta.get("obs_layout"):
        return [(str(n), int(k)) for n, k in meta["obs_layout"]]
    if meta.get("env_obs_dim") == records.OBS_DIM:
        return records.layout_fields(records.OBS_LAYOUT)
    return None


def _obs_index(meta: dict, env, name: str) -> np.ndarray | None:
    """Columns of ``env``'s observation that give the model's layout (None: the same)."""
    from quad_env import records

    layout = _env_attr(env, "obs_layout")
    want = trained_layout(meta)
    if layout is None or want is None:
        dim = _single_obs_dim(env)
        if meta.get("env_obs_dim") and dim and dim != meta["env_obs_dim"]:
            raise ValueError(f"pretrained model {name!r} expects {meta['env_obs_dim']} "
                             f"observation entries from the env, this env has {dim}")
        return None
    if records.layout_fields(layout) == want:
        return None
    for n, k in want:
        if n not in layout or layout[n].stop - layout[n].start != k:
            raise ValueError(f"pretrained model {name!r} was trained on observation entry "
                             f"{n!r} ({k} floats), which this env does not produce "
                             f"(its entries: {', '.join(n for n, _ in records.layout_fields(layout))})")
    return records.select_indices(layout, [n for n, _ in want])


def _compose(meta: dict, model, env, normalize, name: str = "model"):
    residual = meta.get("residual")
    index = _obs_index(meta, env, name)
    if residual:
        from policies.residual import ResidualPolicy, make_base

        base = make_base(residual, env)
        pol = ResidualPolicy(base, model, scale=meta.get("residual_scale", 0.1),
                              include_estimates=bool(meta.get("include_estimates", False)),
                              nominal=_env_attr(env, "nominal_params"), normalize=normalize,
                              gate=meta.get("residual_gate"),
                              level=meta.get("residual_level") or "action",
                              smoothing=float(meta.get("residual_smoothing") or 0.0),
                              ctrl_dt=_env_attr(env, "ctrl_dt"),
                              obs_layout=_env_attr(env, "obs_layout"))
        pol.obs_index = index
        return pol
    return LearnedPolicy(model, normalize, obs_dim=meta.get("env_obs_dim"), obs_index=index)


def _check_env(meta: dict, env, name: str) -> None:
    want = meta.get("action_type")
    have = _env_attr(env, "action_type")
    if want and have and want != have:
        raise ValueError(f"pretrained model {name!r} was trained with action_type {want!r}; "
                         f"this env has {have!r}")
    _obs_index(meta, env, name)  # the env can produce the layout the model was trained on


def _load_safe(folder: Path, name: str, meta: dict, env):
    from policies.mlp import MLPPolicy

    spec = meta.get("policy_network")
    if not isinstance(spec, dict):
        raise ValueError(f"{folder / (name + META_SUFFIX)} has no 'policy_network' record")
    model = MLPPolicy.from_files(folder / f"{name}{WEIGHTS_SUFFIX}", spec)
    norm = ObsNormalizer.from_dict(meta.get("obs_normalization"))
    if norm is not None and norm.mean.shape != (model.obs_dim,):
        raise ValueError(f"{name}: normalization statistics of length {norm.mean.shape[0]}, the "
                         f"network takes {model.obs_dim} inputs")
    return _compose(meta, model, env, norm, name)


def load_pretrained(name: str, env, *, folder: str | Path | None = None, device: str = "cpu"):
    """A ``predict``-protocol policy for ``env`` (single or vector) from a model in the safe
    format (``NAME.safetensors`` + ``NAME.json``).

    Args:
        name: ``"ppo"``, ``"residual-ppo"`` (or whatever ``available()`` lists); a plain name.
        env: the env it will act in; its action type and observation width are checked, and a
            residual model's base controller is built for it (``policies.make``).
        folder: another folder of models (default ``policies/pretrained``).
        device: kept for compatibility; the network runs in numpy on the CPU.

    Raises:
        ValueError: a name with path separators or ``..``; env incompatible with the model;
            damaged files (weights not matching their recorded SHA-256 or architecture).
        UnsafeModelError (a ValueError): only an SB3 ``NAME.zip`` is there (see
            ``load_sb3_zip``). KeyError: unknown name.
    """
    meta = metadata(name, folder)
    _check_env(meta, env, name)
    d = Path(folder) if folder else PRETRAINED_DIR
    return _load_safe(d, name, meta, env)


def load_run(run_dir: str | Path, env, *, best: bool = False, device: str = "cpu",
             unsafe_allow_pickle: bool = False):
    """A ``predict``-protocol policy from a training run folder (``python -m train --out``):
    its final ``policy.safetensors`` + ``policy.json``, or with ``best`` those of its ``best/``
    folder (lowest MSE on the first evaluation track) when there is one.

    A run folder written before the safe format has only ``model.zip`` and
    ``vecnormalize.pkl`` (pickles): refused unless ``unsafe_allow_pickle=True`` (UNSAFE: a
    crafted file runs code; only for run folders you wrote yourself)."""
    import yaml

    run = Path(run_dir)
    if not (run / "config.yml").exists():
        raise FileNotFoundError(f"{run} is not a training run folder (no config.yml)")
    with open(run / "config.yml", encoding="utf-8") as fh:
        cfg = yaml.safe_load(fh)
    folder = run / "best" if best and (run / "best" / f"policy{WEIGHTS_SUFFIX}").exists() else run
    meta = {"residual": cfg.get("residual"), "residual_scale": cfg.get("residual_scale", 0.1),
            "include_estimates": cfg.get("include_estimates", False),
            "residual_gate": cfg.get("residual_gate"),
            "residual_level": cfg.get("residual_level", "action"),
            "residual_smoothing": cfg.get("residual_smoothing", 0.0)}
    if (folder / f"policy{WEIGHTS_SUFFIX}").exists():
        meta = {**meta, **_read_json(folder / f"policy{META_SUFFIX}")}
        _check_env(meta, env, str(folder))
        return _load_safe(folder, "policy", meta, env)
    if best and (run / "best" / "model.zip").exists():
        folder = run / "best"
    if not (folder / "model.zip").exists():
        raise FileNotFoundError(f"{folder}: no policy{WEIGHTS_SUFFIX} (nor model.zip)")
    if not unsafe_allow_pickle:
        raise UnsafeModelError(_pickle_hint(folder / "model.zip"))
    vn = folder / "vecnormalize.pkl"
    return load_sb3_zip(folder / "model.zip", env, meta={**meta, "algo": cfg["algo"]},
                        vecnormalize=vn if vn.exists() else None, device=device,
                        unsafe_allow_pickle=True)


def load_sb3_zip(path: str | Path, env, *, meta: dict | None = None, vecnormalize=None,
                 device: str = "cpu", unsafe_allow_pickle: bool = False):
    """UNSAFE: a policy from a stable-baselines3 ``.zip`` (and, optionally, a VecNormalize
    ``.pkl`` for the observation statistics). Both are pickles, and unpickling a crafted file
    runs arbitrary code, so this refuses unless ``unsafe_allow_pickle=True``; pass it only for
    files you trust. Needs torch and stable-baselines3 (the ``train`` extra).

    ``meta``: the model's description as in ``NAME.json`` (``algo``, ``residual``,
    ``residual_scale``, ``include_estimates``, ``residual_gate``, ``obs_normalization``);
    ``algo`` defaults to ``"ppo"``."""
    path = Path(path)
    if not unsafe_allow_pickle:
        raise UnsafeModelError(_pickle_hint(path))
    try:
        import stable_baselines3 as sb3
    except ImportError as e:  # pragma: no cover - depends on the install
        raise ImportError("loading an SB3 zip needs torch and stable-baselines3: "
                          "pip install 'quad_env[train]'") from e
    meta = dict(meta or {})
    algo = str(meta.get("algo", "ppo")).lower()
    Algo = {"ppo": sb3.PPO, "sac": sb3.SAC}[algo]
    model = Algo.load(path, device=device)
    normalize = ObsNormalizer.from_dict(meta.get("obs_normalization"))
    if vecnormalize is not None:
        import pickle

        with open(vecnormalize, "rb") as fh:
            normalize = ObsNormalizer.from_vecnormalize(pickle.load(fh))  # noqa: S301 (opted in)
    return _compose(meta, model, env, normalize)
