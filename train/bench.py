"""Training throughput: env steps per second seen by PPO with the native vector env (through
the SB3 adapter) against the same env as SB3's ``DummyVecEnv`` of single envs.

    python -m train.bench [--env ID] [--n-envs 16,64] [--steps N] [--residual BASE] [--json FILE]
    python -m train.bench --entries KEY1,KEY2 [--rounds 2] [--updates 2] [--threads K]
                          [--numba-threads K]

For each N it times ``PPO.learn`` (same hyperparameters both ways: ``n_steps = 4096 / N``,
batch 1024, 5 epochs, 64x64 MLP, one torch thread) and, separately, the bare stepping rate with
random actions (no learning). Figures are env steps per second (all sub-envs together).

``--entries`` instead times whole training configurations of ``train/configs/ppo.yml`` as
``python -m train`` builds them (native vector env, residual wrapper, VecNormalize, the entry's
policy, n_envs, n_steps, batch size and epochs), alternately (``--rounds`` times each, so that
the load of a shared machine hits both alike): env steps per second seen by PPO over
``--updates`` rollout+update cycles after one warm-up cycle, with the split of the time
between collecting rollouts (env + policy inference) and the update. Its threads are those of
``python -m train``: by default chosen per phase (``train.callbacks.PhaseThreads``: torch on one
thread and the env kernels on every core in rollouts, torch on the process's cores in updates);
``--threads`` / ``--numba-threads`` fix them.
"""

from __future__ import annotations

import argparse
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


def _entry_rate(key: str, updates: int, torch_threads: int, hp: dict | None = None,
                config_file: str | None = None, numba_threads: int = 0) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    import train.policies  # noqa: F401 (the AsymmetricMlpPolicy alias)
    from train.config import build_config
    from train.envs import make_sb3_vec
    from train.run import _algo_kwargs

    from train.callbacks import set_threads

    thread_cbs, threads_note = set_threads(torch_threads, numba_threads, on_policy=True)
    residual = "adaptive" if "residual" in key.split(":")[-1] else None
    cfg = build_config(algo="ppo", env_id=key.split(":")[0], residual=residual, entry=key,
                       config_file=config_file,
                       overrides={"out": "/tmp/unused", "hyperparams": hp or None})
    kw = _algo_kwargs(cfg)
    gamma = float(kw.get("gamma", 0.99))
    venv = make_sb3_vec(cfg.env_id, cfg.n_envs, cfg.env_kwargs, **cfg.residual_kwargs(), seed=0, normalize=cfg.normalize, gamma=gamma)
    if cfg.policy == "AsymmetricMlpPolicy":
        from train.policies import privileged_slice

        pk = kw.setdefault("policy_kwargs", {})
        pk.setdefault("privileged", privileged_slice(venv.get_attr("obs_layout")[0]))

    class Clock(BaseCallback):
        def __init__(self):
            super().__init__()
            self.rollout = 0.0
            self._t = None

        def _on_rollout_start(self):
            self._t = time.perf_counter()

        def _on_rollout_end(self):
            self.rollout += time.perf_counter() - self._t

        def _on_step(self):
            return True

    model = PPO(cfg.policy, venv, seed=0, verbose=0, device="cpu", **kw)
    per = model.n_steps * cfg.n_envs
    model.learn(per, callback=CallbackList(list(thread_cbs)))  # warm-up (JIT, allocations)
    clock = Clock()
    t0 = time.perf_counter()
    model.learn(updates * per, reset_num_timesteps=False,
                callback=CallbackList([*thread_cbs, clock]))
    wall = time.perf_counter() - t0
    venv.close()
    return {"entry": key, "n_envs": cfg.n_envs, "n_steps": model.n_steps,
            "batch_size": model.batch_size, "n_epochs": model.n_epochs,
            "samples_per_update": per, "ppo_rate": updates * per / wall,
            "rollout_share": clock.rollout / wall, "wall": wall, "threads": threads_note}


def bench_entries(keys, rounds: int = 2, updates: int = 2, torch_threads: int = 0,
                  log=print, hp: dict | None = None, config_file: str | None = None,
                  numba_threads: int = 0) -> list[dict]:
    """``_entry_rate`` of each entry, alternately, ``rounds`` times (``hp``: algorithm
    hyperparameter overrides for every entry; threads as ``train.callbacks.set_threads``,
    0: chosen per phase as ``python -m train`` does)."""
    rows = []
    for r in range(rounds):
        for key in keys:
            row = _entry_rate(key, updates, torch_threads, hp, config_file, numba_threads)
            row["round"] = r
            row["loadavg"] = os.getloadavg()[0]
            rows.append(row)
            log(f"[bench] round {r} {key:<45} N={row['n_envs']:<5} {row['samples_per_update']:>6} "
                f"samples/update  PPO {row['ppo_rate']:>9,.0f} env-steps/s  (rollouts "
                f"{100 * row['rollout_share']:.0f} % of the time; load {row['loadavg']:.1f}; "
                f"{row['threads']})",
                flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    from train.cli import nonnegative_int

    p = argparse.ArgumentParser(prog="python -m train.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="quad_env/RandomTrack-v0")
    p.add_argument("--n-envs", default="16,64")
    p.add_argument("--steps", type=lambda s: int(float(s)), default=65536)
    p.add_argument("--residual", default=None)
    p.add_argument("--json", default=None)
    p.add_argument("--entries", default=None,
                   help="comma-separated ppo.yml keys to time as whole training configurations")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--updates", type=int, default=2)
    p.add_argument("--threads", type=nonnegative_int, default=0,
                   help="torch threads of --entries (default 0: per phase, as python -m train)")
    p.add_argument("--numba-threads", type=nonnegative_int, default=0,
                   help="env kernel threads (default 0: every core with --entries, numba's "
                        "setting without)")
    p.add_argument("--config", default=None, help="hyperparameter YAML file for --entries")
    a = p.parse_args(argv)
    if a.numba_threads and not a.entries:
        import numba

        numba.set_num_threads(min(a.numba_threads, numba.config.NUMBA_NUM_THREADS))
    if a.entries:
        rows = bench_entries(a.entries.split(","), a.rounds, a.updates, a.threads,
                             config_file=a.config, numba_threads=a.numba_threads)
    else:
        rows = bench(a.env, [int(x) for x in a.n_envs.split(",")], a.steps, a.residual)
    if a.json:
        from quad_env.atomic import write_json

        write_json(a.json, {"rows": rows, "cpus": os.cpu_count()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
