"""Stable-Baselines3 ``VecEnv`` over the native ``QuadrotorVectorEnv``.

Importing this module imports stable-baselines3 (and torch); ``import quad_env`` does not.

SB3 semantics: a sub-env that ends is reset in the same step (the native env runs with
``autoreset_mode=SAME_STEP``); its ``infos[i]`` then holds ``"terminal_observation"``,
``"TimeLimit.truncated"`` (truncated and not terminated) and ``"termination"`` (the reason, or
None for a truncation). ``dones = terminated | truncated``; rewards are float32. ``evaluate_policy``
and SB3's algorithms (PPO, SAC, ...) run on it directly::

    from quad_env.sb3 import make_sb3_vec_env
    venv = make_sb3_vec_env("quad_env/RandomTrack-v0", num_envs=64)
    model = stable_baselines3.PPO("MlpPolicy", venv).learn(100_000)

Per-env info dicts are built only for the sub-envs that ended (plus ``info_keys``, copied for
every sub-env each step, which costs Python time per sub-env).
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from quad_env.envs.vector_env import QuadrotorVectorEnv

__all__ = ["QuadrotorSB3VecEnv", "make_sb3_vec_env"]


class QuadrotorSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` wrapping a ``QuadrotorVectorEnv`` built with ``autoreset_mode=SAME_STEP``.

    Args:
        venv: the native vector env (``gym.make_vec(..., autoreset_mode="SameStep")`` or
            ``QuadrotorVectorEnv(..., autoreset_mode=AutoresetMode.SAME_STEP)``), or a
            gymnasium ``VectorWrapper`` around one (its ``step``/``reset`` and spaces are used).
        info_keys: top-level ``info`` keys (non-dict ones, e.g. ``"position_error"``,
            ``"true_mass"``) copied into every sub-env's info dict each step.

    ``get_attr``/``set_attr``/``env_method`` act on the one native env (the same value or
    result for every index); ``env_is_wrapped`` is False (no per-env gymnasium wrappers).
    """

    def __init__(self, venv: QuadrotorVectorEnv, info_keys: Sequence[str] = ()) -> None:
        native = getattr(venv, "unwrapped", venv)
        if not isinstance(native, QuadrotorVectorEnv):
            raise ValueError(f"venv must be a QuadrotorVectorEnv, got {type(venv).__name__}")
        if native.autoreset_mode is not AutoresetMode.SAME_STEP:
            raise ValueError("the SB3 adapter needs autoreset_mode=SAME_STEP (SB3 resets in the "
                             "step that ends an episode); build the env with "
                             "autoreset_mode='SameStep' or use make_sb3_vec_env")
        self.venv = venv
        self.native = native
        self.info_keys = tuple(info_keys)
        self._actions: np.ndarray | None = None
        # the outermost vector env's spaces (a gymnasium VectorWrapper may change them)
        super().__init__(native.num_envs, venv.single_observation_space,
                         venv.single_action_space)

    # ---- core -----------------------------------------------------------------------------
    def reset(self):
        seeds = self._seeds
        opts = self._options
        kwargs: dict[str, Any] = {}
        if any(s is not None for s in seeds):
            kwargs["seed"] = list(seeds)
        if any(opts):
            if not all(o == opts[0] for o in opts):
                raise ValueError("per-env reset options must be identical for this adapter")
            kwargs["options"] = dict(opts[0])
        obs, info = self.venv.reset(**kwargs)
        self.reset_infos = self._per_env(info, None)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        infos = self._per_env(info, dones)
        if dones.any():
            final_obs = info["final_obs"]
            reasons = info["final_info"]["termination"]
            for i in np.flatnonzero(dones):
                d = infos[i]
                d["terminal_observation"] = final_obs[i]
                d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                d["termination"] = reasons[i]
        return obs, rew.astype(np.float32), dones, infos

    def _per_env(self, info: dict, dones) -> list[dict]:
        n = self.num_envs
        infos: list[dict] = [{} for _ in range(n)]
        for key in self.info_keys:
            if key not in info:
                raise KeyError(f"info has no key {key!r}")
            arr = info[key]
            if isinstance(arr, dict):
                raise ValueError(f"info_keys takes top-level non-dict keys, {key!r} is a dict")
            for i in range(n):
                v = arr[i]
                infos[i][key] = v.copy() if isinstance(v, np.ndarray) else v
        return infos

    def close(self) -> None:
        self.venv.close()

    # ---- attributes -----------------------------------------------------------------------
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.native, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.native, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        result = getattr(self.native, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return list(self.native.render())


def make_sb3_vec_env(env_id: str = "quad_env/RandomTrack-v0", num_envs: int = 1,
                     info_keys: Sequence[str] = (), **kwargs) -> QuadrotorSB3VecEnv:
    """``gym.make_vec(env_id, num_envs, autoreset_mode=SAME_STEP, **kwargs)`` wrapped for SB3."""
    import quad_env  # noqa: F401  (registers the ids)

    kwargs["autoreset_mode"] = AutoresetMode.SAME_STEP
    venv = gym.make_vec(env_id, num_envs=num_envs, **kwargs)
    return QuadrotorSB3VecEnv(venv, info_keys=info_keys)
