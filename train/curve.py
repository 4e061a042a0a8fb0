"""Training curve of a run: ``python -m train.curve RUN_DIR [--out FILE.png]``.

Plots the evaluation history (``RUN_DIR/eval.csv``: position MSE and crash rate per eval track
against env steps) and prints it as a markdown table.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

__all__ = ["read_history", "markdown", "plot_curve", "main"]


def read_history(run_dir: str | Path) -> list[dict]:
    with open(Path(run_dir) / "eval.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k, v in r.items():
            if k != "track":
                r[k] = float(v)
    return rows


def markdown(rows: list[dict]) -> str:
    tracks = list(dict.fromkeys(r["track"] for r in rows))
    steps = sorted({int(r["num_timesteps"]) for r in rows})
    head = "| env steps | " + " | ".join(f"{t} MSE (crash)" for t in tracks) + " |"
    lines = [head, "|---" * (len(tracks) + 1) + "|"]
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


def plot_curve(rows: list[dict], path: str | Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from evaluate.io import save_figure

    tracks = list(dict.fromkeys(r["track"] for r in rows))
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True, height_ratios=[3, 1])
    for t in tracks:
        rs = [r for r in rows if r["track"] == t]
        x = [r["num_timesteps"] for r in rs]
        a1.plot(x, [r["pos_mse"] if math.isfinite(r["pos_mse"]) else float("nan") for r in rs], "o-",
                label=t, ms=3)
        a2.plot(x, [r["crash_rate"] for r in rs], "o-", ms=3)
    a1.set_yscale("log")
    a1.set_ylabel("position MSE (m^2)")
    a1.legend(fontsize=8)
    a1.set_title(title)
    a2.set_ylabel("crash rate")
    a2.set_xlabel("env steps")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m train.curve", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--out", default=None, help="PNG path (default RUN_DIR/curve.png)")
    p.add_argument("--title", default=None)
    a = p.parse_args(argv)
    rows = read_history(a.run_dir)
    out = a.out or str(Path(a.run_dir) / "curve.png")
    plot_curve(rows, out, a.title or Path(a.run_dir).name)
    print(markdown(rows))
    print(f"[curve] wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
