"""SB3 policies for the quadrotor tasks: an asymmetric actor-critic (the critic sees privileged
observation entries the actor does not) with an optional zero-initialized action head.

``AsymmetricActorCriticPolicy`` is an ``ActorCriticPolicy`` (PPO, A2C) whose actor reads the
observation without the ``privileged`` slice and whose critic reads all of it: the env's
``obs_options={"privileged": True}`` appends true mass, inertia, motor lag, the time to the
next parameter event and a wind slot (``quad_env.envs.task.PRIVILEGED_FIELDS``), which a
deployed actor cannot measure but a value function may use (Learning to Fly in Seconds,
SimpleFlight: asymmetric actor-critic). The privileged entries still travel in the observation
at deployment; the actor's output does not depend on them (tested).

``zero_action_init=True`` zeroes the action head (weights and bias), so the initial mean action
is exactly 0: a residual policy starts as its base controller (residual policy learning,
Silver et al. 2018).

``AsymmetricSACPolicy`` is the same for SAC: its actor (and so the deployed policy) reads the
observation without the privileged slice, its twin Q critics read all of it; with
``zero_action_init`` the actor's mean head starts at zero (tanh(0) = 0: the base exactly, up to
the exploration noise of training), and its log-std head starts at ``log_std_init`` (which
SB3's own SAC actor ignores without gSDE).

Registered as the policy alias ``"AsymmetricMlpPolicy"`` of PPO, A2C and SAC when this module is
imported (``python -m train`` imports it; rl-zoo3: ``--gym-packages train.policies``). Saves
and loads like any SB3 policy: its keyword arguments are stored in the model zip.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor
from stable_baselines3.sac.policies import SACPolicy
from torch import nn

__all__ = ["AsymmetricActorCriticPolicy", "AsymmetricSACPolicy", "DropSlice", "privileged_slice",
           "ALIAS"]

ALIAS = "AsymmetricMlpPolicy"


def privileged_slice(obs_layout: dict) -> tuple[int, int] | None:
    """``(start, stop)`` of the env's privileged block from its ``obs_layout``, or None."""
    s = obs_layout.get("privileged")
    return None if s is None else (int(s.start), int(s.stop))


class DropSlice(BaseFeaturesExtractor):
    """Flattened observation without entries ``[start, stop)``."""

    def __init__(self, observation_space: gym.spaces.Box, start: int, stop: int) -> None:
        dim = int(np.prod(observation_space.shape))
        if not 0 <= start < stop <= dim:
            raise ValueError(f"privileged slice ({start}, {stop}) outside the observation "
                             f"(dim {dim})")
        super().__init__(observation_space, dim - (stop - start))
        self.start, self.stop = int(start), int(stop)
        keep = np.r_[0:start, stop:dim]
        self.register_buffer("keep", th.as_tensor(keep, dtype=th.long), persistent=False)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return th.flatten(observations, 1).index_select(1, self.keep)


class _TwoInputMlpExtractor(nn.Module):
    """``MlpExtractor`` with different input sizes for the actor and the critic."""

    def __init__(self, pi_dim: int, vf_dim: int, net_arch, activation_fn, device) -> None:
        super().__init__()
        pi = MlpExtractor(pi_dim, net_arch=net_arch, activation_fn=activation_fn, device=device)
        vf = MlpExtractor(vf_dim, net_arch=net_arch, activation_fn=activation_fn, device=device)
        self.policy_net = pi.policy_net
        self.value_net = vf.value_net
        self.latent_dim_pi = pi.latent_dim_pi
        self.latent_dim_vf = vf.latent_dim_vf

    def forward(self, features):  # pragma: no cover - the policy never shares features
        raise RuntimeError("the asymmetric extractor needs separate actor and critic features")

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features)

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return self.value_net(features)


class _Asymmetric:
    """The two options both asymmetric policies take (``privileged``, ``zero_action_init``),
    with separate actor and critic extractors, stored in the model zip."""

    def __init__(self, observation_space, action_space, lr_schedule, *args,
                 privileged: tuple[int, int] | list | None = None,
                 zero_action_init: bool = False, **kwargs: Any) -> None:
        self.privileged = None if privileged is None else (int(privileged[0]),
                                                           int(privileged[1]))
        self.zero_action_init = bool(zero_action_init)
        kwargs["share_features_extractor"] = False
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(privileged=self.privileged, zero_action_init=self.zero_action_init)
        data.pop("share_features_extractor", None)
        return data

    def _zero_if_asked(self, head: nn.Linear) -> None:
        """Zero the action head (weights and bias) with ``zero_action_init``."""
        if self.zero_action_init:
            with th.no_grad():
                head.weight.zero_()
                head.bias.zero_()


class AsymmetricActorCriticPolicy(_Asymmetric, ActorCriticPolicy):
    """Actor on the observation without ``privileged`` entries, critic on all of it.

    Args (besides ``ActorCriticPolicy``'s):
        privileged: ``(start, stop)`` of the entries only the critic sees, or None (a plain
            MLP actor-critic with separate extractors).
        zero_action_init: zero the action head so the initial mean action is exactly 0.
    """

    def make_features_extractor(self) -> BaseFeaturesExtractor:
        # ActorCriticPolicy makes the actor's extractor first, then the critic's
        if self.privileged is not None and not hasattr(self, "_made_actor_extractor"):
            self._made_actor_extractor = True
            return DropSlice(self.observation_space, *self.privileged)
        return super().make_features_extractor()

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = _TwoInputMlpExtractor(
            self.pi_features_extractor.features_dim, self.vf_features_extractor.features_dim,
            self.net_arch, self.activation_fn, self.device)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        self._zero_if_asked(self.action_net)


class AsymmetricSACPolicy(_Asymmetric, SACPolicy):
    """SAC's policy with the actor on the observation without ``privileged`` entries and the
    critics on all of it (arguments as ``AsymmetricActorCriticPolicy``'s besides SAC's)."""

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None):
        if self.privileged is not None:
            features_extractor = DropSlice(self.observation_space, *self.privileged)
        actor = super().make_actor(features_extractor)
        if not self.actor_kwargs.get("use_sde", False):
            # SB3's SAC actor reads log_std_init only with gSDE; otherwise its log-std head
            # starts near 0 (std 1: a random residual of most of its range). Here it starts at
            # log_std_init for every observation.
            with th.no_grad():
                actor.log_std.weight.zero_()
                actor.log_std.bias.fill_(float(self.actor_kwargs["log_std_init"]))
        self._zero_if_asked(actor.mu)
        return actor


def register() -> None:
    """Add the alias to PPO's, A2C's and SAC's policy tables (idempotent)."""
    from stable_baselines3 import A2C, PPO, SAC

    for algo in (PPO, A2C):
        algo.policy_aliases = {**algo.policy_aliases, ALIAS: AsymmetricActorCriticPolicy}
    SAC.policy_aliases = {**SAC.policy_aliases, ALIAS: AsymmetricSACPolicy}


register()
