"""``python -m evaluate compare``: every controller, the learned policy and the residual
policy on the paper's tracks, under three conditions.

Tracks: hover, helix, figure-8 (and the flip, nominal only, for the policies that support
attitude-only segments: the controllers). Conditions (``train.tracks``): ``nominal``;
``uncertain`` (the paper's mass and inertia jumps; the figure-8 as ``figure8-uncertain``, i.e.
with the IMU and a 20 ms motor lag too); ``randomized`` (mass and inertia drawn per seed from
the training ranges); ``wind`` (the ``*-wind`` scenarios: the Mambo with its estimated
aerodynamic coefficients in the "gusty" wind, ``docs/AERODYNAMICS.md``) and, on request,
``wind-calm``, ``wind-breeze``, ``wind-gusty``, ``wind-storm`` (the same airframe in each wind
preset; the README's wind table is
``--policies adaptive --tracks helix,figure8 --conditions wind-calm,wind-breeze,wind-gusty,wind-storm``). Each (policy, track, condition) is flown on K seeds at once in the native
vector env (sub-env i seeded ``seed + i``), one episode each.

Metrics per episode: position MSE per axis over the tracking phase (``t >= 10 s`` on the helix
and figure-8, the whole flight otherwise), final position error, crash (terminated before the
time limit), control effort (time-mean collective thrust in N and RMS body torque in N m, from
the applied wrench), smoothness (mean step-to-step action change ``|a_t - a_{t-1}|`` in the
policy's own action units, and the rate at which the applied roll/pitch torque flips sign from
one env step (decision) to the next, between torques above round-off level,
``train.tracks.EpisodeMetrics.FLIP_TORQUE_FLOOR``). Reported as the mean (and standard deviation) over the episodes that did
not crash, with the crash rate beside it.

Outputs in ``--out`` (default ``results/compare``): ``compare.md``, ``compare.csv``,
``compare.json`` and ``compare.png`` (bar chart of the total position MSE).

With ``--ray`` (a local Ray) or ``--address ADDR`` (a Ray cluster; the ``sweep`` extra) every
cell (policy, track, condition) is a Ray task of one CPU; the rows are gathered in the serial
order and are the serial run's, bit for bit (only their ``wall_time`` differs).

Learned policies come from ``policies.load_pretrained`` (``ppo``, ``residual-ppo``, whatever is
shipped) or from training-run folders (``--run NAME=DIR``: its ``policy.safetensors``); both read
only code-free files (safetensors + JSON), never an SB3 zip or pickle. Every argument is
checked before anything runs: a bad one is one line on stderr (with a did-you-mean), exit 2.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from train.cli import choice_message, fail, positive_float, positive_int

__all__ = ["add_arguments", "main", "evaluate_one", "run_compare", "compare_cells", "evaluate_cell",
           "learned_rows", "CONTROLLERS", "format_markdown"]

CONTROLLERS = ("adaptive", "lee", "lee-adaptive", "logmap")
DEFAULT_TRACKS = ("hover", "helix", "figure8", "flip")
QUICK_TRACKS = ("hover", "figure8")


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--out", default="results/compare", help="output folder (default results/compare)")
    p.add_argument("--episodes", type=positive_int, default=10,
                   help="seeds per track and condition (default 10)")
    p.add_argument("--seed", type=int, default=0, help="first seed (sub-env i uses seed + i)")
    p.add_argument("--policies", default=None,
                   help="comma-separated: controllers and pretrained names (default: all four "
                        "controllers and every shipped model)")
    p.add_argument("--run", action="append", default=[], metavar="NAME=DIR",
                   help="also evaluate a training-run folder under NAME (its final "
                        "policy.safetensors; DIR:best for its best/ one)")
    p.add_argument("--tracks", default=None,
                   help=f"comma-separated tracks (default {','.join(DEFAULT_TRACKS)}; with --quick "
                        f"{','.join(QUICK_TRACKS)})")
    p.add_argument("--conditions", default="nominal,uncertain,randomized,wind",
                   help="comma-separated conditions (also wind-calm, wind-breeze, wind-gusty, "
                        "wind-storm)")
    p.add_argument("--duration", type=positive_float, default=None,
                   help="cap every episode at this many seconds (quick looks; default: full)")
    p.add_argument("--quick", action="store_true",
                   help="CI smoke: 2 episodes of 3 s, on hover and figure-8 unless --tracks says otherwise")
    p.add_argument("--no-plot", action="store_true", help="skip the bar chart")
    g = p.add_argument_group("Ray (the sweep extra): the grid's cells as Ray tasks, gathered into "
                             "the same table as the serial run")
    g.add_argument("--ray", action="store_true",
                   help="run the cells as tasks on a local Ray started for this command")
    g.add_argument("--address", default=None, metavar="ADDR",
                   help="run the cells on the Ray cluster at ADDR (HOST:6379 of `ray start --head`, or auto)")
    g.add_argument("--workers", type=positive_int, default=None,
                   help="CPUs of the local Ray (default: all); one cell per CPU at a time")
    g.add_argument("--ray-temp-dir", default=None, help="session folder of the local Ray (default /tmp/ray)")
    g.add_argument("--no-ship", action="store_true",
                   help="with --address: do not ship the project folder (every node has this checkout)")
    return p


# --------------------------------------------------------------------------------------------
# policies
# --------------------------------------------------------------------------------------------
def _policy_factories(names: list[str], runs: dict[str, str]) -> dict[str, tuple[Callable, bool]]:
    """name -> (factory(env) -> predict-protocol policy, supports attitude-only segments).
    A learned policy's factory carries ``env_kwargs``: the env keyword arguments it was trained
    and evaluated with (its observation options, action type, decision rate), which its
    evaluation envs get on top of the track's."""
    out: dict[str, tuple[Callable, bool]] = {}

    def with_kwargs(f, kw):
        f.env_kwargs = dict(kw or {})
        return f

    for n in names:
        if n in CONTROLLERS:
            out[n] = ((lambda env, n=n: __import__("policies").make(n, env)), True)
        else:
            from policies.pretrained import load_pretrained, metadata

            meta = metadata(n)
            out[n] = (with_kwargs(lambda env, n=n: load_pretrained(n, env),
                                  meta.get("eval_env_kwargs")),
                      bool(meta.get("supports_attitude", False)))
    for n, d in runs.items():
        from policies.pretrained import load_run

        best = d.endswith(":best")
        d = d[:-5] if best else d
        from train.run import read_config

        kw = read_config(d).policy_env_kwargs()
        out[n] = (with_kwargs(lambda env, d=d, best=best: load_run(d, env, best=best), kw), False)
    return out


