"""Compile every numba kernel once, filling the on-disk cache: ``python -m quad_env.warmup``.

The first call of each kernel compiles it (``quad_env.progress.COLD_COMPILE_SECONDS`` in all on
a cold cache); later processes load the cached machine code. CI runs this before the tests so
that the test workers load the kernels rather than each compiling them. It prints a line at
once (announcing the compilation and its expected duration when the cache is cold), one per
step, and a "still working" line whenever 8 s pass without one.

Numba compiles in one thread, so with ``--jobs 2`` (the default on a machine with two cores or
more) the kernels are compiled by two processes at once, each a group of parts
(``GROUPS``): the plant and the controllers in one, the trajectories and the environments in
the other. The groups share a few kernels (the environments step the plant); those are compiled
by both, and the cache index stays whole (``quad_env._jit_cache.serialize_cache_writes``).
``--parts`` runs the named parts in this process (what each job runs).
"""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
import threading
import time
from typing import Callable

import numpy as np

from quad_env.progress import Heartbeat, compile_notice

# Modules whose import or first call compiles kernels; optional ones are skipped if absent.
_MODULES = ["quad_env.so3", "quad_env.rng", "quad_env.dynamics", "quad_env.trajectories",
            "quad_env.sensors", "quad_env.envs", "policies"]


def _plant(step: Callable[[str], None]) -> None:
    from quad_env import QuadrotorParams, so3, wind
    from quad_env.plant import Plant
    from quad_env.threads import PARALLEL_MIN_VEHICLES as big

    step("SO(3) and plant kernels")
    so3.log(so3.exp(np.array([[0.1, 0.2, 0.3]])))
    so3.left_jacobian_inv(np.zeros((1, 3)))
    for n in (1, big):
        for aero in (False, True):  # the lean kernels, and those with aerodynamics and wind
            plant = Plant(QuadrotorParams.mambo(aero=aero), n)
            if aero:
                plant.set_wind("storm")
            plant.step_wrench(np.full(n, 0.6), np.zeros((n, 3)))
            plant.step_rotor_speeds(np.full((n, 4), 1800.0))
    wind.wind_series("storm", 0.005, 10)


def _trajectories(step: Callable[[str], None]) -> None:
    from quad_env import trajectories

    step("trajectory kernels")
    trajectories.warmup()


def _environments(step: Callable[[str], None]) -> None:
    import gymnasium as gym

    import quad_env  # noqa: F401  (registers the environments)
    from quad_env.threads import PARALLEL_MIN_VEHICLES as big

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


def _controllers(step: Callable[[str], None]) -> None:
    import policies

    step("controller kernels")
    policies.warmup()


#: the parts, in the order one process runs them
PARTS: dict[str, Callable[[Callable[[str], None]], None]] = {
    "plant": _plant, "trajectories": _trajectories, "environments": _environments,
    "controllers": _controllers}
#: the parts each of two jobs runs (about the same compile time each: 2-core VM, cold cache)
GROUPS = [["plant", "controllers"], ["trajectories", "environments"]]


def _run_parts(parts: list[str], prefix: str) -> None:
    t0 = time.perf_counter()
    with Heartbeat(prefix) as hb:
        def step(what: str) -> None:
            hb.stage(what)
            hb.log(f"{prefix} {what} [{time.perf_counter() - t0:5.1f} s]")

        step("importing the modules")
        for name in _MODULES:
            importlib.import_module(name)
        for part in parts:
            PARTS[part](step)


_PRINT_LOCK = threading.Lock()


def _forward(stream) -> None:
    """Print a job's lines as they come, each in one write (two jobs' lines never mix)."""
    for line in stream:
        with _PRINT_LOCK:
            sys.stdout.write(line if line.endswith("\n") else line + "\n")
            sys.stdout.flush()


def _run_jobs(groups: list[list[str]]) -> None:
    """Each group in a process of its own; their lines are printed as they come. The first
    job that fails stops the others."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs, readers = [], []
    try:
        for k, group in enumerate(groups):
            cmd = [sys.executable, "-m", "quad_env.warmup", "--parts", ",".join(group),
                   "--prefix", f"[warmup {k + 1}/{len(groups)}]"]
            proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True, errors="replace")
            reader = threading.Thread(target=_forward, args=(proc.stdout,), daemon=True)
            reader.start()
            procs.append(proc)
            readers.append(reader)
        while any(proc.poll() is None for proc in procs):
            if any(proc.returncode not in (None, 0) for proc in procs):
                break
            time.sleep(0.2)
    finally:  # an interrupt or a failed job: stop the others too
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    for reader in readers:
        reader.join(timeout=5.0)
    failed = [(g, p.returncode) for g, p in zip(groups, procs) if p.returncode != 0]
    if failed:
        raise SystemExit("[warmup] failed: " + "; ".join(
            f"parts {','.join(g)} exited with {c}" for g, c in failed))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m quad_env.warmup", description=__doc__.split(
        "\n\n")[0])
    ap.add_argument("--jobs", type=int, default=None,
                    help="processes that compile at once (1 or 2; default: 2 with two cores or "
                         "more)")
    ap.add_argument("--parts", default=None,
                    help=f"comma-separated parts to run in this process ({', '.join(PARTS)})")
    ap.add_argument("--prefix", default="[warmup]", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.parts is not None:
        parts = [p.strip() for p in args.parts.split(",") if p.strip()]
        unknown = [p for p in parts if p not in PARTS]
        if unknown or not parts:
            ap.error(f"--parts: unknown part(s) {unknown or args.parts!r}; known: "
                     f"{', '.join(PARTS)}")
        _run_parts(parts, args.prefix)
        print(f"{args.prefix} parts {','.join(parts)} done in {time.perf_counter() - t0:.1f} s",
              flush=True)
        return
    jobs = args.jobs if args.jobs is not None else (2 if (os.cpu_count() or 1) >= 2 else 1)
    if jobs not in (1, 2):
        ap.error(f"--jobs must be 1 or 2, got {jobs}")
    print(compile_notice("[warmup]") or "[warmup] loading the compiled kernels from the cache "
          "(compiling any that changed)", flush=True)
    if jobs == 1:
        _run_parts(list(PARTS), "[warmup]")
    else:
        print(f"[warmup] {jobs} jobs: " + "; ".join(",".join(g) for g in GROUPS), flush=True)
        _run_jobs(GROUPS)
    print(f"[warmup] done in {time.perf_counter() - t0:.1f} s", flush=True)


if __name__ == "__main__":
    main()
