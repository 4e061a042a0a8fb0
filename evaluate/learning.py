"""``python -m evaluate learning``: the learned policies against their base, over training seeds.

    python -m evaluate learning --sweep runs/sweeps/learning           # the trials of a sweep
    python -m evaluate learning --run scratch=DIR --run scratch=DIR2 --run residual=DIR3 ...

Every run (a training-run folder; from ``--sweep``: every trial, grouped as ``scratch`` or
``residual`` by whether it trained a residual) and the adaptive controller (the residual's base,
``policies.make("adaptive", env)``: one configuration per airframe) fly the same cells, tracks
hover, helix, figure-8 under the conditions nominal, uncertain (the paper's mass and inertia
jumps; the figure-8 as ``figure8-uncertain``), randomized (mass and inertia), wind (gusty) and
wind-storm, ``--episodes`` evaluation seeds each (``evaluate compare``'s protocol: total
position MSE over ``t >= 10 s``, crashes, smoothness). The evaluation tracks are the paper's and
never appear in training (``train.tracks``); the evaluation seeds are not used to pick anything.

Per group and cell: the mean +- std over training seeds of each seed's mean MSE, the change
against the base (each seed's ``mse / mse_base - 1``, then mean +- std), and the crashes summed
over seeds and episodes. Then issue 14's acceptance criteria, each with its measured figure and
whether it is met.

Outputs in ``--out`` (default ``results/learning``): ``learning.md``, ``learning.json`` and, per
policy, ``rows/<name>.json`` (its rows, written atomically when the policy is done: an
interrupted evaluation resumes at the next policy; ``--fresh`` evaluates everything again). A
sweep trial whose own final evaluation (``sweep_result.json``) flew every cell with the same
episodes and seed is not flown again: its rows are those.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from evaluate.compare import _policy_factories, run_compare

__all__ = ["TRACKS", "CONDITIONS", "runs_of_sweep", "summarize_groups", "criteria", "format_markdown", "main"]

BASE = "adaptive"
TRACKS = ("hover", "helix", "figure8")
CONDITIONS = ("nominal", "uncertain", "randomized", "wind", "wind-storm")


def runs_of_sweep(folder: str | Path) -> dict[str, list[str]]:
    """group -> run folders of a ``train sweep`` folder's trials (``scratch``: no residual,
    ``residual``: a residual, as the run's own ``config.yml`` says, whether the sweep set it in
    its ``base`` or per trial), each sorted by its seed; only trials whose run has a final
    ``policy.safetensors``."""
    from train.run import read_config

    groups: dict[str, list[tuple[int, str]]] = {}
    for d in sorted((Path(folder) / "runs").glob("*")):
        info = d / "sweep_trial.json"
        if not info.exists() or not (d / "policy.safetensors").exists():
            continue
        cfg = read_config(d)
        group = "residual" if cfg.residual else "scratch"
        groups.setdefault(group, []).append((int(cfg.seed), str(d)))
    return {g: [d for _s, d in sorted(v)] for g, v in sorted(groups.items())}


def _policy_names(groups: dict[str, list[str]]) -> dict[str, str]:
    """policy name (``<group>-<k>``) -> run folder."""
    return {f"{g}-{k}": d for g, ds in groups.items() for k, d in enumerate(ds)}


def _sweep_rows(run_dir: str | None, name: str, episodes: int, seed: int,
                best: bool = False) -> list[dict] | None:
    """The rows of a sweep trial's own final evaluation (``sweep_result.json``) when it flew
    every cell with this protocol (episodes, seed, full length, the final model or with
    ``best`` its best/ one), renamed ``name``."""
    if run_dir is None or not (Path(run_dir) / "sweep_result.json").exists():
        return None
    import yaml

    sweep_file = Path(run_dir).parents[1] / "sweep.yml"
    ev = (yaml.safe_load(sweep_file.read_text(encoding="utf-8")) or {}).get("evaluate", {}) \
        if sweep_file.exists() else None
    if ev is None or ev.get("duration") is not None or bool(ev.get("best")) != best:
        return None
    rows = json.loads((Path(run_dir) / "sweep_result.json").read_text(encoding="utf-8")).get("evaluation", [])
    cells = {(r["track"], r["condition"]): r for r in rows
             if r.get("episodes") == episodes and r.get("seed") == seed and "error" not in r}
    if any((t, c) not in cells for t in TRACKS for c in CONDITIONS):
        return None
    return [{**cells[(t, c)], "policy": name} for t in TRACKS for c in CONDITIONS]


def _rows_for(name: str, factories: dict, out: Path, episodes: int, seed: int, fresh: bool,
              run_dir: str | None = None, best: bool = False) -> list[dict]:
    from quad_env.atomic import write_json

    path = out / "rows" / f"{name}.json"
    if path.exists() and not fresh:
        saved = json.loads(path.read_text(encoding="utf-8"))
        if saved.get("episodes") == episodes and saved.get("seed") == seed \
                and bool(saved.get("best")) == best:
            print(f"[learning] {name}: rows from {path}")
            return saved["rows"]
    rows = None if fresh else _sweep_rows(run_dir, name, episodes, seed, best)
    if rows is not None:
        print(f"[learning] {name}: rows from its sweep trial's evaluation ({run_dir}/sweep_result.json)")
    else:
        rows = run_compare({name: factories[name]}, list(TRACKS), list(CONDITIONS), episodes, seed)
    write_json(path, {"episodes": episodes, "seed": seed, "best": best, "rows": rows})
    return rows


def _cell(rows: list[dict], name: str, track: str, cond: str) -> dict | None:
    for r in rows:
        if r["policy"] == name and r["track"] == track and r["condition"] == cond and "error" not in r:
            return r
    return None


def _mean_std(x: list[float]) -> tuple[float, float]:
    x = [v for v in x if v is not None and math.isfinite(v)]
    if not x:
        return math.nan, math.nan
    return float(np.mean(x)), float(np.std(x, ddof=1)) if len(x) > 1 else 0.0


def summarize_groups(rows: list[dict], groups: dict[str, list[str]]) -> list[dict]:
    """One entry per (group, track, condition): MSE mean +- std over the group's seeds, change
    against the base (mean +- std of the per-seed changes), crashes against the base's."""
    names = {g: [f"{g}-{k}" for k in range(len(ds))] for g, ds in groups.items()}
    out = []
    for track in TRACKS:
        for cond in CONDITIONS:
            base = _cell(rows, BASE, track, cond)
            if base is None:
                continue
            for g, members in names.items():
                cells = [_cell(rows, n, track, cond) for n in members]
                cells = [c for c in cells if c is not None]
                if not cells:
                    continue
                mse = [c["mse"] for c in cells]
                change = [c["mse"] / base["mse"] - 1.0 for c in cells
                          if math.isfinite(c["mse"]) and base["mse"] > 0]
                out.append({
                    "group": g, "track": track, "condition": cond, "seeds": len(cells),
                    "mse": _mean_std(mse), "base_mse": base["mse"], "change": _mean_std(change),
                    "crashes": int(round(sum(c["crash_rate"] * c["episodes"] for c in cells))),
                    "episodes": int(sum(c["episodes"] for c in cells)),
                    "base_crashes": int(round(base["crash_rate"] * base["episodes"])) * len(cells),
                    "action_change": _mean_std([c.get("action_change") for c in cells]),
                    "torque_flip_rate": _mean_std([c.get("torque_flip_rate") for c in cells]),
                    "base_action_change": base.get("action_change"),
                    "base_torque_flip_rate": base.get("torque_flip_rate"),
                })
    return out


