"""Controllers as policies: the paper's adaptive geometric controller and three baselines.

``policies.make(name, env)`` builds one for an environment (``"adaptive"``, ``"lee"``,
``"lee-adaptive"``, ``"logmap"``); each is an SB3 ``PolicyPredictor``
(``predict(obs, state, episode_start, deterministic) -> (action, state)``). The compiled cores
are in ``policies.core``, the gains in ``policies.gains``; closed-loop rollouts through the
environment's core are ``evaluate.rollout.fly``. Nothing here imports torch (``policies.residual`` / ``policies.pretrained``
import it lazily).
"""

from __future__ import annotations

import quad_env as _quad_env  # noqa: F401  (first: its cache locators stamp the kernels below)
from policies import laws
from policies.gains import GeometricGains, ParameterRanges, c_bound
from policies.geometric import (AdaptiveGeometricPolicy, GeometricPolicy, LeeAdaptivePolicy,
                                LeeGeometricPolicy, LogMapGeometricPolicy, policy_class)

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
    "laws",
    "make",
    "names",
    "warmup",
    "load_pretrained",
]

#: registry name -> policy class, one per registered control law (``policies.laws.LAWS``)
REGISTRY: dict[str, type[GeometricPolicy]] = {law.name: policy_class(law.name)
                                              for law in laws.LAWS}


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
    from policies.records import CONTROLLER_INPUT

    big = core.PARALLEL_MIN_VEHICLES
    for law in laws.LAWS:
        pol = REGISTRY[law.name]()
        obs = np.zeros((1, pol.obs_dim), dtype=np.float32)
        for name in ("rotation", "att_ref_rotation"):
            obs[0, pol.obs_layout[name]] = np.eye(3).ravel()
        pol.predict(obs)
        pol.predict(np.repeat(obs, big, axis=0))
        st = core.initial_state(big, pol.packed_gains)
        inp = np.zeros((big, core.IN_DIM))
        inp[:, CONTROLLER_INPUT.slice("rotation")] = np.eye(3).ravel()
        core.controller_step(inp, st, pol.packed_gains, 0.005)
        core.controller_step(inp[:1], st[:1], pol.packed_gains, 0.005)
    for at in ("motor_speeds",):
        AdaptiveGeometricPolicy(action_type=at).predict(obs)
