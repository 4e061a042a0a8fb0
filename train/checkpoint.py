"""Atomic, checksummed training checkpoints: model, VecNormalize statistics, SAC replay buffer,
step count, and the policy in the code-free format.

Layout under ``OUT/checkpoints/``::

    step-000123456/     model.zip, vecnormalize.pkl + vecnormalize.json, replay_buffer.pkl
                        (off-policy), state.json, policy.safetensors + policy.json (the actor,
                        for load_run / export),
                        manifest.json (size and SHA-256 of every other file)
    latest.json         {"dir": "step-000123456", "num_timesteps": 123456, ...}

A checkpoint is written into a hidden temporary folder and renamed into place (atomic on one
filesystem); ``latest.json`` is replaced atomically afterwards, so a kill at any moment leaves
the previous checkpoint usable. Older checkpoints beyond ``keep`` are deleted.

Damage (a truncated or missing file, a disk error, a hand edit) is caught by the manifest:
``find_checkpoint`` checks the folder ``latest.json`` names, then every other ``step-*``
folder, newest first, and returns the newest intact one with the reasons the newer ones were
skipped (a damaged or unreadable ``latest.json`` only costs the pointer). The manifest detects
damage, not tampering; ``--resume`` does not unpickle anything: it builds the model from the
run's config and reads the network and optimizer tensors of ``model.zip`` with torch's
``weights_only`` loader (SB3's ``set_parameters``: its pickled ``data`` entry is never read) and
the normalization statistics from ``vecnormalize.json``. The pickles (the zip's ``data``,
``vecnormalize.pkl``, SAC's ``replay_buffer.pkl``) are read only with ``--unsafe-allow-pickle``:
a checkpoint written before ``vecnormalize.json`` existed, and SAC's replay buffer (without it
SAC resumes with an empty buffer, said in a message).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from quad_env.atomic import json_default, write_json

__all__ = ["save_checkpoint", "latest_checkpoint", "find_checkpoint", "verify_folder",
           "write_manifest", "write_json_atomic", "save_model_dir", "MANIFEST",
           "vecnormalize_state", "restore_vecnormalize"]

#: name of the per-folder manifest
MANIFEST = "manifest.json"


def write_json_atomic(path: str | os.PathLike, data: Any) -> Path:
    """``quad_env.atomic.write_json`` with this package's lenient encoder (``_default``: a
    config may hold a callable or another object, written as its name or ``repr``)."""
    return write_json(path, data, default=_default)


def _default(o):
    try:
        return json_default(o)  # numpy, paths
    except TypeError:
        return getattr(o, "__qualname__", repr(o)) if callable(o) else repr(o)


def vecnormalize_state(vn) -> dict:
    """The running statistics of an SB3 ``VecNormalize`` as plain numbers (what
    ``restore_vecnormalize`` needs to continue it; no pickle)."""
    def rms(r):
        return {"mean": np.asarray(r.mean).tolist(), "var": np.asarray(r.var).tolist(),
                "count": float(r.count)}

    return {"obs_rms": rms(vn.obs_rms), "ret_rms": rms(vn.ret_rms),
            "returns": np.asarray(vn.returns).tolist()}


def restore_vecnormalize(vn, state: dict) -> None:
    """Put ``vecnormalize_state``'s statistics back into ``vn`` (shapes checked)."""
    for name in ("obs_rms", "ret_rms"):
        r, d = getattr(vn, name), state[name]
        mean, var = np.asarray(d["mean"], np.float64), np.asarray(d["var"], np.float64)
        if mean.shape != np.shape(r.mean) or var.shape != np.shape(r.var):
            raise ValueError(f"vecnormalize.json: {name} of shape {mean.shape}, the env has "
                             f"{np.shape(r.mean)}")
        r.mean, r.var, r.count = mean, var, float(d["count"])
    returns = np.asarray(state["returns"], np.float64)
    if returns.shape == np.shape(vn.returns):
        vn.returns = returns


def _vecnormalize(env):
    from stable_baselines3.common.vec_env import VecNormalize, unwrap_vec_normalize

    return env if isinstance(env, VecNormalize) else unwrap_vec_normalize(env)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_manifest(folder: str | os.PathLike) -> Path:
    """``folder/manifest.json``: size and SHA-256 of every (non-hidden) file in ``folder``."""
    folder = Path(folder)
    files = {}
    for p in sorted(folder.iterdir()):
        if p.is_file() and not p.name.startswith(".") and p.name != MANIFEST:
            files[p.name] = {"size": p.stat().st_size, "sha256": _sha256(p)}
    return write_json_atomic(folder / MANIFEST, {"files": files})


