"""What both environments expose beyond Gymnasium's API, written once: the attributes that
controllers, residual wrappers and training read (``policies.make(name, env)``)."""

from __future__ import annotations

from quad_env.params import QuadrotorParams

__all__ = ["EnvContract"]


class EnvContract:
    """Mixin of ``QuadrotorEnv`` and ``QuadrotorVectorEnv``: read-only views of ``self.config``
    (an ``EnvConfig``) and the curriculum hook of ``self._core`` (a ``BatchCore``)."""

    @property
    def obs_layout(self) -> dict[str, slice]:
        """Observation layout: name -> slice (of a single observation's last axis)."""
        return dict(self.config.obs_layout)

    def set_curriculum(self, reward_weights=None, aggressiveness=None) -> None:
        """Curriculum hook: new reward weights (next step on) and/or track aggressiveness in
        [0.05, 1] (next episode on); see ``core.BatchCore.set_curriculum``."""
        self._core.set_curriculum(reward_weights, aggressiveness)

    @property
    def nominal_params(self) -> QuadrotorParams:
        """The nominal airframe that scales the actions (the true one at t = 0 before
        randomization)."""
        return self.config.nominal_params

    @property
    def ctrl_dt(self) -> float:
        """Control period (s): simulated time per step."""
        return self.config.ctrl_dt

    @property
    def action_type(self) -> str:
        return self.config.action_type

    @property
    def scenario(self):
        """The resolved ``quad_env.scenarios.Scenario`` (events included)."""
        return self.config.scenario
