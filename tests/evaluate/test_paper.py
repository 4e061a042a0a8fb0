"""``python -m evaluate paper --quick``: the paper's qualitative claims, the outputs, determinism,
resuming from the cache and interruption.

One quick run (with figures) is shared by the module (``quick`` fixture); the determinism test
adds a second, fresh quick run without figures and without the cache.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math

import pytest

from evaluate import paper
from evaluate.paper import learned
from evaluate.paper.tables import json_safe
from quad_env.atomic import write_json

CLAIMS = ("nominal_within_3x", "logmap_unstable_J", "logmap_m_altitude", "ours_mJ_best",
          "m_hat_converges")
FIGURES = ("fig2_jl_inv_bounds.png", "fig3_flip.png", "fig4_helix.png", "fig5_figure8.png")


def _silent(msg: str) -> None:
    pass


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_quick")
    res = paper.run_paper(out, seed=0, quick=True, log=_silent)
    return out, res


# ---- the paper's claims (never weaken these: if one fails, the table says so) --------------
@pytest.mark.parametrize("claim_id", CLAIMS)
def test_claim(quick, claim_id):
    _, res = quick
    claims = {c["id"]: c for c in res["claims"]}
    assert set(claims) == set(CLAIMS)
    c = claims[claim_id]
    assert c["passed"], f"claim not reproduced: {c['claim']} ({c['criterion']}): {c['measured']}"


def test_claims_are_reported_in_the_table(quick):
    out, res = quick
    md = (out / "table2.md").read_text()
    assert "## Claims" in md
    for c in res["claims"]:
        assert c["claim"] in md
        assert c["measured"] in md
    # the paper's law's claims table, then the same claims with the saturation-aware extension
    assert md.count("**PASS**") + md.count("**FAIL**") == 2 * len(CLAIMS)
    for c in res["extension"]["claims"]:
        assert c["measured"] in md


# ---- outputs ---------------------------------------------------------------------------------
def test_outputs_exist_and_nothing_half_written(quick):
    out, _ = quick
    for name in ("table2.md", "table2.csv", "results.json", *FIGURES):
        assert (out / name).is_file(), name
    for name in FIGURES:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name
    leftovers = [p.name for p in out.rglob("*") if p.name.endswith(".tmp")]
    assert leftovers == []


def test_table2_markdown(quick):
    out, res = quick
    md = (out / "table2.md").read_text()
    # the averaging window is stated
    assert "Averaging window: the tracking phase t >= 10 s" in md
    assert "QUICK RUN" in md
    # the paper's seven rows with the paper's numbers, then the extra rows
    for c, u, x, y, z in paper.PAPER_TABLE2:
        assert f"| {x:.4f} | {y:.4f} | {z:.4f} |" in md
    assert md.count("| paper row |") == 7
    assert md.count("| extra |") == 16 - 7
    # [22] under J diverges; the mark gives the time
    row = next(r for r in res["table2"] if (r["controller"], r["condition"]) == ("logmap", "J"))
    assert row["diverged_fraction"] == 1.0
    assert f"diverged at t={row['diverged_time']:.2f} s" in md
    assert all(math.isfinite(x) for x in row["mse_before_divergence"])


def test_table2_csv(quick):
    out, res = quick
    rows = list(csv.DictReader(io.StringIO((out / "table2.csv").read_text())))
    assert {r["law"] for r in rows} == {"paper", "extension"}
    assert sum(r["law"] == "extension" for r in rows) == 16 + 12
    rows = [r for r in rows if r["law"] == "paper"]
    helix = [r for r in rows if r["group"] == "helix"]
    fig8 = [r for r in rows if r["group"] == "figure8"]
    assert len(helix) == 16 and len(fig8) == 12
    assert {(r["controller"], r["condition"]) for r in helix} == {
        (c, u) for c in paper.CONTROLLERS for u in paper.UNCERTAINTIES}
    assert sum(r["kind"] == "paper" for r in helix) == 7
    r = next(r for r in helix if (r["controller"], r["condition"]) == ("adaptive", "mJ"))
    assert float(r["paper_z"]) == pytest.approx(0.0237)
    assert float(r["window_start_s"]) == 10.0 and float(r["window_end_s"]) == 40.0


def test_results_json(quick):
    out, res = quick
    data = json.loads((out / "results.json").read_text())  # strict JSON values
    assert data["config"]["seed"] == 0 and data["config"]["quick"] is True
    assert "revision" in data["git"]
    for pkg in ("numpy", "numba", "gymnasium"):
        assert data["versions"][pkg]
    assert len(data["runs"]) == len(paper.plan(quick=True))
    assert len(data["claims"]) == len(CLAIMS)
    assert data["wall_time_s"] > 0
    assert sorted(data["figures"]) == sorted(FIGURES)


def test_fig2_bounds(quick):
    _, res = quick
    f2 = res["fig2"]
    assert f2["rho_m"] == pytest.approx(math.sqrt(3.0), abs=1e-9)
    assert f2["rho_M"] == pytest.approx(math.sqrt(1.0 + math.pi**2 / 2.0), abs=1e-6)
    assert f2["rho_m"] > 0 and f2["axis_spread"] < 1e-9
    assert f2["spectral_sup"] == pytest.approx(math.pi / 2.0, abs=1e-6)


def test_flip_turns_once(quick):
    _, res = quick
    flip = res["flip"]
    assert flip["pitch_sweep_deg"] > 330.0
    assert abs(flip["body_y_turn_deg"] - 360.0) < 20.0
    assert flip["final_distance"] < 0.2


# ---- determinism, cache, interruption --------------------------------------------------------
def test_same_seed_gives_identical_csv(quick, tmp_path):
    out, _ = quick
    paper.run_paper(tmp_path, seed=0, quick=True, figures=False, use_cache=False, learned=False,
                    log=_silent)
    assert (tmp_path / "table2.csv").read_bytes() == (out / "table2.csv").read_bytes()
    assert not (tmp_path / ".cache").exists()


def test_rerun_reuses_the_cache(quick):
    out, _ = quick
    before = (out / "table2.csv").read_bytes()
    res = paper.run_paper(out, seed=0, quick=True, figures=False, log=_silent)
    assert all(r["cached"] for r in res["runs"].values())
    assert all(r["cached"] for r in res["learned"]["rows"])
    assert (out / "table2.csv").read_bytes() == before


def test_interrupt_leaves_no_partial_file_and_resumes(tmp_path, monkeypatch):
    real = paper.execute
    calls = []

    def interrupted(spec, seed):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(spec.name)
        return real(spec, seed)

    monkeypatch.setattr(paper.run, "execute", interrupted)  # what fly_all calls
    args = argparse.Namespace(out=str(tmp_path), seed=0, quick=True, no_cache=False,
                              no_figures=True, no_learned=True)
    assert paper.main_from_args(args) == 130
    files = sorted(p.name for p in tmp_path.rglob("*") if p.is_file())
    assert len(files) == 2 and all(f.endswith(".npz") for f in files)  # two finished runs
    assert not (tmp_path / "table2.csv").exists()
    # the finished runs are found again
    specs = paper.plan(quick=True)[:2]
    fp = paper.code_fingerprint()
    for spec in specs:
        assert (tmp_path / ".cache" / f"{paper.run_key(spec, 0, fp)}.npz").is_file()


# ---- extra section: the shipped learned and residual policies ------------------------------
def test_learned_section_flies_every_shipped_policy_on_the_paper_tracks(quick):
    pytest.importorskip("torch")
    pytest.importorskip("stable_baselines3")
    from policies.pretrained import available

    out, res = quick
    sec = res["learned"]
    assert sec["skipped"] is None
    names = [paper.LEARNED_REFERENCE, *available()]
    assert {(r["policy"], r["track"], r["condition"]) for r in sec["rows"]} == {
        (n, t, c) for n in names for t, c in paper.LEARNED_CASES}
    for r in sec["rows"]:
        assert 0.0 <= r["crash_rate"] <= 1.0
        assert r["crash_rate"] > 0 or math.isfinite(r["mse"]), r
    md = (out / "table2.md").read_text()
    assert "## Learned and residual policies (extra)" in md
    for n in names:
        assert f"| {n} | figure8 | uncertain |" in md
    # The env-flown adaptive controller is the same closed loop as the table's fly() run up to
    # the action clipping at saturation: same order of magnitude on the nominal helix.
    env_row = next(r for r in sec["rows"] if r["policy"] == paper.LEARNED_REFERENCE
                   and (r["track"], r["condition"]) == ("helix", "nominal"))
    fly_row = next(r for r in res["table2"] if r["controller"] == "adaptive"
                   and r["condition"] == "none")
    assert env_row["crash_rate"] == 0
    assert 0.5 < env_row["mse"] / fly_row["mse_sum"] < 2.0


def test_a_failing_learned_policy_is_reported_not_fatal(monkeypatch, tmp_path):
    pytest.importorskip("torch")
    pytest.importorskip("stable_baselines3")
    import evaluate.compare

    def broken(*args, **kwargs):
        raise RuntimeError("model does not fit this env")

    monkeypatch.setattr(evaluate.compare, "evaluate_one", broken)
    sec = paper.run_learned(paper.QUICK_DURATIONS, 0, tmp_path, _silent,
                            cases=[("helix", "nominal")])
    assert sec["skipped"] is None and sec["rows"]
    assert all("model does not fit" in r["error"] for r in sec["rows"])
    md = paper.format_learned(sec, paper.QUICK_DURATIONS)
    assert md.count("error: RuntimeError") == len(sec["rows"])
    assert not list(tmp_path.glob("learned-*.json"))  # failures are not cached


def test_learned_cache_rows_round_trip_non_finite_numbers(tmp_path):
    row = {k: 0.0 for k in learned._LEARNED_KEYS}
    row.update(policy="ppo", track="helix", condition="nominal", crash_rate=1.0,
               mse=math.nan, final_error=math.inf)
    path = tmp_path / "learned-x.json"
    write_json(path, json_safe(row))
    back = learned._learned_cache_load(path)
    assert math.isnan(back["mse"]) and back["final_error"] == math.inf
    path.write_text('{"policy": "ppo"}')  # incomplete: flown again
    assert learned._learned_cache_load(path) is None
    path.write_text("{not json")
    assert learned._learned_cache_load(path) is None


def test_learned_section_runs_without_torch(monkeypatch, tmp_path):
    """The shipped models are code-free files run in numpy: the learned rows need neither torch
    nor stable-baselines3 (issue 16: they were skipped without the train extra before)."""
    import sys

    for mod in ("torch", "stable_baselines3"):
        monkeypatch.setitem(sys.modules, mod, None)  # makes ``import torch`` fail
    cases = [("helix", "nominal")]
    sec = paper.run_learned(paper.QUICK_DURATIONS, 0, tmp_path, _silent, cases=cases)
    assert sec["skipped"] is None
    names = {r["policy"] for r in sec["rows"]}
    assert {"ppo", "residual-ppo"} <= names
    assert all("error" not in r for r in sec["rows"]), sec["rows"]


def test_learned_section_without_shipped_models_is_skipped(tmp_path):
    sec = paper.run_learned(paper.QUICK_DURATIONS, 0, tmp_path, _silent, names=[])
    assert sec["rows"] == [] and "no shipped" in sec["skipped"]
    assert "Skipped" in paper.format_learned(sec, paper.QUICK_DURATIONS)


def test_command_line_has_the_paper_subcommand(capsys):
    from evaluate.__main__ import main

    with pytest.raises(SystemExit) as e:
        main(["paper", "--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    for flag in ("--out", "--seed", "--quick"):
        assert flag in text


# ---- figures and progress (issue 16, item 9) -----------------------------------------------
def test_figures_have_unique_panel_letters_and_mark_the_jumps(quick, monkeypatch):
    """Every panel of Figs. 2-5 opens its title with its own letter, (a), (b), ... in order,
    and the time panels of Figs. 4 and 5 mark the inertia (10 s) and mass (20 s) jumps."""
    from evaluate.paper import figures

    out, _ = quick
    drawn = {}

    def capture(fig, path, **kwargs):
        drawn[__import__("pathlib").Path(path).name] = fig
        return path

    monkeypatch.setattr(figures, "save_figure", capture)
    paper.run_paper(out, seed=0, quick=True, learned=False, log=_silent)
    assert sorted(drawn) == sorted(FIGURES)
    for name, fig in drawn.items():
        letters = figures.panel_letters(fig)
        titled = [ax for ax in fig.axes if ax.get_title()]
        assert len(letters) == len(titled), (name, [ax.get_title() for ax in titled])
        assert letters == [chr(ord("a") + k) for k in range(len(letters))], (name, letters)
    for name in ("fig4_helix.png", "fig5_figure8.png"):
        marked = [ax for ax in drawn[name].axes
                  if {10.0, 20.0} <= {round(float(ln.get_xdata()[0]), 6) for ln in ax.lines
                                      if ln.get_linestyle() == ":" and len(ln.get_xdata()) == 2
                                      and ln.get_xdata()[0] == ln.get_xdata()[1]}]
        assert len(marked) >= 5, name


def test_paper_prints_at_once_and_at_least_every_10_s(quick):
    """``python -m evaluate paper`` says something within 5 s of its start and then at least
    every 10 s (here from the cache: the figures take the longest)."""
    import os
    import subprocess
    import sys
    import time
    from pathlib import Path

    out, _ = quick
    root = Path(paper.__file__).resolve().parents[2]
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(root), PYTHONUNBUFFERED="1")
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "evaluate", "paper", "--quick",
                             "--no-learned", "--out", str(out)], cwd=root, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    stamps = []
    for line in proc.stdout:
        stamps.append((time.monotonic() - t0, line.rstrip()))
    assert proc.wait(timeout=600) in (0, 1)
    assert stamps and stamps[0][0] < 5.0, stamps[:3]
    gaps = [b[0] - a[0] for a, b in zip(stamps, stamps[1:])]
    assert max(gaps, default=0.0) < 10.0, max(zip(gaps, stamps[1:]))


def test_heartbeat_speaks_during_a_long_silent_step():
    from quad_env.progress import Heartbeat

    lines = []
    with Heartbeat("[x]", every=0.3, log=lines.append) as hb:
        hb.log("[x] start")
        hb.stage("a long step")
        __import__("time").sleep(1.2)
    assert lines[0] == "[x] start"
    beats = [m for m in lines[1:] if m.startswith("[x] ... a long step")]
    assert len(beats) >= 2, lines


def test_cold_cache_is_detected_and_announced(tmp_path, monkeypatch):
    from quad_env import progress

    src = tmp_path / "pkg"
    (src / "__pycache__").mkdir(parents=True)
    (src / "mod.py").write_text("")
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(progress, "_CORE_MODULES", [(src, "mod")])
    monkeypatch.setattr(progress, "_cache_dirs", lambda d: [d / "__pycache__"])
    assert progress.jit_cache_is_cold()
    assert "compiling the numba kernels, about" in progress.compile_notice("[p]")
    (src / "__pycache__" / "mod.kernel-12.py311.nbi").write_bytes(b"")
    assert not progress.jit_cache_is_cold() and progress.compile_notice("[p]") is None
