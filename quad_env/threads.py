"""Threads of the parallel kernels: steady throughput beside other busy processes.

A ``parallel=True`` kernel splits its vehicles statically over numba's threads (numba's OpenMP
layer: ``#pragma omp for``, no dynamic schedule) and returns when the slowest thread is done.
Beside another process that keeps a core busy, two things made that collapse (measured on the
2-core machine, issue 16: 6k env-steps/s at N = 64 against 450k alone on one thread):

1. GNU OpenMP's idle threads spin (``OMP_WAIT_POLICY`` unset: up to ~300k spins) between
   kernels, burning the core the other process and our own second thread need. Fix: passive
   waiting (``OMP_WAIT_POLICY=PASSIVE``), which libgomp reads once, when it loads; so
   ``configure()`` (run by ``import quad_env``) sets it, starts numba's thread pool (which
   loads libgomp) and restores the environment, leaving torch's own libgomp and child
   processes as they were. An ``OMP_WAIT_POLICY`` you set yourself is kept.
2. A kernel waits for a thread that the scheduler has parked for a whole time slice
   (milliseconds) while another process runs. Fix: a kernel uses at most one thread per
   ``MIN_VEHICLES_PER_THREAD`` vehicles (so one thread, no fork/join, below 512) and, by
   default, no more threads than there are free cores at the moment (``free_cores``, from
   the kernel's count of runnable tasks, sampled every 0.2 s): on a busy machine a second
   thread cannot run anyway.

Thread count: ``threads_for(n) = min(numba.get_num_threads(), n // MIN_VEHICLES_PER_THREAD,
free_cores())``, at least 1, or with ``QUAD_ENV_NUM_THREADS=k`` (environment variable, read
at import) ``min(numba.get_num_threads(), n // MIN_VEHICLES_PER_THREAD, k)`` whatever the load.
``NUMBA_NUM_THREADS`` caps numba's pool; ``numba.set_num_threads(k)`` is honoured per calling
thread. Results do not depend on the thread count (every vehicle is computed by the same code,
independently), so adapting it to the load changes speed only.

Threading layer: OpenMP (``omp``). TBB is not installable here (no ``libtbb``; the ``tbb``
package is not on this project's registry), and the ``workqueue`` layer is not thread-safe
(concurrent calls from two Python threads abort the process). ``NUMBA_THREADING_LAYER``
still overrides it.
"""

from __future__ import annotations

import inspect
import os
import time

__all__ = ["MIN_VEHICLES_PER_THREAD", "PARALLEL_MIN_VEHICLES", "max_threads", "threads_for",
           "free_cores", "configure", "run_parallel", "row_kernels", "kernel_for", "run_rows"]

#: below this many vehicles per thread the fork/join of a parallel kernel is not worth it on a
#: shared machine (one vehicle-step of the env kernel is ~2 us: 256 vehicles ~0.5 ms)
MIN_VEHICLES_PER_THREAD = 256

#: the batched wrappers run their serial kernel below this size; from it on, the parallel
#: kernel (on one thread below ``2 * MIN_VEHICLES_PER_THREAD``: its body is 2-3x faster than
#: the serial kernel's, numba marking a parallel kernel's arguments noalias). Measured
#: break-even with the serial kernel: 8-16 vehicles.
PARALLEL_MIN_VEHICLES = 32


def _env_threads() -> int:
    raw = os.environ.get("QUAD_ENV_NUM_THREADS", "").strip()
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    if not raw:
        return max(1, cpus)
    try:
        k = int(raw)
    except ValueError:
        raise ValueError(f"QUAD_ENV_NUM_THREADS must be an integer >= 1, got {raw!r}") from None
    if k < 1:
        raise ValueError(f"QUAD_ENV_NUM_THREADS must be an integer >= 1, got {raw!r}")
    return k


def _cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


_CPUS = _cpus()
_CAP = _env_threads()
#: without QUAD_ENV_NUM_THREADS the thread count follows the free cores (``free_cores``)
_ADAPTIVE = not os.environ.get("QUAD_ENV_NUM_THREADS", "").strip()
_configured = False


def max_threads() -> int:
    """The cap from ``QUAD_ENV_NUM_THREADS`` (or the CPUs available to this process)."""
    return _CAP


def configure() -> None:
    """Passive waiting for numba's OpenMP threads (see the module docstring); once."""
    global _configured
    if _configured:
        return
    _configured = True
    import numba

    had = "OMP_WAIT_POLICY" in os.environ
    if not had:
        os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    try:
        numba.get_num_threads()  # launches numba's thread pool: libgomp loads and reads it
    except Exception:  # noqa: BLE001  (no usable threading layer: kernels then fail by name)
        pass
    finally:
        if not had:
            del os.environ["OMP_WAIT_POLICY"]


#: how often the free cores are sampled (s)
LOAD_SAMPLE_PERIOD = 0.2
_free = [0.0, 1 << 30]  # [time of the last sample, free cores then]


def free_cores() -> int:
    """Cores not busy with other tasks right now, from the kernel's count of runnable tasks
    (``/proc/loadavg``, 4th field, minus this thread; scaled to the CPUs this process may use
    when the machine has more); sampled at most every ``LOAD_SAMPLE_PERIOD`` s. Called
    between kernels, when this process's passive workers sleep. Large when unknown."""
    now = time.monotonic()
    if now - _free[0] < LOAD_SAMPLE_PERIOD:
        return _free[1]
    _free[0] = now
    try:
        with open("/proc/loadavg", "rb") as fh:
            running = int(fh.read().split()[3].split(b"/")[0])
    except (OSError, ValueError, IndexError):
        _free[1] = 1 << 30
        return _free[1]
    others = max(0, running - 1) * _CPUS / max(_CPUS, os.cpu_count() or _CPUS)
    _free[1] = max(1, int(round(_CPUS - others)))
    return _free[1]


