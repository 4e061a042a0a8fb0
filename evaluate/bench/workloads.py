"""The benchmarked workloads (``Workload``: ``run()`` returns the vehicle-steps or calls it did),
shared by our sections and the peer pairs (``evaluate.bench.peers``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from evaluate.bench.measure import CTRL_DT, ENV_ID

@dataclass
class Workload:
    """``run()`` advances the workload and returns how many vehicle-steps (or calls) it did."""

    run: Callable[[], int]
    n: int = 1
    dt: float = CTRL_DT
    close: Callable[[], None] = field(default=lambda: None)


def random_actions(n: int, blocks: int = 8, seed: int = 0) -> np.ndarray:
    """(blocks, n, 4) float32 uniform in [-1, 1] (drawn once: sampling is not timed)."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (blocks, n, 4)).astype(np.float32)


def plant_workload(n: int, aero: bool = False, wind=None) -> Workload:
    """``Plant.step_wrench`` at hover thrust; ``aero``: the Mambo's aerodynamic coefficients,
    ``wind``: a wind (``quad_env.wind``; the vehicles restart every call so they stay aloft)."""
    from quad_env import QuadrotorParams
    from quad_env.plant import Plant

    params = QuadrotorParams.mambo(aero=aero)
    plant = Plant(params, n)
    plant.reset(position=[0.0, 0.0, -4.0])
    if wind is not None:
        plant.set_wind(wind)
    thrust = np.full(n, params.weight)
    torque = np.zeros((n, 3))
    steps = max(1, 20000 // n)

    def run():
        if wind is not None:
            plant.reset(position=[0.0, 0.0, -4.0])
        for _ in range(steps):
            plant.step_wrench(thrust, torque)
        return steps * n

    return Workload(run, n, float(plant.ctrl_dt))


def single_env_workload(action_type: str = "thrust_torque", env_id: str = ENV_ID,
                        **kwargs) -> Workload:
    """``gym.make(env_id)`` (default wrappers), random actions, reset when an episode ends."""
    import gymnasium as gym

    import quad_env  # noqa: F401  (registers the ids)

    env = gym.make(env_id, action_type=action_type, **kwargs)
    env.reset(seed=0)
    acts = random_actions(4096, 1)[0]
    state = {"i": 0}
    steps = 2000

    def run():
        i = state["i"]
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(acts[i])
            i = (i + 1) & 4095
            if term or trunc:
                env.reset()
        state["i"] = i
        return steps

    return Workload(run, 1, float(env.unwrapped.ctrl_dt), env.close)


def vector_env_workload(n: int, *, imu: bool, randomize: bool, env_id: str = ENV_ID,
                        actions: str = "random", **kwargs) -> Workload:
    """``gym.make_vec(env_id, num_envs=n)`` (native vector env), autoreset; ``actions``:
    ``"random"`` (uniform in the box: most commands saturate the rotors, as in early RL) or
    ``"hover"`` (hover thrust and zero torque, +-0.02 uniform jitter: flights last, the mixer
    rarely saturates)."""
    import gymnasium as gym

    import quad_env  # noqa: F401

    venv = gym.make_vec(env_id, num_envs=n, imu=imu, randomize=randomize, **kwargs)
    venv.reset(seed=0)
    acts = random_actions(n)
    if actions == "hover":
        p = venv.unwrapped.nominal_params
        hover = venv.unwrapped.wrench_to_action(np.full(n, p.weight), np.zeros((n, 3)))
        acts = np.clip(hover[None] + 0.02 * acts, -1.0, 1.0).astype(np.float32)
    elif actions != "random":
        raise ValueError(f"actions must be 'random' or 'hover', got {actions!r}")
    return Workload(cycling(venv.step, acts, max(1, 20000 // n), n), n, float(venv.ctrl_dt),
                    venv.close)


def cycling(step: Callable, acts, steps: int, n: int) -> Callable[[], int]:
    """A ``run()`` calling ``step(acts[i])`` ``steps`` times, cycling through the action blocks
    ``acts`` from where the previous call stopped; returns ``steps * n``."""
    state = {"i": 0}

    def run():
        i = state["i"]
        for _ in range(steps):
            step(acts[i])
            i = (i + 1) % len(acts)
        state["i"] = i
        return steps * n

    return run


def _env_observations(n: int, env_id: str = ENV_ID):
    """A vector env of n and its first observations (realistic controller inputs)."""
    import gymnasium as gym

    import quad_env  # noqa: F401

    venv = gym.make_vec(env_id, num_envs=n)
    obs, _ = venv.reset(seed=0)
    return venv, obs


def policy_workload(name: str, n: int, env_id: str = ENV_ID) -> Workload:
    """``policy.predict(obs, state, episode_start)`` on n observations of ``env_id`` (a 1-D
    observation for n = 1, as a single env gives it), state carried between calls."""
    import policies

    venv, obs = _env_observations(n, env_id)
    pol = policies.make(name, venv)
    venv.close()
    x = obs[0] if n == 1 else obs
    start = np.zeros(n, dtype=bool)
    holder = {"state": pol.initial_state(n)}
    calls = max(1, 2000 // n)

    def run():
        st = holder["state"]
        for _ in range(calls):
            _, st = pol.predict(x, st, start)
        holder["state"] = st
        return calls * n

    return Workload(run, n, CTRL_DT)


def loop_single_workload(name: str = "adaptive", env_id: str = ENV_ID, **kwargs) -> Workload:
    """The controller driving ``gym.make(env_id)``: ``predict`` + ``step``, reset at episode
    end (``episode_start`` set then)."""
    import gymnasium as gym

    import policies
    import quad_env  # noqa: F401

    env = gym.make(env_id, **kwargs)
    pol = policies.make(name, env)
    obs, _ = env.reset(seed=0)
    start = np.ones(1, dtype=bool)
    no_start = np.zeros(1, dtype=bool)
    holder = {"obs": obs, "state": pol.initial_state(1), "start": start}
    steps = 1000

    def run():
        o, st, es = holder["obs"], holder["state"], holder["start"]
        for _ in range(steps):
            a, st = pol.predict(o, st, es)
            o, _, term, trunc, _ = env.step(a)
            es = no_start
            if term or trunc:
                o, _ = env.reset()
                es = start
        holder.update(obs=o, state=st, start=es)
        return steps

    return Workload(run, 1, float(env.unwrapped.ctrl_dt), env.close)


def loop_vector_workload(n: int, name: str = "adaptive", env_id: str = ENV_ID,
                         **kwargs) -> Workload:
    """The controller driving ``gym.make_vec(env_id, num_envs=n)`` (NEXT_STEP autoreset: the
    observation after a done step's successor is a first one, so ``episode_start`` is the
    previous call's done flags)."""
    import gymnasium as gym

    import policies
    import quad_env  # noqa: F401

    venv = gym.make_vec(env_id, num_envs=n, **kwargs)
    pol = policies.make(name, venv)
    obs, _ = venv.reset(seed=0)
    holder = {"obs": obs, "state": pol.initial_state(n), "start": np.ones(n, dtype=bool),
              "done": np.zeros(n, dtype=bool)}
    steps = max(1, 20000 // n)

    def run():
        o, st, es, done = holder["obs"], holder["state"], holder["start"], holder["done"]
        for _ in range(steps):
            a, st = pol.predict(o, st, es)
            o, _, term, trunc, _ = venv.step(a)
            es = done
            done = term | trunc
        holder.update(obs=o, state=st, start=es, done=done)
        return steps * n

    return Workload(run, n, float(venv.ctrl_dt), venv.close)
