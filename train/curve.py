"""Training curve of a run: ``python -m train.curve RUN_DIR [--out FILE.png] [--reference BASE|none]``.

Plots the evaluation history (``RUN_DIR/eval.csv``, or the ``training_curve`` of a shipped
model's ``NAME.json`` given instead of a folder) and prints it as a markdown table.

One panel per evaluation track, each on its own logarithmic MSE axis: the tracks' errors differ
by up to 20 decades (a hover holds 1e-21 m^2, a figure-8 0.3 m^2), so one shared axis shows
every curve as flat. Each panel draws, as a dashed line, the position MSE of a reference
controller on the same track (``--reference``, default the run's residual base, else
``adaptive``; flown once by this command with ``evaluate.compare.evaluate_one`` on seeds
``10000 + seed``, those of the first training-time evaluation (later evaluations of a randomized
track draw new airframes); cached in ``RUN_DIR/curve_reference.json``), and the title of
each panel gives the last evaluation as a ratio to it (below 1: better than the controller).
Evaluations with a crash are marked with a cross at the top of the panel (the MSE of a crashed
episode is infinite).
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

__all__ = ["read_history", "markdown", "plot_curve", "reference_mse", "main"]


def read_history(run_dir: str | Path) -> list[dict]:
    """Evaluation rows from ``RUN_DIR/eval.csv``, or from a model JSON's ``training_curve``."""
    p = Path(run_dir)
    if p.suffix == ".json":
        rows = [dict(r) for r in json.loads(p.read_text(encoding="utf-8")).get("training_curve", [])]
    else:
        with open(p / "eval.csv", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    for r in rows:
        for k, v in r.items():
            if k != "track":
                r[k] = float(v)
    return rows


def markdown(rows: list[dict], reference: dict | None = None) -> str:
    tracks = list(dict.fromkeys(r["track"] for r in rows))
    steps = sorted({int(r["num_timesteps"]) for r in rows})
    head = "| env steps | " + " | ".join(f"{t} MSE m^2 (crash)" for t in tracks) + " |"
    lines = [head, "|---" * (len(tracks) + 1) + "|"]
    if reference:
        lines.append("| reference | " + " | ".join(
            f"{reference[t]:.4g}" if reference.get(t) is not None else "" for t in tracks) + " |")
    for s in steps:
        cells = []
        for t in tracks:
            r = next((r for r in rows if r["track"] == t and int(r["num_timesteps"]) == s), None)
            if r is None:
                cells.append("")
            else:
                m = r["pos_mse"]
                cells.append(f"{m:.4g} ({r['crash_rate']:.0%})" if math.isfinite(m) else f"- ({r['crash_rate']:.0%})")
        lines.append(f"| {s:,} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reference_mse(tracks: list[str], base: str, *, seed: int = 0, episodes: int = 4,
                  duration: float | None = None, log=print) -> dict[str, float | None]:
    """Position MSE (m^2, mean over the episodes that did not crash) of controller ``base`` on
    each evaluation track label (``"figure8-uncertain"`` ...), flown as the training-time
    evaluation flies them: ``episodes`` seeds from ``10000 + seed`` on randomized tracks, one
    otherwise. None for a label that is not a paper track."""
    import policies
    from evaluate.compare import evaluate_one
    from train.tracks import CONDITIONS, TRACKS

    out: dict[str, float | None] = {}
    for label in tracks:
        name, _, cond = label.partition("-")
        cond = cond or "nominal"
        if name not in TRACKS or cond not in CONDITIONS:
            out[label] = None
            continue
        n = episodes if cond == "randomized" else 1
        r = evaluate_one(lambda env: policies.make(base, env), name, cond, n, 10_000 + seed, duration)
        out[label] = r["mse"] if math.isfinite(r["mse"]) else None
        log(f"[curve] reference {base} on {label}: MSE {r['mse']:.4g} m^2 ({n} episode(s))")
    return out


def plot_curve(rows: list[dict], path: str | Path, title: str = "", reference: dict | None = None,
               reference_name: str = "reference") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from quad_env.atomic import save_figure

    tracks = list(dict.fromkeys(r["track"] for r in rows))
    n = max(1, len(tracks))
    cols = 2 if n > 1 else 1
    nrows = -(-n // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(5.2 * cols, 2.9 * nrows), squeeze=False)
    reference = reference or {}
    for k, t in enumerate(tracks):
        ax = axes[k // cols][k % cols]
        rs = [r for r in rows if r["track"] == t]
        x = np.array([r["num_timesteps"] for r in rs]) / 1e6
        y = np.array([r["pos_mse"] for r in rs], dtype=float)
        crashed = np.array([r["crash_rate"] for r in rs]) > 0
        finite = np.isfinite(y) & (y > 0)
        ax.plot(x[finite], y[finite], "o-", ms=3, color="C0", label="learned policy")
        ref = reference.get(t)
        ax.set_yscale("log")
        if ref is not None and ref > 0:
            lo, hi = ax.get_ylim()
            off = "" if not finite.any() or lo <= ref <= hi else " (off the axis)"
            ax.axhline(ref, color="k", ls="--", lw=1, label=f"{reference_name}: {ref:.3g} m$^2${off}")
            if off:
                ax.set_ylim(lo, hi)
        if not finite.any():
            ax.text(0.5, 0.5, "every evaluation crashed", transform=ax.transAxes, ha="center",
                    va="center", fontsize=9, color="C3")
        lo, hi = ax.get_ylim()
        if crashed.any():
            ax.plot(x[crashed], np.full(crashed.sum(), hi), "x", color="C3", ms=6, clip_on=False,
                    label="evaluation with a crash")
        last = y[-1] if len(y) else math.nan
        ratio = f"; last / {reference_name}: {last / ref:.3g}" if ref and math.isfinite(last) else ""
        ax.set_title(f"({chr(ord('a') + k)}) {t}{ratio}", fontsize=9)
        ax.set_xlabel("env steps (millions)")
        ax.set_ylabel("position MSE (m$^2$)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    for k in range(len(tracks), nrows * cols):
        axes[k // cols][k % cols].set_visible(False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)


def _run_facts(source: Path) -> dict:
    """seed, residual base and eval episode cap of a run folder or a model JSON."""
    if source.suffix == ".json":
        meta = json.loads(source.read_text(encoding="utf-8"))
        return {"seed": int(meta.get("seed") or 0), "residual": meta.get("residual"), "duration": None,
                "episodes": 4}
    from train.run import read_config

    cfg = read_config(source)
    steps = cfg.eval_env_kwargs.get("max_episode_steps")
    freq = float(cfg.eval_env_kwargs.get("ctrl_freq", 200.0))
    return {"seed": cfg.seed, "residual": cfg.residual, "duration": steps / freq if steps else None,
            "episodes": cfg.eval_episodes}


def main(argv: list[str] | None = None) -> int:
    from train.cli import OneLineParser

    p = OneLineParser(prog="python -m train.curve", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", help="training run folder, or a shipped model's NAME.json")
    p.add_argument("--out", default=None, help="PNG path (default RUN_DIR/curve.png, or NAME.curve.png)")
    p.add_argument("--title", default=None)
    p.add_argument("--reference", default=None,
                   help="controller drawn for reference (policies.make name; default the run's "
                        "residual base, else adaptive); 'none' for no reference")
    a = p.parse_args(argv)
    src = Path(a.run_dir)
    if not (src / "eval.csv").exists() and not (src.suffix == ".json" and src.is_file()):
        p.error(f"argument run_dir: {src} has no eval.csv (and is not a model JSON)")
    rows = read_history(src)
    facts = _run_facts(src)
    base = a.reference or facts["residual"] or "adaptive"
    reference = None
    if base != "none":
        import policies

        if base not in policies.names():
            from train.cli import choice_message

            p.error(choice_message("--reference", base, [*policies.names(), "none"], "controller"))
        tracks = list(dict.fromkeys(r["track"] for r in rows))
        cache = None if src.suffix == ".json" else src / "curve_reference.json"
        key = {"base": base, "tracks": tracks, **facts}
        if cache is not None and cache.exists() and json.loads(cache.read_text()).get("key") == key:
            reference = json.loads(cache.read_text())["mse"]
        else:
            reference = reference_mse(tracks, base, seed=facts["seed"], episodes=facts["episodes"],
                                      duration=facts["duration"])
            if cache is not None:
                from train.checkpoint import write_json_atomic

                write_json_atomic(cache, {"key": key, "mse": reference})
    out = a.out or (str(src.with_suffix("")) + ".curve.png" if src.suffix == ".json" else str(src / "curve.png"))
    plot_curve(rows, out, a.title or src.stem if src.suffix == ".json" else a.title or src.name,
               reference=reference, reference_name=f"{base} controller")
    print(markdown(rows, reference))
    print(f"[curve] wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
