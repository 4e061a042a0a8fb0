"""Gymnasium registration of the ``quad_env/*`` ids (called by ``import quad_env``).

Light on purpose: it imports the scenario registry (for the episode lengths) but none of the
compiled environment code, which loads when an environment is first made.
"""

from __future__ import annotations

from quad_env import scenarios, trajectories

__all__ = ["ENV_IDS", "RANDOM_TRACK_SCENARIO", "ensure_random_track_scenario", "register_envs"]

RANDOM_TRACK_SCENARIO = "random-track"
RANDOM_TRACK_DURATION = 20.0
DEFAULT_CTRL_FREQ = 200.0

#: registered id -> scenario name
ENV_IDS = {
    "quad_env/Hover-v0": "hover",
    "quad_env/Helix-v0": "helix-nominal",
    "quad_env/Figure8-v0": "figure8-nominal",
    "quad_env/Flip-v0": "flip",
    "quad_env/RandomTrack-v0": RANDOM_TRACK_SCENARIO,
}


def ensure_random_track_scenario() -> None:
    """Add the training scenario ``"random-track"`` to ``quad_env.scenarios`` (once)."""
    if RANDOM_TRACK_SCENARIO in scenarios.names():
        return
    scenarios.register(scenarios.Scenario(
        name=RANDOM_TRACK_SCENARIO,
        description="Training: a random smooth track per episode from (0, 0, -4), randomized "
                    "mass, inertia and motors, the paper's IMU, mid-flight parameter changes "
                    "in a share of episodes. 20 s.",
        trajectory=trajectories.RandomSmooth(position=(0.0, 0.0, -4.0)),
        duration=RANDOM_TRACK_DURATION,
        initial_position=(0.0, 0.0, -4.0),
        imu=True,
        randomize=True,
    ))


def register_envs() -> None:
    """Register every id of ``ENV_IDS`` (skipping ids already registered)."""
    import gymnasium as gym

    ensure_random_track_scenario()
    for env_id, name in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        duration = scenarios.get(name).duration
        gym.register(
            id=env_id,
            entry_point="quad_env.envs.quadrotor_env:QuadrotorEnv",
            vector_entry_point="quad_env.envs.vector_env:QuadrotorVectorEnv",
            max_episode_steps=int(round(duration * DEFAULT_CTRL_FREQ)),
            kwargs={"scenario": name},
        )
