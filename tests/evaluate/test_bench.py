"""``python -m evaluate bench --quick --json FILE``: the command runs and writes valid JSON with
every section (no timing is asserted: figures depend on the machine and its load)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SECTIONS = ("plant", "env", "aero", "policy", "loop", "jit", "memory", "load")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "quick.json"
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "evaluate", "bench", "--quick", "--json", str(out)],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out, proc.stdout


def test_quick_bench_writes_valid_json(quick_run):
    path, stdout = quick_run
    data = json.loads(path.read_text())
    assert data["quick"] is True
    assert list(data["sections"]) == list(SECTIONS)
    assert {r["section"] for r in data["rows"]} == set(SECTIONS)
    for r in data["rows"]:
        for key in ("name", "unit", "median", "min", "max", "repeats", "n"):
            assert key in r, (key, r)
        assert math.isfinite(r["median"]) and r["min"] <= r["median"] <= r["max"], r
        if r["section"] in ("plant", "env", "policy", "loop"):
            assert r["median"] > 0 and r["repeats"] >= 3, r
    names = {r["name"] for r in data["rows"]}
    assert "plant.step_wrench N=1" in names
    assert "adaptive.predict N=1" in names
    assert any(n.startswith("gym.make_vec N=1024 imu+rand") for n in names)
    assert any(n.startswith("adaptive + gym.make_vec") for n in names)
    # simulated time per wall second rides along with every stepping row
    for r in data["rows"]:
        if r["section"] in ("plant", "env", "loop"):
            assert r["sim_s_per_s"] == pytest.approx(r["median"] * r["ctrl_dt"])
    assert {t["target"] for t in data["targets"]}  # targets were checked
    assert data["machine"]["cpus"] >= 1 and len(data["load_start"]) == 3
    assert "[bench] targets:" in stdout


def test_quick_bench_writes_scaling_plot(quick_run):
    path, _ = quick_run
    png = path.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_peers_flag_skips_cleanly_without_peers(capsys):
    from evaluate.bench import peers as bench_peers

    avail = bench_peers.availability()
    if all(avail[k]["available"] for k in bench_peers.PEERS):
        pytest.skip("peers installed here: the skip path is not reachable")
    res = bench_peers.run_peers(["plant", "env", "policy", "loop"], quick=True)
    out = capsys.readouterr().out
    assert "skipping" in out and "requirements-peers.txt" in out
    assert res["skipped"] and all(s["reason"] for s in res["skipped"])


def test_unknown_section_is_an_error():
    from evaluate.bench import run_bench

    with pytest.raises(KeyError, match="known"):
        run_bench("nonsense", quick=True)


def test_quick_bench_measures_the_vector_env_beside_a_second_process(quick_run):
    """Issue 16, item 7: the ``load`` row starts its competing process, stops it, and reports
    the loaded figure against the single-thread figure alone (the 0.5x target is checked as a
    target, not asserted: it depends on the machine's other load)."""
    path, _ = quick_run
    data = json.loads(path.read_text())
    loaded = [r for r in data["rows"] if r["section"] == "load" and "ratio_to_alone_1_thread" in r]
    assert loaded and loaded[0]["n"] == 64
    r = loaded[0]
    assert r["ratio_to_alone_1_thread"] == pytest.approx(r["median"] / r["alone_1_thread"])
    for pid in r["competitor_pids"]:  # stopped again
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert any(t["target"].startswith("vector env N=64 beside a second busy process")
               for t in data["targets"])
