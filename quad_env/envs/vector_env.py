"""``QuadrotorVectorEnv``: N quadrotors stepped by one compiled call (``core.py``)."""

from __future__ import annotations

import inspect
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quad_env.envs import task as T
from quad_env.envs.contract import EnvContract
from quad_env.envs.core import BatchCore, EnvConfig, check_seed, warn_late_events
from quad_env.envs.info import vector_info
from quad_env.envs.options import EnvOptions, env_signature
from quad_env.validate import count
from quad_env.envs.quadrotor_env import _DOC_COMMON

__all__ = ["QuadrotorVectorEnv"]

_AR = {AutoresetMode.NEXT_STEP: T.AR_NEXT, AutoresetMode.SAME_STEP: T.AR_SAME,
       AutoresetMode.DISABLED: T.AR_DISABLED}


class QuadrotorVectorEnv(EnvContract, VectorEnv):
    __doc__ = r"""
    ## Description

    `num_envs` independent quadrotors (see `QuadrotorEnv`), all advanced by one compiled,
    multi-threaded call per `step`: events, plant, sensors, reference, observation, reward and
    termination are fused in one kernel. Each sub-env has its own randomization, events and
    noise streams; with the same seed, sub-env i produces exactly (bit for bit) what
    `QuadrotorEnv` reset with seed `seed + i` produces, for any `num_envs`. It is the
    `vector_entry_point` of the registered ids, so `gym.make_vec(id, num_envs=N)` builds it.

    ## Vector conventions

    - Spaces: `single_observation_space`/`single_action_space` as `QuadrotorEnv`;
      `observation_space` (N, 50) and `action_space` (N, 4).
    - `reset(seed=s)` seeds sub-env i with `s + i` (a list seeds each); `reset()` without a seed
      starts the next episode of every sub-env. `options={"reset_mask": mask}` resets only the
      masked sub-envs (the others return their current observation; their info masks are
      False); `options={"initial_state": {...}}` as the single env, values of shape (3,) or
      (k, 3) for the k reset sub-envs.
    - Autoreset (`autoreset_mode`, declared in `metadata["autoreset_mode"]`): `NEXT_STEP`
      (default): the call after a sub-env ended resets it (reward 0, not terminated/truncated,
      the action is ignored); `SAME_STEP`: it is reset in the step that ended it, the returned
      observation is the new episode's first, and `info["final_obs"]` (object array, None for
      the others) and `info["final_info"]` hold the last ones; `DISABLED`: reset with a mask.
    - Truncation: by the env itself after `max_episode_steps` (default the scenario's duration
      times `ctrl_freq`; -1: never).
    - A non-finite action row terminates that sub-env with `info["termination"] ==
      "invalid_action"` (its state is not advanced; the other sub-envs are untouched);
      a wrong action shape raises `ValueError`.
    - `info` follows Gymnasium's vector convention exactly as `SyncVectorEnv` builds it from the
      single envs' infos: every key holds an array with a leading N axis (nested dicts for
      `reward_terms`, `state` and `reference`), and a boolean `_key` mask beside it (all True
      after a step; the reset mask after a masked reset). Arrays are views of one fresh buffer
      per call (never overwritten later). `termination` is an object array (str or None).
    - `action_to_wrench(a)` takes (N, 4) and returns thrust (N,) and torque (N, 3);
      `wrench_to_action(f, tau)` the inverse (float32 (N, 4)).
    - `render()` returns a tuple of frames of the sub-envs in `render_indices` (default the
      first).
    """ + _DOC_COMMON.replace("## Arguments", "## Arguments\n\n    - `num_envs`: N >= 1.\n"
                              "    - `max_episode_steps`: truncation length (`make_vec` passes "
                              "the registration's).\n    - `autoreset_mode`: an "
                              "`AutoresetMode` or its value string.\n    - `render_indices`: "
                              "sub-envs drawn by `render()`.") + r"""
    ## Version History

    - v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 200,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario="hover", *,
                 max_episode_steps: int | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, render_indices: Sequence[int] = (0,),
                 **options) -> None:
        num_envs = count("num_envs", num_envs)
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"unknown autoreset_mode {autoreset_mode!r}; valid: "
                             f"{[m.value for m in AutoresetMode]}") from None
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}, got {render_mode!r}")
        self.config = EnvConfig(EnvOptions.from_kwargs({"scenario": scenario, **options},
                                                       "QuadrotorVectorEnv"))
        if max_episode_steps is None:
            max_episode_steps = self.config.default_max_episode_steps
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps,
                                                                 (int, np.integer)):
            raise ValueError(f"max_episode_steps must be an int, got {max_episode_steps!r}")
        if max_episode_steps == -1:
            self.max_episode_steps = None
        elif max_episode_steps >= 1:
            self.max_episode_steps = int(max_episode_steps)
        else:
            raise ValueError(f"max_episode_steps must be >= 1 or -1, got {max_episode_steps}")
        warn_late_events(self.config, self.max_episode_steps)
        n = int(num_envs)
        self.num_envs = n
        self.autoreset_mode = mode
        self.render_mode = render_mode
        self.render_indices = tuple(int(i) for i in render_indices)
        if any(not 0 <= i < n for i in self.render_indices):
            raise ValueError(f"render_indices must lie in [0, {n}), got {render_indices!r}")
        self.metadata = dict(self.metadata, autoreset_mode=mode,
                             render_fps=int(round(self.config.ctrl_freq)))
        self._core = BatchCore(n, self.config, _AR[mode], self.max_episode_steps)
        self.single_observation_space = spaces.Box(self.config.obs_low, self.config.obs_high,
                                                   (self.config.obs_dim,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._all = np.ones(n, dtype=bool)
        self._all.setflags(write=False)
        self._reset_done = False
        self._renderers: dict[int, Any] = {}

    # ---- contract attributes: quad_env.envs.contract.EnvContract -----------------------------
    def action_to_wrench(self, actions) -> tuple[np.ndarray, np.ndarray]:
        """Thrust (N,) and torque (N, 3) commanded by ``actions`` (N, 4) (see ``QuadrotorEnv``)."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 4):
            raise ValueError(f"actions must have shape ({self.num_envs}, 4), got {a.shape}")
        return self._core.action_to_wrench(a, self._core.measured_rates())

    def wrench_to_action(self, thrust, torque) -> np.ndarray:
        """Actions float32 (N, 4) commanding ``thrust`` (N,) and ``torque`` (N, 3)."""
        n = self.num_envs
        f = np.broadcast_to(np.asarray(thrust, dtype=np.float64), (n,))
        tau = np.broadcast_to(np.asarray(torque, dtype=np.float64), (n, 3))
        return self._core.wrench_to_action(f, tau, self._core.measured_rates())

    # ---- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None):
        n = self.num_envs
        core = self._core
        options = dict(options or {})
        bad = sorted(set(options) - {"reset_mask", "initial_state"})
        if bad:
            raise ValueError(f"unknown reset options {bad}; known: ['initial_state', 'reset_mask']")
        mask = options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.dtype != np.bool_ or mask.shape != (n,):
                raise ValueError(f"reset_mask must be a bool array of shape ({n},), got "
                                 f"{mask.dtype} {mask.shape}")
            if not mask.any():
                raise ValueError("reset_mask must select at least one sub-env")
            if not self._reset_done and not mask.all():
                raise ValueError("the first reset must reset every sub-env")
        # validate every argument before anything changes (a failed reset leaves the env as
        # it was: same episode counters, same generator); seeds follow the single env's rule
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            seed = check_seed(seed, "seed", span=n)
            seeds = None
        elif not isinstance(seed, (list, tuple, np.ndarray)):
            raise ValueError(f"seed must be an int, a list of {n} ints/None, or None, got "
                             f"{seed!r}")
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"a list of seeds must have length {n}, got {len(seeds)}")
            seeds = [check_seed(s, f"seed[{i}]") for i, s in enumerate(seeds)]
        k = n if mask is None else int(mask.sum())
        init = core.check_initial_state(options.get("initial_state"), k)
        if seeds is None:
            super().reset(seed=seed)
            if mask is None:
                core.set_counters_fast(seed)
            else:
                core.set_counters([seed + i for i in range(n)], mask, self.np_random)
        else:
            core.set_counters(seeds, self._all if mask is None else mask, self.np_random)
        obs, Y = core.reset(mask, init)
        self._reset_done = True
        if mask is None:
            info = vector_info(Y, self._all)
        else:
            m = mask.copy()
            m.setflags(write=False)
            info = vector_info(Y, m)
        return obs, info

    def step(self, actions):
        if not self._reset_done:
            raise gym.error.ResetNeeded("call reset() before step()")
        core = self._core
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 4):
            raise ValueError(f"actions must have shape ({self.num_envs}, 4), got {a.shape}")
        if not a.flags.c_contiguous:
            a = np.ascontiguousarray(a)
        obs, Y, rew, term, trunc = core.run(core.ops_step, a)
        info = vector_info(Y, self._all)
        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            done = term | trunc
            if done.any():
                idx = np.flatnonzero(done)
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in idx:
                    final_obs[i] = core.fobs[i].copy()
                fY = np.zeros_like(core.fY)
                fY[idx] = core.fY[idx]
                done.setflags(write=False)
                info["final_obs"] = final_obs
                info["_final_obs"] = done
                info["final_info"] = vector_info(fY, done)
                info["_final_info"] = done
        return obs, rew, term, trunc, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from quad_env.envs.rendering import Renderer

        frames = []
        for i in self.render_indices:
            r = self._renderers.get(i)
            if r is None:
                r = self._renderers[i] = Renderer()
            frames.append(r.draw_vehicle(self._core, i))
        return tuple(frames)

    def close_extras(self, **kwargs) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


_KW = inspect.Parameter.KEYWORD_ONLY
QuadrotorVectorEnv.__init__.__signature__ = env_signature(
    leading=(inspect.Parameter("num_envs", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=1,
                               annotation="int"),),
    trailing=(inspect.Parameter("max_episode_steps", _KW, default=None, annotation="int | None"),
              inspect.Parameter("autoreset_mode", _KW, default=AutoresetMode.NEXT_STEP,
                                annotation="AutoresetMode | str"),
              inspect.Parameter("render_mode", _KW, default=None, annotation="str | None"),
              inspect.Parameter("render_indices", _KW, default=(0,),
                                annotation="Sequence[int]")))
