"""The tables of ``python -m evaluate paper``: Table 2's and the figure-8's rows from the run
summaries (``helix_rows``, ``fig8_rows``), and their text: ``table2.csv`` (``format_csv``, fixed
float format), ``table2.md`` (``format_markdown`` and its sections), the console table, and the
strict-JSON form of the results (``json_safe``)."""

from __future__ import annotations

import math

import numpy as np

from evaluate.paper.plan import (CONTROLLERS, FIG8_CONDITIONS, FIG8_LABEL, LEARNED_REFERENCE,
                                 METHOD, METHOD_LONG, PAPER_ROWS, PAPER_TABLE2, T_START,
                                 UNC_LABEL, UNCERTAINTIES)

#: the float format of ``table2.csv``
CSV_FMT = ".6e"


def mse_row(S: dict) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(mean MSE (3,) over the non-diverged vehicles (inf when all diverged), std of the
    total over vehicles, diverged fraction, first divergence time)."""
    mse = np.asarray(S["mse"], dtype=np.float64)
    div = np.asarray(S["diverged"], dtype=bool)
    frac = float(div.mean())
    tdiv = float(np.nanmin(S["diverged_time"])) if div.any() else math.nan
    if div.all():
        return np.full(3, math.inf), math.nan, frac, tdiv
    good = mse[~div]
    std = float(np.std(good.sum(axis=1))) if good.shape[0] > 1 else math.nan
    return good.mean(axis=0), std, frac, tdiv


def helix_rows(summ: dict[str, dict]) -> list[dict]:
    paper = {(c, u): (x, y, z) for c, u, x, y, z in PAPER_TABLE2}
    order = list(PAPER_ROWS) + [(c, u) for u in UNCERTAINTIES for c in CONTROLLERS
                                if (c, u) not in PAPER_ROWS]
    rows = []
    for c, u in order:
        S = summ[f"helix/{c}/{u}"]
        mse, _, frac, tdiv = mse_row(S)
        rows.append(dict(
            group="helix", kind="paper" if (c, u) in paper else "extra", controller=c,
            method=METHOD[c], condition=u, num_vehicles=S["num_vehicles"],
            window=S["window"], mse=mse.tolist(), mse_sum=float(mse.sum()), mse_sum_std=math.nan,
            diverged_fraction=frac, diverged_time=tdiv,
            mse_before_divergence=S["mse_before_divergence"][0],
            paper=list(paper.get((c, u), (math.nan,) * 3)),
            m_hat_final=S["m_hat_final"][0],
        ))
    return rows


def fig8_rows(summ: dict[str, dict]) -> list[dict]:
    rows = []
    for cond in FIG8_CONDITIONS:
        for c in CONTROLLERS:
            S = summ[f"figure8/{c}/{cond}"]
            mse, std, frac, tdiv = mse_row(S)
            rows.append(dict(
                group="figure8", kind="extra" if cond == "uncertain+cf" else "paper",
                controller=c, method=METHOD[c], condition=cond, num_vehicles=S["num_vehicles"],
                window=S["window"], mse=mse.tolist(), mse_sum=float(mse.sum()), mse_sum_std=std,
                diverged_fraction=frac, diverged_time=tdiv,
                mse_before_divergence=S["mse_before_divergence"][0], paper=[math.nan] * 3,
                m_hat_final=float(np.mean(S["m_hat_final"])),
                max_speed=float(np.max(S["max_speed"])),
                max_roll_deg=float(np.max(S["max_roll_deg"])),
                saturated_fraction=float(np.mean(S["saturated_fraction"])),
                rpm_max=float(np.max(S["rpm_max"])),
            ))
    return rows


# ------------------------------------------------------------------------------------------
# formatting
# ------------------------------------------------------------------------------------------
def fmt(x) -> str:
    """Human format: 3 significant digits."""
    x = float(x)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf"
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e4:
        return f"{x:.3g}" if abs(x) < 1 else f"{x:.4g}"
    return f"{x:.2e}"


def fmt3(v) -> str:
    return "(" + ", ".join(fmt(x) for x in v) + ")"


def _csv_num(x) -> str:
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return format(x, CSV_FMT)


CSV_COLUMNS = ("law", "group", "kind", "method", "controller", "condition", "num_vehicles",
               "window_start_s", "window_end_s", "mse_x", "mse_y", "mse_z", "mse_sum",
               "mse_sum_std", "diverged_fraction", "diverged_time_s", "pre_div_mse_x",
               "pre_div_mse_y", "pre_div_mse_z", "paper_x", "paper_y", "paper_z",
               "m_hat_final")


def format_csv(rows: list[dict]) -> str:
    lines = [",".join(CSV_COLUMNS)]
    for r in rows:
        vals = [r.get("law", "paper"), r["group"], r["kind"], r["method"], r["controller"],
                r["condition"],
                str(int(r["num_vehicles"])), _csv_num(r["window"][0]), _csv_num(r["window"][1]),
                *[_csv_num(x) for x in r["mse"]], _csv_num(r["mse_sum"]),
                _csv_num(r["mse_sum_std"]), _csv_num(r["diverged_fraction"]),
                _csv_num(r["diverged_time"]),
                *[_csv_num(x) for x in r["mse_before_divergence"]],
                *[_csv_num(x) for x in r["paper"]], _csv_num(r["m_hat_final"])]
        lines.append(",".join(vals))
    return "\n".join(lines) + "\n"


def window_text(quick: bool, durations: dict) -> str:
    h = durations["helix"]
    base = (f"Averaging window: the tracking phase t >= {T_START:g} s of a {h:g} s run that "
            "starts at rest at (0, 0, -5) (equations.md section 10: the paper gives neither the "
            "window nor the run length), every 200 Hz control sample, MSE per axis in m^2.")
    if quick:
        base += (f" QUICK RUN: the helix is cut to {h:g} s (window {T_START:g}-{h:g} s), the "
                 f"figure-8 to {durations['figure8']:g} s; these numbers are not comparable "
                 "with the paper's 60 s run (use the full run).")
    return base


def format_extension(rows: list[dict], f8rows: list[dict], claims: list[dict]) -> str:
    """The section of the saturation-aware extension: every helix and figure-8 row flown again
    with ``saturation_aware=True`` (the same configuration otherwise), and the claims on it."""
    L = ["## With the saturation-aware extension (law: extension)", "",
         "The same runs with `GeometricGains.for_airframe(params)` as shipped "
         "(`saturation_aware=True`: thrust-vector bound, tilt governor, augmented-error mass law; "
         "policies/README.md). Applied to all four controllers (the same output stage).", "",
         "| track | method | condition | X | Y | Z | sum | m_hat final |",
         "|---|---|---|---|---|---|---|---|"]
    for r in rows + f8rows:
        if r["diverged_fraction"] > 0:
            cells = [f"diverged at t={r['diverged_time']:.2f} s"] + [""] * 3
        else:
            cells = [fmt(x) for x in r["mse"]] + [fmt(r["mse_sum"])]
        L.append(f"| {r['group']} | {r['method']} | {r['condition']} | " + " | ".join(cells)
                 + f" | {r['m_hat_final']:.4f} |")
    L += ["", "| claim (with the extension) | result | measured |", "|---|---|---|"]
    for c in claims:
        L.append(f"| {c['claim']} | **{'PASS' if c['passed'] else 'FAIL'}** | {c['measured']} |")
    L.append("")
    return "\n".join(L)


def format_markdown(rows: list[dict], f8rows: list[dict], flip: dict, claims: list[dict],
                    meta: dict, fig2: dict, learned: str = "", extension: str = "") -> str:
    """``table2.md``: Table 2 beside the paper's numbers, the claims, the figure-8 rows, the
    extension's and the learned policies' sections (``extension``, ``learned``: their Markdown),
    the flip, Fig. 2's bounds, the gains, the figures and why the numbers differ
    (``meta["differences"]``)."""
    L = _md_table2(rows, meta) + _md_claims(claims) + _md_figure8(f8rows, meta["durations"])
    if extension:
        L.append(extension)
    if learned:
        L.append(learned)
    L += _md_flip(flip) + _md_fig2(fig2) + _md_provenance(meta)
    return "\n".join(L)


def _md_table2(rows: list[dict], meta: dict) -> list[str]:
    """The title, the law, the window and Table 2 itself."""
    quick = meta["quick"]
    d = meta["durations"]
    L: list[str] = []
    L.append("# Table 2: elliptical helix tracking, position MSE per axis (m^2)")
    L.append("")
    L.append("Law: every row of Table 2, the figure-8 rows and Figs. 3-4 fly the paper's law "
             "exactly (`GeometricGains.for_airframe(params, saturation_aware=False)`: one "
             "configuration for every track, no per-scenario preset); the section \"With the "
             "saturation-aware extension\" and Fig. 5 fly the same runs with the shipped "
             "configuration (`saturation_aware=True`).")
    L.append("")
    L.append(window_text(quick, d))
    L.append("")
    L.append(f"Seed {meta['seed']}; git revision {meta['git']['revision'] or 'unknown'}"
             + (" (with uncommitted changes)" if meta["git"].get("dirty") else "")
             + f"; {'quick' if quick else 'full'} run. Regenerate with "
             f"`python -m evaluate paper{' --quick' if quick else ''} --seed {meta['seed']}`.")
    L.append("")
    L.append("| | method | uncertainty | ours X | ours Y | ours Z | ours sum | paper X | "
             "paper Y | paper Z | paper sum | note |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        div = r["diverged_fraction"] > 0
        if div:
            ours = ["diverged"] * 3 + ["-"]
            pre = r["mse_before_divergence"]
            note = (f"diverged at t={r['diverged_time']:.2f} s; MSE over {T_START:g} s <= t < "
                    f"{r['diverged_time']:.2f} s: {fmt3(pre)}")
        else:
            ours = [fmt(x) for x in r["mse"]] + [fmt(r["mse_sum"])]
            note = ""
        if r["kind"] == "paper":
            pap = [f"{x:.4f}" for x in r["paper"]] + [f"{sum(r['paper']):.4f}"]
        else:
            pap = ["-"] * 4
            note = ("extra (not in the paper)" + ("; " + note if note else ""))
        L.append(f"| {'paper row' if r['kind'] == 'paper' else 'extra'} | {r['method']} | "
                 f"{UNC_LABEL[r['condition']]} | " + " | ".join(ours) + " | "
                 + " | ".join(pap) + f" | {note} |")
    L.append("")
    L.append("Methods: " + "; ".join(f"{METHOD[c]} = {METHOD_LONG[c]}" for c in
                                     ("lee", "lee-adaptive", "logmap", "adaptive")) + ". "
             "Matched gains (equations.md section 7). \"diverged\": the position error "
             "exceeded 100 m or the command went non-finite (`evaluate.rollout.fly` then stops "
             "flying that vehicle); the paper's simulator kept integrating, hence its finite "
             "numbers for [22] under J.")
    L.append("")
    return L


def _md_claims(claims: list[dict]) -> list[str]:
    """The claims table and the line on what did not reproduce."""
    L: list[str] = []
    L.append("## Claims")
    L.append("")
    L.append("| claim | criterion | result | measured |")
    L.append("|---|---|---|---|")
    for c in claims:
        L.append(f"| {c['claim']} | {c['criterion']} | **{'PASS' if c['passed'] else 'FAIL'}** "
                 f"| {c['measured']} |")
    fails = [c for c in claims if not c["passed"]]
    L.append("")
    if fails:
        L.append("**Not reproduced:** " + "; ".join(c["claim"] for c in fails) + ". The "
                 "measured numbers are in the table above; every controller was flown under "
                 "every uncertainty (the extra rows) with the controllers' shipped gains "
                 "(`GeometricGains.for_airframe`), on the real plant (rotor saturation, motor "
                 "lag where the scenario has one).")
    else:
        L.append("All claims reproduce.")
    L.append("")
    return L


def _md_figure8(f8rows: list[dict], d: dict) -> list[str]:
    """The figure-8 rows (``d``: the durations)."""
    L: list[str] = []
    L.append("## Figure-8 (paper section 6.4), position MSE per axis (m^2)")
    L.append("")
    L.append(f"Window t >= {T_START:g} s of a {d['figure8']:g} s run starting at rest at "
             "(8, 0, -4). The paper gives no numbers for this scenario. Rows with more than one "
             "vehicle are the mean over noise seeds (std of the sum beside it).")
    L.append("")
    L.append("| method | condition | X | Y | Z | sum | max speed (m/s) | max roll (deg) | "
             "saturated steps | max rotor rpm | m_hat end (kg) | note |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in f8rows:
        if r["diverged_fraction"] >= 1.0:
            cells = ["diverged"] * 3 + ["-"]
        else:
            cells = [fmt(x) for x in r["mse"]] + [
                fmt(r["mse_sum"]) + (f" +- {fmt(r['mse_sum_std'])}"
                                      if math.isfinite(r["mse_sum_std"]) else "")]
        note = []
        if r["diverged_fraction"] > 0:
            note.append(f"diverged at t={r['diverged_time']:.2f} s "
                        f"({r['diverged_fraction']:.0%} of {r['num_vehicles']} seeds)")
        if r["num_vehicles"] > 1:
            note.append(f"{r['num_vehicles']} noise seeds")
        if r["kind"] == "extra":
            note.append("extra")
        L.append(f"| {r['method']} | {FIG8_LABEL[r['condition']]} | " + " | ".join(cells)
                 + f" | {r['max_speed']:.2f} | {r['max_roll_deg']:.1f} | "
                 f"{r['saturated_fraction']:.1%} | {r['rpm_max']:.0f} | {r['m_hat_final']:.4f} "
                 f"| {'; '.join(note)} |")
    L.append("")
    return L


def _section(title: str, *paragraphs: str) -> list[str]:
    """A ``## title`` section of ``paragraphs``, each followed by a blank line."""
    L = [f"## {title}", ""]
    for text in paragraphs:
        L += [text, ""]
    return L


