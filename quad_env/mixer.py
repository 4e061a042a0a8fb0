"""The one wrench mixer: rotor thrusts for a wrench ``[f, tau]`` within rotor thrust limits,
with a saturation priority.

Two priorities serve the two places where a wrench meets the rotors:

- ``PRIORITY_YAW`` (the plant, ``quad_env.dynamics``, true limits): roll/pitch torque, then yaw
  torque, then collective thrust. The thrust is moved into the interval the torques allow; if
  no thrust makes the torques feasible, the yaw torque is scaled down, and only if roll/pitch
  alone still do not fit are they scaled down (with zero yaw).
- ``PRIORITY_THRUST`` (the controllers' output stage, ``policies.allocation``, the nominal
  airframe's limits): roll/pitch torque, then collective thrust, then yaw torque. Roll/pitch
  are scaled down only if they alone do not fit; the thrust is moved into the interval they
  leave (at zero yaw); the yaw torque is scaled down to what fits at that thrust (what PX4's
  mixer does: yaw is the first to give).

Scales are found in closed form (every rotor bound is linear in a scale). Arrays: ``ainv`` holds
the row-major ``A^-1`` at ``ainv[ao:ao + 16]`` (``A`` maps rotor thrusts to ``[f, tau]``), rotor
thrust limits ``fmin``, ``fmax`` (N).
"""

from __future__ import annotations

import math

import numba as nb

from quad_env.records import P_AINV, P_KF, P_NMAX, P_NMIN

__all__ = ["PRIORITY_YAW", "PRIORITY_THRUST", "mix_into", "mix_wrench", "thrust_interval",
           "thrust_interval4"]

_JIT = dict(cache=True, nogil=True, error_model="numpy")

PRIORITY_YAW = 0  #: roll/pitch > yaw > thrust (the plant)
PRIORITY_THRUST = 1  #: roll/pitch > thrust > yaw (the controllers' output stage)


@nb.njit(inline="always", **_JIT)
def _rotor_interval(c, t, fmin, fmax, lo, hi):
    """(lo, hi) narrowed by one rotor: ``f c + t`` in ``[fmin, fmax]``; empty if impossible."""
    if c > 0.0:
        return max(lo, (fmin - t) / c), min(hi, (fmax - t) / c)
    if c < 0.0:
        return max(lo, (fmax - t) / c), min(hi, (fmin - t) / c)
    if t < fmin or t > fmax:
        return 1.0, -1.0
    return lo, hi


@nb.njit(inline="always", **_JIT)
def thrust_interval4(ainv, ao, fmin, fmax, t0, t1, t2, t3):
    """Interval of collective thrust f for which every ``f c_i + t_i`` lies in the rotor
    thrust limits (``c`` the first column of ``A^-1``, ``t_i`` rotor i's torque part); returns
    (lo, hi), empty (lo > hi) when no thrust fits."""
    lo, hi = _rotor_interval(ainv[ao], t0, fmin, fmax, -1e300, 1e300)
    lo, hi = _rotor_interval(ainv[ao + 4], t1, fmin, fmax, lo, hi)
    lo, hi = _rotor_interval(ainv[ao + 8], t2, fmin, fmax, lo, hi)
    lo, hi = _rotor_interval(ainv[ao + 12], t3, fmin, fmax, lo, hi)
    return lo, hi


@nb.njit(inline="always", **_JIT)
def thrust_interval(ainv, ao, fmin, fmax, scale_rp, scale_y, tr, ty):
    """``thrust_interval4`` with torque parts ``t_i = scale_rp * tr[i] + scale_y * ty[i]``."""
    return thrust_interval4(ainv, ao, fmin, fmax, scale_rp * tr[0] + scale_y * ty[0],
                            scale_rp * tr[1] + scale_y * ty[1], scale_rp * tr[2] + scale_y * ty[2],
                            scale_rp * tr[3] + scale_y * ty[3])


@nb.njit(inline="always", **_JIT)
def _rotor_bounds(ainv, ao, fmin, fmax, i, a, b):
    """Rotor ``i``'s interval of collective thrust ``[lo0 + lo1 s, hi0 + hi1 s]`` when its
    torque part is ``a + s b`` (requires ``A^-1[i, 0] != 0``)."""
    c = ainv[ao + 4 * i]
    if c > 0.0:
        return (fmin - a) / c, -b / c, (fmax - a) / c, -b / c
    return (fmax - a) / c, -b / c, (fmin - a) / c, -b / c


@nb.njit(inline="always", **_JIT)
def _max_feasible_scale(ainv, ao, fmin, fmax, a, b):
    """Largest ``s`` in [0, 1] for which rotor torque parts ``a + s b`` leave a non-empty
    collective-thrust interval, assuming ``s = 0`` does. Closed form: every pair of rotor
    bounds ``lo_i(s) <= hi_j(s)`` is linear in ``s``."""
    s = 1.0
    for i in range(4):
        if ainv[ao + 4 * i] == 0.0:  # this rotor ignores the thrust: a + s b in the limits
            if b[i] > 0.0:
                s = min(s, (fmax - a[i]) / b[i])
            elif b[i] < 0.0:
                s = min(s, (fmin - a[i]) / b[i])
            continue
        lo0, lo1, _, _ = _rotor_bounds(ainv, ao, fmin, fmax, i, a[i], b[i])
        for j in range(4):
            if ainv[ao + 4 * j] == 0.0:
                continue
            _, _, hi0, hi1 = _rotor_bounds(ainv, ao, fmin, fmax, j, a[j], b[j])
            slope = lo1 - hi1
            if slope > 0.0:
                s = min(s, (hi0 - lo0) / slope)
    return max(s, 0.0)


