"""``run_paper``: every run of the plan, the learned rows, the tables, the claims and the
figures of ``python -m evaluate paper``, written into the output folder (each file atomically,
``quad_env.atomic``), and the console summary."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

from quad_env.atomic import write_json, write_text
from evaluate.paper import run
from evaluate.paper.claims import check_claims, differences
from evaluate.paper.learned import run_learned
from evaluate.paper.plan import (CF_SEEDS, EXT_SUFFIX, FULL_DURATIONS, METHOD, PAPER_TABLE2,
                                 QUICK_DURATIONS, T_START, code_fingerprint, git_revision, plan,
                                 versions)
from evaluate.paper.tables import (console_table, fig8_rows, format_csv, format_extension,
                                   format_learned, format_markdown, helix_rows, json_safe,
                                   window_text)


def run_paper(out: str | Path = "results/paper", seed: int = 0, quick: bool = False, *,
              figures: bool = True, use_cache: bool = True, learned: bool = True,
              log: Callable[[str], None] | None = None) -> dict:
    """Run everything and write the outputs into ``out``; returns the results dict (what
    ``results.json`` holds, non-finite floats as in Python). ``learned``: add the extra
    section of the shipped learned policies (``run_learned``; no torch needed)."""
    from quad_env.progress import Heartbeat, compile_notice

    if log is None:
        def log(msg: str) -> None:
            print(msg, flush=True)

    # a line at once, then one at least every 8 s (numba compiles for a minute or more on a
    # cold cache; a single long run can take longer than that)
    with Heartbeat("[paper]", log=log) as hb:
        hb.log(f"[paper] starting: {'quick' if quick else 'full'} run -> {out}")
        notice = compile_notice("[paper]")
        if notice:
            hb.log(notice)
        return _run_paper(out, seed, quick, figures=figures, use_cache=use_cache,
                          learned=learned, log=hb.log, stage=hb.stage)


def _run_paper(out, seed, quick, *, figures, use_cache, learned, log, stage) -> dict:
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache_dir = out / ".cache"
    runs = plan(quick)
    durations = QUICK_DURATIONS if quick else FULL_DURATIONS
    fp = code_fingerprint()
    log(f"[paper] {'quick' if quick else 'full'} run, seed {seed}, {len(runs)} runs -> {out}")
    # ``run.fly_all`` looked up at call time: the tests interrupt ``run.execute`` in place
    flown = run.fly_all(runs, seed, fp, cache_dir if use_cache else None, log, stage, t0)
    learned_section = _learned_section(learned, durations, seed,
                                       cache_dir if use_cache else None, log, stage)
    tables = _tables(flown.summaries)

    from evaluate.paper import figures as figs

    fig2 = figs.jl_inv_bounds()
    fig_files = figs.draw_paper_figures(fig2, flown.series, flown.summaries, out, log, stage) \
        if figures else []
    gains: dict[str, list[str]] = {}
    for name, S in flown.summaries.items():
        gains.setdefault(S["gains"], []).append(name)
    meta = dict(quick=quick, seed=int(seed), durations=durations, git=git_revision(),
                figures=fig_files, gains=gains,
                differences=differences(flown.summaries, tables["flip"]))
    md = format_markdown(tables["rows"], tables["f8rows"], tables["flip"], tables["claims"], meta,
                         fig2, learned=format_learned(learned_section, durations),
                         extension=format_extension(tables["ext_rows"], tables["ext_f8rows"],
                                                    tables["ext_claims"]))
    csv_text = format_csv(tables["rows"] + tables["f8rows"] + tables["ext_rows"]
                          + tables["ext_f8rows"])
    wall = time.perf_counter() - t0
    results = dict(
        config=dict(quick=quick, seed=int(seed), durations=durations, t_start=T_START,
                    cf_seeds=CF_SEEDS, window_note=window_text(quick, durations)),
        git=meta["git"], versions=versions(), code_fingerprint=fp,
        paper_table2=[dict(controller=c, method=METHOD[c], uncertainty=u, mse=[x, y, z])
                      for c, u, x, y, z in PAPER_TABLE2],
        table2=tables["rows"], figure8=tables["f8rows"], flip=tables["flip"],
        claims=tables["claims"], fig2=fig2,
        extension=dict(table2=tables["ext_rows"], figure8=tables["ext_f8rows"],
                       claims=tables["ext_claims"]),
        runs={k: dict(summary=v, cache_key=flown.keys[k], cached=flown.cached[k])
              for k, v in flown.summaries.items()},
        figures=fig_files, wall_time_s=wall, differences=meta["differences"],
        learned=learned_section,
    )
    write_text(out / "table2.md", md)
    write_text(out / "table2.csv", csv_text)
    write_json(out / "results.json", json_safe(results))
    if use_cache and cache_dir.is_dir():
        _prune_cache(cache_dir, flown.keys, learned_section)
    _log_summary(log, tables, out, fig_files, wall, flown.cached)
    return results


def _learned_section(learned: bool, durations: dict, seed: int, cache_dir: Path | None,
                     log, stage) -> dict:
    if not learned:
        return {"rows": [], "skipped": "not requested (--no-learned)"}
    stage("the learned-policy rows")
    section = run_learned(durations, seed, cache_dir, log)
    if section["skipped"]:
        log(f"[paper] learned-policy rows skipped: {section['skipped']}")
    return section


def _tables(summaries: dict[str, dict]) -> dict:
    """Table 2's and the figure-8's rows and the claims, with the paper's law and (``ext_*``)
    with the saturation-aware extension, and the flip's metrics."""
    ext_summ = dict(summaries)
    ext_summ.update({k[:-len(EXT_SUFFIX)]: v for k, v in summaries.items()
                     if k.endswith(EXT_SUFFIX)})
    t = dict(rows=helix_rows(summaries), f8rows=fig8_rows(summaries),
             claims=check_claims(summaries), ext_rows=helix_rows(ext_summ),
             ext_f8rows=fig8_rows(ext_summ), ext_claims=check_claims(ext_summ),
             flip=summaries["flip/adaptive/none"]["flip"])
    for r in t["rows"] + t["f8rows"]:
        r["law"] = "paper"
    for r in t["ext_rows"] + t["ext_f8rows"]:
        r["law"] = "extension"
    return t