def _find(summary, group, track, cond):
    for s in summary:
        if (s["group"], s["track"], s["condition"]) == (group, track, cond):
            return s
    return None


def criteria(summary: list[dict]) -> list[dict]:
    """Issue 14's acceptance criteria with their measured figures (``met``: True, False, or None
    where the cells are missing)."""
    out = []

    def change(group, track, cond, limit, what):
        s = _find(summary, group, track, cond)
        m, sd = s["change"] if s else (math.nan, math.nan)
        measured = "missing" if not s else (f"{m:+.1%} +- {sd:.1%}" if math.isfinite(m) else
                                             f"no flight to compare: {s['crashes']}/{s['episodes']} "
                                             f"crashed (base {s['base_crashes']})")
        out.append({"criterion": what, "target": f"<= {limit:+.0%}", "measured": measured,
                    "met": (bool(m <= limit) if math.isfinite(m) else False) if s else None})

    for track, cond in (("figure8", "uncertain"), ("figure8", "randomized"), ("figure8", "wind"),
                        ("helix", "wind")):
        change("residual", track, cond, -0.20, f"residual vs base, {track} {cond}")
    for track in ("figure8", "helix"):
        change("residual", track, "wind-storm", -0.30, f"residual vs base, {track} wind-storm")
    change("residual", "helix", "nominal", 0.05, "residual vs base, helix nominal")
    res = [s for s in summary if s["group"] == "residual"]
    if res:
        worse = [f"{s['track']} {s['condition']} ({s['crashes']} vs {s['base_crashes']})"
                 for s in res if s["crashes"] > s["base_crashes"]]
        out.append({"criterion": "residual: no more crashes than the base, every cell",
                    "target": "0 cells worse", "measured": "; ".join(worse) or "0 cells worse",
                    "met": not worse})
    scratch_cells = [_find(summary, "scratch", t, c) for t in ("helix", "figure8")
                     for c in ("nominal", "uncertain")]
    if all(scratch_cells):
        n = sum(s["crashes"] for s in scratch_cells)
        per = ", ".join(f"{s['track']} {s['condition']} {s['crashes']}/{s['episodes']}" for s in scratch_cells)
        out.append({"criterion": "scratch: no crash on helix and figure-8, nominal and m,J",
                    "target": "0", "measured": f"{n} ({per})", "met": n == 0})
    s = _find(summary, "scratch", "figure8", "uncertain")
    if s:
        m, sd = s["mse"]
        ratio = m / s["base_mse"] if math.isfinite(m) else math.inf
        out.append({"criterion": "scratch: figure8-uncertain MSE within 2x of the adaptive controller",
                    "target": "<= 2x", "measured": f"{ratio:.2f}x ({m:.3g} +- {sd:.2g} m^2 of the flights "
                                                   f"that did not crash; base {s['base_mse']:.3g})",
                    "met": bool(ratio <= 2.0) and s["crashes"] == 0})
    s = _find(summary, "scratch", "hover", "nominal")
    if s:
        (da, da_sd), (fl, fl_sd) = s["action_change"], s["torque_flip_rate"]
        out.append({"criterion": "scratch: hover steady, no step-to-step torque sign flip",
                    "target": "flip rate < 0.25 per decision",
                    "measured": f"mean |a_t - a_t-1| {da:.3g} +- {da_sd:.2g}; flip rate {fl:.3f} +- {fl_sd:.3f} "
                                f"(adaptive: {s['base_action_change']:.3g}, {s['base_torque_flip_rate']:.3f})",
                    "met": bool(fl < 0.25)})
    return out


