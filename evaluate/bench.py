"""Throughput benchmarks: ``python -m evaluate bench [plant|env|policy|loop|all]``.

Every figure is the median of at least 3 timed repeats after a warm-up call, reported with the
minimum and maximum. Throughput is in vehicle control steps per second: one step is one
control period (200 Hz by default) with all its physics substeps (5 at 1 kHz).
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Callable

import numpy as np

SECTIONS: dict[str, Callable[[bool], list[dict]]] = {}


def section(name: str):
    def deco(fn):
        SECTIONS[name] = fn
        return fn

    return deco


def measure(run: Callable[[], int], *, repeats: int = 5, min_time: float = 0.2) -> dict:
    """Time ``run`` (which returns the number of vehicle-steps it did) ``repeats`` times, each
    repeat looping until ``min_time`` seconds; returns median/min/max rates per second."""
    run()  # warm-up (JIT compilation, caches)
    rates = []
    for _ in range(max(3, repeats)):
        count = 0
        t0 = time.perf_counter()
        while True:
            count += run()
            elapsed = time.perf_counter() - t0
            if elapsed >= min_time:
                break
        rates.append(count / elapsed)
    return {"median": statistics.median(rates), "min": min(rates), "max": max(rates), "repeats": len(rates)}


@section("plant")
def bench_plant(quick: bool) -> list[dict]:
    from quad_env import QuadrotorParams
    from quad_env.dynamics import Plant

    params = QuadrotorParams.mambo()
    rows = []
    sizes = (1, 64, 1024) if quick else (1, 64, 1024, 4096, 16384)
    for n in sizes:
        plant = Plant(params, n)
        plant.reset(position=[0.0, 0.0, -4.0])
        thrust = np.full(n, params.weight)
        torque = np.zeros((n, 3))
        steps = max(1, 20000 // n)

        def run(plant=plant, thrust=thrust, torque=torque, steps=steps, n=n):
            for _ in range(steps):
                plant.step_wrench(thrust, torque)
            return steps * n

        r = measure(run, repeats=3 if quick else 5, min_time=0.05 if quick else 0.3)
        rows.append({"section": "plant", "name": f"plant.step_wrench N={n}", "n": n, "unit": "vehicle-steps/s", **r})
    return rows


def machine_info() -> dict:
    import numba

    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "numba_threads": numba.config.NUMBA_NUM_THREADS,
    }


def format_rows(rows: list[dict]) -> str:
    lines = [f"{'benchmark':<48} {'median':>14} {'min':>14} {'max':>14}  unit"]
    for r in rows:
        lines.append(
            f"{r['name']:<48} {r['median']:>14,.0f} {r['min']:>14,.0f} {r['max']:>14,.0f}  {r['unit']}"
        )
    return "\n".join(lines)


def run_bench(which: str = "all", quick: bool = False, json_path: str | None = None) -> dict:
    names = list(SECTIONS) if which == "all" else [which]
    for n in names:
        if n not in SECTIONS:
            raise KeyError(f"unknown benchmark section {n!r}; known: {', '.join(SECTIONS)}")
    t0 = time.perf_counter()
    rows: list[dict] = []
    for n in names:
        print(f"[bench] {n} ...", flush=True)
        got = SECTIONS[n](quick)
        rows.extend(got)
        print(format_rows(got), flush=True)
    result = {"machine": machine_info(), "quick": quick, "rows": rows, "wall_time_s": time.perf_counter() - t0}
    if json_path:
        from evaluate.io import write_json

        write_json(json_path, result)
        print(f"[bench] wrote {json_path}")
    return result
