"""Controllers as policies: the paper's adaptive geometric controller and three baselines.

``policies.make(name, env)`` builds one for an environment (``"adaptive"``, ``"lee"``,
``"lee-adaptive"``, ``"logmap"``); each is an SB3 ``PolicyPredictor``
(``predict(obs, state, episode_start, deterministic) -> (action, state)``). The compiled cores
are in ``policies.core``, the gains in ``policies.gains``; closed-loop rollouts through the
environment's core are ``evaluate.rollout.fly``. Nothing here imports torch (``policies.residual`` / ``policies.pretrained``
import it lazily).
"""

from __future__ import annotations

from policies.gains import GeometricGains, ParameterRanges, c_bound
from policies.geometric import (AdaptiveGeometricPolicy, GeometricPolicy, LeeAdaptivePolicy,
                                LeeGeometricPolicy, LogMapGeometricPolicy)

__all__ = [
    "GeometricGains",
    "ParameterRanges",
    "c_bound",
    "GeometricPolicy",
    "AdaptiveGeometricPolicy",
    "LeeGeometricPolicy",
    "LeeAdaptivePolicy",
    "LogMapGeometricPolicy",
    "REGISTRY",
    "make",
    "names",
    "warmup",
    "load_pretrained",
]

#: registry name -> policy class
REGISTRY: dict[str, type[GeometricPolicy]] = {
    "adaptive": AdaptiveGeometricPolicy,
    "lee": LeeGeometricPolicy,
    "lee-adaptive": LeeAdaptivePolicy,
    "logmap": LogMapGeometricPolicy,
}


def names() -> list[str]:
    """The registered controller names."""
    return list(REGISTRY)


def make(name: str, env=None, **gains) -> GeometricPolicy:
    """The controller ``name`` built for ``env`` (``Policy.for_env(env, **gains)``), or with the
    Mambo defaults when ``env`` is None (``gains`` then go to the policy constructor, e.g.
    ``gains=GeometricGains.mambo()``, ``ctrl_dt=...``, ``action_type=...``).

    Raises:
        ValueError: unknown name (the message lists the known ones).
    """
    try:
        cls = REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(REGISTRY)}") from None
    if env is None:
        return cls(**gains)
    repeat = getattr(getattr(getattr(env, "unwrapped", env), "config", None), "action_repeat", 1)
    if repeat != 1:  # its adaptive laws and rate filters integrate over one control period
        raise ValueError(f"controller {name!r} runs every control period; this env holds each "
                         f"action for action_repeat={repeat} periods (use action_repeat=1)")
    return cls.for_env(env, **gains)


def load_pretrained(*args, **kwargs):
    """``policies.pretrained.load_pretrained`` (imported on call)."""
    from policies.pretrained import load_pretrained as _load

    return _load(*args, **kwargs)


def warmup() -> None:
    """Compile (or load from the cache) every kernel of this package once."""
    import numpy as np

    from policies import core

    for law in range(4):
        pol = REGISTRY[core.LAW_NAMES[law]]()
        obs = np.zeros((1, pol.obs_dim), dtype=np.float32)
        obs[0, 6:15] = np.eye(3).ravel()
        obs[0, 30:39] = np.eye(3).ravel()
        pol.predict(obs)
        pol.predict(np.repeat(obs, core.PARALLEL_MIN_VEHICLES, axis=0))
        st = core.initial_state(core.PARALLEL_MIN_VEHICLES, pol.packed_gains)
        inp = np.zeros((core.PARALLEL_MIN_VEHICLES, core.IN_DIM))
        inp[:, core.IN_R:core.IN_R + 9] = np.eye(3).ravel()
        core.controller_step(inp, st, pol.packed_gains, 0.005)
        core.controller_step(inp[:1], st[:1], pol.packed_gains, 0.005)
    for at in ("motor_speeds",):
        AdaptiveGeometricPolicy(action_type=at).predict(obs)
