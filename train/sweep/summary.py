"""The results of ``python -m train sweep``: the trials found in the output folder
(``collect_trials``), mean +- std over seeds per configuration (``summarize_trials``), and
``trials.csv``, ``summary.{md,csv,json,png}`` (``write_summary``)."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from pathlib import Path
from typing import Any

from train.sweep.spec import DEFAULT_EVALUATE, SweepSpec, canonical_key
from train.sweep.trial import _run_state, _trial_summary, config_label


def collect_trials(out: str | os.PathLike) -> list[dict]:
    """Every trial of the sweep folder (from the run folders, so trials of earlier sessions
    count): ``{"key", "params", "config", "status", "metrics"}``, sorted by key. Status:
    ``done`` (evaluated), ``trained`` (trained, not evaluated), ``stopped`` (a checkpoint, not
    finished: stopped early by the scheduler, or unfinished), ``started``."""
    trials = []
    for d in sorted((Path(out) / "runs").glob("*")):
        tj = d / "sweep_trial.json"
        if not tj.exists():
            continue
        info = json.loads(tj.read_text(encoding="utf-8"))
        rp = d / "sweep_result.json"
        if rp.exists():
            res = json.loads(rp.read_text(encoding="utf-8"))
            status, metrics = "done", res["metrics"]
        else:
            state = _run_state(d)
            status = {"trained": "trained", "resumable": "stopped", "new": "started"}[state]
            metrics = {}
            if (d / "run.json").exists():
                metrics = {k: v for k, v in _trial_summary(d).items() if k != "status"}
            else:
                from train.checkpoint import latest_checkpoint

                ck = latest_checkpoint(d)
                if ck is not None:
                    st = json.loads((ck / "state.json").read_text(encoding="utf-8"))
                    metrics = {"num_timesteps": int(st["num_timesteps"])}
                    for row in st.get("history", []):
                        for k in ("pos_mse", "mean_reward", "crash_rate"):
                            metrics[f"train_{row['track']}_{k}"] = float(row[k])
        trials.append({"key": info["key"], "params": info["params"], "config": config_label(info["params"]),
                       "status": status, "metrics": metrics})
    return trials


_SUMMARY_SKIP = ("numba_threads", "torch_threads", "trained_this_session", "resumed_from_step", "wall_time")


def summarize_trials(trials: list[dict]) -> list[dict]:
    """Per configuration (in order of first appearance): the seeds, and for every metric of the
    done trials the mean and the sample standard deviation (ddof 1; NaN with one seed) over
    them. Trials that are not done are counted (``n_not_done``), not averaged."""
    import numpy as np

    groups: dict[str, list[dict]] = {}
    for t in trials:
        groups.setdefault(t["config"], []).append(t)
    out = []
    for label, ts in groups.items():
        done = [t for t in ts if t["status"] == "done"]
        row: dict[str, Any] = {"config": label, "n_seeds": len(done), "n_not_done": len(ts) - len(done),
                               "seeds": [t["params"].get("seed", None) for t in done],
                               "params": {k: v for k, v in ts[0]["params"].items() if canonical_key(k) != ("seed",)}}
        names = []
        for t in done:
            for k in t["metrics"]:
                if k not in names and k not in _SUMMARY_SKIP and isinstance(t["metrics"][k], (int, float)):
                    names.append(k)
        for k in names:
            x = np.array([float(t["metrics"].get(k, math.nan)) for t in done], dtype=np.float64)
            row[f"{k}_mean"] = float(np.mean(x))
            row[f"{k}_std"] = float(np.std(x, ddof=1)) if x.size > 1 else math.nan
            row[f"{k}_values"] = [float(v) for v in x]
        out.append(row)
    return out


def _fmt(v: Any, spec: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-" if v is None or math.isnan(v) else str(v)
    return format(v, spec)


def _cases(summary: list[dict]) -> list[tuple[str, str]]:
    cases = []
    for row in summary:
        for k in row:
            # conditions may hold a hyphen (wind-storm); track names have none
            m = re.fullmatch(r"eval_([a-z0-9]+)_([a-z0-9-]+)_mse_mean", k)
            if m and (m.group(1), m.group(2)) not in cases:
                cases.append((m.group(1), m.group(2)))
    return cases


def format_summary_markdown(name: str, trials: list[dict], summary: list[dict], evaluation: dict) -> str:
    ev = {**DEFAULT_EVALUATE, **evaluation}
    n_done = sum(t["status"] == "done" for t in trials)
    duration = "" if ev["duration"] is None else f" ({ev['duration']} s episodes)"
    lines = [f"# Sweep {name}", "",
             f"{len(trials)} trials ({n_done} done) in {len(summary)} configurations. Each trial's "
             f"{'best/ (chosen during training)' if ev['best'] else 'final'} "
             f"model flown on {ev['episodes']} evaluation seeds per track and condition"
             f"{duration}"
             f" (python -m evaluate compare's metrics: position MSE summed over the axes, m^2, over "
             f"the tracking phase, mean over the episodes that did not crash; crash rate). Per "
             f"configuration: mean +- sample standard deviation over the training seeds.", ""]
    for track, cond in _cases(summary):
        lines += [f"## {track}, {cond}", "",
                  "| configuration | seeds | MSE (m^2) | crash rate | final error (m) | MSE per seed |",
                  "|---|---|---|---|---|---|"]
        for r in summary:
            p = f"eval_{track}_{cond}"
            if f"{p}_mse_mean" not in r:
                continue
            per_seed = ", ".join(f"s{s}: {_fmt(v)}" for s, v in zip(r["seeds"], r[f"{p}_mse_values"]))
            lines.append(f"| {r['config']} | {r['n_seeds']} | {_fmt(r[p + '_mse_mean'])} +- "
                         f"{_fmt(r[p + '_mse_std'], '.2g')} | {_fmt(r[p + '_crash_rate_mean'], '.2f')} | "
                         f"{_fmt(r[p + '_final_error_mean'])} | {per_seed} |")
        lines.append("")
    lines += ["## Training", "", "| configuration | seeds | not done | env steps | last training-time evaluation |",
              "|---|---|---|---|---|"]
    for r in summary:
        train_keys = [k[:-5] for k in r if k.startswith("train_") and k.endswith("_mean")]
        last = "; ".join(f"{k[6:]} {_fmt(r[k + '_mean'])}" for k in train_keys) or "-"
        lines.append(f"| {r['config']} | {r['n_seeds']} | {r['n_not_done']} | "
                     f"{_fmt(r.get('num_timesteps_mean'), '.0f')} | {last} |")
    lines += ["", "## Trials", "", "| trial | status | env steps |", "|---|---|---|"]
    for t in trials:
        lines.append(f"| {t['key']} | {t['status']} | {t['metrics'].get('num_timesteps', '-')} |")
    return "\n".join(lines) + "\n"


def _csv_text(rows: list[dict], first: list[str]) -> str:
    keys = list(first)
    for r in rows:
        for k in r:
            if k not in keys and not k.endswith("_values"):
                keys.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in r.items()})
    return buf.getvalue()


def plot_summary(summary: list[dict], path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from quad_env.atomic import save_figure

    cases = _cases(summary)
    if not cases:
        return None
    ncol = min(3, len(cases))
    nrow = -(-len(cases) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
    colors = plt.get_cmap("tab10").colors
    for ax, (track, cond) in zip(axes.flat, cases):
        p = f"eval_{track}_{cond}_mse"
        for j, r in enumerate(summary):
            if f"{p}_mean" not in r:
                continue
            vals = np.array(r[f"{p}_values"], dtype=float)
            mean, sd = r[f"{p}_mean"], r[f"{p}_std"]
            ax.bar(j, mean if math.isfinite(mean) else 0.0, color=colors[j % len(colors)], alpha=0.6,
                   yerr=sd if math.isfinite(sd) else 0.0, capsize=3)
            ax.plot(np.full(vals.size, j), vals, "k.", ms=5)
        finite = [v for r in summary for v in r.get(f"{p}_values", []) if math.isfinite(v) and v > 0]
        if finite and max(finite) / min(finite) > 30:
            ax.set_yscale("log")
        ax.set_title(f"{track}, {cond}", fontsize=9)
        ax.set_xticks(range(len(summary)))
        ax.set_xticklabels([f"c{j}" for j in range(len(summary))], fontsize=8)
        ax.set_ylabel("position MSE (m^2)", fontsize=8)
    for ax in list(axes.flat)[len(cases):]:
        ax.axis("off")
    fig.suptitle("; ".join(f"c{j}: {r['config']}" for j, r in enumerate(summary))[:300], fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def write_summary(out: str | os.PathLike, spec: SweepSpec, plot: bool = True) -> dict:
    """``trials.csv``, ``summary.{md,csv,json,png}`` in ``out`` from its run folders (each file
    written atomically). Returns ``{"trials", "summary"}``."""
    from quad_env.atomic import write_json, write_text

    out = Path(out)
    trials = collect_trials(out)
    summary = summarize_trials(trials)
    flat_trials = [{"key": t["key"], "config": t["config"], "status": t["status"],
                    **{f"param:{k}": v for k, v in t["params"].items()}, **t["metrics"]} for t in trials]
    write_text(out / "trials.csv", _csv_text(flat_trials, ["key", "config", "status"]))
    write_text(out / "summary.csv", _csv_text(summary, ["config", "n_seeds", "n_not_done", "seeds"]))
    write_json(out / "summary.json", {"name": spec.name, "trials": trials, "summary": summary})
    write_text(out / "summary.md", format_summary_markdown(spec.name, trials, summary, spec.evaluate))
    if plot:
        plot_summary(summary, out / "summary.png")
    return {"trials": trials, "summary": summary}

