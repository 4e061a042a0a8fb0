"""Throughput benchmarks: ``python -m evaluate bench [plant|env|policy|loop|jit|memory|all]
[--quick] [--json FILE] [--peers]``.

Every rate is the median of at least 3 timed repeats after a warm-up call, reported with the
minimum and maximum. Throughput is in vehicle control steps per second: one step is one
control period (200 Hz by default) with all its physics substeps (5 at 1 kHz). Each row also
gives the simulated time per wall second (``sim_s_per_s``: vehicle-seconds of simulated flight
per second of wall time, the fair figure across control rates) and, for batches, the wall time
per simulated second of the whole batch (``wall_per_sim_s``), and ``foreign_cores``: the CPU
other processes used meanwhile (in cores; on this 2-core machine, numba's parallel kernels
slow down many times over when it is above 0).

Sections:

- ``plant``: ``Plant.step_wrench`` for N = 1, 64, 1024, 4096, 16384 (no env, no Python
  wrappers beyond the plant's own).
- ``env``: ``gym.make("quad_env/Helix-v0")`` with its default wrappers, one row per action
  type, random actions, resets included; ``gym.make_vec`` for N = 64 ... 16384 with IMU noise and
  randomization on and off (random actions, autoreset included), and at N = 4096 with
  near-hover actions (the rotors rarely saturate).
- ``policy``: each registered controller through ``predict`` (us per call at N = 1,
  vehicle-evaluations/s at N = 4096; the adaptive one at every N).
- ``loop``: the adaptive controller driving ``gym.make`` (N = 1) and ``gym.make_vec``
  (``predict`` + ``step``, ``episode_start`` handled as SB3 does).
- ``aero``: the plant (N = 1, 1024) and ``gym.make_vec`` (N = 1024, near-hover actions, no
  position or ground termination) with the Mambo's
  aerodynamics in the ``"storm"`` wind (Dryden turbulence, gusts, sinusoid) against the same
  without them, measured alternately (one repeat of each in turn) so that the machine's load
  hits both alike; the ``ratio`` row is the median of the per-repeat ratios (target >= 0.8).
- ``jit``: first-call times (import, first ``reset``/``step``/``predict``) in fresh
  subprocesses, on an empty JIT cache (cold; skipped with ``--quick``) and a filled one (warm).
- ``memory``: peak resident memory per vehicle of the vector env (and with the controller), in
  fresh subprocesses.
- ``load``: the vector env at N = 64 and 4096 beside a second process stepping its own vector
  env (N = 1024), which the benchmark starts and stops, against the same workload alone on one
  thread, measured alternately (target: >= 0.5x, see ``quad_env.threads``).

``--peers`` adds the same workloads on RotorPy and PyFlyt, measured alternately with ours
(``evaluate.bench_peers``). With ``--json FILE`` the results go to FILE (atomically) and a
log-log scaling plot to FILE with the suffix ``.png``.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

SECTIONS: dict[str, Callable[[bool], list[dict]]] = {}

#: the default control period of the environments (200 Hz) and the plant
CTRL_DT = 0.005
ENV_ID = "quad_env/Helix-v0"
PLANT_SIZES = (1, 64, 1024, 4096, 16384)
VEC_SIZES = (64, 1024, 4096, 16384)
LOOP_SIZES = (64, 1024, 4096, 16384)
POLICY_SIZES = (1, 64, 1024, 4096, 16384)
ACTION_TYPES = ("thrust_torque", "motor_speeds", "ctbr")


def section(name: str):
    def deco(fn):
        SECTIONS[name] = fn
        return fn

    return deco


def measure(run: Callable[[], int], *, repeats: int = 5, min_time: float = 0.2) -> dict:
    """Time ``run`` (which returns the number of vehicle-steps it did) ``repeats`` times, each
    repeat looping until ``min_time`` seconds; returns median/min/max rates per second."""
    run()  # warm-up (JIT compilation, caches)
    rates = [_timed(run, min_time) for _ in range(max(3, repeats))]
    return _stats(rates)


def _timed(run: Callable[[], int], min_time: float) -> float:
    """One repeat: call ``run`` until ``min_time`` seconds have passed; the rate per second."""
    count = 0
    t0 = time.perf_counter()
    while True:
        count += run()
        elapsed = time.perf_counter() - t0
        if elapsed >= min_time:
            return count / elapsed


def _stats(rates: list[float]) -> dict:
    return {"median": statistics.median(rates), "min": min(rates), "max": max(rates),
            "repeats": len(rates), "rates": [float(r) for r in rates]}


class CpuMeter:
    """CPU used by other processes while a measurement ran, in cores (0 = a quiet machine):
    the machine's busy time from ``/proc/stat`` minus this process's own CPU time, over the
    wall time. Figures measured while ``foreign_cores`` is well above 0 are load-limited."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self.busy0 = _busy_seconds()
        self.own0 = _own_seconds()

    def foreign_cores(self) -> float | None:
        busy = _busy_seconds()
        if busy is None or self.busy0 is None:
            return None
        wall = time.perf_counter() - self.t0
        other = (busy - self.busy0) - (_own_seconds() - self.own0)
        return round(max(0.0, other / wall), 2) if wall > 0 else None


