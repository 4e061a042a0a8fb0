"""Regenerate ``pretrained_reference.npz``: the shipped models' actions as their SB3 originals
give them, for ``tests/policies/test_pretrained.py`` to compare the code-free files against.

    python -m tests.policies.data.record_reference ppo=RUN_DIR residual-ppo=RUN_DIR --unsafe-allow-pickle

Each model flies ``figure8-uncertain`` (4 envs, seeds 0-3, 60 decisions, the model's own env
keywords) with its training run's SB3 ``model.zip`` and ``vecnormalize.pkl`` (of ``best/`` when
the shipped model was exported from there), composed exactly as ``policies.pretrained`` composes
the shipped network (observation columns, residual base, gate, smoothing); the raw observations
and the actions are recorded. The zip and the pickle can run code when read: only for runs you
trained yourself, hence the flag.
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np

OUT = Path(__file__).with_name("pretrained_reference.npz")
STEPS = 60
N_ENVS = 4


def reference_env(name: str):
    """The env the test replays ``name`` in (also used here to record it)."""
    import gymnasium as gym

    import quad_env  # noqa: F401
    from policies.pretrained import metadata

    return gym.make_vec("quad_env/Figure8-v0", num_envs=N_ENVS, vectorization_mode="vector_entry_point",
                        max_episode_steps=200, scenario="figure8-uncertain",
                        **(metadata(name).get("eval_env_kwargs") or {}))


def record(name: str, run: Path) -> tuple[np.ndarray, np.ndarray]:
    import stable_baselines3 as sb3

    import train.policies  # noqa: F401  (the asymmetric policy class the zip names)
    from policies.pretrained import _compose, metadata

    meta = metadata(name)
    folder = run / "best" if meta.get("source") == "best" else run
    model = sb3.PPO.load(folder / "model.zip", device="cpu")
    with open(folder / "vecnormalize.pkl", "rb") as fh:
        vn = pickle.load(fh)
    env = reference_env(name)
    pol = _compose(meta, model, env, lambda x: vn.normalize_obs(np.asarray(x, np.float32)), name)
    obs, _ = env.reset(seed=0)
    state, seen, acts = None, [], []
    for t in range(STEPS):
        a, state = pol.predict(obs, state=state, episode_start=np.full(N_ENVS, t == 0), deterministic=True)
        seen.append(np.asarray(obs, np.float32))
        acts.append(np.asarray(a, np.float32))
        obs, *_ = env.step(np.asarray(a, np.float32))
    env.close()
    return np.stack(seen), np.stack(acts)


def main() -> int:
    p = argparse.ArgumentParser(prog="python -m tests.policies.data.record_reference")
    p.add_argument("models", nargs="+", metavar="NAME=RUN_DIR")
    p.add_argument("--unsafe-allow-pickle", action="store_true", required=True,
                   help="read the runs' SB3 zips and VecNormalize pickles (they can run code)")
    args = p.parse_args()
    data = dict(np.load(OUT)) if OUT.exists() else {}
    for item in args.models:
        name, _, run = item.partition("=")
        obs, acts = record(name, Path(run))
        data[f"{name}.obs"], data[f"{name}.actions"] = obs, acts
        print(f"{name}: {obs.shape[0]} steps, max |a| {np.abs(acts).max():.3f}")
    from quad_env.atomic import atomic_write

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:  # a file object: savez would append .npz to a name
            np.savez_compressed(fh, **data)

    atomic_write(OUT, write)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