def _prune_cache(cache_dir: Path, keys: dict[str, str], learned_section: dict) -> None:
    """Drop the cache entries of older code / configurations; the learned rows only when the
    section ran (``--no-learned`` keeps them)."""
    live = set(keys.values()) | {f"learned-{r['cache_key']}" for r in learned_section["rows"]}
    stale = [*cache_dir.glob("*.npz")]
    if learned_section["skipped"] is None:
        stale += cache_dir.glob("learned-*.json")
    for f in stale:
        if f.stem not in live:
            try:
                f.unlink()
            except OSError:
                pass


def _log_summary(log, tables: dict, out: Path, fig_files: list[str], wall: float,
                 cached: dict[str, bool]) -> None:
    claims, ext_claims = tables["claims"], tables["ext_claims"]
    n_pass = sum(c["passed"] for c in claims)
    log("")
    log(console_table(tables["rows"]))
    log("")
    for c in claims:
        log(f"[paper] claim {'PASS' if c['passed'] else 'FAIL'}: {c['claim']} -- {c['measured']}")
    for c in ext_claims:
        log(f"[paper] with the extension: claim {'PASS' if c['passed'] else 'FAIL'}: "
            f"{c['claim']} -- {c['measured']}")
    log(f"[paper] {n_pass}/{len(claims)} claims pass with the paper's law, "
        f"{sum(c['passed'] for c in ext_claims)}/{len(ext_claims)} with the extension; wrote table2.md, table2.csv, "
        f"results.json{', ' + ', '.join(fig_files) if fig_files else ''} in {out}")
    log(f"[paper] wall time {wall:.1f} s ({sum(not v for v in cached.values())} runs flown, "
        f"{sum(cached.values())} from the cache)")
