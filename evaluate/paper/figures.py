"""Figures of ``python -m evaluate paper``: the counterparts of the paper's Figs. 2-5.

Every function takes the decimated time series that ``evaluate.paper.run`` keeps (dicts of numpy
arrays: ``t``, ``position``, ``ref_position``, ``velocity``, ``rotation`` (T, 9 row-major),
``r_err``, ``m_hat``, ``true_mass``, ``J_err``, ``thrust_cmd``, ``torque_cmd``,
``applied_wrench``, ``rotor_rpm``, ``attitude_mode``; NaN after a divergence) and writes one PNG
atomically (``quad_env.atomic.save_figure``). Matplotlib's object API only (no pyplot state, no
display). Plots show North ``x``, East ``y`` and the altitude ``h = -z`` (NED).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Callable

import numpy as np

from quad_env.atomic import save_figure

__all__ = ["jl_inv_bounds", "fig2", "fig3", "fig4", "fig5", "ROW_STYLE", "PAPER_JUMPS",
           "panel_letters", "draw_paper_figures"]

DPI = 110

#: (controller, uncertainty) -> (label, colour, line style) of the paper's Table 2 rows
ROW_STYLE = {
    ("lee", "none"): ("[16] nominal", "tab:blue", "-"),
    ("lee-adaptive", "none"): ("[17] nominal", "tab:green", "-"),
    ("adaptive", "none"): ("ours nominal", "tab:purple", "-"),
    ("lee-adaptive", "mJ"): ("[17] m, J", "tab:cyan", "-"),
    ("logmap", "m"): ("[22] m", "tab:olive", "-"),
    ("logmap", "J"): ("[22] J", "tab:red", "-"),
    ("adaptive", "mJ"): ("ours m, J", "tab:orange", "-"),
}
CTRL_STYLE = {"adaptive": ("ours", "tab:orange"), "lee": ("[16]", "tab:blue"),
              "lee-adaptive": ("[17]", "tab:green"), "logmap": ("[22]", "tab:olive")}


def _figure(w, h):
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=DPI, layout="constrained")


#: the paper's parameter jumps (``quad_env.scenarios``: helix-mJ, figure8-uncertain)
PAPER_JUMPS = ((10.0, "inertia x51"), (20.0, "mass 0.063 -> 0.093 kg"))


def _mark_jumps(ax, jumps) -> None:
    """Dotted vertical lines at the parameter jumps, labelled at the top of the panel."""
    from matplotlib.transforms import blended_transform_factory

    tr = blended_transform_factory(ax.transData, ax.transAxes)
    for t, label in jumps:
        ax.axvline(t, color="0.25", ls=":", lw=0.9, zorder=0)
        ax.text(t, 0.98, f" {label}", transform=tr, rotation=90, va="top", ha="right",
                fontsize=6.5, color="0.25")


def _euler_deg(rot9: np.ndarray) -> np.ndarray:
    from quad_env import so3

    R = rot9.reshape(-1, 3, 3)
    out = np.full((R.shape[0], 3), np.nan)
    ok = np.all(np.isfinite(R.reshape(-1, 9)), axis=1)
    if ok.any():
        out[ok] = np.degrees(so3.rotation_to_euler321(R[ok]))
    return out


# ------------------------------------------------------------------------------------------
# Fig. 2
# ------------------------------------------------------------------------------------------
def _sphere(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (Fibonacci lattice; deterministic)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def jl_inv_bounds(num_axes: int = 256, num_angles: int = 721) -> dict:
    """``|J_l(r)^-T|_F`` over ``S = {phi a : |phi| < pi, a in S^2}`` sampled numerically with
    ``quad_env.so3.left_jacobian_inv``: per-angle min / max over the axes, the global bounds
    ``rho_m``, ``rho_M`` (the sup is approached as ``|r| -> pi``) and the spectral norm."""
    from quad_env import so3

    axes = _sphere(num_axes)
    ang = np.linspace(0.0, math.pi, num_angles)
    ang[-1] = math.pi * (1.0 - 1e-9)  # |r| < pi
    phi = ang[:, None, None] * axes[None, :, :]  # (A, N, 3)
    Jinv = so3.left_jacobian_inv(phi.reshape(-1, 3))
    JT = np.swapaxes(Jinv, -1, -2)
    fro = np.linalg.norm(JT, axis=(1, 2)).reshape(len(ang), num_axes)
    two = np.linalg.norm(JT, ord=2, axis=(1, 2)).reshape(len(ang), num_axes)
    lo, hi = fro.min(axis=1), fro.max(axis=1)
    half = ang / 2.0
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(half > 0, half / np.sin(half), 1.0)
    analytic = np.sqrt(1.0 + 2.0 * s**2)
    return dict(
        samples=int(fro.size), angles=ang.tolist(), fro_min=lo.tolist(), fro_max=hi.tolist(),
        spectral_max=two.max(axis=1).tolist(), analytic=analytic.tolist(),
        rho_m=float(fro.min()), rho_M=float(fro.max()),
        rho_m_analytic=math.sqrt(3.0), rho_M_analytic=math.sqrt(1.0 + math.pi**2 / 2.0),
        axis_spread=float(np.max(hi - lo)), analytic_max_error=float(np.max(np.abs(hi - analytic))),
        spectral_sup=float(two.max()),
    )


def fig2(data: dict, path) -> str:
    from quad_env import so3

    fig = _figure(11, 4.2)
    ax, ax2 = fig.subplots(1, 2, width_ratios=[1.3, 1])
    a = np.asarray(data["angles"])
    ax.fill_between(a, data["fro_min"], data["fro_max"], color="tab:blue", alpha=0.3,
                    label="min-max over 256 axes")
    ax.plot(a, data["fro_max"], color="tab:blue", lw=1.5, label=r"$\|J_l(r)^{-T}\|_F$ (numerical)")
    ax.plot(a, data["analytic"], "k:", lw=1.2,
            label=r"$\sqrt{1 + 2\,((|r|/2)/\sin(|r|/2))^2}$")
    ax.plot(a, data["spectral_max"], color="tab:gray", lw=1.0, ls="--",
            label=r"$\|J_l(r)^{-T}\|_2$ (sup $\pi/2$)")
    ax.axhline(data["rho_m"], color="tab:green", lw=1.0)
    ax.axhline(data["rho_M"], color="tab:red", lw=1.0)
    ax.text(2.2, data["rho_m"] - 0.09, rf"$\rho_m$ = {data['rho_m']:.4f} ($|r| \to 0$)",
            color="tab:green")
    ax.text(0.05, data["rho_M"] + 0.03, rf"$\rho_M$ = {data['rho_M']:.4f} ($|r| \to \pi$)",
            color="tab:red")
    ax.set_xlim(0, math.pi)
    ax.set_xticks([0, math.pi / 4, math.pi / 2, 3 * math.pi / 4, math.pi],
                  ["0", r"$\pi/4$", r"$\pi/2$", r"$3\pi/4$", r"$\pi$"])
    ax.set_xlabel(r"rotation angle $|r|$ (rad)")
    ax.set_ylabel("norm")
    ax.set_ylim(0.9, data["rho_M"] + 0.35)
    ax.legend(loc="center left", fontsize=8)
    ax.set_title(r"(a) bounds of $\|J_l(r)^{-T}\|_F$ over $|r| < \pi$")
    # (b) a slice of S: r = (r_x, 0, r_z)
    g = np.linspace(-math.pi, math.pi, 241)
    X, Z = np.meshgrid(g, g)
    r = np.stack([X.ravel(), np.zeros(X.size), Z.ravel()], axis=1)
    inside = np.linalg.norm(r, axis=1) < math.pi
    val = np.full(X.size, np.nan)
    J = so3.left_jacobian_inv(r[inside])
    val[inside] = np.linalg.norm(np.swapaxes(J, -1, -2), axis=(1, 2))
    im = ax2.pcolormesh(X, Z, val.reshape(X.shape), shading="auto", cmap="viridis")
    ax2.set_aspect("equal")
    ax2.set_xlabel(r"$r_x$ (rad)")
    ax2.set_ylabel(r"$r_z$ (rad)")
    ax2.set_title(r"(b) $\|J_l(r)^{-T}\|_F$ on the slice $r_y = 0$")
    fig.colorbar(im, ax=ax2, shrink=0.9)
    save_figure(fig, path)
    return str(path)


# ------------------------------------------------------------------------------------------
# Fig. 3: flip
# ------------------------------------------------------------------------------------------
def fig3(s: dict, path, flip_start: float = 15.0, flip_end: float = 15.5) -> str:
    t = s["t"]
    p = s["position"]
    h = -p[:, 2]
    R = s["rotation"].reshape(-1, 3, 3)
    fig = _figure(14, 8.5)
    gs = fig.add_gridspec(2, 3)
    # (a) X-Z with body axes
    ax = fig.add_subplot(gs[:, 0])
    view = (t >= flip_start - 1.0) & (t <= flip_end + 1.5)
    ax.plot(p[view, 0], h[view], color="0.4", lw=1.0, label="path (14-17 s)")
    snaps = np.flatnonzero((t >= flip_start - 1e-9) & (t <= flip_end + 0.05))
    snaps = snaps[:: max(1, len(snaps) // 12)]
    L = 0.06
    for k in snaps:
        x0, h0 = p[k, 0], h[k]
        bx, bz = R[k, :, 0], R[k, :, 2]  # body x (front) and z (down) in NED
        ax.plot([x0 - L * bx[0], x0 + L * bx[0]], [h0 + L * bx[2], h0 - L * bx[2]], color="k",
                lw=2.0, solid_capstyle="round")  # the arm, front to back
        ax.annotate("", xy=(x0 - L * bz[0], h0 + L * bz[2]), xytext=(x0, h0),
                    arrowprops=dict(arrowstyle="->", color="tab:red", lw=1.2))  # thrust (-z_B)
        ax.plot(x0 + L * bx[0], h0 - L * bx[2], "o", color="tab:blue", ms=3)  # the nose
    ax.set_xlabel("x North (m)")
    ax.set_ylabel("altitude -z (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("(a) flip in the X-Z plane\n(black: body x arm, blue dot: nose, red: thrust "
                 "direction; every ~0.04 s)", fontsize=9)
    ax.grid(alpha=0.3)
    # (b) position
    ax = fig.add_subplot(gs[0, 1])
    _position_panel(ax, t, p, s["ref_position"])
    ax.axvspan(flip_start, flip_end, color="0.85")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m")
    ax.set_title("(b) position p (dashed: reference)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    zoom = (t >= flip_start - 0.5) & (t <= flip_end + 2.0)
    # (c) Euler angles
    ax = fig.add_subplot(gs[0, 2])
    e = _euler_deg(s["rotation"])
    for j, (lab, col) in enumerate(zip((r"$\phi$ roll", r"$\theta$ pitch", r"$\psi$ yaw"),
                                       ("C0", "C1", "C2"))):
        ax.plot(t[zoom], e[zoom, j], color=col, label=lab)
    turn = np.degrees(np.arctan2(R[:, 0, 2], R[:, 2, 2]))
    ax.plot(t[zoom], turn[zoom], color="k", ls=":", lw=1.2,
            label=r"turn about $y_B$: atan2($R_{13}$, $R_{33}$)")
    ax.axvspan(flip_start, flip_end, color="0.85")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("deg")
    ax.set_title("(c) Euler angles (3-2-1)")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    # (d) attitude error and inputs
    ax = fig.add_subplot(gs[1, 1])
    ax.plot(t[zoom], np.linalg.norm(s["r_err"][zoom], axis=1), color="tab:red")
    ax.axvspan(flip_start, flip_end, color="0.85")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("rad")
    ax.set_title(r"(d) attitude error $\|\tilde r\|_2$")
    ax.grid(alpha=0.3)
    ax = fig.add_subplot(gs[1, 2])
    ax.plot(t[zoom], s["thrust_cmd"][zoom], color="k", label="f (N) commanded")
    ax.plot(t[zoom], s["applied_wrench"][zoom, 0], color="0.5", ls="--", lw=1.0,
            label="f (N) applied")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("N")
    ax.axvspan(flip_start, flip_end, color="0.85")
    ax2 = ax.twinx()
    for j, col in enumerate(("C0", "C1", "C2")):
        ax2.plot(t[zoom], 1e3 * s["applied_wrench"][zoom, 1 + j], color=col, lw=1.0,
                 label=rf"$\tau_{'xyz'[j]}$ applied (mN m)")
    ax2.set_ylabel("mN m (applied, after the mixer's saturation)")
    tmax = 1e3 * float(np.nanmax(np.abs(s["torque_cmd"][zoom])))
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper right")
    ax.set_title(r"(e) inputs $f$, $\tau$" + f" (commanded |tau_i| up to {tmax:.0f} mN m)",
                 fontsize=10)
    ax.grid(alpha=0.3)
    fig.suptitle("Fig. 3: 360 deg flip (ours); grey band: attitude-only segment")
    save_figure(fig, path)
    return str(path)


# ------------------------------------------------------------------------------------------
# Fig. 4: helix
# ------------------------------------------------------------------------------------------
def fig4(series: dict, summaries: dict, path, max_thrust: float = 1.3072,
         jumps=PAPER_JUMPS) -> str:
    fig = _figure(16, 13)
    gs = fig.add_gridspec(3, 3, height_ratios=[1.15, 1, 1])
    ref = next(iter(series.values()))
    pr = ref["ref_position"]
    # (a) 3-D, stable runs
    ax = fig.add_subplot(gs[0, 0], projection="3d")
    ax.plot(pr[:, 0], pr[:, 1], -pr[:, 2], "k--", lw=1.0, label="reference")
    hidden = []
    for key, (lab, col, ls) in ROW_STYLE.items():
        s = series[key]
        if summaries[key]["diverged"][0]:
            hidden.append(lab)
            continue
        ax.plot(s["position"][:, 0], s["position"][:, 1], -s["position"][:, 2], color=col,
                ls=ls, lw=1.0, label=lab)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("altitude (m)")
    ax.set_title("(a) 3-D paths" + (f"\n(not shown, diverged: {', '.join(hidden)})"
                                    if hidden else ""), fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    # (b) X-Z, every run (clipped)
    ax = fig.add_subplot(gs[0, 1:])
    ax.plot(pr[:, 0], -pr[:, 2], "k--", lw=1.0, label="reference")
    for key, (lab, col, ls) in ROW_STYLE.items():
        s = series[key]
        S = summaries[key]
        extra = f" (diverged at t={S['diverged_time'][0]:.1f} s)" if S["diverged"][0] else ""
        ax.plot(s["position"][:, 0], -s["position"][:, 2], color=col, ls=ls, lw=1.0,
                label=lab + extra)
    xmax = float(np.nanmax(pr[:, 0]))
    ax.set_xlim(-2.0, xmax + 2.0)
    ax.set_ylim(1.0, 8.0)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("altitude -z (m)")
    ax.set_title("(b) X-Z paths under nominal and uncertain conditions (clipped)")
    ax.legend(fontsize=7, ncol=2, loc="upper right")
    ax.grid(alpha=0.3)
    # (c) m_hat and (d) |J - J_hat|_2
    ax = fig.add_subplot(gs[1, 0])
    _rows_over_time(ax, series, [k for k in ROW_STYLE if k[0] in ("adaptive", "lee-adaptive")],
                    lambda s: s["m_hat"], log=False, lw=None)
    mJ = series[("adaptive", "mJ")]
    ax.plot(mJ["t"], mJ["true_mass"], "k--", lw=0.8, label="true mass (m, J runs)")
    _time_panel(ax, "kg", r"(c) mass estimate $\hat m$", jumps)
    ax = fig.add_subplot(gs[1, 1])
    _rows_over_time(ax, series, [k for k in ROW_STYLE if k[1] != "none"],
                    lambda s: np.maximum(s["J_err"], 1e-9), lw=None)
    ax.set_ylim(1e-6, 1e-1)
    _time_panel(ax, r"kg m$^2$", r"(d) inertia estimation error $\|J - \hat J\|_2$", jumps,
                log=True)
    # (e) position error norm
    ax = fig.add_subplot(gs[1, 2])
    _rows_over_time(ax, series, list(ROW_STYLE), lambda s: np.maximum(
        np.linalg.norm(s["position"] - s["ref_position"], axis=1), 1e-6))
    ax.set_ylim(1e-4, 2e2)
    _time_panel(ax, "m", r"(e) position error $\|p - p_{ref}\|_2$", jumps, ncol=2, log=True)
    # (f) attitude error and (g, h) inputs
    show = [("adaptive", "none"), ("adaptive", "mJ"), ("lee-adaptive", "mJ"), ("logmap", "m"),
            ("logmap", "J")]
    ax = fig.add_subplot(gs[2, 0])
    _rows_over_time(ax, series, show,
                    lambda s: np.maximum(np.linalg.norm(s["r_err"], axis=1), 1e-6))
    ax.set_ylim(1e-5, 5)
    _time_panel(ax, "rad", r"(f) attitude error $\|\tilde r\|_2$", jumps, log=True)
    ax = fig.add_subplot(gs[2, 1])
    _rows_over_time(ax, series, show, lambda s: s["thrust_cmd"], log=False)
    ax.axhline(max_thrust, color="k", ls=":", lw=0.8)
    ax.set_ylim(0.0, 1.6 * max_thrust)
    _time_panel(ax, "N", "(g) thrust f (commanded; dotted: rotors' maximum)", jumps)
    ax = fig.add_subplot(gs[2, 2])
    _rows_over_time(ax, series, show,
                    lambda s: np.maximum(np.linalg.norm(s["torque_cmd"], axis=1), 1e-9))
    ax.set_ylim(1e-7, 1.0)
    _time_panel(ax, "N m", r"(h) torque $\|\tau\|_2$ (commanded)", jumps, log=True)
    fig.suptitle("Fig. 4: elliptical helix; dotted lines: the inertia jump at 10 s and the mass "
                 "jump at 20 s (in the J / m runs)")
    save_figure(fig, path)
    return str(path)


def _rows_over_time(ax, series: dict, keys, quantity, *, log: bool = True,
                    lw: float | None = 1.0) -> None:
    """``quantity(series[key])`` over time for each Table 2 row ``key`` in its ``ROW_STYLE``."""
    plot = ax.semilogy if log else ax.plot
    for key in keys:
        lab, col, ls = ROW_STYLE[key]
        plot(series[key]["t"], quantity(series[key]), color=col, ls=ls, label=lab,
             **({} if lw is None else {"lw": lw}))


def _time_panel(ax, ylabel: str, title: str, jumps, *, fontsize: float = 7, ncol: int = 1,
                log: bool = False) -> None:
    """The labels, title, jump marks, legend and grid of a panel over time (``log``: a grid on
    the minor ticks of a log axis too)."""
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    _mark_jumps(ax, jumps)
    ax.legend(fontsize=fontsize, ncol=ncol)
    ax.grid(alpha=0.3, which="both" if log else "major")


def _position_panel(ax, t, p, pr) -> None:
    """Position ``p`` (x, y and the altitude -z) over time, the reference ``pr`` dashed."""
    for j, (lab, col) in enumerate(zip(("x", "y", "altitude -z"), ("C0", "C1", "C2"))):
        sgn = -1.0 if j == 2 else 1.0
        ax.plot(t, sgn * p[:, j], color=col, label=lab)
        ax.plot(t, sgn * pr[:, j], color=col, ls="--", lw=0.8)


# ------------------------------------------------------------------------------------------
# Fig. 5: figure-8
# ------------------------------------------------------------------------------------------
def fig5(s: dict, others: dict, path, rpm_limits=(372.0, 2631.0), jumps=PAPER_JUMPS) -> str:
    from matplotlib import cm, colors

    t = s["t"]
    p = s["position"]
    pr = s["ref_position"]
    v = s["velocity"]
    speed = np.linalg.norm(v, axis=1)
    fig = _figure(16, 9.5)
    gs = fig.add_gridspec(2, 3)
    # (a) 3-D path coloured by speed
    ax = fig.add_subplot(gs[0, 0], projection="3d")
    ax.plot(pr[:, 0], pr[:, 1], -pr[:, 2], "k--", lw=0.8, label="reference")
    ok = np.isfinite(speed)
    norm = colors.Normalize(vmin=0.0, vmax=float(np.nanmax(speed)) if ok.any() else 1.0)
    ax.scatter(p[ok, 0], p[ok, 1], -p[ok, 2], c=speed[ok], cmap="viridis", norm=norm, s=2,
               depthshade=False)
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap="viridis"), ax=ax, shrink=0.6, pad=0.15,
                 label="|v| (m/s)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("altitude (m)")
    ax.set_zlim(2.0, 6.0)
    ax.set_box_aspect((1.0, 1.0, 0.4))
    ax.set_title("(a) 3-D path coloured by speed (ours)")
    # (b) position
    ax = fig.add_subplot(gs[0, 1])
    _position_panel(ax, t, p, pr)
    _time_panel(ax, "m", "(b) position p (dashed: reference)", jumps, fontsize=8)
    # (c) velocity
    ax = fig.add_subplot(gs[0, 2])
    for j, col in enumerate(("C0", "C1", "C2")):
        ax.plot(t, v[:, j], color=col, lw=1.0, label=f"$v_{'xyz'[j]}$")
    ax.plot(t, speed, color="k", lw=1.2, label="|v|")
    _time_panel(ax, "m/s", f"(c) velocity v (max |v| = {np.nanmax(speed):.2f} m/s)", jumps,
                fontsize=8, ncol=2)
    # (d) Euler angles
    ax = fig.add_subplot(gs[1, 0])
    e = _euler_deg(s["rotation"])
    for j, (lab, col) in enumerate(zip((r"$\phi$", r"$\theta$", r"$\psi$"), ("C0", "C1", "C2"))):
        ax.plot(t, e[:, j], color=col, lw=1.0, label=lab)
    _time_panel(ax, "deg", f"(d) Euler angles (max |roll| = {np.nanmax(np.abs(e[:, 0])):.1f} deg)",
                jumps, fontsize=8)
    # (e) rotor speeds (index j = PX4 motor j + 1, quad_env.params.quad_x_geometry)
    ax = fig.add_subplot(gs[1, 1])
    for j, where in enumerate(("FR", "RL", "FL", "RR")):
        ax.plot(t, s["rotor_rpm"][:, j], lw=0.7, label=f"motor {j + 1} ({where})")
    for lim in rpm_limits:
        ax.axhline(lim * 60.0 / (2.0 * math.pi), color="k", ls=":", lw=0.8)
    _time_panel(ax, "rpm", "(e) motor speeds (dotted: rotor limits)", jumps, fontsize=8, ncol=2)
    # (f) position error of every controller
    ax = fig.add_subplot(gs[1, 2])
    for c, ser in others.items():
        lab, col = CTRL_STYLE[c]
        err = np.linalg.norm(ser["position"] - ser["ref_position"], axis=1)
        ax.semilogy(ser["t"], np.maximum(err, 1e-6), color=col, lw=1.0, label=lab)
    _time_panel(ax, "m", r"(f) position error $\|p - p_{ref}\|_2$, every controller", jumps,
                fontsize=8, log=True)
    fig.suptitle("Fig. 5: figure-8 with the inertia jump at 10 s and the mass jump at 20 s "
                 "(dotted lines), the paper's IMU and a 20 ms motor lag")
    save_figure(fig, path)
    return str(path)


def draw_paper_figures(fig2_data: dict, series: dict, summaries: dict, out: Path,
                       log: Callable[[str], None], stage: Callable[[str], None]) -> list[str]:
    """Figs. 2-5 of ``python -m evaluate paper`` from its runs' series and summaries (by run
    name) into ``out``; returns the file names."""
    from quad_env import scenarios
    from evaluate.paper.plan import CONTROLLERS, EXT_SUFFIX, PAPER_ROWS

    t_fig = time.perf_counter()
    plant = scenarios.get("helix-nominal").base_params
    log("[paper] figures ...")
    stage("drawing the figures")
    files = [fig2(fig2_data, out / "fig2_jl_inv_bounds.png"),
             fig3(series["flip/adaptive/none"], out / "fig3_flip.png"),
             fig4({(c, u): series[f"helix/{c}/{u}"] for c, u in PAPER_ROWS},
                  {(c, u): summaries[f"helix/{c}/{u}"] for c, u in PAPER_ROWS},
                  out / "fig4_helix.png", max_thrust=plant.max_thrust),
             # the figure-8 under the paper's conditions with the extension: with the paper's
             # law and the one configuration every controller diverges there (Table 2's
             # figure-8 rows)
             fig5(series["figure8/adaptive/uncertain" + EXT_SUFFIX],
                  {c: series[f"figure8/{c}/uncertain{EXT_SUFFIX}"] for c in CONTROLLERS},
                  out / "fig5_figure8.png",
                  rpm_limits=(plant.rotor_speed_min, plant.rotor_speed_max))]
    log(f"[paper] figures done in {time.perf_counter() - t_fig:.1f} s")
    return [Path(f).name for f in files]


def panel_letters(fig) -> list[str]:
    """The panel letters "(x)" that open the titles of ``fig``'s axes (for the tests)."""
    import re

    out = []
    for ax in fig.axes:
        m = re.match(r"\((\w)\)", ax.get_title())
        if m:
            out.append(m.group(1))
    return out
