"""Desired attitude and rates (``../shared/equations.md`` section 5; njit).

* Desired attitude from the thrust axis ``z_B_des`` and the yaw reference, sign of ``x_B_des``
  flipped to the current attitude's side when ``|y_c x z_B_des| < singular_threshold``.
* Desired rates: filtered numerical differentiation (default, as the paper's footnote 3),
  ``w_d = log(R_d_prev^T R_d)/dt`` low-passed (``tau_w``), ``w_d_dot`` the difference of the
  filtered ``w_d`` low-passed (``tau_wd``) and capped in norm; or analytic (``analytic_rates``
  gain): exact derivatives of the commanded ``R_d`` along the nominal closed loop (tracking
  errors obeying the ideal linear error dynamics), i.e. from the reference's jerk and snap plus
  the error terms.
* Attitude-only mode (``attitude_reference``): ``R_d, w_d, w_d_dot`` from the reference.
"""

from __future__ import annotations

import math

import numba as nb

from policies.linalg import JIT, cross, cross_rates, dot, norm, relative_log, unit_derivs
from policies.position import error_feedback
from policies.records import (GAIN_ANALYTIC, GAIN_TAU_W, GAIN_TAU_WD,
                              GAIN_WDD_CAP, IN_JERK, IN_PERR, IN_RATT, IN_SNAP, IN_VERR,
                              IN_WATT, IN_WDATT, IN_YAW, M_RD, M_RDPREV, V_ACMD, V_WD, V_WDD,
                              V_WDDF, V_WDF, allocate_matrices, allocate_vectors)

__all__ = ["desired_attitude", "analytic_rates", "desired_rates", "attitude_reference"]

_DA_YC, _DA_Q, _DA_X, _DA_Y = allocate_vectors("desired_attitude", "y_c", "q", "x", "y")


@nb.njit(inline="always", **JIT)
def _body_axis_off(R, k, z, x):
    """``x`` = body axis ``k`` (column of ``R``) projected onto the plane normal to ``z``; its norm."""
    for i in range(3):
        x[i] = R[i, k]
    p = dot(x, z)
    for i in range(3):
        x[i] -= p * z[i]
    return norm(x)


@nb.njit(**JIT)
def desired_attitude(z, psi, R, thresh, Rd, V):
    """R_d = [x, y, z] from the thrust axis z (unit) and the yaw reference (section 5).

    Returns the sign applied to x (+1, -1) or 0 when y_c || z (x then taken from the current
    body x axis)."""
    yc = V[_DA_YC]
    q = V[_DA_Q]
    x = V[_DA_X]
    y = V[_DA_Y]
    yc[0] = -math.sin(psi)
    yc[1] = math.cos(psi)
    yc[2] = 0.0
    cross(yc, z, q)
    n = norm(q)
    sgn = 1.0
    if n < 1e-9:
        sgn = 0.0
        # current body x axis projected onto the plane normal to z
        m = _body_axis_off(R, 0, z, x)
        if m < 1e-9:  # body x along z as well: use body y
            _body_axis_off(R, 1, z, x)
            cross(x, z, x)  # y x z = x direction
            m = norm(x)
        for i in range(3):
            x[i] /= m
    else:
        for i in range(3):
            x[i] = q[i] / n
        if n < thresh:
            if x[0] * R[0, 0] + x[1] * R[1, 0] + x[2] * R[2, 0] < 0.0:
                sgn = -1.0
                for i in range(3):
                    x[i] = -x[i]
    cross(z, x, y)
    for i in range(3):
        Rd[i, 0] = x[i]
        Rd[i, 1] = y[i]
        Rd[i, 2] = z[i]
    return sgn


# rows of analytic_rates: derivatives of the velocity error (err) and of a = a_c, the
# thrust-axis chain v = -a -> z_B, the yaw chain y_c, q = y_c x z_B -> x_B, and y_B
(_ERR_D, _ERR_DD, _A_D, _A_DD, _T1, _T2, _V, _VD, _VDD, _ZB, _ZBD, _ZBDD, _YC, _YCD, _YCDD, _Q,
 _QD, _QDD, _XB, _XBD, _XBDD, _YB, _YBD, _YBDD) = allocate_vectors(
    "analytic_rates", "err_d", "err_dd", "a_d", "a_dd", "px_term", "pv_term", "v", "v_d", "v_dd",
    "z_b", "z_b_d", "z_b_dd", "y_c", "y_c_d", "y_c_dd", "q", "q_d", "q_dd", "x_b", "x_b_d",
    "x_b_dd", "y_b", "y_b_d", "y_b_dd")


