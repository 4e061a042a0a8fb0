"""Ship a trained model in the code-free format: ``python -m train.export RUN_DIR NAME [--best] [--dest DIR]``.

Writes ``DIR/NAME.safetensors`` (the actor network's weights, ``policies.mlp``) and
``DIR/NAME.json`` (default ``DIR`` = ``policies/pretrained``): algorithm, env id and kwargs,
residual base/scale/gate/estimates, the env's action type and observation width, the network
architecture with the weights' SHA-256, the observation-normalization statistics (VecNormalize's
mean, var, count, clip, epsilon) and the command, step count, wall time and training curve of the
run. Neither file holds code: ``policies.load_pretrained(NAME, env)`` reads them with JSON and
safetensors only (no pickle) and runs the network in numpy.

The run folder's own ``policy.safetensors`` / ``policy.json`` (written by ``python -m train`` at
every checkpoint, best model and the end of training) are the source; ``model.zip`` and
``vecnormalize.pkl`` are not read.

Converting a stable-baselines3 zip (a pickle: loading it can run code, so only for files you
trust, and only with the explicit flag)::

    python -m train.export --from-sb3-zip MODEL.zip NAME --unsafe-allow-pickle \\
        [--vecnormalize VECNORMALIZE.pkl] [--meta OLD.json] [--dest DIR]
    python -m train.export RUN_DIR NAME --unsafe-allow-pickle   # an old run folder (model.zip only)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from quad_env.atomic import copy_file
from train.checkpoint import write_json_atomic

__all__ = ["export", "main", "mlp_from_sb3", "write_policy", "convert_sb3_zip"]


# --------------------------------------------------------------------------------------------
# SB3 model (in memory) -> policies.mlp.MLPPolicy
# --------------------------------------------------------------------------------------------
def _activation_name(module) -> str:
    import torch.nn as nn

    if isinstance(module, nn.Tanh):
        return "tanh"
    if isinstance(module, nn.ReLU):
        return "relu"
    if isinstance(module, nn.ELU) and float(module.alpha) == 1.0:
        return "elu"
    if isinstance(module, nn.Identity):
        return "identity"
    raise ValueError(f"activation {module!r} cannot be exported (supported: Tanh, ReLU, ELU(1), Identity)")


def _mlp_layers(seq) -> tuple[list, str]:
    import torch.nn as nn

    layers, acts = [], set()
    for m in seq:
        if isinstance(m, nn.Linear):
            layers.append((m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()))
        else:
            acts.add(_activation_name(m))
    if len(acts) > 1:
        raise ValueError(f"mixed activations {sorted(acts)} cannot be exported")
    return layers, (acts.pop() if acts else "identity")


def mlp_from_sb3(model):
    """The actor network of an SB3 PPO or SAC ``MlpPolicy`` as a ``policies.mlp.MLPPolicy``
    (same deterministic actions as ``model.predict``)."""
    import numpy as np
    import stable_baselines3 as sb3
    from stable_baselines3.common.torch_layers import FlattenExtractor

    from policies.mlp import MLPPolicy
    from train.policies import DropSlice

    def dropped(fx):  # the slice an asymmetric actor drops (None: it reads everything)
        return (fx.start, fx.stop) if isinstance(fx, DropSlice) else None

    space = model.action_space
    low, high = np.asarray(space.low, np.float32), np.asarray(space.high, np.float32)
    pol = model.policy
    if getattr(pol, "use_sde", False):
        raise ValueError("policies with gSDE cannot be exported")
    if isinstance(model, sb3.PPO):
        fx = pol.pi_features_extractor
        if not isinstance(fx, (FlattenExtractor, DropSlice)) or pol.squash_output:
            raise ValueError("only PPO MlpPolicy / AsymmetricMlpPolicy (flatten features, no "
                             "squashing) can be exported")
        hidden, act = _mlp_layers(pol.mlp_extractor.policy_net)
        mean = (pol.action_net.weight.detach().cpu().numpy(), pol.action_net.bias.detach().cpu().numpy())
        log_std = pol.log_std.detach().cpu().numpy()
        return MLPPolicy(hidden, mean, act, "gaussian", low, high, log_std=log_std,
                         drop=dropped(fx))
    if isinstance(model, sb3.SAC):
        actor = pol.actor
        fx = actor.features_extractor
        if not isinstance(fx, (FlattenExtractor, DropSlice)):
            raise ValueError("only SAC MlpPolicy / AsymmetricMlpPolicy (flatten features) can "
                             "be exported")
        hidden, act = _mlp_layers(actor.latent_pi)
        mean = (actor.mu.weight.detach().cpu().numpy(), actor.mu.bias.detach().cpu().numpy())
        log_std = (actor.log_std.weight.detach().cpu().numpy(), actor.log_std.bias.detach().cpu().numpy())
        return MLPPolicy(hidden, mean, act, "squashed-gaussian", low, high, log_std=log_std,
                         drop=dropped(fx))
    raise ValueError(f"cannot export {type(model).__name__} (PPO and SAC only)")


def write_policy(model, folder: str | Path, *, name: str = "policy", meta: dict | None = None,
                 vecnormalize=None) -> Path:
    """Write ``folder/NAME.safetensors`` and ``folder/NAME.json`` (``meta`` + the architecture +
    the observation statistics of ``vecnormalize``, an SB3 ``VecNormalize`` or None); each file
    atomically. Returns the JSON path."""
    from policies.pretrained import ObsNormalizer, check_name

    check_name(name)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    net = mlp_from_sb3(model)
    spec = net.save(folder / f"{name}.safetensors")
    norm = ObsNormalizer.from_vecnormalize(vecnormalize)
    record = {**(meta or {}), "policy_network": spec,
              "obs_normalization": norm.to_dict() if norm is not None else None}
    return write_json_atomic(folder / f"{name}.json", record)


def policy_meta(cfg) -> dict:
    """What ``load_run`` / ``load_pretrained`` need from a run's ``TrainConfig``, with the
    action type and observation width of its training env (checked when loading)."""
    action_type, obs_dim, obs_layout = _env_facts(cfg)
    return {"algo": cfg.algo, "env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs,
            "residual": cfg.residual, "residual_scale": cfg.residual_scale,
            "include_estimates": cfg.include_estimates, "residual_gate": cfg.residual_gate,
            "residual_level": cfg.residual_level, "residual_smoothing": cfg.residual_smoothing,
            "eval_env_kwargs": cfg.policy_env_kwargs(), "action_type": action_type,
            "env_obs_dim": obs_dim, "obs_layout": obs_layout, "seed": cfg.seed}


# --------------------------------------------------------------------------------------------
# run folder -> shipped files
# --------------------------------------------------------------------------------------------
def _env_facts(cfg) -> tuple[str | None, int, list | None]:
    """Action type, observation width and layout ((name, size) entries) of the training env."""
    from quad_env import records
    from train.envs import make_single

    env = make_single(cfg.env_id, cfg.env_kwargs)
    try:
        layout = getattr(env.unwrapped, "obs_layout", None)
        return (getattr(env.unwrapped, "action_type", None), int(env.observation_space.shape[0]),
                None if layout is None else [list(f) for f in records.layout_fields(layout)])
    finally:
        env.close()


def export(run_dir: str | Path, name: str, *, dest: str | Path | None = None, best: bool = False,
           extra: dict | None = None, unsafe_allow_pickle: bool = False) -> Path:
    """Ship ``run_dir``'s final (or, with ``best``, its ``best/``) policy as
    ``dest/NAME.safetensors`` + ``dest/NAME.json``; returns the weights path. A run folder
    without ``policy.safetensors`` (written before the safe format) is converted from its
    ``model.zip`` only with ``unsafe_allow_pickle=True``."""
    from policies.pretrained import PRETRAINED_DIR, UnsafeModelError, check_name
    from train.run import read_config

    check_name(name)
    run = Path(run_dir)
    cfg = read_config(run)
    src = run / "best" if best and ((run / "best" / "policy.safetensors").exists()
                                    or (run / "best" / "model.zip").exists()) else run
    dest = Path(dest) if dest else PRETRAINED_DIR
    dest.mkdir(parents=True, exist_ok=True)
    with open(run / "run.json", encoding="utf-8") as fh:
        summary = json.load(fh)
    if not (src / "policy.safetensors").exists():
        if not (src / "model.zip").exists():
            raise FileNotFoundError(f"{src}: no policy.safetensors (nor model.zip) to export")
        if not unsafe_allow_pickle:
            raise UnsafeModelError(f"{src} has only model.zip (a pickle: loading it can run code); "
                                   "pass --unsafe-allow-pickle to convert it if you wrote it yourself")
        _convert_into(src / "model.zip", src, "policy", policy_meta(cfg),
                      src / "vecnormalize.pkl" if (src / "vecnormalize.pkl").exists() else None)
    with open(src / "policy.json", encoding="utf-8") as fh:
        record = json.load(fh)
    best_state = {}
    if (src / "state.json").exists() and src != run:
        with open(src / "state.json", encoding="utf-8") as fh:
            best_state = json.load(fh)
    command, sweep = summary.get("command"), None
    if (run / "sweep_trial.json").exists() and (run.parents[1] / "sweep.yml").exists():
        # a sweep trial: the equivalent python -m train command, and where it came from
        from train.sweep.spec import load_spec
        from train.sweep.trial import train_command

        trial = json.loads((run / "sweep_trial.json").read_text(encoding="utf-8"))
        spec = load_spec(run.parents[1] / "sweep.yml")
        command = train_command(spec.base, trial["params"], int(spec.cpus_per_trial)) or command
        sweep = {"name": spec.name, "trial": trial["key"], "params": trial["params"]}
    meta = {
        "name": name,
        **policy_meta(cfg),
        **({"sweep": sweep} if sweep else {}),
        "source": "best" if src != run else "final",
        "source_num_timesteps": best_state.get("num_timesteps", summary.get("num_timesteps")),
        "command": command,
        "num_timesteps": summary.get("num_timesteps"),
        "wall_time": summary.get("wall_time"),
        "training_curve": summary.get("history", []),
        "versions": summary.get("versions"),
        "threads": summary.get("threads"),  # the run's torch / numba split (train.callbacks)
        "policy_network": record["policy_network"],
        "obs_normalization": record.get("obs_normalization"),
        **(extra or {}),
    }
    copy_file(src / "policy.safetensors", dest / f"{name}.safetensors")
    write_json_atomic(dest / f"{name}.json", meta)
    print(f"[export] {src / 'policy.safetensors'} -> {dest / (name + '.safetensors')} (+ {name}.json)")
    return dest / f"{name}.safetensors"


def _convert_into(zip_path: Path, dest: Path, name: str, meta: dict, vecnormalize: Path | None) -> Path:
    import pickle

    import stable_baselines3 as sb3

    algo = str(meta.get("algo", "ppo")).lower()
    model = {"ppo": sb3.PPO, "sac": sb3.SAC}[algo].load(zip_path, device="cpu")
    vn = None
    if vecnormalize is not None:
        with open(vecnormalize, "rb") as fh:
            vn = pickle.load(fh)  # noqa: S301 (the caller opted in: unsafe_allow_pickle)
    record = dict(meta)
    if vn is None and record.get("obs_normalization"):
        # statistics already in the old JSON: keep them
        path = write_policy(model, dest, name=name, meta=record)
        data = json.loads(path.read_text())
        data["obs_normalization"] = meta["obs_normalization"]
        return write_json_atomic(path, data)
    return write_policy(model, dest, name=name, meta=record, vecnormalize=vn)


def convert_sb3_zip(zip_path: str | Path, name: str, *, dest: str | Path | None = None,
                    meta: dict | None = None, vecnormalize: str | Path | None = None,
                    unsafe_allow_pickle: bool = False) -> Path:
    """UNSAFE (opt-in): convert a stable-baselines3 zip (+ VecNormalize pickle) you trust into
    ``dest/NAME.safetensors`` + ``dest/NAME.json`` (``meta`` kept, e.g. the old ``NAME.json``).
    Loading the zip unpickles it, which runs any code a crafted file holds: refused unless
    ``unsafe_allow_pickle=True``."""
    from policies.pretrained import PRETRAINED_DIR, UnsafeModelError, check_name

    check_name(name)
    if not unsafe_allow_pickle:
        raise UnsafeModelError(f"{zip_path} is a pickle; pass unsafe_allow_pickle=True "
                               "(--unsafe-allow-pickle) only for a file you trust")
    dest = Path(dest) if dest else PRETRAINED_DIR
    dest.mkdir(parents=True, exist_ok=True)
    path = _convert_into(Path(zip_path), dest, name, {**(meta or {}), "name": name},
                         Path(vecnormalize) if vecnormalize else None)
    print(f"[export] converted {zip_path} -> {dest / (name + '.safetensors')} (+ {path.name})")
    return dest / f"{name}.safetensors"


def main(argv: list[str] | None = None) -> int:
    from train.cli import OneLineParser

    p = OneLineParser(prog="python -m train.export", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", nargs="?", help="training run folder (python -m train --out)")
    p.add_argument("name", help="model name (a plain name: letters, digits, '.', '_', '-')")
    p.add_argument("--dest", default=None, help="destination folder (default policies/pretrained)")
    p.add_argument("--best", action="store_true",
                   help="ship the best/ model (lowest MSE on the first eval track), not the final one")
    p.add_argument("--from-sb3-zip", default=None, metavar="ZIP",
                   help="convert this stable-baselines3 zip instead of a run folder (needs "
                        "--unsafe-allow-pickle)")
    p.add_argument("--vecnormalize", default=None, help="with --from-sb3-zip: its VecNormalize .pkl")
    p.add_argument("--meta", default=None, help="with --from-sb3-zip: JSON record to keep (e.g. the old NAME.json)")
    p.add_argument("--unsafe-allow-pickle", action="store_true",
                   help="UNSAFE: allow reading SB3 zips / pickles (they can run code); only for "
                        "files you trust")
    a = p.parse_args(argv)
    from policies.pretrained import check_name

    if not a.from_sb3_zip and not a.run_dir:
        p.error("argument run_dir: a training run folder and a NAME are required (or --from-sb3-zip ZIP NAME)")
    try:
        check_name(a.name)
    except ValueError as e:
        p.error(f"argument name: {e}")
    if a.from_sb3_zip:
        if a.run_dir:
            p.error("argument --from-sb3-zip: give a zip or a run folder, not both")
        if not a.unsafe_allow_pickle:
            p.error("argument --from-sb3-zip: an SB3 zip is a pickle and can run code when "
                    "loaded; add --unsafe-allow-pickle if you trust the file")
        meta = json.loads(Path(a.meta).read_text()) if a.meta else None
        convert_sb3_zip(a.from_sb3_zip, a.name, dest=a.dest, meta=meta, vecnormalize=a.vecnormalize,
                        unsafe_allow_pickle=True)
        return 0
    export(a.run_dir, a.name, dest=a.dest, best=a.best, unsafe_allow_pickle=a.unsafe_allow_pickle)
    return 0


if __name__ == "__main__":
    sys.exit(main())
