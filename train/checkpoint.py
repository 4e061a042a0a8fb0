"""Atomic training checkpoints: model, VecNormalize statistics, SAC replay buffer, step count.

Layout under ``OUT/checkpoints/``::

    step-000123456/     model.zip, vecnormalize.pkl, replay_buffer.pkl (off-policy), state.json
    latest.json         {"dir": "step-000123456", "num_timesteps": 123456, ...}

A checkpoint is written into a hidden temporary folder and renamed into place (atomic on one
filesystem); ``latest.json`` is replaced atomically afterwards, so a kill at any moment leaves
the previous checkpoint usable. Older checkpoints beyond ``keep`` are deleted.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["save_checkpoint", "latest_checkpoint", "write_json_atomic", "save_model_dir"]


def write_json_atomic(path: str | os.PathLike, data: Any) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=2, sort_keys=True, default=_default)
            fh.write("\n")
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _default(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    if callable(o):
        return getattr(o, "__qualname__", repr(o))
    return repr(o)


def _vecnormalize(env):
    from stable_baselines3.common.vec_env import VecNormalize, unwrap_vec_normalize

    return env if isinstance(env, VecNormalize) else unwrap_vec_normalize(env)


def save_model_dir(model, folder: str | os.PathLike, *, replay_buffer: bool = False,
                   extra: dict | None = None) -> Path:
    """Save ``model`` (+ its VecNormalize statistics, + replay buffer) into ``folder``
    atomically: written beside it, then renamed; an existing ``folder`` is replaced."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        model.save(tmp / "model.zip")
        vn = _vecnormalize(model.get_env()) if model.get_env() is not None else None
        if vn is not None:
            vn.save(tmp / "vecnormalize.pkl")
        if replay_buffer and getattr(model, "replay_buffer", None) is not None:
            model.save_replay_buffer(tmp / "replay_buffer.pkl")
        state = {"num_timesteps": int(model.num_timesteps), **(extra or {})}
        write_json_atomic(tmp / "state.json", state)
        old = None
        if folder.exists():
            old = folder.with_name(f".{folder.name}.old-{os.getpid()}")
            os.replace(folder, old)
        os.replace(tmp, folder)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def save_checkpoint(model, out: str | os.PathLike, *, reason: str = "periodic", keep: int = 2,
                    extra: dict | None = None) -> Path:
    """Write ``OUT/checkpoints/step-N`` and point ``latest.json`` at it."""
    root = Path(out) / "checkpoints"
    steps = int(model.num_timesteps)
    name = f"step-{steps:012d}"
    off_policy = hasattr(model, "replay_buffer")
    info = {"reason": reason, **(extra or {})}
    folder = save_model_dir(model, root / name, replay_buffer=off_policy, extra=info)
    write_json_atomic(root / "latest.json", {"dir": name, "num_timesteps": steps, "reason": reason})
    ckpts = sorted(p for p in root.glob("step-*") if p.is_dir())
    for p in ckpts[:-keep] if keep > 0 else []:
        if p.name != name:
            shutil.rmtree(p, ignore_errors=True)
    return folder


def latest_checkpoint(out: str | os.PathLike) -> Path | None:
    """The folder of the latest complete checkpoint under ``OUT/checkpoints``, or None."""
    root = Path(out) / "checkpoints"
    p = root / "latest.json"
    if p.exists():
        with open(p, encoding="utf-8") as fh:
            d = json.load(fh)
        folder = root / d["dir"]
        if (folder / "model.zip").exists() and (folder / "state.json").exists():
            return folder
    ckpts = sorted(q for q in root.glob("step-*") if (q / "state.json").exists())
    return ckpts[-1] if ckpts else None