@nb.njit(**JIT)
def analytic_rates(inp, g, a, sgn, Rd, wd, wdd, V):
    """Exact w_d, w_d_dot of the R_d built from a_c, along the nominal closed loop."""
    pe = inp[IN_PERR : IN_PERR + 3]
    ye = inp[IN_VERR : IN_VERR + 3]
    yd = V[_ERR_D]
    ydd = V[_ERR_DD]
    ad = V[_A_D]
    add = V[_A_DD]
    t1 = V[_T1]
    t2 = V[_T2]
    # error dynamics of the ideal loop: x_dot = y, y_dot = -PX x - PV y
    error_feedback(g, pe, ye, yd, t1, t2)
    error_feedback(g, ye, yd, ydd, t1, t2)
    error_feedback(g, yd, ydd, add, t1, t2)
    for i in range(3):
        ad[i] = ydd[i] + inp[IN_JERK + i]
        add[i] += inp[IN_SNAP + i]
    # z = -a/|a|
    v = V[_V]
    vd = V[_VD]
    vdd = V[_VDD]
    for i in range(3):
        v[i] = -a[i]
        vd[i] = -ad[i]
        vdd[i] = -add[i]
    z = V[_ZB]
    zd = V[_ZBD]
    zdd = V[_ZBDD]
    unit_derivs(v, vd, vdd, z, zd, zdd)
    psi = inp[IN_YAW]
    psd = inp[IN_YAW + 1]
    psdd = inp[IN_YAW + 2]
    sp = math.sin(psi)
    cp = math.cos(psi)
    yc = V[_YC]
    ycd = V[_YCD]
    ycdd = V[_YCDD]
    yc[0] = -sp
    yc[1] = cp
    yc[2] = 0.0
    ycd[0] = -cp * psd
    ycd[1] = -sp * psd
    ycd[2] = 0.0
    ycdd[0] = sp * psd * psd - cp * psdd
    ycdd[1] = -cp * psd * psd - sp * psdd
    ycdd[2] = 0.0
    q = V[_Q]
    qd = V[_QD]
    qdd = V[_QDD]
    cross(yc, z, q)
    if norm(q) < 1e-9 or sgn == 0.0:
        for i in range(3):
            wd[i] = 0.0
            wdd[i] = 0.0
        return
    cross_rates(yc, ycd, ycdd, z, zd, zdd, qd, qdd, t1, t2)
    x = V[_XB]
    xd = V[_XBD]
    xdd = V[_XBDD]
    unit_derivs(q, qd, qdd, x, xd, xdd)
    for i in range(3):
        x[i] *= sgn
        xd[i] *= sgn
        xdd[i] *= sgn
    y = V[_YB]
    yd_ = V[_YBD]
    ydd_ = V[_YBDD]
    cross(z, x, y)
    cross_rates(z, zd, zdd, x, xd, xdd, yd_, ydd_, t1, t2)
    # w = vee(R^T R_dot), w_dot = vee(skew(R^T R_ddot)); use the constructed columns
    wd[0] = dot(z, yd_)
    wd[1] = dot(x, zd)
    wd[2] = dot(y, xd)
    wdd[0] = 0.5 * (dot(z, ydd_) - dot(y, zdd))
    wdd[1] = 0.5 * (dot(x, zdd) - dot(z, xdd))
    wdd[2] = 0.5 * (dot(y, xdd) - dot(x, ydd_))


(_RAW,) = allocate_vectors("numeric_rates", "log_increment")
(_DR,) = allocate_matrices("numeric_rates", "R_d_prev_T_R_d")


@nb.njit(inline="always", **JIT)
def _cap(v, cap):
    """Scale ``v`` (in place) down to norm ``cap``."""
    nv = norm(v)
    if nv > cap:
        s = cap / nv
        for i in range(3):
            v[i] *= s


@nb.njit(inline="always", **JIT)
def desired_rates(inp, g, dt, sgn, a_norm, initialized, V, M):
    """``w_d``, ``w_d_dot`` (``V[V_WD]``, ``V[V_WDD]``) of ``R_d`` (``M[M_RD]``) and the rate
    filter's memories (``V[V_WDF]``, ``V[V_WDDF]``): analytic when that gain is set (and
    ``|a| > 0``), else filtered numerical differentiation (zero on the first call)."""
    Rd = M[M_RD]
    wd = V[V_WD]
    wdd = V[V_WDD]
    wdf = V[V_WDF]
    wddf = V[V_WDDF]
    if g[GAIN_ANALYTIC] > 0.5 and a_norm > 1e-9:
        analytic_rates(inp, g, V[V_ACMD], sgn, Rd, wd, wdd, V)
        _cap(wdd, g[GAIN_WDD_CAP])
        for i in range(3):
            wdf[i] = wd[i]
            wddf[i] = wdd[i]
    elif initialized:
        Rdp = M[M_RDPREV]
        raw = V[_RAW]
        relative_log(Rdp, Rd, M[_DR], raw)
        tw = g[GAIN_TAU_W]
        twd = g[GAIN_TAU_WD]
        aw = dt / (tw + dt)
        awd = dt / (twd + dt)
        for i in range(3):
            wn = wdf[i] + aw * (raw[i] / dt - wdf[i])
            dd = (wn - wdf[i]) / dt
            wddf[i] = wddf[i] + awd * (dd - wddf[i])
            wdf[i] = wn
        _cap(wddf, g[GAIN_WDD_CAP])
        for i in range(3):
            wd[i] = wdf[i]
            wdd[i] = wddf[i]
    else:
        for i in range(3):
            wdf[i] = 0.0
            wddf[i] = 0.0
            wd[i] = 0.0
            wdd[i] = 0.0


@nb.njit(inline="always", **JIT)
def attitude_reference(inp, V, M):
    """Attitude-only mode: ``R_d``, ``w_d``, ``w_d_dot`` from the reference (the rate filter's
    memories follow them)."""
    Rd = M[M_RD]
    wd = V[V_WD]
    wdd = V[V_WDD]
    wdf = V[V_WDF]
    wddf = V[V_WDDF]
    for i in range(3):
        for j in range(3):
            Rd[i, j] = inp[IN_RATT + 3 * i + j]
        wd[i] = inp[IN_WATT + i]
        wdd[i] = inp[IN_WDATT + i]
        wdf[i] = wd[i]
        wddf[i] = wdd[i]
