"""evaluate.learning: the learned policies' acceptance figures from compare rows (synthetic rows:
the arithmetic and the criteria, not the flying, which evaluate compare's tests cover)."""

import json

import pytest

from evaluate.learning import CONDITIONS, TRACKS, criteria, format_markdown, runs_of_sweep, summarize_groups


def _row(policy, track, cond, mse, crash_rate=0.0, episodes=10, action_change=0.01, flips=0.05):
    return {"policy": policy, "track": track, "condition": cond, "mse": mse, "crash_rate": crash_rate,
            "episodes": episodes, "action_change": action_change, "torque_flip_rate": flips}


def _rows(residual_factor, scratch_mse=0.5, scratch_crash=0.0, scratch_flips=0.05):
    rows = []
    for t in TRACKS:
        for c in CONDITIONS:
            rows.append(_row("adaptive", t, c, 0.1))
            for k, f in enumerate(residual_factor):
                rows.append(_row(f"residual-{k}", t, c, 0.1 * f))
            for k in range(3):
                rows.append(_row(f"scratch-{k}", t, c, scratch_mse, scratch_crash, flips=scratch_flips))
    return rows


GROUPS = {"residual": ["a", "b", "c"], "scratch": ["d", "e", "f"]}


def test_change_is_the_mean_and_sample_std_of_the_per_seed_changes():
    summary = summarize_groups(_rows([0.7, 0.8, 0.9]), GROUPS)
    s = next(s for s in summary if (s["group"], s["track"], s["condition"]) == ("residual", "figure8", "uncertain"))
    assert s["seeds"] == 3 and s["base_mse"] == 0.1
    assert s["change"][0] == pytest.approx(-0.2) and s["change"][1] == pytest.approx(0.1)
    assert s["mse"][0] == pytest.approx(0.08) and s["crashes"] == 0 and s["episodes"] == 30


def test_criteria_are_met_or_not_by_their_measured_figures():
    good = {c["criterion"]: c["met"] for c in criteria(summarize_groups(_rows([0.6, 0.65, 0.7]), GROUPS))}
    # -30 to -40 % everywhere meets every residual target; the scratch policy at 5x the base
    # misses the 2x target
    assert all(v for k, v in good.items() if k.startswith("residual")), good
    assert good["scratch: figure8-uncertain MSE within 2x of the adaptive controller"] is False
    assert good["scratch: no crash on helix and figure-8, nominal and m,J"] is True
    assert good["scratch: hover steady, no step-to-step torque sign flip"] is True
    bad = {c["criterion"]: c["met"] for c in criteria(summarize_groups(
        _rows([0.9, 0.95, 1.0], scratch_mse=0.15, scratch_crash=0.1, scratch_flips=0.9), GROUPS))}
    assert bad["residual vs base, figure8 uncertain"] is False  # -5 % is not -20 %
    assert bad["residual vs base, helix nominal"] is True
    assert bad["scratch: no crash on helix and figure-8, nominal and m,J"] is False
    assert bad["scratch: figure8-uncertain MSE within 2x of the adaptive controller"] is False  # crashes
    assert bad["scratch: hover steady, no step-to-step torque sign flip"] is False


def test_a_residual_that_crashes_where_the_base_does_not_fails_the_crash_criterion():
    rows = _rows([0.7, 0.7, 0.7])
    for r in rows:
        if r["policy"] == "residual-1" and r["track"] == "helix" and r["condition"] == "uncertain":
            r["crash_rate"] = 0.1
    crit = {c["criterion"]: c for c in criteria(summarize_groups(rows, GROUPS))}
    c = crit["residual: no more crashes than the base, every cell"]
    assert c["met"] is False and "helix uncertain (1 vs 0)" in c["measured"]
    md = format_markdown(summarize_groups(rows, GROUPS), list(crit.values()), GROUPS, 10)
    assert "| residual | helix | uncertain |" in md and "**no**" in md


def test_runs_of_a_sweep_are_grouped_by_residual_and_ordered_by_seed(tmp_path):
    from train.config import TrainConfig
    from train.run import write_config

    # the residual as the run's config has it: set per trial (a variant) or in the sweep's base
    # (trial params hold only the seed, as in learning5)
    for seed, residual, in_params in ((2, None, False), (0, None, False), (1, "adaptive", True),
                                      (3, "adaptive", False)):
        d = tmp_path / "runs" / f"t{seed}{residual}"
        d.mkdir(parents=True)
        variant = {"entry": "k", **({"residual": residual} if in_params else {})}
        (d / "sweep_trial.json").write_text(json.dumps({"params": {"variant": variant, "seed": seed}}))
        (d / "policy.safetensors").write_bytes(b"")
        write_config(TrainConfig(residual=residual, seed=seed, out=str(d)), d)
    (tmp_path / "runs" / "unfinished").mkdir()
    (tmp_path / "runs" / "unfinished" / "sweep_trial.json").write_text(json.dumps({"params": {"seed": 5}}))
    g = runs_of_sweep(tmp_path)
    assert list(g) == ["residual", "scratch"]
    assert [p.rsplit("/", 1)[1] for p in g["scratch"]] == ["t0None", "t2None"]
    assert [p.rsplit("/", 1)[1] for p in g["residual"]] == ["t1adaptive", "t3adaptive"]


def test_a_sweep_trials_own_evaluation_is_reused_only_when_it_is_the_same_protocol(tmp_path):
    from evaluate.learning import _sweep_rows

    run = tmp_path / "runs" / "t0"
    run.mkdir(parents=True)
    rows = [{**_row("t0-key", t, c, 0.1), "seed": 0} for t in TRACKS for c in CONDITIONS]
    (run / "sweep_result.json").write_text(json.dumps({"evaluation": rows}))
    (tmp_path / "sweep.yml").write_text("evaluate: {episodes: 10, duration: null, best: false}\n")
    got = _sweep_rows(str(run), "scratch-0", 10, 0)
    assert got is not None and len(got) == len(rows) and {r["policy"] for r in got} == {"scratch-0"}
    assert _sweep_rows(str(run), "scratch-0", 5, 0) is None  # other episode count
    assert _sweep_rows(str(run), "scratch-0", 10, 1) is None  # other seeds
    (tmp_path / "sweep.yml").write_text("evaluate: {episodes: 10, duration: 5.0}\n")
    assert _sweep_rows(str(run), "scratch-0", 10, 0) is None  # shortened flights
    (tmp_path / "sweep.yml").write_text("evaluate: {episodes: 10}\n")
    (run / "sweep_result.json").write_text(json.dumps({"evaluation": rows[:-1]}))
    assert _sweep_rows(str(run), "scratch-0", 10, 0) is None  # a cell missing
