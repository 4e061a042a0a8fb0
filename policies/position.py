"""The position loop (``../shared/equations.md`` section 4) and the thrust-vector bound (njit).

All laws (written in its expanded PD form, identical to ``a_c = -K_v v_err - p_err - g e3 +
v_r_dot`` with ``v_r = p_ref_dot - K_p p_err``)::

    a_c = -(K_v K_p + I) p_err - (K_v + K_p) (v - p_ref_dot) - g e3 + p_ref_ddot

Backstepping (the laws with ``projected_thrust = False``: adaptive, lee-adaptive, logmap):
``f = m_hat |a_c|``, ``z_B_des = -a_c/|a_c|``, and the paper's mass law
(``policies.adaptation.mass_law``) where the law adapts the mass. Lee 2010 [16]
(``projected_thrust``): ``F = m_nom a_c`` (the same PD gains, ``k_x = m (K_v K_p + I)``,
``k_v = m (K_v + K_p)``), thrust ``f = -F . R e3`` (projection on the current body axis).

Saturation-aware extension (``saturation_aware``; off = the paper's law exactly): the thrust
vector ``F = m a_c`` is bounded (``bound_thrust_vector``: collective range, horizontal margin,
tilt limit) to ``m a_s``; ``R_d`` and ``f`` come from ``a_s``; the tilt governor keeps the
desired thrust axis within ``max_tilt_error`` of the body z axis; the mass law then runs after
the torque (``policies.saturation``).
"""

from __future__ import annotations

import math

import numba as nb

from policies.adaptation import mass_law
from policies.linalg import JIT, mv, norm
from policies.records import (GAIN_FMAX, GAIN_FMIN, GAIN_GM, GAIN_GRAV, GAIN_MASS_LAW,
                              GAIN_MNOM, GAIN_PROJ_THRUST, GAIN_PV, GAIN_PX, GAIN_RMAX, GAIN_SAT,
                              GAIN_TANTILT, GAIN_XYMARG, IN_ACC, IN_PERR, IN_VERR, M_R, V_AC,
                              V_ACMD, V_Z, V_ZERO, allocate_vectors)

__all__ = ["bound_thrust_vector", "tilt_governor", "position_loop"]


@nb.njit(**JIT)
def bound_thrust_vector(a, m, fmin, fmax, tan_tilt, xy_margin, out):
    """``out = F_s / m`` with ``F_s`` the thrust vector ``F = m a`` bounded to what the rotors
    can give (PX4's position-controller order: vertical first, then horizontal).

    ``a`` is the commanded acceleration minus gravity (NED: up is -z). The upward component
    ``-F_z`` is clipped to ``[fmin, sqrt(fmax^2 - min(|F_xy|, xy_margin)^2)]``; the horizontal
    part is then scaled down to
    ``min(F_up tan(max_tilt), sqrt(fmax^2 - F_up^2))`` (the tilt limit and what is left of the
    collective thrust range). Returns True when the bound changed ``a``."""
    up = -m * a[2]
    hx = m * a[0]
    hy = m * a[1]
    hn = math.sqrt(hx * hx + hy * hy)
    # PX4's horizontal margin: up to xy_margin of horizontal thrust is kept before the vertical
    # part takes the rest (without it a large altitude error leaves no horizontal control)
    halloc = min(hn, xy_margin)
    upmax = math.sqrt(max(fmax * fmax - halloc * halloc, 0.0))
    ups = min(max(up, fmin), max(upmax, fmin))
    rest = fmax * fmax - ups * ups
    hmax = math.sqrt(rest) if rest > 0.0 else 0.0
    if tan_tilt < math.inf:
        hmax = min(hmax, ups * tan_tilt)
    changed = ups != up
    if hn > hmax:
        s = hmax / hn
        hx *= s
        hy *= s
        changed = True
    out[0] = hx / m
    out[1] = hy / m
    out[2] = -ups / m
    return changed



