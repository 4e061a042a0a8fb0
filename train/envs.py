"""Environment construction for training and evaluation.

``make_gym_vec`` builds the natively batched vector env (``gym.make_vec`` through the env's
``vector_entry_point``, SAME_STEP autoreset), optionally wrapped in ``ResidualVectorEnv``;
``make_sb3_vec`` puts the SB3 ``VecEnv`` adapter of ``quad_env.sb3`` on top, then
``VecNormalize`` when asked.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

__all__ = ["make_gym_vec", "make_sb3_vec", "to_sb3", "make_single", "register_envs"]

SAME_STEP = gym.vector.AutoresetMode.SAME_STEP


def register_envs(env_id: str) -> None:
    """Import the package that registers ``env_id`` (``quad_env`` for ``quad_env/...``)."""
    ns = env_id.split("/")[0] if "/" in env_id else None
    if ns:
        try:
            __import__(ns)
        except ImportError:
            pass


def _held_episode_length(spec, kwargs: dict) -> dict:
    """With ``action_repeat`` r > 1 and no explicit ``max_episode_steps``: the registered
    length divided by r, so that an episode lasts the scenario's duration (the registered
    length counts 200 Hz control periods, ``max_episode_steps`` counts env steps)."""
    r = kwargs.get("action_repeat", 1)
    if isinstance(r, int) and r > 1 and "max_episode_steps" not in kwargs \
            and spec.max_episode_steps is not None:
        kwargs = {**kwargs, "max_episode_steps": max(1, spec.max_episode_steps // r)}
    return kwargs


def make_gym_vec(env_id: str, n_envs: int, env_kwargs: dict | None = None, *,
                 residual: str | Any | None = None, autoreset_mode=SAME_STEP,
                 **residual_options) -> gym.vector.VectorEnv:
    """The natively batched vector env (SAME_STEP autoreset by default), with the residual
    wrapper when ``residual`` names a base controller (``residual_options``: see
    ``_residual_wrapper_kwargs``)."""
    register_envs(env_id)
    spec = gym.spec(env_id)
    kwargs = _held_episode_length(spec, dict(env_kwargs or {}))
    if spec.vector_entry_point is not None:
        env = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                           autoreset_mode=autoreset_mode, **kwargs)
    else:
        env = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="sync",
                           vector_kwargs={"autoreset_mode": autoreset_mode}, **kwargs)
    if residual is not None:
        from policies.residual import ResidualVectorEnv

        env = ResidualVectorEnv(env, base=residual, **_residual_wrapper_kwargs(residual_options))
    return env


def _residual_wrapper_kwargs(options: dict) -> dict:
    """The residual wrapper's keyword arguments from the training keys that name them
    (``residual_scale`` -> ``scale``, ..., ``include_estimates`` as it is; the keys of
    ``TrainConfig.residual_kwargs``); the wrapper's own defaults fill the rest and its
    signature refuses unknown keys."""
    return {k if k == "include_estimates" else k.removeprefix("residual_"): v
            for k, v in options.items()}


def make_single(env_id: str, env_kwargs: dict | None = None, *, residual=None,
                **residual_options) -> gym.Env:
    """One env through ``gym.make`` (with the residual wrapper when asked)."""
    register_envs(env_id)
    env = gym.make(env_id, **_held_episode_length(gym.spec(env_id), dict(env_kwargs or {})))
    if residual is not None:
        from policies.residual import ResidualEnv

        env = ResidualEnv(env, base=residual, **_residual_wrapper_kwargs(residual_options))
    return env


def to_sb3(vec_env: gym.vector.VectorEnv, info_keys=()):
    """Wrap a gymnasium vector env (SAME_STEP autoreset) in the SB3 ``VecEnv`` adapter of
    ``quad_env.sb3`` (``info_keys``: per-step info entries copied into every sub-env's info)."""
    from quad_env.sb3 import QuadrotorSB3VecEnv

    venv = QuadrotorSB3VecEnv(vec_env, info_keys=tuple(info_keys))
    # the adapter takes the native env's spaces; a wrapper (the residual one) changes them
    venv.observation_space = vec_env.single_observation_space
    venv.action_space = vec_env.single_action_space
    return venv


#: per-step info entries the evaluation callbacks read
EVAL_INFO_KEYS = ("position_error", "time", "applied_wrench")


def make_sb3_vec(env_id: str, n_envs: int, env_kwargs: dict | None = None, *, residual=None,
                 seed: int | None = None, normalize: dict | None = None, training: bool = True,
                 gamma: float = 0.99, info_keys=(), **residual_options):
    """SB3 ``VecEnv`` for training or evaluation: native vector env -> (residual) -> adapter ->
    (``VecNormalize`` with ``normalize`` kwargs; ``training=False`` freezes the statistics and
    returns raw rewards). A ``VecMonitor`` records episode returns and lengths."""
    from stable_baselines3.common.vec_env import VecMonitor

    venv = VecMonitor(to_sb3(make_gym_vec(env_id, n_envs, env_kwargs, residual=residual,
                                          **residual_options), info_keys))
    if seed is not None:
        venv.seed(seed)
    if normalize is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        kw = dict(normalize)
        kw.setdefault("gamma", gamma)
        if not training:
            kw["norm_reward"] = False
        venv = VecNormalize(venv, training=training, **kw)
    return venv