def _md_flip(flip: dict) -> list[str]:
    """The flip's summary."""
    return _section(
        "360 degree flip (paper section 6.2), ours",
        f"Attitude-only turn about body y during {flip['flip_start']:g}-"
        f"{flip['flip_end']:g} s: pitch swept {flip['pitch_sweep_deg']:.1f} deg, body-y "
        f"rate integral {flip['body_y_turn_deg']:.1f} deg, max attitude error "
        f"{flip['r_err_max_segment']:.3f} rad during the turn and "
        f"{flip['r_err_max_after']:.3f} rad after it (the w_d step at its ends), max x "
        f"drift {flip['x_drift_max']:.3f} m, altitude lost during the turn "
        f"{flip['altitude_loss_segment']:.3f} m, final distance to (0, 0, -2) "
        f"{flip['final_distance']:.3f} m.",
        f"Adaptation during the flip (no uncertainty: the true m and J are nominal): "
        f"max |J - J_hat|_2 = {flip['J_err_max']:.3g} kg m^2 "
        f"({flip['J_err_max'] / flip['J_norm']:.1f}x |J|), {flip['J_err_final']:.3g} at "
        f"the end; m_hat in [{flip['m_hat_min']:.4f}, {flip['m_hat_max']:.4f}] kg, final "
        f"{flip['m_hat_final']:.4f} kg (true 0.063); the mixer saturated in "
        f"{flip['saturated_fraction_segment']:.0%} of the turn's control steps, commanded "
        f"torque up to {flip['torque_cmd_over_available_max']:.1f}x what the rotors can "
        "give on an axis.")


