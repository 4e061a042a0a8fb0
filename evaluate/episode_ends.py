"""Where a run's training episodes end after the reference's velocity step: ``python -m
evaluate.episode_ends RUN``.

A family track (helix, figure-8) of the random-track env starts with a velocity step, as the
paper's do (the figure-8's is 5.6 m/s), and a share of the mid-flight mass and inertia jumps is
placed at it (``randomize={"event_at_start": ...}``). Behind a step of ``v`` a vehicle falls
about ``v * 0.5 s`` back before it can turn, so an episode end at a small tracking error
(``max_position_error``) can end such episodes before any catch-up is flown, and then a policy
never learns one (``catch_up_error`` / ``catch_up_time`` widen the end for a while after the
start).

This flies a run's policy in its own training environment (the run's env keywords, the
configured aggressiveness: the end of the curriculum) for one episode per vehicle and tabulates,
by the reference's speed just after its start and by whether a light airframe (inertia <= 2x
nominal) jumps to a heavy one (>= 10x) at that moment, the share of episodes that a termination
ended and how long after the start it did. The figures describe the training distribution as
the policy sees it; no evaluation track is flown.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["episode_ends", "run_episode_ends", "table", "format_markdown", "main"]

#: reference speed bins (m/s) of the table
SPEED_BINS = (0.0, 2.0, 4.0, 6.0, math.inf)


def episode_ends(env_kwargs: dict, policy_for: Callable, episodes: int = 512, seed: int = 0,
                 env_id: str = "quad_env/RandomTrack-v0", max_time: float = 30.0) -> dict:
    """One episode per vehicle of ``env_id`` with ``env_kwargs`` (``episodes`` vehicles,
    seeds ``seed``, ...), flown by ``policy_for(env)`` (a ``predict``-protocol policy).

    Returns arrays (episodes,): ``start_time`` (s, when the reference leaves its start; NaN
    without one), ``step_speed`` (m/s, the reference speed at that time), ``heavy_jump`` (a
    jump from <= 2x to >= 10x the nominal inertia at that time), ``ended`` (by a termination,
    not the time limit or ``max_time``), ``end_time`` (s) and ``reason``."""
    import gymnasium as gym

    from quad_env import records as rec
    from quad_env.trajectories import TRAJ_OUT, eval_traj_into, start_time_of
    from train.envs import make_gym_vec

    if int(episodes) < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes!r}")
    env = make_gym_vec(env_id, int(episodes), env_kwargs,
                       autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP)
    try:
        policy = policy_for(env)
        obs, _ = env.reset(seed=seed)
        core = env.unwrapped._core
        X = core.X.copy()  # the episode's draw: track, airframe and events (records.VEHICLE)
        n = X.shape[0]
        coef = slice(rec.X_COEF, rec.X_COEF + rec.TRAJ_PARAMS)
        t0 = np.array([start_time_of(int(x[rec.X_CODE]), x[coef]) for x in X])
        speed = np.full(n, np.nan)
        ref = np.zeros(TRAJ_OUT)
        for i, x in enumerate(X):
            if math.isfinite(t0[i]):
                eval_traj_into(int(x[rec.X_CODE]), x[coef], t0[i], ref)
                speed[i] = float(np.linalg.norm(ref[3:6]))
        j_nom = core.cfg[rec.CFG_PRM + rec.P_J]
        heavy = np.zeros(n, dtype=bool)
        for k in range(rec.MAX_EVENTS):
            r = rec.X_EV + k * rec.EVD
            at_start = (X[:, rec.X_NEV] > k) & (X[:, r + rec.EV_TIME] == t0)
            heavy |= (at_start & (X[:, r + rec.EV_RAMP] == 0.0)
                      & (X[:, r + rec.EV_J] / j_nom >= 10.0)
                      & (X[:, rec.X_PRM + rec.P_J] / j_nom <= 2.0))
        done = np.zeros(n, dtype=bool)
        ended = np.zeros(n, dtype=bool)
        end_time = np.full(n, np.nan)
        reason = np.full(n, "time", dtype=object)
        state = None
        for _ in range(int(math.ceil(max_time / env.unwrapped.ctrl_dt / core.config.action_repeat))):
            action, state = policy.predict(obs, state)
            obs, _, term, trunc, info = env.step(action)
            new = (term | trunc) & ~done
            end_time[new] = np.asarray(info["time"])[new]
            for i in np.where(new & term)[0]:
                ended[i] = True
                reason[i] = info["termination"][i]
            done |= new
            if done.all():
                break
    finally:
        env.close()
    return dict(start_time=t0, step_speed=speed, heavy_jump=heavy, ended=ended,
                end_time=end_time, reason=reason)


def run_episode_ends(run_dir: str | Path, episodes: int = 512, seed: int = 0,
                     best: bool = False) -> dict:
    """``episode_ends`` for a training run folder: its env keywords, its policy (final, or
    ``best/``)."""
    from policies.pretrained import load_run
    from train.run import read_config

    cfg = read_config(run_dir)
    if cfg.residual:
        raise ValueError(f"{run_dir}: a residual run (on {cfg.residual!r}); this tool flies "
                         "from-scratch policies")
    return episode_ends(cfg.env_kwargs, lambda env: load_run(run_dir, env, best=best),
                        episodes=episodes, seed=seed, env_id=cfg.env_id)


def table(result: dict, bins=SPEED_BINS) -> list[dict]:
    """Rows per (speed bin, heavy jump or not): ``episodes``, ``ended_share`` and the median
    time from the start to the end of the ended ones (``median_after_start``, s)."""
    rows = []
    has_start = np.isfinite(result["start_time"])
    for lo, hi in zip(bins[:-1], bins[1:]):
        for heavy in (False, True):
            m = has_start & (result["step_speed"] >= lo) & (result["step_speed"] < hi) & (
                result["heavy_jump"] == heavy)
            if not m.any():
                continue
            e = m & result["ended"]
            after = result["end_time"][e] - result["start_time"][e]
            rows.append(dict(speed=(lo, hi), heavy_jump=heavy, episodes=int(m.sum()),
                             ended_share=float(e.sum() / m.sum()),
                             median_after_start=float(np.median(after)) if e.any() else math.nan))
    return rows


def format_markdown(rows: list[dict], total: int) -> str:
    lines = [f"{total} episodes, one per vehicle.", "",
             "| step speed (m/s) | light-to-heavy jump at it | episodes | ended by a termination | median time from the start to the end (s) |",
             "|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["speed"]
        span = f"{lo:g}-{hi:g}" if math.isfinite(hi) else f">= {lo:g}"
        lines.append(f"| {span} | {'yes' if r['heavy_jump'] else 'no'} | {r['episodes']} | "
                     f"{100 * r['ended_share']:.0f} % | {r['median_after_start']:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m evaluate.episode_ends", description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a training run folder (python -m train --out)")
    ap.add_argument("--episodes", type=int, default=512, help="vehicles, one episode each")
    ap.add_argument("--seed", type=int, default=0, help="seed of the first vehicle")
    ap.add_argument("--best", action="store_true", help="fly the run's best/ model")
    args = ap.parse_args(argv)
    if not (Path(args.run) / "config.yml").exists():
        ap.error(f"argument run: {args.run} is not a training run folder (no config.yml)")
    if args.episodes < 1:
        ap.error(f"argument --episodes: must be >= 1, got {args.episodes}")
    result = run_episode_ends(args.run, args.episodes, args.seed, args.best)
    print(format_markdown(table(result), args.episodes))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