def default_policy_names() -> list[str]:
    names = list(CONTROLLERS)
    try:
        from policies.pretrained import available

        names += available()
    except Exception:  # noqa: BLE001 - no shipped models
        pass
    return names


# --------------------------------------------------------------------------------------------
# evaluation
# --------------------------------------------------------------------------------------------
def evaluate_one(factory: Callable, track_name: str, condition: str, episodes: int = 10,
                 seed: int = 0, duration: float | None = None) -> dict:
    """Fly ``episodes`` seeds of (track, condition) with the policy ``factory(env)`` builds,
    in one native vector env; return the per-episode metrics and their summary."""
    import gymnasium as gym

    import quad_env  # noqa: F401 (registers the ids)
    from train.tracks import TRACKS, EpisodeMetrics, track_kwargs

    t = TRACKS[track_name]
    kwargs = {**track_kwargs(track_name, condition), **getattr(factory, "env_kwargs", {})}
    repeat = int(kwargs.get("action_repeat", 1))
    spec = gym.spec(t.env_id)
    if duration is not None:
        ctrl_freq = float(kwargs.get("ctrl_freq", 200.0))
        kwargs["max_episode_steps"] = max(1, min(int(round(duration * ctrl_freq)),
                                                 spec.max_episode_steps or 10**9) // repeat)
    elif repeat > 1 and spec.max_episode_steps:
        kwargs["max_episode_steps"] = max(1, spec.max_episode_steps // repeat)
    env = gym.make_vec(t.env_id, num_envs=episodes, vectorization_mode="vector_entry_point",
                       autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP, **kwargs)
    t0 = time.perf_counter()
    try:
        policy = factory(env)
        obs, _ = env.reset(seed=seed)
        m = EpisodeMetrics(episodes, min(t.t_start, (duration or math.inf) / 2))
        state = None
        start = np.ones(episodes, dtype=bool)
        steps = 0
        while not m.done.all():
            action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
            obs, _r, term, trunc, info = env.step(np.asarray(action, dtype=np.float32))
            m.add_batch(info, term, trunc, action=action)
            start = np.zeros(episodes, dtype=bool)
            steps += 1
    finally:
        env.close()
    r = m.result()
    return {"track": track_name, "condition": condition, "episodes": episodes, "seed": seed,
            "steps": steps, "wall_time": time.perf_counter() - t0, **summarize(r)}


def summarize(r: dict) -> dict:
    crashed = r["crashed"]
    ok = ~crashed
    out: dict[str, Any] = {"crash_rate": float(np.mean(crashed)), "n_ok": int(ok.sum())}

    def stat(name, x):
        x = np.asarray(x, dtype=np.float64)
        x = x[np.isfinite(x)]
        out[name] = float(np.mean(x)) if x.size else math.nan
        out[name + "_std"] = float(np.std(x)) if x.size else math.nan

    mse = r["mse"][ok]
    for k, axis in enumerate("xyz"):
        stat(f"mse_{axis}", mse[:, k] if mse.size else [])
    stat("mse", mse.sum(axis=1) if mse.size else [])
    stat("final_error", r["final_error"][ok])
    stat("effort_thrust", r["effort_thrust"][ok])
    stat("effort_torque", r["effort_torque"][ok])
    stat("action_change", r["action_change"][ok])
    stat("torque_flip_rate", r["torque_flip_rate"][ok])
    out["per_episode_mse"] = [float(v) if ok[i] else None for i, v in enumerate(r["mse"].sum(axis=1))]
    return out


def compare_cells(policies: dict[str, tuple[Callable, bool]], tracks: list[str],
                  conditions: list[str]) -> list[tuple[str, str, str]]:
    """The grid's cells ``(policy, track, condition)`` in report order (the flip only nominal
    and only for policies with attitude-only segments)."""
    cells = []
    for track_name in tracks:
        for cond in conditions:
            if track_name == "flip" and cond != "nominal":  # no flip variant of the others
                continue
            for name, (_factory, attitude) in policies.items():
                if track_name == "flip" and not attitude:
                    continue
                cells.append((name, track_name, cond))
    return cells


def evaluate_cell(factory: Callable, name: str, track_name: str, cond: str, episodes: int,
                  seed: int = 0, duration: float | None = None) -> dict:
    """One row of the table: ``evaluate_one`` with the policy's name, or the error it raised."""
    try:
        row = evaluate_one(factory, track_name, cond, episodes, seed, duration)
        row["policy"] = name
    except Exception as e:  # noqa: BLE001 - report, keep going
        row = {"policy": name, "track": track_name, "condition": cond,
               "error": f"{type(e).__name__}: {e}"}
    return row


def _log_row(row: dict, log: Callable[[str], None]) -> None:
    name, track_name, cond = row["policy"], row["track"], row["condition"]
    if "error" in row:
        log(f"[compare] {name:<14} {track_name:<8} {cond:<10} ERROR {row['error']}")
    else:
        log(f"[compare] {name:<14} {track_name:<8} {cond:<10} MSE {row['mse']:.4g} "
            f"(x {row['mse_x']:.3g} y {row['mse_y']:.3g} z {row['mse_z']:.3g}) "
            f"crash {row['crash_rate']:.2f}  [{row['wall_time']:.1f} s]")


def run_compare(policies: dict[str, tuple[Callable, bool]], tracks: list[str], conditions: list[str],
                episodes: int, seed: int = 0, duration: float | None = None,
                log: Callable[[str], None] = print, cell_map: Callable | None = None) -> list[dict]:
    """The table's rows, one per cell of ``compare_cells``, in that order. ``cell_map(fn,
    cells, on_result)`` evaluates the cells some other way (``evaluate.cluster.ray_map``: as
    Ray tasks); each cell builds its own env and policy, so the rows do not depend on where or
    in which order they were computed (only ``wall_time`` does)."""
    cells = compare_cells(policies, tracks, conditions)

    def one(cell):
        name, track_name, cond = cell
        return evaluate_cell(policies[name][0], name, track_name, cond, episodes, seed, duration)

    if cell_map is None:
        rows = []
        for cell in cells:
            rows.append(one(cell))
            _log_row(rows[-1], log)
        return rows
    return list(cell_map(one, cells, lambda i, row: _log_row(row, log)))


def learned_rows(cases, episodes: int = 10, seed: int = 0, names=None, duration: float | None = None,
                 log=lambda s: None) -> list[dict]:
    """Rows for the shipped learned/residual models (default: every one ``available()``) on
    ``cases`` = [(track, condition), ...], e.g. ``[("helix", "uncertain")]``: what
    ``evaluate paper`` adds to its extra section. Empty when nothing is shipped or torch is
    missing."""
    try:
        from policies.pretrained import available

        names = list(names) if names is not None else available()
        factories = _policy_factories(names, {})
    except ImportError:
        return []
    rows = []
    for track_name, cond in cases:
        rows += run_compare(factories, [track_name], [cond], episodes, seed, duration, log=log)
    return rows


# --------------------------------------------------------------------------------------------
# reports
# --------------------------------------------------------------------------------------------
CSV_FIELDS = ["policy", "track", "condition", "episodes", "n_ok", "crash_rate", "mse", "mse_std",
              "mse_x", "mse_y", "mse_z", "final_error", "final_error_std", "effort_thrust",
              "effort_torque", "action_change", "torque_flip_rate", "steps", "wall_time", "error"]


def _fmt(v, spec=".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def format_markdown(rows: list[dict], episodes: int) -> str:
    lines = ["# Controller and learned-policy comparison", "",
             f"{episodes} seeds per track and condition (one episode each). Position MSE per axis "
             "(m^2) over the tracking phase (t >= 10 s on the helix and figure-8, the whole flight "
             "otherwise), mean +- std over the episodes that did not crash; final error (m); crash "
             "rate; effort: mean thrust (N) and RMS torque (mN m); smoothness: mean |a_t - a_{t-1}| "
             "(the policy's action units) and the roll/pitch torque sign-flip rate per decision.", ""]
    keys = []
    for r in rows:
        k = (r["track"], r["condition"])
        if k not in keys:
            keys.append(k)
    for track_name, cond in keys:
        lines += [f"## {track_name}, {cond}", "",
                  "| policy | MSE x | MSE y | MSE z | MSE total | final error | crash rate | thrust | torque "
                  "| abs(da) | torque flips |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if (r["track"], r["condition"]) != (track_name, cond):
                continue
            if "error" in r:
                lines.append(f"| {r['policy']} | error: {r['error']} | | | | | | | | | |")
                continue
            lines.append(
                f"| {r['policy']} | {_fmt(r['mse_x'])} | {_fmt(r['mse_y'])} | {_fmt(r['mse_z'])} | "
                f"{_fmt(r['mse'])} +- {_fmt(r['mse_std'], '.2g')} | {_fmt(r['final_error'])} | "
                f"{r['crash_rate']:.2f} | {_fmt(r['effort_thrust'])} | "
                f"{_fmt(r['effort_torque'] * 1e3 if r.get('effort_torque') is not None else None)} | "
                f"{_fmt(r.get('action_change'), '.2g')} | {_fmt(r.get('torque_flip_rate'), '.2f')} |")
        lines.append("")
    return "\n".join(lines)


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_FIELDS, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


def plot(rows: list[dict], path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quad_env.atomic import save_figure

    keys = []
    for r in rows:
        k = (r["track"], r["condition"])
        if k not in keys:
            keys.append(k)
    names = []
    for r in rows:
        if r["policy"] not in names:
            names.append(r["policy"])
    if not keys:
        return None
    fig, ax = plt.subplots(figsize=(min(16.0, max(8.0, 0.35 * len(keys) * len(names))), 4.5))
    # markers, not bars: on a log axis a bar's length depends on where the axis starts (hover
    # MSEs of 1e-21 would otherwise be drawn up from an arbitrary floor)
    width = 0.8 / max(1, len(names))
    colors = plt.get_cmap("tab10").colors
    shown = []
    for j, n in enumerate(names):
        xs, ys, lo, hi = [], [], [], []
        for i, k in enumerate(keys):
            r = next((r for r in rows if r["policy"] == n and (r["track"], r["condition"]) == k), None)
            if r is None or "error" in r or not math.isfinite(r.get("mse", math.nan)) \
                    or r["mse"] <= 0.0:
                continue
            y = r["mse"]
            sd = r["mse_std"] if math.isfinite(r["mse_std"]) else 0.0
            xs.append(i + (j - (len(names) - 1) / 2) * width)
            ys.append(y)
            lo.append(min(sd, 0.9 * y))  # the lower whisker stays above 0 on the log axis
            hi.append(sd)
        shown.extend(ys)
        ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o", ms=5, capsize=2, lw=1.0,
                    color=colors[j % len(colors)], label=n)
    ax.set_yscale("log")
    if shown:
        ax.set_ylim(min(shown) / 10.0, max(shown) * 10.0)
    for i in range(1, len(keys)):
        ax.axvline(i - 0.5, color="0.85", lw=0.8, zorder=0)
    for j, n in enumerate(names):
        for i, k in enumerate(keys):
            r = next((r for r in rows if r["policy"] == n and (r["track"], r["condition"]) == k), None)
            if r is not None and "error" not in r and r["crash_rate"] > 0:
                ax.text(i + (j - (len(names) - 1) / 2) * width, 0.02, f"{r['crash_rate']:.0%}",
                        ha="center", va="bottom", fontsize=6, rotation=90,
                        transform=ax.get_xaxis_transform())
    ax.set_xticks(range(len(keys)))
    ax.set_xticklabels([f"{t}\n{c}" for t, c in keys])
    ax.set_ylabel("position MSE, sum of axes (m^2)")
    ax.set_title("Position MSE per policy (mean over non-crashed seeds, +- 1 sd; "
                 "numbers: crash rate)", fontsize=10)
    ax.legend(fontsize=8, ncol=min(len(names), 6))
    ax.grid(alpha=0.3, axis="y", which="both")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def _split(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def resolve_args(args: argparse.Namespace) -> dict:
    """Check every argument before anything runs or is written; ``SystemExit(2)`` with one
    line on stderr naming the argument, the valid choices and the closest one."""
    from policies.pretrained import available, check_name
    from train.tracks import CONDITIONS, TRACKS

    prog = "python -m evaluate compare"
    episodes = 2 if args.quick else int(args.episodes)
    duration = 3.0 if args.quick and args.duration is None else args.duration
    tracks = _split(args.tracks) if args.tracks is not None else list(
        QUICK_TRACKS if args.quick else DEFAULT_TRACKS)
    conditions = _split(args.conditions)
    for t in tracks:
        if t not in TRACKS:
            fail(prog, choice_message("--tracks", t, TRACKS, "track"))
    for c in conditions:
        if c not in CONDITIONS:
            fail(prog, choice_message("--conditions", c, CONDITIONS, "condition"))
    if not tracks or not conditions:
        fail(prog, f"argument {'--tracks' if not tracks else '--conditions'}: empty list")
    shipped = available()
    names = _split(args.policies) if args.policies else default_policy_names()
    for n in names:
        if n not in CONTROLLERS and n not in shipped:
            fail(prog, choice_message("--policies", n, [*CONTROLLERS, *shipped], "policy"))
    runs = {}
    for item in args.run:
        if "=" not in item:
            fail(prog, f"argument --run: expected NAME=DIR, got {item!r}")
        k, v = item.split("=", 1)
        try:
            check_name(k)
        except ValueError as e:
            fail(prog, f"argument --run: {e}")
        d = Path(v[:-5] if v.endswith(":best") else v)
        if not (d / "config.yml").exists():
            fail(prog, f"argument --run: {d} is not a training run folder (no config.yml)")
        if not (d / "policy.safetensors").exists():
            fail(prog, f"argument --run: {d} has no policy.safetensors (a run from before the safe "
                       "format: convert it with python -m train.export DIR NAME --unsafe-allow-pickle "
                       "if you wrote it yourself)")
        runs[k] = v
    return {"episodes": episodes, "duration": duration, "tracks": tracks, "conditions": conditions,
            "names": names, "runs": runs}


def main(args: argparse.Namespace) -> int:
    from quad_env.atomic import write_json, write_text

    r = resolve_args(args)
    episodes, duration, tracks, conditions = r["episodes"], r["duration"], r["tracks"], r["conditions"]
    runs = r["runs"]
    use_ray = bool(getattr(args, "ray", False) or getattr(args, "address", None))
    if use_ray:  # the workers may run elsewhere: run folders by absolute path
        runs = {k: str(Path(v[:-5]).resolve()) + ":best" if v.endswith(":best") else str(Path(v).resolve())
                for k, v in runs.items()}
    factories = _policy_factories(r["names"], runs)
    t0 = time.perf_counter()
    cell_map = None
    if use_ray:
        from evaluate import cluster

        cluster.init_ray(args.address, num_cpus=args.workers, temp_dir=args.ray_temp_dir,
                         ship=False if args.no_ship else None, worker_env={"NUMBA_NUM_THREADS": "1"})

        def cell_map(fn, cells, on_result):
            return cluster.ray_map(fn, cells, num_cpus=1, on_result=on_result)
    try:
        rows = run_compare(factories, tracks, conditions, episodes, args.seed, duration,
                           cell_map=cell_map)
    finally:
        if use_ray:  # stops the local Ray; leaves a cluster running
            cluster.shutdown()
    out = Path(args.out)
    write_text(out / "compare.md", format_markdown(rows, episodes))
    write_text(out / "compare.csv", _csv(rows))
    write_json(out / "compare.json", {"episodes": episodes, "seed": args.seed, "duration": duration,
                                      "tracks": tracks, "conditions": conditions, "rows": rows,
                                      "wall_time_s": time.perf_counter() - t0})
    if not args.no_plot:
        plot(rows, out / "compare.png")
    print(f"[compare] wrote {out}/compare.{{md,csv,json{',png' if not args.no_plot else ''}}} "
          f"in {time.perf_counter() - t0:.0f} s")
    return 0 if all("error" not in r for r in rows) else 1


if __name__ == "__main__":  # python -m evaluate.compare (the lead wires `evaluate compare`)
    import sys

    sys.exit(main(add_arguments(argparse.ArgumentParser(prog="python -m evaluate compare",
                                                        description=__doc__.split("\n\n")[0])).parse_args()))