def _busy_seconds() -> float | None:
    try:
        with open("/proc/stat") as fh:
            f = fh.readline().split()[1:]
    except OSError:
        return None
    v = [int(x) for x in f]
    idle = v[3] + (v[4] if len(v) > 4 else 0)
    total = sum(v[:8])
    return (total - idle) / os.sysconf("SC_CLK_TCK")


def _own_seconds() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _settings(quick: bool) -> dict:
    return {"repeats": 3, "min_time": 0.03} if quick else {"repeats": 5, "min_time": 0.3}


def make_row(section_name: str, name: str, n: int, unit: str, r: dict, *, dt: float | None = None,
             **extra) -> dict:
    """A result row. ``dt`` (control period, s) adds ``sim_s_per_s`` (simulated vehicle-seconds
    per wall second) and ``wall_per_sim_s`` (wall seconds per simulated second of all N)."""
    row = {"section": section_name, "name": name, "n": int(n), "unit": unit, **r, **extra}
    if dt is not None:
        row["ctrl_dt"] = dt
        row["sim_s_per_s"] = r["median"] * dt
        row["wall_per_sim_s"] = n / (r["median"] * dt)
    return row


def _us_row(section_name: str, name: str, r: dict, **extra) -> dict:
    """A per-call row in microseconds from a calls/s measurement (min/max swap)."""
    us = {"median": 1e6 / r["median"], "min": 1e6 / r["max"], "max": 1e6 / r["min"],
          "repeats": r["repeats"], "calls_per_s": r["median"],
          "foreign_cores": r.get("foreign_cores")}
    return {"section": section_name, "name": name, "n": 1, "unit": "us/call", **us, **extra}


# ---- workloads: factories shared with evaluate.bench_peers --------------------------------------
@dataclass
class Workload:
    """``run()`` advances the workload and returns how many vehicle-steps (or calls) it did."""

    run: Callable[[], int]
    n: int = 1
    dt: float = CTRL_DT
    close: Callable[[], None] = field(default=lambda: None)