def _md_fig2(fig2: dict) -> list[str]:
    """Fig. 2's bounds."""
    bounds = (
        f"Numerically over {fig2['samples']} samples of S: rho_m = {fig2['rho_m']:.6f} "
        f"(at r -> 0; sqrt(3) = {math.sqrt(3):.6f}), rho_M = {fig2['rho_M']:.6f} (as |r| -> "
        f"pi; sqrt(1 + pi^2/2) = {math.sqrt(1 + math.pi ** 2 / 2):.6f}); the norm depends on "
        f"|r| only (max spread over axes {fig2['axis_spread']:.1e}). Both bounds are "
        "positive, as the paper's Theorem 2 needs.")
    return _section("Fig. 2: bounds of |J_l(r)^-T|_F over |r| < pi", bounds)


def _md_provenance(meta: dict) -> list[str]:
    """The gains, the figures and why our numbers differ from the paper's."""
    L: list[str] = []
    L.append("## Gains")
    L.append("")
    L.append("Every run uses `GeometricGains.for_airframe(params)` (the airframe's one "
             "configuration), with `saturation_aware=False` (the paper's law) except the "
             "extension runs (`+ext`); the packed gains are part of each run's cache key.")
    L.append("")
    for desc, names in meta.get("gains", {}).items():
        L.append(f"- `{desc}`: {', '.join(names)}")
    L.append("")
    L.append("## Figures")
    L.append("")
    for f in meta.get("figures", []):
        L.append(f"- `{f}`")
    L.append("")
    L.append("## Why our numbers differ from the paper's")
    L.append("")
    L.append(meta["differences"])
    L.append("")
    return L


