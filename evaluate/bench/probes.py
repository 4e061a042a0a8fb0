"""The sections of ``python -m evaluate bench`` that run in fresh interpreters: first-call (JIT)
times, peak memory, and the vector env beside a second busy process (``load``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from evaluate.bench.measure import (CTRL_DT, ENV_ID, CpuMeter, make_row, section, stats,
                                    timed)
from evaluate.bench.workloads import random_actions, vector_env_workload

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
    acts = random_actions(n, 2)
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
    """Run ``from evaluate.bench.probes import ...; call`` in a fresh interpreter; its PROBE line
    (``env`` added to this process's environment, or used as is with ``env_replace``)."""
    code = f"from evaluate.bench.probes import _probe_jit, _probe_memory, _probe_vector; {call}"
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
        rates.append(timed(wl.run, 0.25))
    print("PROBE " + json.dumps({**stats(rates), "threads": numba.get_num_threads(),
                                 "layer": numba.threading_layer()}), flush=True)


def _compete(n: int) -> None:
    """Subprocess body: the competing process, stepping its own vector env until killed."""
    wl = vector_env_workload(n, imu=True, randomize=True)
    wl.run()
    print("READY", flush=True)
    while True:
        wl.run()


def _start_competitor(n: int) -> subprocess.Popen:
    code = f"from evaluate.bench.probes import _compete; _compete({n})"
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
        ra, rl = stats(alone), stats(loaded)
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