def _pm(ms, spec=".3g"):
    m, sd = ms
    return "-" if not math.isfinite(m) else f"{m:{spec}} +- {sd:.2g}"


def format_markdown(summary: list[dict], crit: list[dict], groups: dict[str, list[str]],
                    episodes: int) -> str:
    lines = ["# Learned policies against the adaptive controller", "",
             "Training seeds per group: " + ", ".join(f"{g} {len(d)}" for g, d in groups.items())
             + f"; {episodes} evaluation seeds per cell. Total position MSE (m^2, t >= 10 s on the "
             "helix and figure-8) of the flights that did not crash: mean +- std over training "
             "seeds of each seed's mean; change: each seed's MSE against the base's, mean +- std; "
             "crashes summed over seeds and episodes (the base's times the seeds).", "",
             "## Acceptance (issue 14)", "", "| criterion | target | measured | met |", "|---|---|---|---|"]
    for c in crit:
        met = {True: "yes", False: "**no**", None: "-"}[c["met"]]
        lines.append(f"| {c['criterion']} | {c['target']} | {c['measured']} | {met} |")
    lines += ["", "## Cells", "",
              "| group | track | condition | MSE | base MSE | change | crashes (base) | abs(da) | torque flips |",
              "|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        ch = s["change"]
        chs = "-" if not math.isfinite(ch[0]) else f"{ch[0]:+.1%} +- {ch[1]:.1%}"
        if s["base_mse"] < 1e-12:  # the base holds a hover to round-off: no meaningful ratio
            chs = "(base ~0)"
        lines.append(f"| {s['group']} | {s['track']} | {s['condition']} | {_pm(s['mse'])} | "
                     f"{s['base_mse']:.3g} | {chs} | {s['crashes']}/{s['episodes']} ({s['base_crashes']}) | "
                     f"{_pm(s['action_change'], '.2g')} | {_pm(s['torque_flip_rate'], '.2f')} |")
    return "\n".join(lines) + "\n"


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--sweep", default=None, help="a train sweep folder: evaluate all its trials")
    p.add_argument("--run", action="append", default=[], metavar="GROUP=DIR",
                   help="a training-run folder in GROUP (scratch or residual); repeat per seed")
    p.add_argument("--out", default="results/learning", help="output folder (default results/learning)")
    p.add_argument("--episodes", type=int, default=10, help="evaluation seeds per cell (default 10)")
    p.add_argument("--seed", type=int, default=0, help="first evaluation seed")
    p.add_argument("--fresh", action="store_true", help="evaluate again the policies already in --out/rows")
    p.add_argument("--best", action="store_true",
                   help="fly each run's best/ model (chosen during training on its first eval track: "
                        "the held-out validation set in the entries that have one) instead of its final one")
    return p


def main(args: argparse.Namespace) -> int:
    from quad_env.atomic import write_json, write_text
    from train.cli import fail

    prog = "python -m evaluate learning"
    groups: dict[str, list[str]] = runs_of_sweep(args.sweep) if args.sweep else {}
    for item in args.run:
        g, sep, d = item.partition("=")
        if not sep or g not in ("scratch", "residual"):
            fail(prog, f"argument --run: expected scratch=DIR or residual=DIR, got {item!r}")
        if not (Path(d) / "policy.safetensors").exists():
            fail(prog, f"argument --run: {d} has no policy.safetensors")
        groups.setdefault(g, []).append(d)
    if args.best:
        for d in (d for ds in groups.values() for d in ds):
            if not (Path(d) / "best" / "policy.safetensors").exists():
                fail(prog, f"argument --best: {d} has no best/policy.safetensors")
    if not groups:
        fail(prog, "nothing to evaluate: pass --sweep DIR (with finished trials) or --run GROUP=DIR")
    if args.episodes < 1:
        fail(prog, f"argument --episodes: must be >= 1, got {args.episodes}")
    out = Path(args.out)
    t0 = time.perf_counter()
    runs = _policy_names(groups)
    flown = {n: d + (":best" if args.best else "") for n, d in runs.items()}
    factories = _policy_factories([BASE], flown)
    rows: list[dict] = []
    for k, name in enumerate([BASE, *runs]):
        print(f"[learning] {k + 1}/{len(runs) + 1}: {name}" + (f" ({runs[name]})" if name in runs else ""))
        rows += _rows_for(name, factories, out, args.episodes, args.seed, args.fresh, runs.get(name),
                          best=args.best and name in runs)
    summary = summarize_groups(rows, groups)
    crit = criteria(summary)
    write_json(out / "learning.json", {"groups": groups, "episodes": args.episodes, "seed": args.seed,
                                       "summary": summary, "criteria": crit, "rows": rows})
    write_text(out / "learning.md", format_markdown(summary, crit, groups, args.episodes))
    print(f"[learning] wrote {out}/learning.{{md,json}} in {time.perf_counter() - t0:.0f} s")
    for c in crit:
        print(f"[learning] {'MET ' if c['met'] else 'NOT '} {c['criterion']}: {c['measured']} (target {c['target']})")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main(add_arguments(argparse.ArgumentParser(prog="python -m evaluate learning"))))
