"""The results of ``python -m evaluate bench``: the targets checked on them, the machine, the
console tables, the log-log scaling plot and the Markdown tables of a result file."""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

import numpy as np

from evaluate.bench.measure import fmt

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


def format_rows(rows: list[dict]) -> str:
    lines = [f"{'benchmark':<52} {'median':>13} {'min':>13} {'max':>13}  {'unit':<16} "
             f"{'sim s/s':>11} {'others':>6}"]
    for r in rows:
        name, med, lo, hi, unit, sim, fc = _cells(r)
        lines.append(f"{name:<52} {med:>13} {lo:>13} {hi:>13}  {unit:<16} {sim:>11} {fc:>6}")
    return "\n".join(lines)


def _cells(r: dict) -> list[str]:
    """A result row's cells: name, median, min, max, unit, simulated s per wall s, other load."""
    sim = r.get("sim_s_per_s")
    fc = r.get("foreign_cores")
    return [r["name"], fmt(r["median"]), fmt(r["min"]), fmt(r["max"]), r["unit"],
            fmt(sim) if sim else "", "" if fc is None else f"{fc:.2f}"]


def format_targets(targets: list[dict]) -> str:
    lines = []
    for t in targets:
        mark = "met   " if t["met"] else "MISSED"
        lines.append(f"  [{mark}] {t['target']:<64} {fmt(t['figure'])} {t['unit']}  ({t['row']})")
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
                out.append(f"| {r['name']} | {fmt(r['median'])} | {r['unit']} |")
            continue
        out.append("| benchmark | median | min | max | unit | sim s / wall s | other load |\n"
                   "|---|---:|---:|---:|---|---:|---:|")
        for r in rows:
            out.append("| " + " | ".join(_cells(r)) + " |")
    if result.get("targets"):
        out.append("\n**Targets**\n\n| target | figure | met |\n|---|---:|---|")
        for t in result["targets"]:
            out.append(f"| {t['target']} | {fmt(t['figure'])} {t['unit']} | "
                       f"{'yes' if t['met'] else '**no**'} |")
    pairs = (result.get("peers") or {}).get("pairs", [])
    if pairs:
        out.append("\n**Peers (measured alternately in the same run)**\n\n"
                   "| workload | peer | ours | peer | ours/peer (min-max) | unit | "
                   "sim s / wall s ours, peer | other load |\n"
                   "|---|---|---:|---:|---:|---|---:|---:|")
        for p in pairs:
            fc = p.get("foreign_cores")
            out.append(f"| {p['name']} | {p['peer']} | {fmt(p['ours_median'])} | "
                       f"{fmt(p['peer_median'])} | {p['ratio_median']:.1f}x "
                       f"({p['ratio_min']:.1f}-{p['ratio_max']:.1f}) | {p['unit']} | "
                       f"{fmt(p['ours_sim_s_per_s'])}, {fmt(p['peer_sim_s_per_s'])} | "
                       f"{'' if fc is None else f'{fc:.2f}'} |")
        notes = []
        for p in pairs:
            if p.get("note") and p["note"] not in notes:
                notes.append(p["note"])
        if notes:
            out.append("\nRates and settings: " + "; ".join(notes) + ".")
    return "\n".join(out) + "\n"
