"""A tiny stand-in tracking task and a stateful PD+I base controller with the predict protocol.

Used to test the residual wrappers' bookkeeping (autoreset modes, controller-memory resets)
against Gymnasium's own ``SyncVectorEnv``, independently of the quadrotor environment.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np


class ToyParams:
    mass = 1.0
    inertia = np.eye(3)


class ToyEnv(gym.Env):
    """Point mass in 3-D pulled to the origin; hidden constant acceleration bias per episode.

    Action ``[-1, 1]^4`` (the 4th component only costs effort); observation: position (3),
    velocity (3), previous action (4). Terminates beyond 4 m, truncates after ``max_steps``."""

    metadata = {"render_modes": []}
    nominal_params = ToyParams()
    dt = 0.05

    def __init__(self, max_steps: int = 60):
        self.observation_space = gym.spaces.Box(-10.0, 10.0, (10,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.max_steps = max_steps

    def _obs(self):
        return np.clip(np.concatenate([self.p, self.v, self.prev]), -10, 10).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p = self.np_random.uniform(-1.5, 1.5, 3)
        self.v = np.zeros(3)
        self.bias = self.np_random.uniform(-1.0, 1.0, 3)
        self.prev = np.zeros(4)
        self.t = 0
        return self._obs(), {"time": 0.0}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,) or not np.all(np.isfinite(a)):
            raise ValueError(f"bad action {action!r}")
        a = np.clip(a, -1.0, 1.0)
        self.v = self.v + self.dt * (3.0 * a[:3] + self.bias)
        self.p = self.p + self.dt * self.v
        self.prev = a
        self.t += 1
        err = float(self.p @ self.p)
        terminated = bool(np.max(np.abs(self.p)) > 4.0)
        truncated = self.t >= self.max_steps and not terminated
        reward = -err - 0.1 * float(self.v @ self.v) - 0.01 * float(a @ a) - (10.0 if terminated else 0.0)
        info = {"position_error": self.p.copy(), "time": self.t * self.dt}
        return self._obs(), reward, terminated, truncated, info


class ToyPID:
    """Stateful base controller: ``a = clip((-4 p - 3 v - 2 I) / 3)``, ``I`` the integral of
    ``p``; state is ``I`` (N, 3); rows with ``episode_start`` restart from zero."""

    def __init__(self, env=None):
        self.dt = ToyEnv.dt

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if single:
            obs = obs[None]
        n = obs.shape[0]
        I = np.zeros((n, 3)) if state is None else np.array(state, dtype=np.float64)
        if episode_start is not None:
            I[np.asarray(episode_start, dtype=bool).reshape(n)] = 0.0
        p, v = obs[:, 0:3], obs[:, 3:6]
        I = I + self.dt * p
        a = np.zeros((n, 4), dtype=np.float32)
        a[:, :3] = np.clip((-4.0 * p - 3.0 * v - 2.0 * I) / 3.0, -1.0, 1.0)
        return (a[0] if single else a), I

    def diagnostics(self, state):
        I = np.asarray(state)
        n = I.shape[0]
        return {"m_hat": 1.0 + 0.1 * np.tanh(I[:, 0]), "J_hat": np.tile(np.eye(3), (n, 1, 1)) * 2.0}


def sb3_adapter(vec_env):
    """Minimal SB3 ``VecEnv`` over a SAME_STEP gymnasium vector env (stand-in for
    ``quad_env.sb3`` in the toy tests)."""
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    class _Adapter(VecEnv):
        def __init__(self, env):
            self.env = env
            super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
            self._seed = None
            self._actions = None

        def reset(self):
            obs, _ = self.env.reset(seed=self._seed)
            self._seed = None
            return obs

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            obs, rew, term, trunc, infos = self.env.step(self._actions)
            done = term | trunc
            def row(dd, i):
                return {k: (row(v, i) if isinstance(v, dict) else v[i]) for k, v in dd.items()
                        if not k.startswith("_") and k not in ("final_obs", "final_info")}

            out = []
            for i in range(self.num_envs):
                d = row(infos, i)
                if done[i]:
                    d["terminal_observation"] = infos["final_obs"][i]
                    d.update(row(infos["final_info"], i))
                d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                out.append(d)
            return obs, rew.astype(np.float32), done, out

        def close(self):
            self.env.close()

        def seed(self, seed=None):
            self._seed = seed
            return [seed]

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.env, attr_name)] * self.num_envs

        def set_attr(self, attr_name, value, indices=None):
            setattr(self.env, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [getattr(self.env, method_name)(*args, **kwargs)]

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * self.num_envs

    return _Adapter(vec_env)


TOY_ID = "quad_env_toy/Toy-v0"

TOY_CONFIG = """
quad_env_toy/Toy-v0:
  n_envs: 4
  n_timesteps: 2048
  policy: MlpPolicy
  normalize: true
  eval_tracks: [{label: toy, env_id: quad_env_toy/Toy-v0, t_start: 0.5}]
  n_steps: 64
  batch_size: 128
  n_epochs: 2
  policy_kwargs: "dict(net_arch=[16, 16])"
quad_env_toy/Toy-v0:residual:
  n_envs: 4
  n_timesteps: 2048
  normalize: true
  residual_scale: 0.2
  include_estimates: true
  eval_tracks: [{label: toy, env_id: quad_env_toy/Toy-v0, t_start: 0.5}]
  n_steps: 64
  batch_size: 128
  n_epochs: 2
  policy_kwargs: "dict(net_arch=[16, 16])"
"""

TOY_SAC_CONFIG = """
quad_env_toy/Toy-v0:
  n_envs: 2
  n_timesteps: 400
  normalize: "dict(norm_obs=True, norm_reward=False)"
  buffer_size: 5000
  learning_starts: 50
  batch_size: 32
  policy_kwargs: "dict(net_arch=[16, 16])"
"""


def register() -> None:
    """Register the toy env (idempotent) and route ``train.envs.to_sb3`` to ``sb3_adapter``
    only for it (the quadrotor envs keep ``quad_env.sb3``)."""
    import train.envs as te

    if TOY_ID not in gym.registry:
        gym.register(TOY_ID, entry_point=ToyEnv)
    if getattr(te, "_TOY_ROUTED", False):
        return
    real = te.to_sb3

    def routed(vec_env, info_keys=()):
        inner = vec_env
        while hasattr(inner, "env") and not isinstance(inner, gym.vector.SyncVectorEnv):
            inner = inner.env
        if isinstance(inner, gym.vector.SyncVectorEnv):
            return sb3_adapter(vec_env)
        return real(vec_env, info_keys)

    te.to_sb3 = routed
    te._TOY_ROUTED = True