def json_safe(o):
    if isinstance(o, dict):
        return {str(k): json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if isinstance(o, np.ndarray):
        return json_safe(o.tolist())
    if isinstance(o, (np.floating, float)):
        x = float(o)
        if math.isnan(x):
            return None
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def console_table(rows: list[dict]) -> str:
    L = [f"{'':6s} {'method':6s} {'unc.':5s} {'ours X':>9s} {'ours Y':>9s} {'ours Z':>9s} "
         f"{'paper X':>9s} {'paper Y':>9s} {'paper Z':>9s}"]
    for r in rows:
        if r["diverged_fraction"] > 0:
            ours = f"{'diverged at t=' + format(r['diverged_time'], '.2f') + ' s':>29s}"
        else:
            ours = " ".join(f"{fmt(x):>9s}" for x in r["mse"])
        pap = (" ".join(f"{x:9.4f}" for x in r["paper"]) if r["kind"] == "paper"
               else f"{'(extra)':>9s}")
        L.append(f"{r['kind']:6s} {r['method']:6s} {UNC_LABEL[r['condition']]:5s} {ours} {pap}")
    return "\n".join(L)


def format_learned(section: dict, durations: dict) -> str:
    """Markdown of the extra section (learned and residual policies)."""
    L = ["## Learned and residual policies (extra)", ""]
    if section.get("skipped"):
        L += [f"Skipped: {section['skipped']}.", ""]
        return "\n".join(L)
    L.append(f"Flown through the Gymnasium environment (`gym.make`, the policy's own observation "
             f"and action path; one episode, the helix {durations['helix']:g} s and the figure-8 "
             f"{durations['figure8']:g} s long, MSE over t >= {T_START:g} s). "
             f"`{LEARNED_REFERENCE}` is the adaptive controller on the same path, the reference "
             "for these rows: the closed loop of the table above (`evaluate.rollout.fly` "
             "flies the same environment core, and the controller's action reaches the "
             "plant's mixer unclipped in both); the numbers differ by the episode's seed only. "
             "The learned models are the shipped ones "
             "(`policies.load_pretrained`), trained on `quad_env/RandomTrack-v0`, never on these "
             "tracks; `python -m evaluate compare` has the same policies over 10 seeds and the "
             "randomized condition.")
    L.append("")
    L.append("| policy | track | condition | X | Y | Z | sum | vs adaptive | final error (m) | note |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    ref = {(r["track"], r["condition"]): r for r in section["rows"]
           if r["policy"] == LEARNED_REFERENCE}
    for r in section["rows"]:
        if "error" in r:
            L.append(f"| {r['policy']} | {r['track']} | {r['condition']} | "
                     + " | ".join(["-"] * 6) + f" | error: {r['error']} |")
            continue
        crashed = r["crash_rate"] > 0
        cells = ["crashed"] * 3 + ["-"] if crashed else \
            [fmt(r["mse_x"]), fmt(r["mse_y"]), fmt(r["mse_z"]), fmt(r["mse"])]
        b = ref.get((r["track"], r["condition"]))
        rel = "-"
        if b is not None and r["policy"] != LEARNED_REFERENCE and not crashed \
                and "error" not in b and b["crash_rate"] == 0 and b["mse"] > 0:
            rel = f"{100.0 * (r['mse'] / b['mse'] - 1.0):+.1f} %"
        # one episode: the vector steps flown are the steps until it ended (200 Hz control)
        note = (f"crashed (terminated at t = {r['steps'] / 200.0:.2f} s)" if crashed else "")
        L.append(f"| {r['policy']} | {r['track']} | {r['condition']} | " + " | ".join(cells)
                 + f" | {rel} | {fmt(r['final_error'])} | {note} |")
    L.append("")
    return "\n".join(L)
