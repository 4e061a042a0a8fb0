"""Compile every numba kernel once, filling the on-disk cache: ``python -m quad_env.warmup``.

The first call of each kernel compiles it (``quad_env.progress.COLD_COMPILE_SECONDS`` in all on
a cold cache); later processes load the cached machine code. CI runs this before the tests so
that test workers never race to write the cache. It prints a line at once (announcing the
compilation and its expected duration when the cache is cold), one per step, and a "still
working" line whenever 8 s pass without one.
"""

from __future__ import annotations

import importlib
import time

import numpy as np

from quad_env.progress import Heartbeat, compile_notice

# Modules whose import or first call compiles kernels; optional ones are skipped if absent.
_MODULES = ["quad_env.so3", "quad_env.rng", "quad_env.dynamics", "quad_env.trajectories",
            "quad_env.sensors", "quad_env.envs", "policies"]


def main() -> None:
    t0 = time.perf_counter()
    with Heartbeat("[warmup]") as hb:
        hb.log(compile_notice("[warmup]") or "[warmup] loading the compiled kernels from the "
               "cache (compiling any that changed)")

        def step(what: str) -> None:
            hb.stage(what)
            hb.log(f"[warmup] {what} [{time.perf_counter() - t0:5.1f} s]")

        step("importing the modules")
        for name in _MODULES:
            importlib.import_module(name)
        from quad_env import QuadrotorParams, so3
        from quad_env.plant import Plant

        step("SO(3) and plant kernels")
        so3.log(so3.exp(np.array([[0.1, 0.2, 0.3]])))
        so3.left_jacobian_inv(np.zeros((1, 3)))
        from quad_env.threads import PARALLEL_MIN_VEHICLES as big

        for n in (1, big):
            for aero in (False, True):  # the lean kernels, and those with aerodynamics and wind
                plant = Plant(QuadrotorParams.mambo(aero=aero), n)
                if aero:
                    plant.set_wind("storm")
                plant.step_wrench(np.full(n, 0.6), np.zeros((n, 3)))
                plant.step_rotor_speeds(np.full((n, 4), 1800.0))
        from quad_env import wind

        wind.wind_series("storm", 0.005, 10)
        from quad_env import trajectories

        step("trajectory kernels")
        trajectories.warmup()
        import gymnasium as gym

        import quad_env  # noqa: F401  (registers the environments)

        for env_id in [k for k in gym.registry if k.startswith("quad_env/")]:
            step(f"environment kernels: {env_id}")
            for action_type in ("thrust_torque", "motor_speeds", "ctbr"):
                env = gym.make(env_id, action_type=action_type)
                env.reset(seed=0)
                env.step(env.action_space.sample())
                env.close()
            # above the size where the parallel kernels take over
            for n in (2, big):
                venv = gym.make_vec(env_id, num_envs=n)
                venv.reset(seed=0)
                venv.step(venv.action_space.sample())
                venv.close()
        import policies

        step("controller kernels")
        policies.warmup()
        hb.log(f"[warmup] done in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
