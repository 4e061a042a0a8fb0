"""Training callbacks: periodic/signal checkpoints, wall-clock budget, evaluation on the paper
tracks with tracking metrics, signal handling, and the threads of each training phase."""

from __future__ import annotations

import contextlib
import json
import math
import signal
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from train.checkpoint import save_checkpoint, save_model_dir
from train.tracks import EpisodeMetrics

__all__ = ["StopFlag", "handle_signals", "CheckpointCallback", "TrackEvalCallback", "CurriculumCallback",
           "PhaseThreads", "set_threads"]


class StopFlag:
    """Set by the signal handlers; read by ``CheckpointCallback``."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __bool__(self) -> bool:
        return self.signal is not None


@contextlib.contextmanager
def handle_signals(flag: StopFlag, signals=(signal.SIGINT, signal.SIGTERM)):
    """While active, SIGINT/SIGTERM set ``flag`` (training stops at the next step with a
    checkpoint); a second SIGINT raises ``KeyboardInterrupt`` at once. Main thread only
    (elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = {}

    def handler(signum, frame):
        if flag.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        flag.signal = signum

    for s in signals:
        previous[s] = signal.getsignal(s)
        signal.signal(s, handler)
    try:
        yield flag
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class CheckpointCallback(BaseCallback):
    """Checkpoint every ``freq`` env steps (all envs together), and when ``stop_flag`` is set
    (SIGINT/SIGTERM) or the wall-clock budget ``max_wall_time`` (s) is spent, then stop.

    ``extra()`` returns what goes into each checkpoint's ``state.json`` besides the step count
    (wall time so far, evaluation history)."""

    def __init__(self, out: str | Path, freq: int, stop_flag: StopFlag | None = None,
                 max_wall_time: float | None = None, extra: Callable[[], dict] | None = None,
                 keep: int = 2, verbose: int = 0, policy_meta: dict | None = None) -> None:
        super().__init__(verbose)
        self.policy_meta = policy_meta
        self.out = Path(out)
        self.freq = int(freq)
        self.stop_flag = stop_flag
        self.max_wall_time = max_wall_time
        self.extra = extra or (lambda: {})
        self.keep = keep
        self.stop_reason: str | None = None
        self._next = None
        self._t0 = None
        self.last_saved: int | None = None

    def _on_training_start(self) -> None:
        self._t0 = time.monotonic()
        if self.freq > 0:
            self._next = (self.num_timesteps // self.freq + 1) * self.freq

    def save(self, reason: str) -> Path:
        p = save_checkpoint(self.model, self.out, reason=reason, keep=self.keep, extra=self.extra(),
                            policy_meta=self.policy_meta)
        self.last_saved = int(self.num_timesteps)
        if self.verbose:
            print(f"[train] checkpoint {p} ({reason}, {self.num_timesteps} steps)", flush=True)
        return p

    def _on_step(self) -> bool:
        if self.stop_flag:
            name = signal.Signals(self.stop_flag.signal).name
            self.stop_reason = f"signal {name}"
            self.save(self.stop_reason)
            return False
        if self.max_wall_time is not None and time.monotonic() - self._t0 >= self.max_wall_time:
            self.stop_reason = f"wall-clock budget {self.max_wall_time:.0f} s"
            self.save("wall-clock budget")
            return False
        if self._next is not None and self.num_timesteps >= self._next:
            self.save("periodic")
            self._next = (self.num_timesteps // self.freq + 1) * self.freq
        return True


class TrackEvalCallback(EvalCallback):
    """SB3's ``EvalCallback`` on one paper track, also computing the tracking metrics (position
    MSE per axis over ``t >= t_start``, crash rate) from the step infos and logging them as
    ``eval/<label>/pos_mse`` etc. With ``best_dir`` set, the model (+ VecNormalize statistics)
    with the lowest mean position MSE (a crashed episode counts as ``crash_mse``, default
    infinite) is saved there. With ``eval_seed``, the eval env is reseeded before every
    evaluation, so that each one flies the same episodes (same draws, same sensor noise)."""

    def __init__(self, eval_env, label: str, t_start: float = 0.0, best_dir: str | Path | None = None,
                 history: list | None = None, policy_meta: dict | None = None,
                 eval_seed: int | None = None, crash_mse: float = math.inf, **kwargs) -> None:
        kwargs.setdefault("best_model_save_path", None)
        self.policy_meta = policy_meta
        super().__init__(eval_env, **kwargs)
        self.label = label
        self.t_start = t_start
        self.best_dir = Path(best_dir) if best_dir else None
        self.best_mse = self._saved_best(label)
        self.eval_seed = eval_seed
        self.crash_mse = float(crash_mse)
        self.history = history if history is not None else []
        self._metrics: EpisodeMetrics | None = None
        self._t0 = time.monotonic()

    def _saved_best(self, label: str) -> float:
        """The MSE of the model already in ``best_dir`` (a resumed run), so that a worse model
        does not replace it; infinity when there is none (or it was chosen on another track)."""
        state = self.best_dir / "state.json" if self.best_dir is not None else None
        if state is None or not state.exists():
            return math.inf
        saved = json.loads(state.read_text(encoding="utf-8"))
        if saved.get("track") != label or "pos_mse" not in saved:
            return math.inf
        return float(saved["pos_mse"])

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        n_envs = self.eval_env.num_envs
        per_env = -(-self.n_eval_episodes // n_envs)
        if self._metrics is None:
            self._metrics = EpisodeMetrics(n_envs * per_env, self.t_start)
        info = locals_["info"]
        if "position_error" not in info:
            return
        i = int(locals_["i"])
        k = i * per_env + int(locals_["episode_counts"][i])  # episode slot
        done = bool(locals_["done"])
        truncated = bool(info.get("TimeLimit.truncated", False))
        self._metrics.add(k, info, terminated=done and not truncated, truncated=done and truncated)

    def _on_step(self) -> bool:
        evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if evaluating:
            self._metrics = None
            if self.eval_seed is not None:
                self.eval_env.seed(self.eval_seed)
        cont = super()._on_step()
        if evaluating and self._metrics is not None:
            r = self._metrics.result()
            used = self._metrics.done
            crashed = r["crashed"][used]
            mse = r["mse"][used]
            per_ep = self._metrics.scores(self.crash_mse)
            ok = ~crashed
            mean_axes = np.nanmean(mse[ok], axis=0) if ok.any() else np.full(3, np.nan)
            row = {
                "track": self.label,
                "num_timesteps": int(self.num_timesteps),
                "wall_time": time.monotonic() - self._t0,
                "mean_reward": float(self.last_mean_reward),
                "pos_mse": float(np.mean(per_ep)),
                "pos_mse_x": float(mean_axes[0]),
                "pos_mse_y": float(mean_axes[1]),
                "pos_mse_z": float(mean_axes[2]),
                "crash_rate": float(np.mean(crashed)),
            }
            self.history.append(row)
            for k in ("pos_mse", "pos_mse_x", "pos_mse_y", "pos_mse_z", "crash_rate"):
                self.logger.record(f"eval/{self.label}/{k}", row[k])
            self.logger.record(f"eval/{self.label}/mean_reward", row["mean_reward"])
            if self.verbose:
                print(f"[eval] {self.label} @ {self.num_timesteps}: pos MSE {row['pos_mse']:.4g} "
                      f"(x {row['pos_mse_x']:.3g}, y {row['pos_mse_y']:.3g}, z {row['pos_mse_z']:.3g})"
                      f", crash rate {row['crash_rate']:.2f}, reward {row['mean_reward']:.1f}",
                      flush=True)
            if self.best_dir is not None and row["pos_mse"] < self.best_mse:
                self.best_mse = row["pos_mse"]
                save_model_dir(self.model, self.best_dir, policy_meta=self.policy_meta,
                               extra={"track": self.label, "pos_mse": row["pos_mse"]})
            self.logger.dump(self.num_timesteps)
        return cont


class FreezeNormalizationCallback(BaseCallback):
    """Stops the training env's ``VecNormalize`` statistics (observation mean/variance and the
    return variance) from updating once ``num_timesteps >= steps`` (the YAML key
    ``normalize_freeze``). Normalization is still applied with the frozen statistics, and the
    evaluation envs keep copying them. While they move, the same network maps the same
    observation to a different action; a residual that has learned little can drift that way
    alone. A resumed run past ``steps`` is frozen at its first step."""

    def __init__(self, steps: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        if not steps > 0:
            raise ValueError(f"normalize_freeze must be > 0 env steps, got {steps!r}")
        self.steps = int(steps)
        self.frozen = False

    def _on_step(self) -> bool:
        if not self.frozen and self.num_timesteps >= self.steps:
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                vn.training = False
                if self.verbose:
                    print(f"[train] normalization statistics frozen at {self.num_timesteps} steps",
                          flush=True)
            self.frozen = True
        return True


class CurriculumCallback(BaseCallback):
    """A linear curriculum on the track aggressiveness and the reward weights of the training
    env (``QuadrotorVectorEnv.set_curriculum``), set at the start of every rollout.

    ``schedule`` (the YAML key ``curriculum``)::

        steps: 1.0e7                      # ramp length in env steps (all envs together)
        aggressiveness: [0.3, 1.0]        # start, end (in [0.05, 1])
        reward_weights:                   # name: [start, end]
          smoothness: [0.05, 0.5]

    At ``num_timesteps = n`` each value is ``start + min(1, n / steps) (end - start)``, so a
    resumed run continues where it stopped. The values are logged as ``curriculum/<name>``.
    """

    def __init__(self, schedule: dict, verbose: int = 0) -> None:
        super().__init__(verbose)
        known = {"steps", "aggressiveness", "reward_weights"}
        bad = sorted(set(schedule) - known)
        if bad:
            raise ValueError(f"unknown curriculum keys {bad}; known: {sorted(known)}")
        self.steps = float(schedule.get("steps", 0))
        if not self.steps > 0:
            raise ValueError(f"curriculum steps must be > 0, got {schedule.get('steps')!r}")

        def pair(name, v):
            try:
                a, b = (float(x) for x in v)
            except (TypeError, ValueError):
                raise ValueError(f"curriculum {name} must be [start, end], got {v!r}") from None
            return a, b

        agg = schedule.get("aggressiveness")
        self.aggressiveness = None if agg is None else pair("aggressiveness", agg)
        self.weights = {k: pair(k, v) for k, v in (schedule.get("reward_weights") or {}).items()}

    def values(self, num_timesteps: int) -> dict:
        """The settings at ``num_timesteps``: ``{"aggressiveness": a, "reward_weights": {...}}``."""
        f = min(1.0, max(0.0, num_timesteps / self.steps))
        lerp = lambda ab: ab[0] + f * (ab[1] - ab[0])  # noqa: E731
        return {"aggressiveness": None if self.aggressiveness is None else lerp(self.aggressiveness),
                "reward_weights": {k: lerp(v) for k, v in self.weights.items()} or None}

    def _apply(self) -> None:
        v = self.values(self.num_timesteps)
        self.training_env.env_method("set_curriculum", reward_weights=v["reward_weights"],
                                     aggressiveness=v["aggressiveness"])
        if v["aggressiveness"] is not None:
            self.logger.record("curriculum/aggressiveness", v["aggressiveness"])
        for k, w in (v["reward_weights"] or {}).items():
            self.logger.record(f"curriculum/{k}", w)

    def _on_training_start(self) -> None:
        self._apply()

    def _on_rollout_start(self) -> None:
        self._apply()

    def _on_step(self) -> bool:
        return True


class PhaseThreads(BaseCallback):
    """Torch's threads per phase of an on-policy run (``TrainConfig.threads = 0``, the default).

    PPO alternates two phases that want the cores differently:

    - **rollouts**: the env kernels (numba) and the policy's inference (torch) take turns on
      small batches. Torch's intra-op threads cost more than they give on a 1024 x 100
      forward pass and keep spinning on the core the env kernel's second thread needs
      (measured: rollouts 2-3x slower with two torch threads), so torch runs on one thread
      and the env kernels on the cores (numba's count is set once, by ``set_threads``; each
      kernel uses no more threads than there are free cores, ``quad_env.threads``, which
      changes no result);
    - **updates**: only torch runs (numba's workers wait passively), on minibatches of tens of
      thousands of samples, so it takes ``cores`` threads.

    The update's count is fixed, not taken from the load: torch's results depend on its thread
    count (a different summation order), so a count that followed the load would make the
    same seed train a different policy on a busy machine. On a shared machine ``--threads 1``
    keeps the updates off a busy core (measured beside a busy process: 24-27k env steps/s
    with two update threads against 40-44k with one)."""

    def __init__(self, cores: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        if int(cores) < 1:
            raise ValueError(f"cores must be >= 1, got {cores!r}")
        self.cores = int(cores)

    def _on_rollout_start(self) -> None:
        import torch

        torch.set_num_threads(1)

    def _on_rollout_end(self) -> None:
        import torch

        torch.set_num_threads(self.cores)

    def _on_training_end(self) -> None:
        import torch

        torch.set_num_threads(1)

    def _on_step(self) -> bool:
        return True


def set_threads(torch_threads: int, numba_threads: int, on_policy: bool,
                update_threads: int = 0) -> tuple[list, str]:
    """Set the threads of a training run; returns the callbacks that switch them per phase
    (``PhaseThreads``, or none) and a one-line description for the log.

    ``torch_threads`` > 0 fixes torch's count for the whole run; 0 chooses it per phase for an
    on-policy algorithm (``PhaseThreads`` with ``update_threads`` in the updates, 0: the cores
    this process may use, ``quad_env.threads.max_threads``, which ``QUAD_ENV_NUM_THREADS``
    lowers) and keeps it at 1 for an off-policy one (SAC's updates are minibatches of a few
    hundred samples, too small for a second thread). ``numba_threads`` > 0 fixes the env
    kernels' count; 0 lets them use every core this process may use (each kernel still takes
    no more threads than there are free cores); numba's count is capped by the
    ``NUMBA_NUM_THREADS`` it was started with."""
    import numba
    import torch

    from quad_env.threads import max_threads

    if torch_threads < 0 or numba_threads < 0 or update_threads < 0:
        raise ValueError(f"threads must be >= 0 (0: chosen per phase), got torch {torch_threads!r}, "
                         f"numba {numba_threads!r}, update {update_threads!r}")
    cores = max_threads()
    k_numba = max(1, min(int(numba_threads) or cores, int(numba.config.NUMBA_NUM_THREADS)))
    numba.set_num_threads(k_numba)
    if torch_threads > 0:
        torch.set_num_threads(int(torch_threads))
        return [], f"torch {torch.get_num_threads()} thread(s), env kernels {k_numba}"
    torch.set_num_threads(1)
    if not on_policy:
        return [], f"torch 1 thread, env kernels {k_numba}"
    k_update = int(update_threads) or cores
    return [PhaseThreads(k_update)], (f"rollouts: torch 1 thread, env kernels {k_numba}; updates: "
                                      f"torch {k_update} thread(s)")
