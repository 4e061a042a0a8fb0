"""Environment throughput: ``python -m quad_env.envs.bench [--json FILE] [--quick]``.

Building blocks for the project's benchmark command (``python -m evaluate bench env``):

- ``first_reset_seconds(env_id, num_envs)``: a fresh interpreter's ``import quad_env``,
  ``gym.make``/``gym.make_vec`` and first ``reset`` (JIT compilation or cache loading included);
- ``single_env_rate(env_id)``: steps/s of ``gym.make(env_id)`` with all default wrappers,
  hover actions, resetting at episode ends;
- ``vector_env_rate(env_id, num_envs)``: env-steps/s of ``gym.make_vec(env_id, num_envs)``
  (``RandomTrack-v0``: IMU noise, randomization and events on), small random actions around
  hover;
- ``plant_rate(num_envs)``: the bare plant (``quad_env.dynamics.Plant.step_wrench``) on the same
  machine, the ceiling for the fused kernel.

Rates are the best of several timed blocks (robust to other processes sharing the cores).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np

__all__ = ["first_reset_seconds", "single_env_rate", "vector_env_rate", "plant_rate", "run"]


def first_reset_seconds(env_id: str = "quad_env/Helix-v0", num_envs: int | None = None) -> float:
    """Seconds from a fresh interpreter's ``import quad_env`` to the end of the first reset."""
    make = (f"gym.make({env_id!r})" if num_envs is None
            else f"gym.make_vec({env_id!r}, num_envs={int(num_envs)})")
    code = ("import time; t0 = time.perf_counter(); import gymnasium as gym, quad_env; "
            f"e = {make}; e.reset(seed=0); print(time.perf_counter() - t0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _best_rate(fn, units: float, blocks: int, per_block: int) -> float:
    best = float("inf")
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(per_block):
            fn()
        best = min(best, time.perf_counter() - t0)
    return units * per_block / best


def single_env_rate(env_id: str = "quad_env/Helix-v0", steps: int = 50_000, **kwargs) -> float:
    """Steps per second of ``gym.make(env_id, **kwargs)`` (default wrappers included)."""
    import gymnasium as gym

    import quad_env  # noqa: F401

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    u = env.unwrapped
    a = u.wrench_to_action(u.nominal_params.weight, np.zeros(3))

    def step():
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()

    for _ in range(2000):
        step()
    blocks = 5
    return _best_rate(step, 1.0, blocks, max(1, steps // blocks))


def vector_env_rate(env_id: str = "quad_env/RandomTrack-v0", num_envs: int = 4096,
                    steps: int = 200, **kwargs) -> float:
    """Env-steps per second of ``gym.make_vec(env_id, num_envs, **kwargs)``."""
    import gymnasium as gym

    import quad_env  # noqa: F401

    venv = gym.make_vec(env_id, num_envs=num_envs, **kwargs)
    venv.reset(seed=0)
    u = venv.unwrapped
    hover = u.wrench_to_action(np.full(num_envs, u.nominal_params.weight),
                               np.zeros((num_envs, 3)))
    rng = np.random.default_rng(0)
    acts = [np.clip(hover + 0.02 * rng.standard_normal(hover.shape), -1, 1).astype(np.float32)
            for _ in range(8)]
    k = [0]

    def step():
        venv.step(acts[k[0] % 8])
        k[0] += 1

    for _ in range(10):
        step()
    blocks = 10
    return _best_rate(step, float(num_envs), blocks, max(1, steps // blocks))


def plant_rate(num_envs: int = 4096, steps: int = 200) -> float:
    """Vehicle-steps per second of the bare plant (wrench commands, no env)."""
    from quad_env.plant import Plant
    from quad_env.params import QuadrotorParams

    p = QuadrotorParams.mambo()
    plant = Plant(p, num_envs)
    f = np.full(num_envs, p.weight)
    tau = np.zeros((num_envs, 3))
    for _ in range(10):
        plant.step_wrench(f, tau)
    blocks = 10
    return _best_rate(lambda: plant.step_wrench(f, tau), float(num_envs), blocks,
                      max(1, steps // blocks))


def run(quick: bool = False) -> dict:
    """All figures as a dict (also printed)."""
    s = 0.2 if quick else 1.0
    out = {
        "first_reset_s_single": first_reset_seconds("quad_env/Helix-v0"),
        "first_reset_s_vector_4096": first_reset_seconds("quad_env/RandomTrack-v0", 4096),
        "single_helix_steps_per_s": single_env_rate(steps=int(50_000 * s)),
        "vector_randomtrack_4096_steps_per_s": vector_env_rate(steps=int(200 * s)),
        "vector_helix_4096_steps_per_s": vector_env_rate("quad_env/Helix-v0",
                                                          steps=int(200 * s)),
        "plant_4096_vehicle_steps_per_s": plant_rate(steps=int(200 * s)),
    }
    for k, v in out.items():
        print(f"{k:40s} {v:14,.2f}")
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the figures to this file")
    ap.add_argument("--quick", action="store_true", help="shorter timing runs")
    args = ap.parse_args(argv)
    out = run(args.quick)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