def threads_for(n: int) -> int:
    """Threads for a parallel kernel over ``n`` vehicles: at most one per
    ``MIN_VEHICLES_PER_THREAD`` vehicles, numba's setting, and either ``QUAD_ENV_NUM_THREADS``
    (fixed) or, by default, the free cores (``free_cores``: on a busy machine a second thread
    only waits for the scheduler)."""
    import numba

    k = max(1, min(n // MIN_VEHICLES_PER_THREAD, _CAP, numba.get_num_threads()))
    if k > 1 and _ADAPTIVE:
        k = max(1, min(k, free_cores()))
    return k


def _thread_setters():
    """numba's own C-level get/set of the calling thread's count (about 0.3 us against 4-8 us
    for the checked public functions; numba's pool is running after ``configure``)."""
    import numba

    try:
        from numba.np.ufunc import parallel as p

        numba.get_num_threads()  # launches the pool, binding p._get/_set_num_threads
        return p._get_num_threads, p._set_num_threads
    except (ImportError, AttributeError):
        return numba.get_num_threads, numba.set_num_threads


_GET = _SET = None


def run_parallel(n: int, kernel, *args):
    """``kernel(*args)`` (a ``parallel=True`` kernel over ``n`` vehicles) on
    ``threads_for(n)`` threads; numba's per-thread setting is restored afterwards."""
    global _GET, _SET
    if _GET is None:
        _GET, _SET = _thread_setters()
    prev = _GET()
    k = min(n // MIN_VEHICLES_PER_THREAD, _CAP, prev)
    if k > 1 and _ADAPTIVE:
        k = min(k, free_cores())
    k = max(1, k)
    if k == prev:
        return kernel(*args)
    _SET(k)
    try:
        return kernel(*args)
    finally:
        _SET(prev)


# ---- batched kernels from one loop body -----------------------------------------------------
#: the compile options of the generated kernels (those of every kernel of the package)
_ROW_JIT = dict(cache=True, nogil=True, error_model="numpy")
_ROW_LOOP = """def {name}({params}):
    for i in {loop}({first}.shape[0]):
{body}
"""


def row_kernels(name: str, params: str, body: str, namespace: dict):
    """``(serial, parallel)``: the two batched kernels of one loop body.

    ``body`` computes vehicle ``i`` of the batch from the arrays named in ``params`` (one or
    more statements, e.g. ``"imu_measure_into(a[i], b[i], out[i])"``; the first parameter's
    leading axis is the vehicle axis); ``namespace`` is the calling module's ``globals()``,
    where the names in ``body`` are looked up. Both kernels take ``params`` and run ``body``
    for every ``i``: ``serial`` in a ``range`` loop, ``parallel`` in a ``prange`` loop
    (``parallel=True``). One body serves both, so the two agree bit for bit; ``run_rows``
    picks one by the batch size.

    Why source text: the loop is then exactly the hand-written one. A loop calling a row
    function instead (even one numba inlines) increments and decrements the reference count of
    every array argument per row: 10-20% slower at ~100 ns a row (measured). The kernels
    carry the calling module's name and file, as ``name + "_serial"`` / ``name + "_parallel"``:
    numba caches them (``cache=True``) beside that module's own kernels and recompiles them
    when that file changes (and, like every kernel of the package, when any of its modules
    changes: ``quad_env._jit_cache``).
    """
    import numba

    names = [p.strip() for p in params.split(",") if p.strip()]
    if not names:
        raise TypeError(f"row_kernels({name!r}): params must name the batch arrays")
    body = "\n".join("        " + line.strip() for line in body.strip().splitlines())
    line = inspect.currentframe().f_back.f_lineno
    out = []
    # the calling module's names as they are now (the kernels the body calls are defined above
    # the call), and numba's prange
    glb = {**namespace, "_prange": numba.prange}
    for kind, loop in (("serial", "range"), ("parallel", "_prange")):
        qual = f"{name}_{kind}"
        src = _ROW_LOOP.format(name=qual, params=", ".join(names), loop=loop, first=names[0],
                               body=body)
        code = compile(src, namespace["__file__"], "exec")
        local: dict = {}
        exec(code, glb, local)  # noqa: S102 (a generated loop)
        fn = local[qual]
        fn.__code__ = fn.__code__.replace(co_firstlineno=line)  # the call's line (cache file)
        fn.__module__ = namespace["__name__"]
        fn.__qualname__ = qual
        fn.__doc__ = f"Batched over the leading axis of ``{names[0]}`` ({kind}): {body.strip()}"
        out.append(numba.njit(parallel=kind == "parallel", **_ROW_JIT)(fn))
    return tuple(out)


def kernel_for(n: int, serial, parallel):
    """The kernel of a ``row_kernels`` pair to call for ``n`` vehicles: ``serial`` below
    ``PARALLEL_MIN_VEHICLES``, else ``parallel`` on ``threads_for(n)`` threads."""
    if n < PARALLEL_MIN_VEHICLES:
        return serial
    return lambda *args: run_parallel(n, parallel, *args)


def run_rows(serial, parallel, *args):
    """Run ``kernel_for(n, serial, parallel)`` on the batch ``args`` (``n`` vehicles along the
    first argument's leading axis)."""
    n = args[0].shape[0]
    if n < PARALLEL_MIN_VEHICLES:
        return serial(*args)
    return run_parallel(n, parallel, *args)
