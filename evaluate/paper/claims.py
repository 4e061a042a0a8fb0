"""The paper's qualitative claims (``check_claims``: PASS / FAIL with the measured numbers) and
the paragraph on where and why our numbers differ from the paper's (``differences``), both
from the run summaries of ``python -m evaluate paper``."""

from __future__ import annotations

import math

import numpy as np

from evaluate.paper.plan import CONTROLLERS, METHOD, PAPER_ROWS, PAPER_TABLE2, UNC_LABEL
from evaluate.paper.tables import fmt, fmt3, mse_row

#: the paper's mass after the jump (kg)
MASS_AFTER = 0.093
#: claim thresholds
NOMINAL_FACTOR = 3.0
UNSTABLE_MSE = 1.0          # m^2: "unstable" = diverged or an MSE above this on some axis
LARGE_Z_MSE = 0.1           # m^2: "large altitude error" (RMS ~0.32 m) ...
LARGE_Z_RATIO = 10.0        # ... and 10x ours under m, J on that axis
MASS_TOL = 0.05             # relative: final |m_hat - 0.093| <= 5 % of 0.093


def check_claims(summ: dict[str, dict]) -> list[dict]:
    """The paper's qualitative claims (issue 5), each with its criterion, PASS/FAIL and the
    measured numbers."""
    def H(c, u):
        return summ[f"helix/{c}/{u}"]

    def total(S):
        m, _, _, _ = mse_row(S)
        return float(m.sum())

    claims = []
    # 1. nominal tracking of the three helix methods within a factor of 3
    tot = {c: total(H(c, "none")) for c in ("lee", "lee-adaptive", "adaptive")}
    fin = [v for v in tot.values() if math.isfinite(v)]
    ratio = (max(fin) / min(fin)) if len(fin) == 3 and min(fin) > 0 else math.inf
    claims.append(dict(
        id="nominal_within_3x",
        claim="nominal helix: [16], [17] and ours track within a factor of 3 of each other "
              "(total MSE)",
        criterion=f"max/min of the total MSE <= {NOMINAL_FACTOR:g}",
        passed=bool(ratio <= NOMINAL_FACTOR),
        measured=f"total MSE [16] {fmt(tot['lee'])}, [17] {fmt(tot['lee-adaptive'])}, "
                 f"ours {fmt(tot['adaptive'])} m^2; ratio {ratio:.2f}",
        values=dict(totals=tot, ratio=ratio),
    ))
    # 2. [22] unstable under J
    S = H("logmap", "J")
    m, _, frac, tdiv = mse_row(S)
    unstable = frac > 0 or bool(np.any(m > UNSTABLE_MSE))
    claims.append(dict(
        id="logmap_unstable_J",
        claim="[22] is unstable under the inertia jump (J)",
        criterion=f"diverged (left the 100 m region / non-finite) or an axis MSE > "
                  f"{UNSTABLE_MSE:g} m^2",
        passed=bool(unstable),
        measured=(f"diverged at t={tdiv:.2f} s" if frac > 0 else
                  f"not diverged; MSE {fmt3(m)} m^2"),
        values=dict(diverged_time=tdiv, mse=m.tolist(),
                    mse_before_divergence=S["mse_before_divergence"][0]),
    ))
    # 3. [22] with m: large altitude error
    m22, _, frac22, tdiv22 = mse_row(H("logmap", "m"))
    mo, _, _, _ = mse_row(H("adaptive", "mJ"))
    ok = (frac22 == 0 and m22[2] > LARGE_Z_MSE and m22[2] > LARGE_Z_RATIO * mo[2])
    claims.append(dict(
        id="logmap_m_altitude",
        claim="[22] under the mass jump (m) has a large altitude error",
        criterion=f"not diverged, Z MSE > {LARGE_Z_MSE:g} m^2 and > {LARGE_Z_RATIO:g}x ours "
                  "under m, J",
        passed=bool(ok),
        measured=(f"[22] m: MSE {fmt3(m22)} m^2 (Z RMS {math.sqrt(m22[2]):.3f} m)"
                  if math.isfinite(m22[2]) else f"[22] m diverged at t={tdiv22:.2f} s")
                 + f"; ours m, J: Z {fmt(mo[2])} m^2",
        values=dict(mse=m22.tolist(), ours_mJ_z=float(mo[2])),
    ))
    # 4. ours under m, J: bounded, lowest total MSE among the uncertain rows
    So = H("adaptive", "mJ")
    mo_, _, fo, _ = mse_row(So)
    ours_tot = float(mo_.sum())
    others = {f"{METHOD[c]} {UNC_LABEL[u]}": total(H(c, u))
              for c, u in PAPER_ROWS if u != "none" and c != "adaptive"}
    others_mJ = {f"{METHOD[c]} m, J (extra)": total(H(c, "mJ"))
                 for c in CONTROLLERS if c != "adaptive" and (c, "mJ") not in PAPER_ROWS}
    bounded = fo == 0 and So["clamp_mass"][0] == 0 and math.isfinite(ours_tot)
    lowest = all(ours_tot < v for v in others.values())
    claims.append(dict(
        id="ours_mJ_best",
        claim="ours under m, J stays bounded with the lowest total MSE among the uncertain "
              "rows of Table 2",
        criterion="not diverged, and total MSE below every other uncertain paper row "
                  "([17] m, J; [22] m; [22] J)",
        passed=bool(bounded and lowest),
        measured=f"ours m, J {fmt(ours_tot)} m^2 vs "
                 + ", ".join(f"{k} {fmt(v)}" for k, v in others.items())
                 + "; (extra rows, not part of the claim: "
                 + ", ".join(f"{k} {fmt(v)}" for k, v in others_mJ.items()) + ")",
        values=dict(ours=ours_tot, others=others, extra_mJ=others_mJ,
                    max_position_error=So["max_position_error"][0]),
    ))
    # 5. m_hat bounded and converging toward 0.093 kg
    items = []
    ok_all = True
    for c, u in (("adaptive", "mJ"), ("adaptive", "m")):
        S = H(c, u)
        mh = S["m_hat_final"][0]
        bounded = (S["clamp_mass"][0] == 0 and S["m_hat_min"][0] > 0
                   and not S["diverged"][0])
        conv = (abs(mh - MASS_AFTER) <= MASS_TOL * MASS_AFTER
                and S["m_err_end"][0] < S["m_err_after_jump"][0])
        ok_all &= bool(bounded and conv)
        items.append(f"ours {UNC_LABEL[u]}: m_hat in [{S['m_hat_min'][0]:.4f}, "
                     f"{S['m_hat_max'][0]:.4f}] kg, final {mh:.4f} kg, mean |m_hat - m| "
                     f"{S['m_err_after_jump'][0]:.4f} kg over 20-25 s -> "
                     f"{S['m_err_end'][0]:.5f} kg over the last 5 s, "
                     f"{int(S['clamp_mass'][0])} projection clamps")
    claims.append(dict(
        id="m_hat_converges",
        claim="m_hat stays bounded and converges toward 0.093 kg",
        criterion=f"no projection clamp, m_hat > 0, final |m_hat - 0.093| <= "
                  f"{MASS_TOL:.0%} of 0.093, and the mean error over the last 5 s below that "
                  "over the 5 s after the jump (ours under m, J and under m)",
        passed=ok_all,
        measured="; ".join(items),
        values={},
    ))
    return claims


