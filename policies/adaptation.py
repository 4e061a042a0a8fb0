"""The adaptation laws: Gamma-projection, the mass law and the two inertia laws (njit).

Projection (Lavretsky-Gibson Gamma-projection with scalar Gamma): for a ball of centre
``theta_c``, radius ``r`` and shell ``eps``, ``h = (|theta - theta_c|^2 - r^2)/(2 eps r + eps^2)``;
the update ``gamma y`` loses its outward normal component scaled by ``h`` when ``h > 0`` and
``y . grad h > 0``. The estimate is advanced by forward Euler over ``dt`` (split into sub-steps
when one step could cross the shell, so that the discrete update keeps ``h <= 1`` like the
continuous law); if it still lands outside ``{h <= 1}`` it is put back on that boundary, and
the clamp counter is incremented when it had landed beyond ``h = 1 + CLAMP_TOL`` (smaller
excesses are the O(dt^2) outward drift of an Euler step that slides along the boundary).

* ``mass_law``: ``m_hat_dot = Proj(m_hat, gamma_m y_m)``, ``y_m = -(v_err - xi_v) . a`` with
  ``v_err = (v - p_ref_dot) + K_p p_err``: the paper's law (eq. 16-18; ``xi_v = 0``, ``a`` the
  commanded ``a_c``) and the saturation-aware one (``xi_v`` the augmented-error filter's
  velocity part, ``a`` the applied ``a_app``) are this one function.
* ``inertia_columns_law`` (the paper, eq. 33 as corrected): ``J_hat_dot = Proj_columns(J_hat,
  gamma_J (e wd_db^T + e w_db^T hat(w) - hat(w) e w^T))``, ``e = w_err + c r``.
* ``inertia_theta_law`` ([17]): symmetric ``J_hat``, ``theta = [J11, J22, J33, J12, J13, J23]``,
  ``theta_dot = Proj(theta, gamma_J W^T (e_W + c e_R))``, ``W = Y(a) - hat(w) Y(w)``,
  ``a = w x w_db - wd_db``; each component projected on its own interval (one 6-D ball around
  the box midpoint would reach negative moments of inertia).

Each law counts into its stats row ``[clamps, steps with h > 0, largest h]``.
"""

from __future__ import annotations

import math

import numba as nb

from policies.linalg import JIT, cross, mv
from policies.records import (GAIN_ADAPT_ATT, GAIN_C, GAIN_GJ, GAIN_GM, GAIN_JC, GAIN_JEPS,
                              GAIN_JR, GAIN_KP, GAIN_MC, GAIN_MEPS, GAIN_MR, GAIN_TC, GAIN_TEPS,
                              GAIN_TR, IN_PERR, IN_VERR, M_JHAT, V_RERR, V_STATS_J, V_STATS_M,
                              V_W, V_WDDB, V_WERR, V_WXWDB, allocate_vectors)

__all__ = ["CLAMP_TOL", "proj_step", "mass_law", "inertia_law_runs", "inertia_columns_law",
           "inertia_theta_law"]



# proj_euler and proj_step are inlined into each adaptive law like the other units (issue 11):
# +2 % on the adaptive controller's predict at N = 4096 (README, Performance), for +26 s of cold
# JIT (warm-up 197 -> 223 s)
@nb.njit(inline="always", **JIT)
def proj_euler(theta, y, k, gamma, center, coff, cstride, r, eps, dt):
    """One forward-Euler step of ``theta_dot = Proj(theta, gamma y)``; returns h before it."""
    den = 2.0 * eps * r + eps * eps
    d2 = 0.0
    yg = 0.0
    for j in range(k):
        dj = theta[j] - center[coff + j * cstride]
        d2 += dj * dj
        yg += y[j] * dj
    h = (d2 - r * r) / den
    if h > 0.0 and yg > 0.0 and d2 > 0.0:
        # remove the outward normal component scaled by h (grad h is along d)
        s = h * yg / d2
        for j in range(k):
            dj = theta[j] - center[coff + j * cstride]
            theta[j] += dt * gamma * (y[j] - s * dj)
    else:
        for j in range(k):
            theta[j] += dt * gamma * y[j]
    return h


_PROJ_MAX_SUB = 64
#: a step that lands beyond h = 1 + CLAMP_TOL counts as a discrete-time clamp
CLAMP_TOL = 0.01


