"""The plant's wrench mixer: rotor speed commands for a wrench, with saturation priority
(roll/pitch torque, then yaw torque, then collective thrust; ``quad_env.dynamics``)."""

from __future__ import annotations

import math

import numba as nb

from quad_env.records import P_AINV, P_KF, P_NMAX, P_NMIN

__all__ = ["mix_wrench"]

_JIT = dict(cache=True, nogil=True, error_model="numpy")


@nb.njit(**_JIT)
def _feasible_interval(prm, scale_rp, scale_y, tr, ty):
    """Interval of collective thrust f for which ``f c + t`` lies in the rotor thrust limits,
    with torque part ``t = scale_rp * tr + scale_y * ty``; returns (lo, hi)."""
    fmin = prm[P_KF] * prm[P_NMIN] * prm[P_NMIN]
    fmax = prm[P_KF] * prm[P_NMAX] * prm[P_NMAX]
    lo = -1e300
    hi = 1e300
    for i in range(4):
        c = prm[P_AINV + 4 * i]
        t = scale_rp * tr[i] + scale_y * ty[i]
        if c > 0.0:
            lo = max(lo, (fmin - t) / c)
            hi = min(hi, (fmax - t) / c)
        elif c < 0.0:
            lo = max(lo, (fmax - t) / c)
            hi = min(hi, (fmin - t) / c)
        elif t < fmin or t > fmax:
            return 1.0, -1.0
    return lo, hi


@nb.njit(**_JIT)
def _rotor_bounds(prm, i, a, b):
    """Rotor ``i``'s interval of collective thrust ``[lo0 + lo1 s, hi0 + hi1 s]`` when its
    torque part is ``a + s b`` (requires ``A^-1[i, 0] != 0``)."""
    fmin = prm[P_KF] * prm[P_NMIN] * prm[P_NMIN]
    fmax = prm[P_KF] * prm[P_NMAX] * prm[P_NMAX]
    c = prm[P_AINV + 4 * i]
    if c > 0.0:
        return (fmin - a) / c, -b / c, (fmax - a) / c, -b / c
    return (fmax - a) / c, -b / c, (fmin - a) / c, -b / c


@nb.njit(**_JIT)
def _max_feasible_scale(prm, a, b):
    """Largest ``s`` in [0, 1] for which rotor torque parts ``a + s b`` leave a non-empty
    collective-thrust interval, assuming ``s = 0`` does. Closed form: every pair of rotor
    bounds ``lo_i(s) <= hi_j(s)`` is linear in ``s``."""
    fmin = prm[P_KF] * prm[P_NMIN] * prm[P_NMIN]
    fmax = prm[P_KF] * prm[P_NMAX] * prm[P_NMAX]
    s = 1.0
    for i in range(4):
        if prm[P_AINV + 4 * i] == 0.0:  # this rotor ignores the thrust: a + s b in the limits
            if b[i] > 0.0:
                s = min(s, (fmax - a[i]) / b[i])
            elif b[i] < 0.0:
                s = min(s, (fmin - a[i]) / b[i])
            continue
        lo0, lo1, _, _ = _rotor_bounds(prm, i, a[i], b[i])
        for j in range(4):
            if prm[P_AINV + 4 * j] == 0.0:
                continue
            _, _, hi0, hi1 = _rotor_bounds(prm, j, a[j], b[j])
            slope = lo1 - hi1
            if slope > 0.0:
                s = min(s, (hi0 - lo0) / slope)
    return max(s, 0.0)


@nb.njit(**_JIT)
def mix_wrench(prm, f, tx, ty_, tz, n_cmd_out, work):
    """Rotor speed commands for the wrench ``(f, tau)`` with the documented priority.

    Writes ``n_cmd_out`` (4,) and returns True when the wrench had to be changed;
    ``work`` is (>= 8,) scratch."""
    tr = work[0:4]
    tyaw = work[4:8]
    for i in range(4):
        r = P_AINV + 4 * i
        tr[i] = prm[r + 1] * tx + prm[r + 2] * ty_
        tyaw[i] = prm[r + 3] * tz
    saturated = False
    s_rp = 1.0
    s_y = 1.0
    lo, hi = _feasible_interval(prm, 1.0, 1.0, tr, tyaw)
    if lo > hi:
        saturated = True
        lo0, hi0 = _feasible_interval(prm, 1.0, 0.0, tr, tyaw)
        if lo0 <= hi0:  # roll/pitch fit: keep them, scale the yaw torque down
            s_y = _max_feasible_scale(prm, tr, tyaw)
        else:  # roll/pitch alone do not fit: drop yaw, scale roll/pitch down
            s_y = 0.0
            for i in range(4):
                tyaw[i] = 0.0  # a = 0 for the roll/pitch scale below
            s_rp = _max_feasible_scale(prm, tyaw, tr)
        lo, hi = _feasible_interval(prm, s_rp, s_y, tr, tyaw)
    if f < lo:
        f = lo
        saturated = True
    elif f > hi:
        f = hi
        saturated = True
    fmin = prm[P_KF] * prm[P_NMIN] * prm[P_NMIN]
    fmax = prm[P_KF] * prm[P_NMAX] * prm[P_NMAX]
    for i in range(4):
        fi = prm[P_AINV + 4 * i] * f + s_rp * tr[i] + s_y * tyaw[i]
        fi = min(max(fi, fmin), fmax)  # round-off only
        n_cmd_out[i] = math.sqrt(fi / prm[P_KF])
    return saturated
