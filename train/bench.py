"""Training throughput: env steps per second seen by PPO with the native vector env (through
the SB3 adapter) against the same env as SB3's ``DummyVecEnv`` of single envs.

    python -m train.bench [--env ID] [--n-envs 16,64] [--steps N] [--residual BASE] [--json FILE]

For each N it times ``PPO.learn`` (same hyperparameters both ways: ``n_steps = 4096 / N``,
batch 1024, 5 epochs, 64x64 MLP, one torch thread) and, separately, the bare stepping rate with
random actions (no learning). Figures are env steps per second (all sub-envs together).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

__all__ = ["bench", "main"]


def _dummy(env_id: str, n: int, residual, kwargs: dict):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from train.envs import make_single

    return DummyVecEnv([lambda: make_single(env_id, kwargs, residual=residual) for _ in range(n)])


def _native(env_id: str, n: int, residual, kwargs: dict):
    from train.envs import make_gym_vec, to_sb3

    return to_sb3(make_gym_vec(env_id, n, kwargs, residual=residual))


def _step_rate(venv, steps: int) -> float:
    rng = np.random.default_rng(0)
    venv.seed(0)
    venv.reset()
    n = venv.num_envs
    acts = rng.uniform(-0.2, 0.2, (64, n, 4)).astype(np.float32)
    acts[..., 0] -= 0.05
    k = max(1, steps // n)
    t0 = time.perf_counter()
    for i in range(k):
        venv.step(acts[i % 64])
    return k * n / (time.perf_counter() - t0)


def _ppo_rate(venv, steps: int) -> float:
    from stable_baselines3 import PPO

    n = venv.num_envs
    model = PPO("MlpPolicy", venv, n_steps=max(8, 4096 // n), batch_size=1024, n_epochs=5,
                seed=0, verbose=0, device="cpu")
    model.learn(model.n_steps * n)  # warm-up: one rollout and one update
    t0 = time.perf_counter()
    before = model.num_timesteps
    model.learn(steps, reset_num_timesteps=False)
    return (model.num_timesteps - before) / (time.perf_counter() - t0)


def bench(env_id: str = "quad_env/RandomTrack-v0", n_envs=(16, 64), steps: int = 65536,
          residual: str | None = None, env_kwargs: dict | None = None, log=print) -> list[dict]:
    import torch

    torch.set_num_threads(1)
    rows = []
    for n in n_envs:
        for kind, make in (("native", _native), ("DummyVecEnv", _dummy)):
            venv = make(env_id, n, residual, dict(env_kwargs or {}))
            try:
                step = _step_rate(venv, steps)
                ppo = _ppo_rate(venv, steps)
            finally:
                venv.close()
            row = {"env_id": env_id, "residual": residual, "n_envs": n, "vec_env": kind,
                   "step_rate": step, "ppo_rate": ppo, "steps": steps}
            rows.append(row)
            log(f"[bench] {env_id} {'residual ' + residual if residual else ''} N={n:<4} {kind:<12} "
                f"step {step:>10,.0f} /s   PPO {ppo:>9,.0f} env-steps/s")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m train.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="quad_env/RandomTrack-v0")
    p.add_argument("--n-envs", default="16,64")
    p.add_argument("--steps", type=lambda s: int(float(s)), default=65536)
    p.add_argument("--residual", default=None)
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    rows = bench(a.env, [int(x) for x in a.n_envs.split(",")], a.steps, a.residual)
    if a.json:
        from evaluate.io import write_json

        write_json(a.json, {"rows": rows, "cpus": os.cpu_count()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