@nb.njit(inline="always", **JIT)
def proj_step(theta, y, k, gamma, center, coff, cstride, r, eps, dt):
    """Gamma-projection update of ``theta[0:k]`` (in place) over ``dt`` with direction
    ``y[0:k]`` held. The ball centre is ``center[coff + j*cstride]``.

    The projected ODE keeps ``h <= 1`` in continuous time. Forward Euler keeps it too as long as
    the step's outward motion is below about ``eps`` (the radial ODE is logistic); a longer step
    that could reach the shell is split into up to 64 sub-steps. If the estimate still lands
    outside ``{h <= 1}`` it is put back on that boundary. Returns (h at the start, clamped)."""
    d2 = 0.0
    yy = 0.0
    for j in range(k):
        dj = theta[j] - center[coff + j * cstride]
        d2 += dj * dj
        yy += y[j] * y[j]
    step = dt * gamma * math.sqrt(yy)
    rho = math.sqrt(d2)
    nsub = 1
    if rho + step > r:
        # Euler on d rho/dt = k (R1^2 - rho^2) is monotone for steps below 1/(2 k R1)
        lim = 0.5 * (2.0 * eps * r + eps * eps) / (r + eps)
        if step > lim:
            nsub = min(int(math.ceil(step / lim)), _PROJ_MAX_SUB)
    h0 = proj_euler(theta, y, k, gamma, center, coff, cstride, r, eps, dt / nsub)
    for _ in range(nsub - 1):
        proj_euler(theta, y, k, gamma, center, coff, cstride, r, eps, dt / nsub)
    # back into {h <= 1}, i.e. |theta - c| <= r + eps. Sliding along the boundary, an Euler
    # step ends O(dt^2) outside the sphere (its tangential part); that retraction is not counted.
    # A clamp (counted) is a step that landed past h = 1 + CLAMP_TOL.
    d2 = 0.0
    for j in range(k):
        dj = theta[j] - center[coff + j * cstride]
        d2 += dj * dj
    rmax = r + eps
    clamped = False
    if d2 > rmax * rmax:
        h1 = (d2 - r * r) / (2.0 * eps * r + eps * eps)
        clamped = h1 > 1.0 + CLAMP_TOL
        s = rmax / math.sqrt(d2)
        for j in range(k):
            c = center[coff + j * cstride]
            theta[j] = c + s * (theta[j] - c)
    return h0, clamped



@nb.njit(inline="always", **JIT)
def record_projection(stats, h, clamped):
    """Count one projection step into ``stats`` = [clamps, steps with h > 0, largest h]."""
    if clamped:
        stats[0] += 1.0
    if h > 0.0:
        stats[1] += 1.0
    if h > stats[2]:
        stats[2] = h


_KP_PERR, _MASS, _MASS_RATE = allocate_vectors("mass_law", "K_p_p_err", "m_hat", "m_hat_rate")


@nb.njit(inline="always", **JIT)
def mass_law(inp, g, m_hat, xi_v, regressor, dt, V):
    """The new ``m_hat`` after one projected step of ``gamma_m y_m``,
    ``y_m = -((v - p_ref_dot) + K_p p_err - xi_v) . regressor``."""
    pe = inp[IN_PERR:IN_PERR + 3]
    ye = inp[IN_VERR:IN_VERR + 3]
    kp_pe = V[_KP_PERR]
    mv(g, GAIN_KP, pe, kp_pe)
    ym = 0.0
    for i in range(3):
        ym -= (ye[i] + kp_pe[i] - xi_v[i]) * regressor[i]
    theta = V[_MASS]
    rate = V[_MASS_RATE]
    theta[0] = m_hat
    rate[0] = ym
    h, cl = proj_step(theta, rate, 1, g[GAIN_GM], g, GAIN_MC, 1, g[GAIN_MR], g[GAIN_MEPS], dt)
    record_projection(V[V_STATS_M], h, cl)
    return theta[0]


@nb.njit(inline="always", **JIT)
def inertia_law_runs(g, att_mode):
    """The inertia law runs unless its gain is 0; in attitude-only mode only with
    ``adapt_inertia_in_attitude_mode`` (``policies.core`` says why)."""
    return g[GAIN_GJ] != 0.0 and (not att_mode or g[GAIN_ADAPT_ATT] > 0.5)


