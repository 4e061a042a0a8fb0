"""Aerodynamic terms of the plant (``docs/AERODYNAMICS.md``): rotor drag (H-force), its moment,
blade flapping, translational lift, parasitic drag, ground effect, and the right-hand side with
them. Per-rotor terms linear in the rotor speeds are summed in closed form (``_rotor_sums``)."""

from __future__ import annotations

import math

import numba as nb

from quad_env.records import (
    P_CD, P_DRAG, P_GE, P_GE_R4SQ, P_GE_ZMIN, P_KD, P_KF, P_KFLAP, P_KH, P_KZ,
    P_RPOS, S_POS, S_RATE, S_ROT, S_ROTOR, S_VEL,
)
from quad_env.rigid_body import _rhs_ext

_JIT = dict(cache=True, nogil=True, error_model="numpy")


@nb.njit(inline="always", **_JIT)
def _rotor_sums(prm, n0, n1, n2, n3):
    """The rotor-speed-weighted sums through which the H-force, its moment and the flapping
    moment depend on the rotor speeds ``n_i`` (all are linear in them), as one 10-tuple:
    ``sum n_i``, ``sum n_i r_i`` (3), and the symmetric ``G = sum n_i [r_i]x K [r_i]x``
    (``K = diag(k_d, k_d, k_z)``; entries 00, 01, 02, 11, 12, 22)."""
    k0 = prm[P_KD]
    k2 = prm[P_KZ]
    s0 = n0 + n1 + n2 + n3
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    g00 = 0.0
    g01 = 0.0
    g02 = 0.0
    g11 = 0.0
    g12 = 0.0
    g22 = 0.0
    for i in range(4):
        n = n0 if i == 0 else (n1 if i == 1 else (n2 if i == 2 else n3))
        q = P_RPOS + 3 * i
        r0 = prm[q]
        r1 = prm[q + 1]
        r2 = prm[q + 2]
        s1 += n * r0
        s2 += n * r1
        s3 += n * r2
        # [r]x diag(k0, k0, k2) [r]x, written out
        g00 -= n * (k0 * r2 * r2 + k2 * r1 * r1)
        g01 += n * (k2 * r0 * r1)
        g02 += n * (k0 * r0 * r2)
        g11 -= n * (k0 * r2 * r2 + k2 * r0 * r0)
        g12 += n * (k0 * r1 * r2)
        g22 -= n * (k0 * (r1 * r1 + r0 * r0))
    return (s0, s1, s2, s3, g00, g01, g02, g11, g12, g22)


@nb.njit(inline="always", **_JIT)
def _sums_between(a, b, c):
    """``a + c (b - a)`` entry-wise for two ``_rotor_sums`` tuples: the sums of the rotor
    speeds ``n_cmd + c (n - n_cmd)`` (they are linear in the speeds)."""
    return (a[0] + c * (b[0] - a[0]), a[1] + c * (b[1] - a[1]), a[2] + c * (b[2] - a[2]),
            a[3] + c * (b[3] - a[3]), a[4] + c * (b[4] - a[4]), a[5] + c * (b[5] - a[5]),
            a[6] + c * (b[6] - a[6]), a[7] + c * (b[7] - a[7]), a[8] + c * (b[8] - a[8]),
            a[9] + c * (b[9] - a[9]))


@nb.njit(inline="always", **_JIT)
def _aero_wrench_sums(y, prm, wind, S):
    """``_aero_wrench`` with the rotor sums ``S`` (``_rotor_sums`` of the rotor speeds in
    ``y``) given: the per-rotor terms that are linear in the rotor speeds are summed in closed
    form, ``sum_i H_i = -K (S0 v_a + w x S1)``, ``sum_i r_i x H_i = -S1 x (K v_a) + G w``,
    ``sum_i M_i = k_flap (U_y, -U_x, 0)`` with ``U = S0 v_a + w x S1``; only translational
    lift and ground effect (not linear in ``n_i``) loop over the rotors."""
    r = S_ROT
    a0 = y[S_VEL] - wind[0]
    a1 = y[S_VEL + 1] - wind[1]
    a2 = y[S_VEL + 2] - wind[2]
    b0 = y[r] * a0 + y[r + 3] * a1 + y[r + 6] * a2
    b1 = y[r + 1] * a0 + y[r + 4] * a1 + y[r + 7] * a2
    b2 = y[r + 2] * a0 + y[r + 5] * a1 + y[r + 8] * a2
    sp = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    w0, w1, w2 = y[S_RATE], y[S_RATE + 1], y[S_RATE + 2]
    kd = prm[P_KD]
    kz = prm[P_KZ]
    kfl = prm[P_KFLAP]
    s0 = S[0]
    u0 = s0 * b0 + (w1 * S[3] - w2 * S[2])
    u1 = s0 * b1 + (w2 * S[1] - w0 * S[3])
    u2 = s0 * b2 + (w0 * S[2] - w1 * S[1])
    F0 = -sp * prm[P_CD] * b0 - kd * u0
    F1 = -sp * prm[P_CD + 1] * b1 - kd * u1
    F2 = -sp * prm[P_CD + 2] * b2 - kz * u2
    # -S1 x (K v_a) + G w
    c0 = kd * b0
    c1 = kd * b1
    c2 = kz * b2
    M0 = -(S[2] * c2 - S[3] * c1) + (S[4] * w0 + S[5] * w1 + S[6] * w2) + kfl * u1
    M1 = -(S[3] * c0 - S[1] * c2) + (S[5] * w0 + S[7] * w1 + S[8] * w2) - kfl * u0
    M2 = -(S[1] * c1 - S[2] * c0) + (S[6] * w0 + S[8] * w1 + S[9] * w2)
    kh = prm[P_KH]
    ge = prm[P_GE] > 0.0
    if ge or kh != 0.0:
        kf = prm[P_KF]
        zmin = prm[P_GE_ZMIN]
        r4sq = prm[P_GE_R4SQ]
        pz = y[S_POS + 2]
        e0 = y[r + 6]
        e1 = y[r + 7]
        e2 = y[r + 8]
        for i in range(4):
            q = P_RPOS + 3 * i
            r0 = prm[q]
            r1 = prm[q + 1]
            r2 = prm[q + 2]
            lift = 0.0
            if kh != 0.0:
                v0 = b0 + (w1 * r2 - w2 * r1)
                v1 = b1 + (w2 * r0 - w0 * r2)
                lift = kh * (v0 * v0 + v1 * v1)
            dt = lift
            if ge:
                n = y[S_ROTOR + i]
                # hub height above the ground plane p_z = 0 (NED: height = -z)
                z = max(-(pz + e0 * r0 + e1 * r1 + e2 * r2), zmin)
                # t / (1 - (R/4)^2 / z^2) - t = t (R/4)^2 / (z^2 - (R/4)^2): one division
                dt += (kf * n * n + lift) * r4sq / (z * z - r4sq)
            # the extra thrust acts along -e3 at the hub
            F2 -= dt
            M0 -= r1 * dt
            M1 += r0 * dt
    return F0, F1, F2, M0, M1, M2


