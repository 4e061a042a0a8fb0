"""How ``python -m evaluate bench`` measures: repeated timed calls (``measure``, alternately for
several workloads: ``measure_alternately``), the CPU other processes used meanwhile
(``CpuMeter``), result rows (``make_row``, ``us_row``), the section registry (``SECTIONS``,
``@section``) and the number format of the tables."""

from __future__ import annotations

import os
import statistics
import time
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from evaluate.bench.workloads import Workload

SECTIONS: dict[str, Callable[[bool], list[dict]]] = {}

#: the default control period of the environments (200 Hz) and the plant
CTRL_DT = 0.005
ENV_ID = "quad_env/Helix-v0"


def section(name: str):
    def deco(fn):
        SECTIONS[name] = fn
        return fn

    return deco


def measure(run: Callable[[], int], *, repeats: int = 5, min_time: float = 0.2) -> dict:
    """Time ``run`` (which returns the number of vehicle-steps it did) ``repeats`` times, each
    repeat looping until ``min_time`` seconds; returns median/min/max rates per second."""
    run()  # warm-up (JIT compilation, caches)
    rates = [timed(run, min_time) for _ in range(max(3, repeats))]
    return stats(rates)


def timed(run: Callable[[], int], min_time: float) -> float:
    """One repeat: call ``run`` until ``min_time`` seconds have passed; the rate per second."""
    count = 0
    t0 = time.perf_counter()
    while True:
        count += run()
        elapsed = time.perf_counter() - t0
        if elapsed >= min_time:
            return count / elapsed


def stats(rates: list[float]) -> dict:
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


def settings(quick: bool) -> dict:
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


def us_row(section_name: str, name: str, r: dict, **extra) -> dict:
    """A per-call row in microseconds from a calls/s measurement (min/max swap)."""
    us = {"median": 1e6 / r["median"], "min": 1e6 / r["max"], "max": 1e6 / r["min"],
          "repeats": r["repeats"], "calls_per_s": r["median"],
          "foreign_cores": r.get("foreign_cores")}
    return {"section": section_name, "name": name, "n": 1, "unit": "us/call", **us, **extra}


def measure_workload(wl: Workload, quick: bool) -> dict:
    meter = CpuMeter()
    try:
        r = measure(wl.run, **settings(quick))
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
            rates[k].append(timed(run, min_time))
    return {k: stats(v) for k, v in rates.items()}


def fmt(x: float) -> str:
    if x is None:
        return "-"
    ax = abs(x)
    if ax >= 100:
        return f"{x:,.0f}"
    if ax >= 1:
        return f"{x:.2f}"
    return f"{x:.3g}"


def load_average() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []
