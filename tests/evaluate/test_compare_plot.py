"""``compare.png`` (``evaluate.compare.plot``): every MSE drawn where it is, no bars rising
from an arbitrary floor of a log axis (issue 16, item 9)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from evaluate import compare  # noqa: E402


def test_compare_plot_draws_markers_at_the_values(tmp_path, monkeypatch):
    rows = []
    for pol, scale in (("adaptive", 1.0), ("ppo", 30.0)):
        for track, mse in (("hover", 3.4e-21), ("helix", 0.0025), ("figure8", 0.28)):
            rows.append(dict(policy=pol, track=track, condition="nominal", mse=mse * scale,
                             mse_std=0.1 * mse * scale, crash_rate=0.0))
    figs = []
    monkeypatch.setattr("quad_env.atomic.save_figure", lambda fig, path, **k: figs.append(fig))
    compare.plot(rows, tmp_path / "compare.png")
    (ax,) = figs[0].axes
    bars = [p for p in ax.patches if isinstance(p, Rectangle) and p.get_height() > 0]
    assert not bars
    ys = sorted(float(y) for ln in ax.lines for y in np.atleast_1d(ln.get_ydata())
                if ln.get_marker() == "o")
    assert np.allclose(ys, sorted(r["mse"] for r in rows))
    lo, hi = ax.get_ylim()
    assert lo < min(ys) and hi > max(ys)  # the hover's 3e-21 is on the axis, not clipped