@nb.njit(inline="always", **JIT)
def tilt_governor(z, R, r_max):
    """Keep the desired thrust axis ``z`` (unit, in place) at most ``r_max`` from the current
    body z axis (slerp towards it); yaw is left to the yaw law (the tilt has priority)."""
    cz = z[0] * R[0, 2] + z[1] * R[1, 2] + z[2] * R[2, 2]
    cz = min(max(cz, -1.0), 1.0)
    ang = math.acos(cz)
    if ang > r_max:
        sa = math.sin(ang)
        if sa > 1e-9:
            w0 = math.sin(ang - r_max) / sa
            w1 = math.sin(r_max) / sa
            for i in range(3):
                z[i] = w0 * R[i, 2] + w1 * z[i]
            nz = norm(z)
            for i in range(3):
                z[i] /= nz


_PX_PERR, _PV_VERR, _A_BOUNDED = allocate_vectors("position_loop", "px_p_err", "pv_v_err",
                                                  "a_bounded")


@nb.njit(inline="always", **JIT)
def error_feedback(g, x, y, out, t1, t2):
    """``out = -P_X x - P_V y``: the position loop's feedback on the errors ``x`` (position)
    and ``y`` (velocity), or on their derivatives (``t1``, ``t2``: 3-vector scratch)."""
    mv(g, GAIN_PX, x, t1)
    mv(g, GAIN_PV, y, t2)
    for i in range(3):
        out[i] = -t1[i] - t2[i]


@nb.njit(inline="always", **JIT)
def position_loop(inp, g, m_hat, dt, V, M):
    """Commanded acceleration ``V[V_ACMD]`` (bounded when saturation-aware; ``V[V_AC]`` keeps
    the unbounded ``a_c``), thrust axis ``V[V_Z]`` and collective thrust.

    Returns ``(f, m_hat, bounded, |a|)``: the thrust (N), the mass estimate after the paper's
    mass law (unchanged when saturation-aware: that law runs after the torque), whether the
    bound changed ``a_c``, and the norm of the commanded acceleration."""
    R = M[M_R]
    sat_on = g[GAIN_SAT] > 0.5
    projected = g[GAIN_PROJ_THRUST] > 0.5
    pe = inp[IN_PERR:IN_PERR + 3]
    ye = inp[IN_VERR:IN_VERR + 3]
    a = V[V_ACMD]
    error_feedback(g, pe, ye, a, V[_PX_PERR], V[_PV_VERR])
    for i in range(3):
        a[i] += inp[IN_ACC + i]
    a[2] -= g[GAIN_GRAV]
    bounded = False
    if sat_on:
        # saturation-aware stage (policies/README.md): a_s = bound(a_c) at the mass the thrust
        # is computed with; delta a = a_app - a_c (applied minus commanded) drives the
        # augmented-error filter xi (policies.saturation)
        asat = V[_A_BOUNDED]
        mb = g[GAIN_MNOM] if projected else m_hat
        bounded = bound_thrust_vector(a, mb, g[GAIN_FMIN], g[GAIN_FMAX], g[GAIN_TANTILT],
                                      g[GAIN_XYMARG], asat)
        ac = V[V_AC]
        for i in range(3):
            ac[i] = a[i]
            a[i] = asat[i]
    na = norm(a)
    z = V[V_Z]
    if na > 1e-9:
        for i in range(3):
            z[i] = -a[i] / na
    else:
        for i in range(3):
            z[i] = R[i, 2]
    if projected:
        # [16]: F = m a_c, f = -F . R e3
        f = -g[GAIN_MNOM] * (a[0] * R[0, 2] + a[1] * R[1, 2] + a[2] * R[2, 2])
    else:
        f = m_hat * na
        if g[GAIN_GM] != 0.0 and g[GAIN_MASS_LAW] > 0.5 and not sat_on:
            # the paper's mass law (saturation-aware: it runs after the torque instead)
            m_hat = mass_law(inp, g, m_hat, V[V_ZERO], a, dt, V)
    if sat_on and g[GAIN_RMAX] < math.inf:
        tilt_governor(z, R, g[GAIN_RMAX])
    return f, m_hat, bounded, na