def differences(summ: dict[str, dict], flip: dict) -> str:
    """The paragraph on where and why our numbers differ from the paper's (numbers from this
    run)."""
    from quad_env import scenarios
    from policies.gains import GeometricGains

    def S(name):
        return summ[name]

    def tot(name):
        return float(mse_row(S(name))[0].sum())

    prm = scenarios.get("helix-nominal").params
    g = GeometricGains.for_airframe(scenarios.get("helix-nominal").params)
    kpv = float(g.K_v[2, 2] * g.K_p[2, 2] + 1.0)
    offset = prm.gravity * (MASS_AFTER - prm.mass) / prm.mass / kpv
    z22 = mse_row(S("helix/logmap/m"))[0][2]
    tw_after = prm.max_thrust / (MASS_AFTER * prm.gravity)
    sat_h = S("helix/adaptive/mJ")["saturated_fraction"][0]
    sat_f = S("figure8/adaptive/uncertain")["saturated_fraction"][0]
    x_nom = mse_row(S("helix/adaptive/none"))[0][0]
    x_nom12 = S("helix/adaptive/none")["mse_after_transient"][0][0]
    f8 = S("figure8/adaptive/uncertain")
    ours_mj, l17_mj = tot("helix/adaptive/mJ"), tot("helix/lee-adaptive/mJ")
    je = S("helix/adaptive/mJ")["J_err_final"][0] / float(np.linalg.norm(
        scenarios.PAPER_INERTIA_AFTER, ord=2))
    paper_tot = {(c, u): x + y + z for c, u, x, y, z in PAPER_TABLE2}
    p_ours, p_17 = paper_tot[("adaptive", "mJ")], paper_tot[("lee-adaptive", "mJ")]
    return (
        "Our plant is not MathWorks' Parrot Mambo simulator, and the same story comes out with "
        "different magnitudes. (1) Actuators: each rotor is limited to "
        f"[{prm.rotor_speed_min:.0f}, {prm.rotor_speed_max:.0f}] rad/s (thrust/weight "
        f"{prm.thrust_to_weight:.2f} nominal, {tw_after:.2f} after the mass jump) and the mixer "
        "keeps roll/pitch torque first, then yaw, then collective thrust; after the 51-fold "
        "inertia jump the 4.4 cm arms give 51 times less angular acceleration, so the mixer "
        f"saturates in {sat_h:.0%} of the helix tracking steps (ours, m, J) and {sat_f:.0%} of "
        f"the figure-8's, and in {flip['saturated_fraction_segment']:.0%} of the flip's "
        "(commanded torque up to "
        f"{flip['torque_cmd_over_available_max']:.0f}x the available). The figure-8 adds a "
        "20 ms motor lag; MathWorks' motor map is static. (2) Gains: ours are tuned on this "
        f"plant and matched across the four methods (K_p = {g.K_p[0, 0]:g}, "
        f"K_v = {g.K_v[0, 0]:g}, K_r = {g.K_r[0, 0] / g.nominal_inertia[0, 0]:g} J_nom, "
        f"K_w = {g.K_w[0, 0] / g.nominal_inertia[0, 0]:g} J_nom, gamma_m = {g.gamma_m:g}, "
        f"gamma_J = {g.gamma_J:g}; one configuration of the airframe for every scenario, "
        "GeometricGains.for_airframe), "
        "not the paper's unpublished values. Several rows follow directly from them: [22] "
        "under m flies with a nominal-mass thrust and settles "
        f"g dm / (m (K_v K_p + 1)) = {offset:.2f} m low, hence its Z MSE of {fmt(z22)} m^2 "
        + ("(the paper's 4.17 m^2 points to softer position gains); " if z22 < 4.1671 else
           "(the paper: 4.17 m^2); ")
        + "with our gains (stiff attitude gains, chosen to survive the jump) [17] and ours "
        f"under m, J come out {p_17 / l17_mj:.0f}x and {p_ours / ours_mj:.0f}x below the paper's totals "
        f"({fmt(l17_mj)} and {fmt(ours_mj)} m^2 against "
        f"{p_17:.4f} and {p_ours:.4f}), with a smaller gap between them "
        f"({1 - ours_mj / l17_mj:.0%} against the paper's {1 - p_ours / p_17:.0%}), since [17] "
        "uses the same adaptive-mass backstepping loop here (the paper does not say what its "
        "position loop is). (3) Window: the paper states neither the averaging window nor the "
        "run length; over t >= 10 s the transient after the helix reference's (1, pi/7, 0) m/s "
        f"velocity step at 10 s dominates the nominal X error ({fmt(x_nom)} m^2 for ours, "
        f"against the paper's 0.0009; {fmt(x_nom12)} m^2 over t >= 12 s). (4) Divergence: `fly` stops a vehicle once its position "
        "error passes 100 m and reports the time; the paper's simulator integrated on, hence its "
        "finite 190/100/12 m^2 for [22] under J. (5) Figure-8: our closed loop peaks at "
        f"{max(f8['max_speed']):.1f} m/s and {max(f8['max_roll_deg']):.0f} deg of roll after the "
        f"5.6 m/s reference velocity step (the paper: above 9 m/s and above 30 deg), rotor "
        f"speeds {min(f8['rpm_min']):.0f}-{max(f8['rpm_max']):.0f} rpm. (6) Inertia estimate: "
        f"bounded, but at the end of the helix |J - J_hat|_2 is still {je:.0%} of |J| (ours, "
        "m, J): the references excite the axes too little for J_hat to converge, which the "
        "paper's theory (boundedness) does not promise either."
    )