_E, _WXE, _COL, _COL_RATE = allocate_vectors("inertia_columns_law", "e", "w_cross_e", "column",
                                             "column_rate")


@nb.njit(inline="always", **JIT)
def inertia_columns_law(g, dt, V, M):
    """The paper's inertia law on each column of ``J_hat`` (``M[M_JHAT]``, in place)."""
    J_hat = M[M_JHAT]
    w = V[V_W]
    r = V[V_RERR]
    werr = V[V_WERR]
    wddb = V[V_WDDB]
    wxwdb = V[V_WXWDB]
    e = V[_E]
    c = g[GAIN_C]
    for i in range(3):
        e[i] = werr[i] + c * r[i]
    wxe = V[_WXE]
    cross(w, e, wxe)
    col = V[_COL]
    rate = V[_COL_RATE]
    stats = V[V_STATS_J]
    for j in range(3):
        for i in range(3):
            col[i] = J_hat[i, j]
            rate[i] = e[i] * (wddb[j] - wxwdb[j]) - wxe[i] * w[j]
        h, cl = proj_step(col, rate, 3, g[GAIN_GJ], g, GAIN_JC + j, 3, g[GAIN_JR + j],
                          g[GAIN_JEPS + j], dt)
        for i in range(3):
            J_hat[i, j] = col[i]
        record_projection(stats, h, cl)


_U, _A, _WXU, _THETA, _THETA_2, _THETA_RATE, _THETA_RATE_2, _TK, _YK = allocate_vectors(
    "inertia_theta_law", "u", "a", "w_cross_u", "theta", "theta_2", "theta_rate",
    "theta_rate_2", "theta_k", "theta_k_rate")


@nb.njit(inline="always", **JIT)
def inertia_theta_law(g, dt, eR, V, M):
    """[17]'s inertia law on ``theta`` (the symmetric ``J_hat``, ``M[M_JHAT]``, in place), with
    ``u = e_W + c e_R``: ``theta_dot = gamma (Y(a)^T u + Y(w)^T (w x u))``."""
    J_hat = M[M_JHAT]
    w = V[V_W]
    werr = V[V_WERR]
    u = V[_U]
    c = g[GAIN_C]
    for i in range(3):
        u[i] = -werr[i] + c * eR[i]
    aa = V[_A]
    wxwdb = V[V_WXWDB]
    wddb = V[V_WDDB]
    for i in range(3):
        aa[i] = wxwdb[i] - wddb[i]
    wu = V[_WXU]
    cross(w, u, wu)
    th = V[_THETA:_THETA + 2].reshape(6)
    yv = V[_THETA_RATE:_THETA_RATE + 2].reshape(6)
    th[0] = J_hat[0, 0]
    th[1] = J_hat[1, 1]
    th[2] = J_hat[2, 2]
    th[3] = J_hat[0, 1]
    th[4] = J_hat[0, 2]
    th[5] = J_hat[1, 2]
    yv[0] = aa[0] * u[0] + w[0] * wu[0]
    yv[1] = aa[1] * u[1] + w[1] * wu[1]
    yv[2] = aa[2] * u[2] + w[2] * wu[2]
    yv[3] = aa[1] * u[0] + aa[0] * u[1] + w[1] * wu[0] + w[0] * wu[1]
    yv[4] = aa[2] * u[0] + aa[0] * u[2] + w[2] * wu[0] + w[0] * wu[2]
    yv[5] = aa[2] * u[1] + aa[1] * u[2] + w[2] * wu[1] + w[1] * wu[2]
    tk = V[_TK]
    yk = V[_YK]
    stats = V[V_STATS_J]
    for k in range(6):
        tk[0] = th[k]
        yk[0] = yv[k]
        h, cl = proj_step(tk, yk, 1, g[GAIN_GJ], g, GAIN_TC + k, 1, g[GAIN_TR + k],
                          g[GAIN_TEPS + k], dt)
        th[k] = tk[0]
        record_projection(stats, h, cl)
    J_hat[0, 0] = th[0]
    J_hat[1, 1] = th[1]
    J_hat[2, 2] = th[2]
    J_hat[0, 1] = th[3]
    J_hat[1, 0] = th[3]
    J_hat[0, 2] = th[4]
    J_hat[2, 0] = th[4]
    J_hat[1, 2] = th[5]
    J_hat[2, 1] = th[5]
