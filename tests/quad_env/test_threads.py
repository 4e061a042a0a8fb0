"""Thread policy of the parallel kernels (issue 16, item 7; throughput itself is measured by
``python -m evaluate bench load``, not here)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

import quad_env
from quad_env import threads

ROOT = Path(quad_env.__file__).resolve().parent.parent


def _python(code: str, **env) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY",)}
    e.update(PYTHONPATH=str(ROOT), **env)
    return subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, text=True,
                          timeout=300)


def test_numba_openmp_threads_wait_passively_and_the_environment_is_restored():
    """libgomp reads OMP_WAIT_POLICY once, when it loads: import quad_env sets it for numba's
    pool only (OMP_DISPLAY_ENV makes libgomp print what it read)."""
    got = _python("import os, quad_env, numba; print('policy', os.environ.get('OMP_WAIT_POLICY'),"
                  " numba.threading_layer())", OMP_DISPLAY_ENV="TRUE")
    assert got.returncode == 0, got.stderr
    assert "OMP_WAIT_POLICY = 'PASSIVE'" in got.stderr, got.stderr[-2000:]
    assert "policy None omp" in got.stdout  # restored: torch and child processes unaffected
    mine = _python("import quad_env, numba; numba.get_num_threads()", OMP_DISPLAY_ENV="TRUE",
                   OMP_WAIT_POLICY="ACTIVE")
    assert "OMP_WAIT_POLICY = 'ACTIVE'" in mine.stderr  # a user's own setting is kept


def test_thread_count_rule(monkeypatch):
    monkeypatch.setattr(threads, "free_cores", lambda: 1 << 30)  # an idle machine
    cap = min(threads.max_threads(), numba.get_num_threads())
    assert threads.threads_for(64) == 1
    assert threads.threads_for(2 * threads.MIN_VEHICLES_PER_THREAD) == min(2, cap)
    assert threads.threads_for(10**6) == cap


def test_quad_env_num_threads_override_and_bad_values():
    ok = _python("from quad_env import threads; print(threads.max_threads(), "
                 "threads.threads_for(10**6))", QUAD_ENV_NUM_THREADS="1")
    assert ok.returncode == 0 and ok.stdout.split() == ["1", "1"], ok.stderr
    bad = _python("import quad_env", QUAD_ENV_NUM_THREADS="zero")
    assert bad.returncode != 0 and "QUAD_ENV_NUM_THREADS must be an integer >= 1" in bad.stderr


def test_results_do_not_depend_on_the_thread_count():
    """The vector env above the parallel threshold: 2 threads, 1 thread and the serial size
    class give the same bits."""
    import gymnasium as gym

    n = 2 * threads.MIN_VEHICLES_PER_THREAD + 5
    acts = np.random.default_rng(0).uniform(-1, 1, (30, n, 4)).astype(np.float32)

    def trace(k):
        old = numba.get_num_threads()
        numba.set_num_threads(min(k, numba.config.NUMBA_NUM_THREADS))
        try:
            venv = gym.make_vec("quad_env/RandomTrack-v0", num_envs=n)
            out = [venv.reset(seed=7)[0]]
            for a in acts:
                out.append(venv.step(a)[0])
            return np.stack(out)
        finally:
            numba.set_num_threads(old)

    np.testing.assert_array_equal(trace(2), trace(1))


def test_thread_count_follows_the_free_cores(monkeypatch):
    """By default a second thread is used only when a core is free (``/proc/loadavg``'s
    runnable tasks); QUAD_ENV_NUM_THREADS fixes the count instead."""
    monkeypatch.setattr(threads, "_ADAPTIVE", True)
    monkeypatch.setattr(threads, "_CAP", 2)
    monkeypatch.setattr(numba, "get_num_threads", lambda: 2)
    monkeypatch.setattr(threads, "free_cores", lambda: 1)
    assert threads.threads_for(4096) == 1
    monkeypatch.setattr(threads, "free_cores", lambda: 2)
    assert threads.threads_for(4096) == 2
    monkeypatch.setattr(threads, "_ADAPTIVE", False)
    monkeypatch.setattr(threads, "free_cores", lambda: 1)
    assert threads.threads_for(4096) == 2


def test_free_cores_reads_the_runnable_tasks(tmp_path, monkeypatch):
    fake = tmp_path / "loadavg"
    real_open = open

    def fake_open(path, *a, **k):
        return real_open(fake if path == "/proc/loadavg" else path, *a, **k)

    monkeypatch.setattr("builtins.open", fake_open)
    monkeypatch.setattr(threads, "_CPUS", 2)
    monkeypatch.setattr(threads.os, "cpu_count", lambda: 2)
    for running, free in ((1, 2), (2, 1), (7, 1)):
        fake.write_text(f"5.15 5.78 4.97 {running}/166 25341\n")
        threads._free[0] = -1e9  # force a new sample
        assert threads.free_cores() == free


# ---- batched kernels from one loop body (threads.row_kernels / run_rows) ---------------------
_ROW_MODULE = '''
import numba as nb
from quad_env.threads import row_kernels

@nb.njit(cache=True)
def scaled_into(x, k, i):
    return k * x + i

scaled_serial, scaled_parallel = row_kernels("scaled", "x, k, out",
                                             "out[i] = scaled_into(x[i], k, i)", globals())
'''


def test_row_kernels_serial_and_parallel_agree_and_carry_the_modules_names(tmp_path, monkeypatch):
    (tmp_path / "rowmod.py").write_text(_ROW_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    import rowmod

    x = np.linspace(-1.0, 1.0, 40)
    a, b = np.empty(40), np.empty(40)
    rowmod.scaled_serial(x, 3.0, a)
    rowmod.scaled_parallel(x, 3.0, b)
    assert np.array_equal(a, 3.0 * x + np.arange(40))
    assert a.tobytes() == b.tobytes()
    for kernel, kind in ((rowmod.scaled_serial, "serial"), (rowmod.scaled_parallel, "parallel")):
        assert kernel.py_func.__qualname__ == f"scaled_{kind}"
        assert kernel.py_func.__module__ == "rowmod"
        assert list(kernel.py_func.__code__.co_varnames[:3]) == ["x", "k", "out"]
        assert kernel.py_func.__code__.co_filename == str(tmp_path / "rowmod.py")
        assert kernel.targetoptions.get("parallel", False) == (kind == "parallel")


def test_row_kernels_are_cached_by_numba_beside_the_rows_module(tmp_path):
    """A fresh process loads both generated kernels from numba's cache (a factory's closure
    would miss: numba keys a closure's cache entry by its cells, a dispatcher that pickles
    differently in every process)."""
    (tmp_path / "rowmod.py").write_text(_ROW_MODULE)
    code = ("import numpy as np, rowmod; x = np.ones(4); o = np.empty(4); "
            "rowmod.scaled_serial(x, 2.0, o); rowmod.scaled_parallel(x, 2.0, o); "
            "print(sum(rowmod.scaled_serial.stats.cache_hits.values()), "
            "sum(rowmod.scaled_parallel.stats.cache_hits.values()))")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), str(ROOT)])
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                           timeout=300) for _ in range(2)]
    assert all(r.returncode == 0 for r in runs), runs[-1].stderr[-2000:]
    assert runs[0].stdout.split() == ["0", "0"]  # compiled
    assert runs[1].stdout.split() == ["1", "1"]  # loaded
    cached = sorted(p.name.split("-")[0] for p in (tmp_path / "__pycache__").glob("*.nbi"))
    assert cached == ["rowmod.scaled_into", "rowmod.scaled_parallel", "rowmod.scaled_serial"]


def test_run_rows_takes_the_serial_kernel_below_the_threshold(monkeypatch):
    calls = []
    serial = lambda x: calls.append("serial")  # noqa: E731
    parallel = lambda x: calls.append("parallel")  # noqa: E731
    monkeypatch.setattr(threads, "run_parallel", lambda n, kernel, *args: kernel(*args))
    threads.run_rows(serial, parallel, np.zeros(threads.PARALLEL_MIN_VEHICLES - 1))
    threads.run_rows(serial, parallel, np.zeros(threads.PARALLEL_MIN_VEHICLES))
    assert calls == ["serial", "parallel"]


def test_the_threshold_is_defined_once():
    """``PARALLEL_MIN_VEHICLES`` lives in quad_env.threads; the modules built on row_kernels
    import it rather than define their own."""
    pkg = ROOT / "quad_env"
    for path in [*(pkg / "sensors").glob("*.py"), *(pkg / "trajectories").glob("*.py"),
                 pkg / "so3.py"]:
        assert "PARALLEL_MIN_VEHICLES =" not in path.read_text(), path