def _random_actions(n: int, blocks: int = 8, seed: int = 0) -> np.ndarray:
    """(blocks, n, 4) float32 uniform in [-1, 1] (drawn once: sampling is not timed)."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (blocks, n, 4)).astype(np.float32)


def plant_workload(n: int, aero: bool = False, wind=None) -> Workload:
    """``Plant.step_wrench`` at hover thrust; ``aero``: the Mambo's aerodynamic coefficients,
    ``wind``: a wind (``quad_env.wind``; the vehicles restart every call so they stay aloft)."""
    from quad_env import QuadrotorParams
    from quad_env.dynamics import Plant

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
    acts = _random_actions(4096, 1)[0]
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
    acts = _random_actions(n)
    if actions == "hover":
        p = venv.unwrapped.nominal_params
        hover = venv.unwrapped.wrench_to_action(np.full(n, p.weight), np.zeros((n, 3)))
        acts = np.clip(hover[None] + 0.02 * acts, -1.0, 1.0).astype(np.float32)
    elif actions != "random":
        raise ValueError(f"actions must be 'random' or 'hover', got {actions!r}")
    steps = max(1, 20000 // n)
    state = {"i": 0}

    def run():
        i = state["i"]
        for _ in range(steps):
            venv.step(acts[i])
            i = (i + 1) % len(acts)
        state["i"] = i
        return steps * n

    return Workload(run, n, float(venv.ctrl_dt), venv.close)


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


def _bench(wl: Workload, quick: bool) -> dict:
    meter = CpuMeter()
    try:
        r = measure(wl.run, **_settings(quick))
    finally:
        wl.close()
    r["foreign_cores"] = meter.foreign_cores()
    return r


def measure_alternately(runs: dict[str, Callable[[], int]], *, repeats: int = 5,
                        min_time: float = 0.2) -> dict[str, dict]:
    """``measure`` for several workloads, one repeat of each in turn (so that a change of the
    machine's load hits all of them alike); each result also has the per-repeat ``rates``."""
    for run in runs.values():
        run()  # warm-up
    rates: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(max(3, repeats)):
        for k, run in runs.items():
            rates[k].append(_timed(run, min_time))
    return {k: _stats(v) for k, v in rates.items()}


# ---- sections ------------------------------------------------------------------------------
@section("plant")
def bench_plant(quick: bool) -> list[dict]:
    rows = []
    for n in (1, 64, 1024) if quick else PLANT_SIZES:
        wl = plant_workload(n)
        r = _bench(wl, quick)
        rows.append(make_row("plant", f"plant.step_wrench N={n}", n, "vehicle-steps/s", r, dt=wl.dt,
                             series="plant"))
    return rows


@section("env")
def bench_env(quick: bool) -> list[dict]:
    rows = []
    for at in ACTION_TYPES:
        wl = single_env_workload(at)
        r = _bench(wl, quick)
        rows.append(make_row("env", f"gym.make {ENV_ID.split('/')[-1]} {at}", 1, "env-steps/s", r,
                             dt=wl.dt, series=f"env.single.{at}", action_type=at))
    for n in (64, 1024) if quick else VEC_SIZES:
        for on in (True, False):
            wl = vector_env_workload(n, imu=on, randomize=on)
            r = _bench(wl, quick)
            tag = "imu+rand" if on else "plain"
            rows.append(make_row("env", f"gym.make_vec N={n} {tag}", n, "env-steps/s", r, dt=wl.dt,
                                 series=f"env.vector.{tag}", imu=on, randomize=on))
    n = 1024 if quick else 4096
    wl = vector_env_workload(n, imu=True, randomize=True, actions="hover")
    r = _bench(wl, quick)
    rows.append(make_row("env", f"gym.make_vec N={n} imu+rand, hover actions", n, "env-steps/s", r,
                         dt=wl.dt, imu=True, randomize=True, actions="hover"))
    return rows


@section("aero")
def bench_aero(quick: bool) -> list[dict]:
    """Aerodynamics + Dryden wind ("storm") on vs off, alternately (see the module docstring)."""
    rows = []
    cases = [("plant.step_wrench", n, lambda n, on: plant_workload(
        n, aero=on, wind="storm" if on else None)) for n in ((1, 256) if quick else (1, 1024))]
    n_vec = 256 if quick else 1024
    # near-hover actions and no position/ground termination for both: the drifting vehicles
    # of the windy case then reset no more often than the others (kernel cost, not resets)
    cases.append(("gym.make_vec", n_vec, lambda n, on: vector_env_workload(
        n, imu=False, randomize=False, actions="hover", max_position_error=1e4,
        ground_altitude=None,
        **({"params": __import__("quad_env").QuadrotorParams.mambo(aero=True), "wind": "storm"}
           if on else {}))))
    for what, n, factory in cases:
        off, on = factory(n, False), factory(n, True)
        meter = CpuMeter()
        try:
            r = measure_alternately({"off": off.run, "on": on.run}, **_settings(quick))
        finally:
            off.close()
            on.close()
        fc = meter.foreign_cores()
        unit = "vehicle-steps/s" if what.startswith("plant") else "env-steps/s"
        for k, label in (("off", "no aero, no wind"), ("on", "aero + storm wind (Dryden)")):
            rows.append(make_row("aero", f"{what} N={n} {label}", n, unit,
                                 {**r[k], "foreign_cores": fc}, dt=off.dt,
                                 series=f"aero.{what}.{k}"))
        ratios = [a / b for a, b in zip(r["on"]["rates"], r["off"]["rates"])]
        rows.append({"section": "aero", "name": f"{what} N={n} aero+wind / off", "n": n,
                     "unit": "x", **_stats(ratios), "foreign_cores": fc, "series": "aero.ratio"})
    return rows


@section("policy")
def bench_policy(quick: bool) -> list[dict]:
    import policies

    rows = []
    big = 1024 if quick else 4096
    for name in policies.names():
        sizes = (1, big) if (quick or name != "adaptive") else POLICY_SIZES
        for n in sizes:
            wl = policy_workload(name, n)
            r = _bench(wl, quick)
            if n == 1:
                rows.append(_us_row("policy", f"{name}.predict N=1", r, series=f"policy.{name}",
                                    policy=name))
            else:
                rows.append(make_row("policy", f"{name}.predict N={n}", n, "vehicle-evals/s", r,
                                     series=f"policy.{name}", policy=name))
    return rows


@section("loop")
def bench_loop(quick: bool) -> list[dict]:
    wl = loop_single_workload()
    r = _bench(wl, quick)
    rows = [make_row("loop", "adaptive + gym.make N=1", 1, "env-steps/s", r, dt=wl.dt,
                     series="loop")]
    for n in (64, 1024) if quick else LOOP_SIZES:
        wl = loop_vector_workload(n)
        r = _bench(wl, quick)
        rows.append(make_row("loop", f"adaptive + gym.make_vec N={n}", n, "env-steps/s", r,
                             dt=wl.dt, series="loop"))
    return rows


# ---- first-call (JIT) times and memory, each in a fresh interpreter ----------------------------
def _probe_jit() -> None:
    """Subprocess body: times of the first calls a user makes, printed as one JSON line."""
    t = {}
    t0 = time.perf_counter()
    import gymnasium as gym

    import quad_env  # noqa: F401

    t["import quad_env"] = time.perf_counter() - t0
    s = time.perf_counter()
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    t["gym.make + first reset"] = time.perf_counter() - s
    s = time.perf_counter()
    env.step(env.action_space.sample())
    t["first step"] = time.perf_counter() - s
    s = time.perf_counter()
    import policies

    pol = policies.make("adaptive", env)
    obs, _ = env.reset()
    pol.predict(obs)
    t["import policies + first predict"] = time.perf_counter() - s
    s = time.perf_counter()
    venv = gym.make_vec(ENV_ID, num_envs=1024, imu=True, randomize=True)
    obs, _ = venv.reset(seed=0)
    venv.step(venv.action_space.sample())
    t["gym.make_vec N=1024 first reset + step"] = time.perf_counter() - s
    s = time.perf_counter()
    pv = policies.make("adaptive", venv)
    pv.predict(obs)
    t["first batched predict N=1024"] = time.perf_counter() - s
    t["total"] = time.perf_counter() - t0
    print("PROBE " + json.dumps(t))


def _probe_memory(n: int) -> None:
    """Subprocess body: peak RSS growth of a vector env of n (and with the controller)."""
    import gymnasium as gym

    import policies
    import quad_env  # noqa: F401

    warm = gym.make_vec(ENV_ID, num_envs=256, imu=True, randomize=True)  # loads every kernel
    wo, _ = warm.reset(seed=0)
    warm.step(warm.action_space.sample())
    policies.make("adaptive", warm).predict(wo)
    warm.close()
    del warm
    base = _reset_peak()
    venv = gym.make_vec(ENV_ID, num_envs=n, imu=True, randomize=True)
    obs, _ = venv.reset(seed=0)
    acts = _random_actions(n, 2)
    for i in range(20):
        venv.step(acts[i % 2])
    env_peak = _peak_rss()
    core = venv.unwrapped._core if hasattr(venv.unwrapped, "_core") else None
    arrays = 0
    if core is not None:
        arrays = sum(v.nbytes for v in vars(core).values() if isinstance(v, np.ndarray))
    pol = policies.make("adaptive", venv)
    st = pol.initial_state(n)
    done = np.zeros(n, dtype=bool)
    for _ in range(20):
        a, st = pol.predict(obs, st, done)
        obs, _, te, tr, _ = venv.step(a)
        done = te | tr
    loop_peak = _peak_rss()
    print("PROBE " + json.dumps({"n": n, "base": base, "env_peak": env_peak,
                                 "loop_peak": loop_peak, "core_array_bytes": arrays,
                                 "controller_state_bytes": int(st.nbytes)}))


def _status_kb(key: str) -> int | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def _reset_peak() -> int:
    """Reset the peak-RSS mark (Linux ``clear_refs`` 5) and return the current RSS (bytes)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass
    kb = _status_kb("VmRSS")
    if kb is None:
        import resource

        kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb * 1024


def _peak_rss() -> int:
    kb = _status_kb("VmHWM")
    if kb is None:
        import resource

        kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb * 1024


def _run_probe(call: str, env: dict | None = None, timeout: float = 900,
               env_replace: bool = False) -> dict:
    """Run ``from evaluate.bench import ...; call`` in a fresh interpreter; its PROBE line
    (``env`` added to this process's environment, or used as is with ``env_replace``)."""
    code = f"from evaluate.bench import _probe_jit, _probe_memory, _probe_vector; {call}"
    e = dict(env or {}) if env_replace else dict(os.environ)
    if not env_replace:
        e.update(env or {})
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=e, timeout=timeout)
    for line in proc.stdout.splitlines()[::-1]:
        if line.startswith("PROBE "):
            return json.loads(line[6:])
    raise RuntimeError(f"probe {call} failed (rc {proc.returncode}):\n{proc.stderr[-2000:]}")


@section("jit")
def bench_jit(quick: bool) -> list[dict]:
    """First-call times in fresh interpreters: warm = the on-disk JIT cache in use (the
    package's ``__pycache__``, or ``NUMBA_CACHE_DIR`` when set: what a user sees after the first
    run or ``python -m quad_env.warmup``); cold = an empty cache
    (``NUMBA_CACHE_DIR`` pointed at a new folder: every kernel compiles), then warm again
    from that folder."""
    runs: list[tuple[str, dict]] = [("warm (cache in use)", {})]
    tmp = None
    if not quick:
        tmp = tempfile.mkdtemp(prefix="quad-bench-jit-")
        runs = [("cold (empty cache)", {"NUMBA_CACHE_DIR": tmp}),
                ("warm (cache just written)", {"NUMBA_CACHE_DIR": tmp})] + runs
    rows = []
    try:
        for label, env in runs:
            got = _run_probe("_probe_jit()", env)
            for what, secs in got.items():
                rows.append({"section": "jit", "name": f"{what} [{label}]", "n": 1, "unit": "s",
                             "median": secs, "min": secs, "max": secs, "repeats": 1,
                             "cache": label.split()[0], "step": what})
    finally:
        if tmp:
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
    return rows


@section("memory")
def bench_memory(quick: bool) -> list[dict]:
    """Peak RSS per vehicle: (peak after 20 steps - RSS before making the env) / N, and the
    slope between two sizes (which removes the fixed cost)."""
    sizes = (1024,) if quick else (4096, 16384, 65536)
    got = [_run_probe(f"_probe_memory({n})") for n in sizes]
    rows = []
    for g in got:
        n = g["n"]
        for what, key in (("vector env", "env_peak"), ("vector env + adaptive", "loop_peak")):
            per = (g[key] - g["base"]) / n
            rows.append({"section": "memory", "name": f"peak RSS/vehicle {what} N={n}", "n": n,
                         "unit": "bytes/vehicle", "median": per, "min": per, "max": per,
                         "repeats": 1, "series": f"memory.{key}", **g})
        rows.append({"section": "memory", "name": f"env arrays/vehicle N={n}", "n": n,
                     "unit": "bytes/vehicle", "median": g["core_array_bytes"] / n,
                     "min": g["core_array_bytes"] / n, "max": g["core_array_bytes"] / n,
                     "repeats": 1})
    if len(got) >= 2:
        a, b = got[0], got[-1]
        for what, key in (("vector env", "env_peak"), ("vector env + adaptive", "loop_peak")):
            slope = ((b[key] - b["base"]) - (a[key] - a["base"])) / (b["n"] - a["n"])
            rows.append({"section": "memory", "name": f"peak RSS slope {what} N={a['n']}..{b['n']}",
                         "n": b["n"], "unit": "bytes/vehicle", "median": slope, "min": slope,
                         "max": slope, "repeats": 1})
    return rows


# ---- steady under load: beside a second busy process -----------------------------------------
LOAD_SIZES = (64, 4096)
LOAD_COMPETITOR_N = 1024


def _probe_vector(n: int, seconds: float) -> None:
    """Subprocess body: the vector env workload of ``bench env`` (IMU + randomization, random
    actions) for ``seconds``; median rate of 0.25 s windows as a PROBE line."""
    import numba

    wl = vector_env_workload(n, imu=True, randomize=True)
    wl.run()
    rates = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        rates.append(_timed(wl.run, 0.25))
    print("PROBE " + json.dumps({**_stats(rates), "threads": numba.get_num_threads(),
                                 "layer": numba.threading_layer()}), flush=True)


def _compete(n: int) -> None:
    """Subprocess body: the competing process, stepping its own vector env until killed."""
    wl = vector_env_workload(n, imu=True, randomize=True)
    wl.run()
    print("READY", flush=True)
    while True:
        wl.run()


def _start_competitor(n: int) -> subprocess.Popen:
    code = f"from evaluate.bench import _compete; _compete({n})"
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_NUM_THREADS",
                                                              "QUAD_ENV_NUM_THREADS")}
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                            env=env)
    line = proc.stdout.readline()  # blocks until its env stepped once (kernels loaded)
    if not line.startswith("READY"):
        proc.kill()
        raise RuntimeError(f"the competing process did not start (rc {proc.wait()})")
    return proc


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@section("load")
def bench_load(quick: bool) -> list[dict]:
    """The vector env (N = 64 and 4096, default threads) beside a second process stepping its
    own vector env (N = 1024, default threads), started and stopped here; against the same
    workload alone on one thread (``NUMBA_NUM_THREADS=1``), measured alternately (alone,
    loaded, alone, ...) in fresh interpreters. Target: loaded >= 0.5x the single-thread
    figure (its fair share of a 2-core machine). ``foreign_cores`` of the loaded rows counts
    the competitor too; the ``alone`` rows' load is what other users of the machine did."""
    rounds, secs = (1, 1.0) if quick else (3, 2.5)
    sizes = (64,) if quick else LOAD_SIZES
    base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_NUM_THREADS",
                                                               "QUAD_ENV_NUM_THREADS")}
    rows = []
    for n in sizes:
        alone, loaded, fc_alone, fc_loaded, threads, pids = [], [], [], [], None, []
        for _ in range(rounds):
            meter = CpuMeter()
            got = _run_probe(f"_probe_vector({n}, {secs})", dict(base, NUMBA_NUM_THREADS="1"),
                             env_replace=True)
            fc_alone.append(meter.foreign_cores())
            alone.append(got["median"])
            comp = _start_competitor(LOAD_COMPETITOR_N)
            pids.append(comp.pid)
            try:
                meter = CpuMeter()
                got = _run_probe(f"_probe_vector({n}, {secs})", base, env_replace=True)
                fc_loaded.append(meter.foreign_cores())
            finally:
                _stop(comp)
            loaded.append(got["median"])
            threads = got["threads"]
        ra, rl = _stats(alone), _stats(loaded)
        ratio = rl["median"] / ra["median"]
        pairs = [b / a for a, b in zip(alone, loaded)]
        fa = [x for x in fc_alone if x is not None]
        fl = [x for x in fc_loaded if x is not None]
        rows.append(make_row("load", f"gym.make_vec N={n} alone, 1 thread", n, "env-steps/s", ra,
                             dt=CTRL_DT, foreign_cores=max(fa) if fa else None, threads=1))
        rows.append(make_row(
            "load", f"gym.make_vec N={n} beside a N={LOAD_COMPETITOR_N} process", n,
            "env-steps/s", rl, dt=CTRL_DT, foreign_cores=max(fl) if fl else None,
            threads=threads, ratio_to_alone_1_thread=ratio, ratio_per_round=pairs,
            alone_1_thread=ra["median"], competitor_pids=pids))
    return rows


