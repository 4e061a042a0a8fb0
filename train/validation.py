"""The base's score on a residual run's validation set: ``python -m train.validation RUN_DIR``.

A run with ``validation`` among its ``eval_tracks`` scores each evaluated model on held-out
episodes of its training distribution (``train.run._eval_spec``). To read such a score you need
the base controller's score on the same episodes. The residual wrapper with a zero residual
flies the base bit for bit, so this flies the run's validation env with zero actions and scores
it as the training-time evaluation does: the mean over episodes of the position MSE, with a
crash counting ``max_position_error^2``.
"""

from __future__ import annotations

import argparse

import numpy as np

__all__ = ["base_validation_score", "main"]


def base_validation_score(run_dir: str) -> dict:
    """``{"score", "crash_rate", "mse_survived", "episodes"}`` of the base controller of the
    residual run ``run_dir`` on that run's validation episodes."""
    from train.envs import EVAL_INFO_KEYS, make_sb3_vec
    from train.run import VALIDATION, _eval_spec, read_config
    from train.tracks import EpisodeMetrics

    cfg = read_config(run_dir)
    if not cfg.residual:
        raise ValueError(f"{run_dir} trains from scratch: it has no base controller to score")
    _, env_id, kwargs, t_start, episodes, crash_mse, seed, _ = _eval_spec(cfg, VALIDATION)
    env = make_sb3_vec(env_id, episodes, {**kwargs, **cfg.policy_env_kwargs()},
                       **cfg.residual_kwargs(), seed=seed, normalize=None, training=False,
                       info_keys=EVAL_INFO_KEYS)
    env.reset()
    metrics = EpisodeMetrics(episodes, t_start)
    zero = np.zeros((episodes, *env.action_space.shape), dtype=np.float32)
    while not metrics.done.all():
        _, _, dones, infos = env.step(zero)
        for i, info in enumerate(infos):
            truncated = bool(info.get("TimeLimit.truncated", False))
            metrics.add(i, info, terminated=bool(dones[i]) and not truncated,
                        truncated=bool(dones[i]) and truncated)
    env.close()
    r = metrics.result()
    crashed = r["crashed"]
    mse = r["mse"].sum(axis=1)
    return {"score": float(np.mean(metrics.scores(crash_mse))),
            "crash_rate": float(np.mean(crashed)),
            "mse_survived": float(np.mean(mse[~crashed])) if (~crashed).any() else float("nan"),
            "episodes": int(episodes)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m train.validation", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", nargs="+", help="residual training-run folders")
    for run in p.parse_args(argv).run_dir:
        s = base_validation_score(run)
        print(f"{run}: base validation score {s['score']:.4g} over {s['episodes']} episodes "
              f"(crash rate {s['crash_rate']:.3f}; MSE of those it survives {s['mse_survived']:.4g} m^2)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