@nb.njit(inline="always", **_JIT)
def _aero_wrench(y, prm, wind):
    """Aerodynamic force and moment in body axes (FRD; N, N m) of the state ``y`` in the wind
    ``wind`` (inertial, m/s): RotorPy's terms with the frames mapped (docs/AERODYNAMICS.md).

    Air-relative velocity in body axes ``v_a = R^T (v - wind)``; at hub ``i``
    ``v_i = v_a + w x r_i``. Parasitic drag ``D = -|v_a| diag(c_D) v_a``; rotor drag
    ``H_i = -n_i diag(k_d, k_d, k_z) v_i``; thrust ``T_i = g_i (k_f n_i^2 + k_h (v_ix^2 +
    v_iy^2))`` along ``-e3`` with the ground-effect ratio ``g_i``, of which the increment over
    ``k_f n_i^2`` is returned here; flapping ``M_i = k_flap n_i (v_i x e3)``. Moments of the
    hub forces ``r_i x F_i``. (Computed by ``_aero_wrench_sums``.)"""
    n = S_ROTOR
    S = _rotor_sums(prm, y[n], y[n + 1], y[n + 2], y[n + 3])
    return _aero_wrench_sums(y, prm, wind, S)


@nb.njit(inline="always", **_JIT)
def _aero_stage(y, prm, wind, S, fe, te):
    """External force (inertial) and torque (body) of one Runge-Kutta stage with the
    aerodynamic wrench of the stage state ``y`` (rotor sums ``S``) added, as six scalars
    ``fe + R F_aero``, ``te + M_aero`` (outside ``_rhs``, the lean kernel of the paper's
    plant)."""
    A0, A1, A2, B0, B1, B2 = _aero_wrench_sums(y, prm, wind, S)
    r = S_ROT
    c0, c1, c2 = prm[P_DRAG], prm[P_DRAG + 1], prm[P_DRAG + 2]
    if c0 != 0.0 or c1 != 0.0 or c2 != 0.0:
        # the linear drag -R diag(c) R^T (v - wind) of _rhs uses v: add its wind part here
        u0, u1, u2 = wind[0], wind[1], wind[2]
        A0 += c0 * (y[r] * u0 + y[r + 3] * u1 + y[r + 6] * u2)
        A1 += c1 * (y[r + 1] * u0 + y[r + 4] * u1 + y[r + 7] * u2)
        A2 += c2 * (y[r + 2] * u0 + y[r + 5] * u1 + y[r + 8] * u2)
    return (fe[0] + (y[r] * A0 + y[r + 1] * A1 + y[r + 2] * A2),
            fe[1] + (y[r + 3] * A0 + y[r + 4] * A1 + y[r + 5] * A2),
            fe[2] + (y[r + 6] * A0 + y[r + 7] * A1 + y[r + 8] * A2),
            te[0] + B0, te[1] + B1, te[2] + B2)


@nb.njit(inline="always", **_JIT)
def _rhs_aero(y, prm, n_cmd, const_wrench, wrench_cmd, fe, te, wind, S, dy):
    """``_rhs`` with the aerodynamic wrench of ``y`` (rotor sums ``S``) in the wind."""
    f0, f1, f2, t0, t1, t2 = _aero_stage(y, prm, wind, S, fe, te)
    _rhs_ext(y, prm, n_cmd, const_wrench, wrench_cmd, f0, f1, f2, t0, t1, t2, dy)