def verify_folder(folder: str | os.PathLike, required=("model.zip", "state.json")) -> str | None:
    """None if ``folder`` is an intact checkpoint (its manifest parses, every file it lists
    exists with that size and SHA-256, ``required`` files are listed and ``state.json`` parses),
    else the first problem found, in words."""
    folder = Path(folder)
    m = folder / MANIFEST
    if not m.exists():
        return f"{MANIFEST} missing"
    try:
        files = json.loads(m.read_text(encoding="utf-8"))["files"]
    except (ValueError, KeyError, TypeError, OSError) as e:
        return f"{MANIFEST} unreadable ({type(e).__name__})"
    for name in required:
        if name not in files:
            return f"{name} not in {MANIFEST}"
    for name, rec in files.items():
        p = folder / name
        if not p.is_file():
            return f"{name} missing"
        size = p.stat().st_size
        if size != rec.get("size"):
            return f"{name} has {size} bytes, {rec.get('size')} expected (truncated?)"
        if _sha256(p) != rec.get("sha256"):
            return f"{name} SHA-256 mismatch"
    try:
        json.loads((folder / "state.json").read_text(encoding="utf-8"))["num_timesteps"]
    except (ValueError, KeyError, TypeError, OSError) as e:
        return f"state.json unreadable ({type(e).__name__})"
    return None


_WARNED: set = set()


def _warn_once(message: str) -> None:
    if message not in _WARNED:
        _WARNED.add(message)
        print(message, flush=True)


def _legacy_intact(folder: Path) -> bool:
    """A checkpoint written before manifests: model.zip present and non-empty, state.json parses."""
    try:
        json.loads((folder / "state.json").read_text(encoding="utf-8"))["num_timesteps"]
        return (folder / "model.zip").stat().st_size > 0
    except (ValueError, KeyError, TypeError, OSError):
        return False


def save_model_dir(model, folder: str | os.PathLike, *, replay_buffer: bool = False,
                   extra: dict | None = None, policy_meta: dict | None = None) -> Path:
    """Save ``model`` (+ its VecNormalize statistics, + replay buffer, + the policy in the safe
    format with ``policy_meta``, + the manifest) into ``folder`` atomically: written beside it,
    then renamed; an existing ``folder`` is replaced."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        model.save(tmp / "model.zip")
        vn = _vecnormalize(model.get_env()) if model.get_env() is not None else None
        if vn is not None:
            vn.save(tmp / "vecnormalize.pkl")
            write_json_atomic(tmp / "vecnormalize.json", vecnormalize_state(vn))
        if replay_buffer and getattr(model, "replay_buffer", None) is not None:
            model.save_replay_buffer(tmp / "replay_buffer.pkl")
        state = {"num_timesteps": int(model.num_timesteps), **(extra or {})}
        write_json_atomic(tmp / "state.json", state)
        from train.export import write_policy

        try:
            write_policy(model, tmp, meta=policy_meta, vecnormalize=vn)
        except ValueError as e:  # an architecture the safe format does not cover: still checkpoint
            _warn_once(f"[train] no policy.safetensors in checkpoints: {e}")
        write_manifest(tmp)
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
                    extra: dict | None = None, policy_meta: dict | None = None) -> Path:
    """Write ``OUT/checkpoints/step-N`` and point ``latest.json`` at it."""
    root = Path(out) / "checkpoints"
    steps = int(model.num_timesteps)
    name = f"step-{steps:012d}"
    off_policy = hasattr(model, "replay_buffer")
    info = {"reason": reason, **(extra or {})}
    folder = save_model_dir(model, root / name, replay_buffer=off_policy, extra=info,
                            policy_meta=policy_meta)
    write_json_atomic(root / "latest.json", {"dir": name, "num_timesteps": steps, "reason": reason})
    ckpts = sorted(p for p in root.glob("step-*") if p.is_dir())
    for p in ckpts[:-keep] if keep > 0 else []:
        if p.name != name:
            shutil.rmtree(p, ignore_errors=True)
    return folder


def find_checkpoint(out: str | os.PathLike) -> tuple[Path | None, list[str]]:
    """The newest intact checkpoint folder under ``OUT/checkpoints`` (``latest.json``'s first,
    then the other ``step-*`` folders, newest first) and, for each newer one skipped, a line
    ``"step-N: reason"`` (``"latest.json: reason"`` when the pointer itself is damaged). A
    folder written before manifests existed is accepted when its model.zip and state.json
    are there, with a note that it was not verified."""
    root = Path(out) / "checkpoints"
    skipped: list[str] = []
    order: list[Path] = []
    p = root / "latest.json"
    if p.exists():
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
            name = str(d["dir"])
            if not name.startswith("step-") or "/" in name or ".." in name:
                raise ValueError(name)
            order.append(root / name)
        except (ValueError, KeyError, TypeError, OSError) as e:
            skipped.append(f"latest.json: unreadable ({type(e).__name__})")
    for q in sorted((q for q in root.glob("step-*") if q.is_dir()), reverse=True):
        if q not in order:
            order.append(q)
    for folder in order:
        problem = verify_folder(folder) if folder.is_dir() else "folder missing"
        if problem is None:
            return folder, skipped
        if problem == f"{MANIFEST} missing" and _legacy_intact(folder):
            skipped.append(f"{folder.name}: written before manifests, not verified")
            return folder, skipped
        skipped.append(f"{folder.name}: {problem}")
    return None, skipped


def latest_checkpoint(out: str | os.PathLike) -> Path | None:
    """The folder of the newest intact checkpoint under ``OUT/checkpoints``, or None
    (``find_checkpoint`` says why the newer ones were skipped)."""
    return find_checkpoint(out)[0]