@nb.njit(inline="always", **_JIT)
def _yaw_scale_at(ainv, ao, fmin, fmax, f, tr, ty):
    """Largest ``s`` in [0, 1] for which ``f c + tr + s ty`` lies in the rotor limits
    (``s = 0`` assumed feasible)."""
    s = 1.0
    for i in range(4):
        base = ainv[ao + 4 * i] * f + tr[i]
        if ty[i] > 0.0:
            s = min(s, (fmax - base) / ty[i])
        elif ty[i] < 0.0:
            s = min(s, (fmin - base) / ty[i])
    return min(max(s, 0.0), 1.0)


@nb.njit(inline="always", **_JIT)
def mix_into(ainv, ao, fmin, fmax, f, tx, ty_, tz, priority, thrusts_out, wrench_out, work):
    """Rotor thrusts ``thrusts_out`` (4,) (N) for the wrench ``(f, tau)`` with ``priority``,
    and the wrench they give, ``wrench_out`` (4,) = ``[f, s_rp tau_x, s_rp tau_y, s_y tau_z]``.
    Returns True when the wrench had to be changed; ``work`` is (>= 12,) scratch."""
    tr = work[0:4]
    tyaw = work[4:8]
    for i in range(4):
        r = ao + 4 * i
        tr[i] = ainv[r + 1] * tx + ainv[r + 2] * ty_
        tyaw[i] = ainv[r + 3] * tz
    saturated = False
    s_rp = 1.0
    s_y = 1.0
    if priority == PRIORITY_YAW:
        lo, hi = thrust_interval(ainv, ao, fmin, fmax, 1.0, 1.0, tr, tyaw)
        if lo > hi:
            saturated = True
            lo0, hi0 = thrust_interval(ainv, ao, fmin, fmax, 1.0, 0.0, tr, tyaw)
            if lo0 <= hi0:  # roll/pitch fit: keep them, scale the yaw torque down
                s_y = _max_feasible_scale(ainv, ao, fmin, fmax, tr, tyaw)
            else:  # roll/pitch alone do not fit: drop yaw, scale roll/pitch down
                s_y = 0.0
                zero = work[8:12]
                for i in range(4):
                    zero[i] = 0.0
                s_rp = _max_feasible_scale(ainv, ao, fmin, fmax, zero, tr)
            lo, hi = thrust_interval(ainv, ao, fmin, fmax, s_rp, s_y, tr, tyaw)
    else:
        lo, hi = thrust_interval(ainv, ao, fmin, fmax, 1.0, 0.0, tr, tyaw)
        if lo > hi:  # roll/pitch alone do not fit: drop yaw, scale roll/pitch down
            saturated = True
            zero = work[8:12]
            for i in range(4):
                zero[i] = 0.0
            s_rp = _max_feasible_scale(ainv, ao, fmin, fmax, zero, tr)
            s_y = 0.0
            lo, hi = thrust_interval(ainv, ao, fmin, fmax, s_rp, 0.0, tr, tyaw)
    if f < lo:
        f = lo
        saturated = True
    elif f > hi:
        f = hi
        saturated = True
    if priority != PRIORITY_YAW and s_y != 0.0:
        for i in range(4):
            tr[i] *= s_rp
        s_rp = 1.0
        s_y = _yaw_scale_at(ainv, ao, fmin, fmax, f, tr, tyaw)
        if s_y != 1.0:
            saturated = True
    for i in range(4):
        fi = ainv[ao + 4 * i] * f + s_rp * tr[i] + s_y * tyaw[i]
        thrusts_out[i] = min(max(fi, fmin), fmax)  # round-off only
    wrench_out[0] = f
    wrench_out[1] = s_rp * tx
    wrench_out[2] = s_rp * ty_
    wrench_out[3] = s_y * tz
    return saturated


@nb.njit(**_JIT)
def mix_wrench(prm, f, tx, ty_, tz, n_cmd_out, work):
    """The plant's mixer (``PRIORITY_YAW``, the true airframe row ``prm``): rotor speed commands
    ``n_cmd_out`` (4,) (rad/s) for the wrench ``(f, tau)``. Returns True when the wrench had to
    be changed; ``work`` is (>= 16,) scratch."""
    fmin = prm[P_KF] * prm[P_NMIN] * prm[P_NMIN]
    fmax = prm[P_KF] * prm[P_NMAX] * prm[P_NMAX]
    saturated = mix_into(prm, P_AINV, fmin, fmax, f, tx, ty_, tz, PRIORITY_YAW, n_cmd_out,
                         work[12:16], work)
    for i in range(4):
        n_cmd_out[i] = math.sqrt(n_cmd_out[i] / prm[P_KF])
    return saturated