# ---- targets -------------------------------------------------------------------------------
def evaluate_targets(rows: list[dict], peers: dict | None = None) -> list[dict]:
    """The targets of the plant, env, controller and benchmark issues, checked on ``rows``."""
    out = []

    def add(what, sel, op, value, unit, pick=max):
        cand = [r for r in rows if sel(r)]
        if not cand:
            return
        best = pick(cand, key=lambda r: r["median"])
        fig = best["median"]
        met = fig >= value if op == ">=" else fig <= value
        out.append({"target": what, "figure": fig, "unit": unit, "op": op, "value": value,
                    "met": bool(met), "row": best["name"]})

    add("plant N=1 >= 100k steps/s", lambda r: r["name"] == "plant.step_wrench N=1", ">=", 1e5,
        "vehicle-steps/s")
    add("plant N>=4096 >= 2M vehicle-steps/s",
        lambda r: r["section"] == "plant" and r["n"] >= 4096, ">=", 2e6, "vehicle-steps/s")
    add("gym.make single env >= 50k steps/s (200 Hz / 1 kHz)",
        lambda r: r.get("series") == "env.single.thrust_torque", ">=", 5e4, "env-steps/s")
    add("gym.make_vec N=4096 >= 2M env-steps/s (IMU + randomization)",
        lambda r: r["name"] == "gym.make_vec N=4096 imu+rand", ">=", 2e6, "env-steps/s")
    add("adaptive predict N=1 <= 10 us", lambda r: r["name"] == "adaptive.predict N=1", "<=", 10.0,
        "us/call", pick=min)
    add("adaptive N=4096 >= 5M vehicle-evals/s", lambda r: r["name"] == "adaptive.predict N=4096",
        ">=", 5e6, "vehicle-evals/s")
    add("closed loop on the vector env >= 1M env-steps/s",
        lambda r: r["section"] == "loop" and r["n"] > 1, ">=", 1e6, "env-steps/s")
    add("first gym.make + reset on a warm cache < 10 s",
        lambda r: r["section"] == "jit" and r.get("step") == "gym.make + first reset"
        and r.get("cache") == "warm", "<=", 10.0, "s", pick=min)
    for r in rows:
        if r["section"] == "load" and "ratio_to_alone_1_thread" in r:
            out.append({"target": f"vector env N={r['n']} beside a second busy process >= 0.5x "
                                  f"its single-thread figure alone",
                        "figure": r["ratio_to_alone_1_thread"], "unit": "x", "op": ">=",
                        "value": 0.5, "met": bool(r["ratio_to_alone_1_thread"] >= 0.5),
                        "row": r["name"]})
        if r.get("series") == "aero.ratio":
            out.append({"target": f"{r['name']} >= 0.8x", "figure": r["median"], "unit": "x",
                        "op": ">=", "value": 0.8, "met": bool(r["median"] >= 0.8),
                        "row": r["name"]})
    for p in (peers or {}).get("pairs", []):
        if p.get("target_ratio"):
            met = p["ratio_median"] >= p["target_ratio"]
            out.append({"target": f"{p['name']} >= {p['target_ratio']:g}x {p['peer']}",
                        "figure": p["ratio_median"], "unit": "x", "op": ">=",
                        "value": p["target_ratio"], "met": bool(met), "row": p["name"]})
    return out


# ---- output --------------------------------------------------------------------------------
def machine_info() -> dict:
    import numba

    try:
        threads = numba.get_num_threads()
    except Exception:  # noqa: BLE001
        threads = numba.config.NUMBA_NUM_THREADS
    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": _cpu_name(),
        "cpus": os.cpu_count(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "numba_threads": threads,
        "numba_threading_layer": _threading_layer(),
        "executable": sys.executable,
    }


def _threading_layer() -> str:
    """The threading layer numba's parallel kernels ran on (after one ran), else the setting."""
    import numba

    try:
        return numba.threading_layer()
    except ValueError:
        return f"not started yet (NUMBA_THREADING_LAYER={numba.config.THREADING_LAYER})"


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _load() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def _fmt(x: float) -> str:
    if x is None:
        return "-"
    ax = abs(x)
    if ax >= 100:
        return f"{x:,.0f}"
    if ax >= 1:
        return f"{x:.2f}"
    return f"{x:.3g}"


def format_rows(rows: list[dict]) -> str:
    lines = [f"{'benchmark':<52} {'median':>13} {'min':>13} {'max':>13}  {'unit':<16} "
             f"{'sim s/s':>11} {'others':>6}"]
    for r in rows:
        sim = r.get("sim_s_per_s")
        fc = r.get("foreign_cores")
        lines.append(f"{r['name']:<52} {_fmt(r['median']):>13} {_fmt(r['min']):>13} "
                     f"{_fmt(r['max']):>13}  {r['unit']:<16} {_fmt(sim) if sim else '':>11} "
                     f"{'' if fc is None else f'{fc:.2f}':>6}")
    return "\n".join(lines)


def format_targets(targets: list[dict]) -> str:
    lines = []
    for t in targets:
        mark = "met   " if t["met"] else "MISSED"
        lines.append(f"  [{mark}] {t['target']:<64} {_fmt(t['figure'])} {t['unit']}  ({t['row']})")
    return "\n".join(lines)


def plot_scaling(result: dict, path: str | os.PathLike) -> Path | None:
    """Log-log plot: env-steps/s and wall time per simulated second against N, ours and peers
    (None when the result has no stepping rows)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quad_env.atomic import save_figure

    series: dict[str, list[tuple[int, float, float]]] = {}
    labels = {"plant": "ours: plant.step_wrench",
              "env.single.thrust_torque": "ours: gym.make (N=1)",
              "env.vector.imu+rand": "ours: gym.make_vec, IMU + randomization",
              "env.vector.plain": "ours: gym.make_vec",
              "loop": "ours: adaptive controller + env"}
    for r in result["rows"]:
        s = r.get("series")
        if s in labels and "ctrl_dt" in r:
            series.setdefault(s, []).append((r["n"], r["median"], r["wall_per_sim_s"]))
    for p in (result.get("peers") or {}).get("pairs", []):
        if p.get("plot") and p.get("peer_dt"):
            key = f"peer: {p['plot']}"
            labels[key] = key
            rate = p["peer_median"]
            series.setdefault(key, []).append((p["n"], rate, p["n"] / (rate * p["peer_dt"])))
    if not series:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2))
    for key, pts in series.items():
        pts = sorted(pts)
        ns = [p[0] for p in pts]
        style = "--" if key.startswith("peer") else "-"
        axes[0].loglog(ns, [p[1] for p in pts], style, marker="o", label=labels.get(key, key))
        axes[1].loglog(ns, [p[2] for p in pts], style, marker="o", label=labels.get(key, key))
    axes[0].set_xlabel("N (vehicles)")
    axes[0].set_ylabel("env-steps/s (vehicle control steps per wall second)")
    axes[1].set_xlabel("N (vehicles)")
    axes[1].set_ylabel("wall seconds per simulated second (all N)")
    axes[1].axhline(1.0, color="grey", lw=0.8, ls=":")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(fontsize=7.5, loc="upper left")
    load = result.get("load_start")
    fig.suptitle(f"quad_env scaling ({result['machine']['cpus']} CPUs, load {load}; "
                 f"{'quick' if result['quick'] else 'full'} run)")
    fig.tight_layout()
    out = save_figure(fig, path, dpi=110)
    plt.close(fig)
    return out


def run_bench(which: str = "all", quick: bool = False, json_path: str | None = None,
              peers: bool = False) -> dict:
    names = list(SECTIONS) if which == "all" else [which]
    for n in names:
        if n not in SECTIONS:
            raise KeyError(f"unknown benchmark section {n!r}; known: {', '.join(SECTIONS)}, all")
    t0 = time.perf_counter()
    rows: list[dict] = []
    loads = {}
    load_start = _load()
    print(f"[bench] load average {load_start} on {os.cpu_count()} CPUs", flush=True)
    for n in names:
        print(f"[bench] {n} ...", flush=True)
        la = _load()
        got = SECTIONS[n](quick)
        loads[n] = {"before": la, "after": _load()}
        rows.extend(got)
        print(format_rows(got), flush=True)
        print(f"[bench] {n}: load average {la} -> {loads[n]['after']}", flush=True)
    result = {"quick": quick, "sections": names, "rows": rows,
              "load_start": load_start, "load": loads,
              "command": "python -m evaluate " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["bench"]
              else None}
    if peers:
        from evaluate import bench_peers

        result["peers"] = bench_peers.run_peers(names, quick)
    result["machine"] = machine_info()
    result["targets"] = evaluate_targets(rows, result.get("peers"))
    result["load_end"] = _load()
    result["wall_time_s"] = time.perf_counter() - t0
    if result["targets"]:
        print("[bench] targets:\n" + format_targets(result["targets"]), flush=True)
    print(f"[bench] load average at the end {result['load_end']}; {result['wall_time_s']:.0f} s")
    if json_path:
        from quad_env.atomic import write_json

        write_json(json_path, result)
        print(f"[bench] wrote {json_path}")
        png = Path(json_path).with_suffix(".png")
        try:
            if plot_scaling(result, png) is not None:
                print(f"[bench] wrote {png}")
        except ImportError as exc:  # matplotlib missing
            print(f"[bench] no scaling plot: {exc}")
    return result


# ---- Markdown tables of a result file (for the README's Performance section) ------------------
def markdown(result: dict) -> str:
    """Markdown tables of a ``--json`` result: our rows by section, the targets, the peer
    pairs. ``python -m evaluate.bench markdown FILE.json`` prints them."""
    out = []
    m = result["machine"]
    out.append(f"Machine: {m.get('processor', '')}, {m['cpus']} CPUs, numba {m['numba']} "
               f"({m['numba_threads']} threads), numpy {m['numpy']}, Python {m['python']}; "
               f"load average {result.get('load_start')} at the start, "
               f"{result.get('load_end')} at the end; {result.get('wall_time_s', 0):.0f} s.")
    titles = {"plant": "Plant", "env": "Environments", "policy": "Controllers",
              "loop": "Closed loop", "jit": "First calls (JIT)", "memory": "Memory",
              "load": "Beside a second busy process"}
    for sec in result["sections"]:
        rows = [r for r in result["rows"] if r["section"] == sec]
        if not rows:
            continue
        out.append(f"\n**{titles.get(sec, sec)}**\n")
        if sec in ("jit", "memory"):
            out.append("| what | value | unit |\n|---|---:|---|")
            for r in rows:
                out.append(f"| {r['name']} | {_fmt(r['median'])} | {r['unit']} |")
            continue
        out.append("| benchmark | median | min | max | unit | sim s / wall s | other load |\n"
                   "|---|---:|---:|---:|---|---:|---:|")
        for r in rows:
            sim = r.get("sim_s_per_s")
            fc = r.get("foreign_cores")
            out.append(f"| {r['name']} | {_fmt(r['median'])} | {_fmt(r['min'])} | "
                       f"{_fmt(r['max'])} | {r['unit']} | {_fmt(sim) if sim else ''} | "
                       f"{'' if fc is None else f'{fc:.2f}'} |")
    if result.get("targets"):
        out.append("\n**Targets**\n\n| target | figure | met |\n|---|---:|---|")
        for t in result["targets"]:
            out.append(f"| {t['target']} | {_fmt(t['figure'])} {t['unit']} | "
                       f"{'yes' if t['met'] else '**no**'} |")
    pairs = (result.get("peers") or {}).get("pairs", [])
    if pairs:
        out.append("\n**Peers (measured alternately in the same run)**\n\n"
                   "| workload | peer | ours | peer | ours/peer (min-max) | unit | "
                   "sim s / wall s ours, peer | other load |\n"
                   "|---|---|---:|---:|---:|---|---:|---:|")
        for p in pairs:
            fc = p.get("foreign_cores")
            out.append(f"| {p['name']} | {p['peer']} | {_fmt(p['ours_median'])} | "
                       f"{_fmt(p['peer_median'])} | {p['ratio_median']:.1f}x "
                       f"({p['ratio_min']:.1f}-{p['ratio_max']:.1f}) | {p['unit']} | "
                       f"{_fmt(p['ours_sim_s_per_s'])}, {_fmt(p['peer_sim_s_per_s'])} | "
                       f"{'' if fc is None else f'{fc:.2f}'} |")
        notes = []
        for p in pairs:
            if p.get("note") and p["note"] not in notes:
                notes.append(p["note"])
        if notes:
            out.append("\nRates and settings: " + "; ".join(notes) + ".")
    return "\n".join(out) + "\n"


if __name__ == "__main__":  # python -m evaluate.bench markdown FILE.json
    if len(sys.argv) == 3 and sys.argv[1] == "markdown":
        print(markdown(json.loads(Path(sys.argv[2]).read_text())))
    else:
        print("usage: python -m evaluate.bench markdown RESULT.json "
              "(benchmarks run with: python -m evaluate bench ...)")
        sys.exit(2)
