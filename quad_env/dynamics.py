"""Batched, compiled quadrotor plant (``equations.md`` section 2).

N vehicles advance together by one control period ``ctrl_dt`` in one compiled call, with
``substeps`` steps of the classical 4th-order Runge-Kutta method (default 200 Hz control,
1 kHz physics). A single vehicle is the N = 1 case.

Model (inertial NED, body FRD, ``R`` body -> inertial)::

    p_dot = v
    v_dot = g e3 - (f/m) R e3 + (f_ext + f_drag)/m,     f_drag = -R diag(c_drag) R^T v
    R_dot = R hat(w)
    J w_dot = -w x (J w) + tau + tau_ext
    n_dot = (n_cmd - n) / tau_motor                    (n = n_cmd when tau_motor = 0)
                                                       (integrated exactly: command held)
    [f, tau] = A [k_f n_i^2]

The rotation matrix is integrated entry-wise by RK4 and pulled back onto SO(3) after every
substep with one Newton step of the polar decomposition. RK4 leaves it ``O(h^5)`` off the
manifold, the projection moves it by as much, so the method stays 4th order and
``|R^T R - I|`` stays at round-off level however long the flight.

Actuators (``actuator=``):

- ``"rotors"`` (default): commands are rotor speeds, or a wrench that the mixer turns into rotor
  speeds. Rotor speeds are clipped to ``[n_min, n_max]``; the motor lag is a first-order system
  (its solution from a clipped command stays inside the limits). When a wrench is infeasible
  the mixer keeps, in order of priority, the roll/pitch torque, then the yaw torque, then the
  collective thrust: the thrust is first moved into the interval the torques allow; if no
  thrust makes the torques feasible, the yaw torque is scaled down, and only if roll/pitch alone
  still do not fit are they scaled down (with zero yaw). Any change flags ``saturated``.
- ``"ideal"``: the commanded wrench acts exactly (no mixer, no limits, no lag); for controller
  analysis (Lyapunov tests) where actuator effects must be absent.

External force (inertial, N) and torque (body, N m) act per vehicle: the arrays
``plant.external_force`` / ``plant.external_torque``, plus an optional ``plant.disturbance``
callable ``(time (N,), plant) -> (force (N,3), torque (N,3))`` added on top, evaluated once per
control period (zero-order hold at the control rate).
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Sequence

import numba as nb
import numpy as np

from quad_env import threads as _threads
from quad_env import wind as _wind
from quad_env.airframe import allocation_into
from quad_env.params import QuadrotorParams, ground_effect_min_height, validate_inertia
from quad_env.so3 import orthonormalize_into

__all__ = [
    "Plant",
    "StepOutput",
    "advance_vehicle",
    "pack_params",
    "STATE_DIM",
    "PARAM_DIM",
    "MODE_WRENCH",
    "MODE_ROTOR_SPEEDS",
    "MODE_IDEAL_WRENCH",
]

_JIT = dict(cache=True, nogil=True, error_model="numpy")

# the packed records (quad_env.records): plant state and airframe parameters
from quad_env.records import (  # noqa: E402
    P_A, P_AERO, P_AINV, P_CD, P_DRAG, P_G, P_GE, P_GE_R4SQ, P_GE_ZMIN, P_J, P_JINV, P_KD, P_KF,
    P_KFLAP, P_KH, P_KTAU, P_KZ, P_MASS, P_NMAX, P_NMIN, P_RPOS, P_TAU, PARAM_DIM, S_POS, S_RATE,
    S_ROT, S_ROTOR, S_VEL, STATE_DIM,
)

MODE_WRENCH = 0
MODE_ROTOR_SPEEDS = 1
MODE_IDEAL_WRENCH = 2



def pack_params(p: QuadrotorParams, out: np.ndarray | None = None) -> np.ndarray:
    """Pack one airframe into the ``PARAM_DIM`` float64 layout the kernels read."""
    if out is None:
        out = np.empty(PARAM_DIM)
    out[P_MASS] = p.mass
    out[P_J : P_J + 9] = p.inertia.ravel()
    out[P_JINV : P_JINV + 9] = np.linalg.inv(p.inertia).ravel()
    out[P_KF] = p.k_f
    out[P_KTAU] = p.k_tau
    out[P_NMIN] = p.rotor_speed_min
    out[P_NMAX] = p.rotor_speed_max
    out[P_TAU] = p.motor_time_constant
    out[P_DRAG : P_DRAG + 3] = p.drag_coefficients
    out[P_A : P_A + 16] = p.allocation_matrix.ravel()
    out[P_AINV : P_AINV + 16] = p.allocation_inverse.ravel()
    out[P_G] = p.gravity
    # the aerodynamic path also carries the wind's part of the linear drag
    out[P_AERO] = 1.0 if (p.has_aero or np.any(p.drag_coefficients != 0.0)) else 0.0
    out[P_CD:P_CD + 3] = (p.c_Dx, p.c_Dy, p.c_Dz)
    out[P_KD] = p.k_d
    out[P_KZ] = p.k_z
    out[P_KH] = p.k_h
    out[P_KFLAP] = p.k_flap
    out[P_GE] = 1.0 if p.ground_effect else 0.0
    out[P_GE_ZMIN] = ground_effect_min_height(p.rotor_radius, p.ground_effect_max_ratio)
    out[P_GE_R4SQ] = (p.rotor_radius / 4.0) ** 2
    out[P_RPOS:P_RPOS + 12] = p.rotor_positions.ravel()
    return out


# --------------------------------------------------------------------------------------------
# Compiled kernels
# --------------------------------------------------------------------------------------------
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


@nb.njit(inline="always", **_JIT)
def _rhs(y, prm, n_cmd, const_wrench, wrench_cmd, fe, te, dy):
    """Time derivative of the packed state ``y`` into ``dy``; with ``const_wrench`` the
    wrench ``wrench_cmd`` acts and the rotor speeds are frozen, else it comes from the rotor
    speeds in ``y`` and their lag towards ``n_cmd``. ``fe`` (inertial) and ``te`` (body):
    external force and torque."""
    _rhs_ext(y, prm, n_cmd, const_wrench, wrench_cmd, fe[0], fe[1], fe[2], te[0], te[1], te[2],
             dy)


@nb.njit(inline="always", **_JIT)
def _rhs_ext(y, prm, n_cmd, const_wrench, wrench_cmd, fe0, fe1, fe2, te0, te1, te2, dy):
    """``_rhs`` with the external force and torque as scalars (no round trip through memory
    for the aerodynamic stages)."""
    m = prm[P_MASS]
    if const_wrench:
        f = wrench_cmd[0]
        tq0 = wrench_cmd[1]
        tq1 = wrench_cmd[2]
        tq2 = wrench_cmd[3]
        for i in range(4):
            dy[S_ROTOR + i] = 0.0
    else:
        kf = prm[P_KF]
        f = 0.0
        tq0 = 0.0
        tq1 = 0.0
        tq2 = 0.0
        tau_m = prm[P_TAU]
        for i in range(4):
            n = y[S_ROTOR + i]
            fi = kf * n * n
            f += prm[P_A + i] * fi
            tq0 += prm[P_A + 4 + i] * fi
            tq1 += prm[P_A + 8 + i] * fi
            tq2 += prm[P_A + 12 + i] * fi
            if tau_m > 0.0:
                dy[S_ROTOR + i] = (n_cmd[i] - n) / tau_m
            else:
                dy[S_ROTOR + i] = 0.0
    # R (row-major) columns: R e3 = third column
    r = S_ROT
    v0, v1, v2 = y[S_VEL], y[S_VEL + 1], y[S_VEL + 2]
    fx, fy, fz = fe0, fe1, fe2
    c0, c1, c2 = prm[P_DRAG], prm[P_DRAG + 1], prm[P_DRAG + 2]
    if c0 != 0.0 or c1 != 0.0 or c2 != 0.0:
        # body velocity R^T v, scaled, back to inertial (the wind's part: _aero_stage)
        b0 = c0 * (y[r] * v0 + y[r + 3] * v1 + y[r + 6] * v2)
        b1 = c1 * (y[r + 1] * v0 + y[r + 4] * v1 + y[r + 7] * v2)
        b2 = c2 * (y[r + 2] * v0 + y[r + 5] * v1 + y[r + 8] * v2)
        fx -= y[r] * b0 + y[r + 1] * b1 + y[r + 2] * b2
        fy -= y[r + 3] * b0 + y[r + 4] * b1 + y[r + 5] * b2
        fz -= y[r + 6] * b0 + y[r + 7] * b1 + y[r + 8] * b2
    fm = f / m
    dy[S_POS] = v0
    dy[S_POS + 1] = v1
    dy[S_POS + 2] = v2
    dy[S_VEL] = -fm * y[r + 2] + fx / m
    dy[S_VEL + 1] = -fm * y[r + 5] + fy / m
    dy[S_VEL + 2] = prm[P_G] - fm * y[r + 8] + fz / m
    w0, w1, w2 = y[S_RATE], y[S_RATE + 1], y[S_RATE + 2]
    # R_dot = R hat(w): row i -> (R_i1 w2 - R_i2 w1, R_i2 w0 - R_i0 w2, R_i0 w1 - R_i1 w0)
    for i in range(3):
        a0 = y[r + 3 * i]
        a1 = y[r + 3 * i + 1]
        a2 = y[r + 3 * i + 2]
        dy[r + 3 * i] = a1 * w2 - a2 * w1
        dy[r + 3 * i + 1] = a2 * w0 - a0 * w2
        dy[r + 3 * i + 2] = a0 * w1 - a1 * w0
    J = P_J
    Jw0 = prm[J] * w0 + prm[J + 1] * w1 + prm[J + 2] * w2
    Jw1 = prm[J + 3] * w0 + prm[J + 4] * w1 + prm[J + 5] * w2
    Jw2 = prm[J + 6] * w0 + prm[J + 7] * w1 + prm[J + 8] * w2
    m0 = tq0 + te0 - (w1 * Jw2 - w2 * Jw1)
    m1 = tq1 + te1 - (w2 * Jw0 - w0 * Jw2)
    m2 = tq2 + te2 - (w0 * Jw1 - w1 * Jw0)
    Ji = P_JINV
    dy[S_RATE] = prm[Ji] * m0 + prm[Ji + 1] * m1 + prm[Ji + 2] * m2
    dy[S_RATE + 1] = prm[Ji + 3] * m0 + prm[Ji + 4] * m1 + prm[Ji + 5] * m2
    dy[S_RATE + 2] = prm[Ji + 6] * m0 + prm[Ji + 7] * m1 + prm[Ji + 8] * m2


@nb.njit(**_JIT)
def _applied_wrench(y, prm, ideal, wrench_cmd, out):
    if ideal:
        for k in range(4):
            out[k] = wrench_cmd[k]
        return
    for k in range(4):
        out[k] = 0.0
    for i in range(4):
        n = y[S_ROTOR + i]
        fi = prm[P_KF] * n * n
        for k in range(4):
            out[k] += prm[P_A + 4 * k + i] * fi


@nb.njit(inline="always", **_JIT)
def _substeps_aero(x, prm, ncmd_out, const_wrench, wrench, fe, te, wind, h, substeps,
                   lagged, decay_half, decay_full, scratch):
    """RK4 substeps with aerodynamics: each stage's external wrench (``fs``, ``ts``) includes
    the aerodynamic wrench of the stage state.

    The stages' rotor speeds are ``n_cmd + c (n0 - n_cmd)`` (``n0`` those at the start of the
    period, ``c`` the motor lag's decay since then; 1 without lag), and the rotor sums of the
    aerodynamic wrench are linear in them: they are computed once per period for ``n_cmd``
    and ``n0`` and interpolated with the stage's ``c`` (the same numbers up to round-off)."""
    k1 = scratch[0]
    k2 = scratch[1]
    k3 = scratch[2]
    k4 = scratch[3]
    yt = scratch[4]
    R = x[S_ROT : S_ROT + 9].reshape((3, 3))
    n = S_ROTOR
    S0 = _rotor_sums(prm, x[n], x[n + 1], x[n + 2], x[n + 3])
    Sc = S0
    if lagged:
        Sc = _rotor_sums(prm, ncmd_out[0], ncmd_out[1], ncmd_out[2], ncmd_out[3])
    c = 1.0  # decay of the rotor speeds' distance to the command since the period's start
    for _ in range(substeps):
        _rhs_aero(x, prm, ncmd_out, const_wrench, wrench, fe, te, wind,
                  _sums_between(Sc, S0, c), k1)
        for j in range(STATE_DIM):
            yt[j] = x[j] + 0.5 * h * k1[j]
        if lagged:
            for i in range(4):
                yt[S_ROTOR + i] = ncmd_out[i] + (x[S_ROTOR + i] - ncmd_out[i]) * decay_half
        Sh = _sums_between(Sc, S0, c * decay_half)
        _rhs_aero(yt, prm, ncmd_out, const_wrench, wrench, fe, te, wind, Sh, k2)
        for j in range(STATE_DIM):
            yt[j] = x[j] + 0.5 * h * k2[j]
        if lagged:
            for i in range(4):
                yt[S_ROTOR + i] = ncmd_out[i] + (x[S_ROTOR + i] - ncmd_out[i]) * decay_half
        _rhs_aero(yt, prm, ncmd_out, const_wrench, wrench, fe, te, wind, Sh, k3)
        for j in range(STATE_DIM):
            yt[j] = x[j] + h * k3[j]
        if lagged:
            for i in range(4):
                yt[S_ROTOR + i] = ncmd_out[i] + (x[S_ROTOR + i] - ncmd_out[i]) * decay_full
        c *= decay_full
        _rhs_aero(yt, prm, ncmd_out, const_wrench, wrench, fe, te, wind,
                  _sums_between(Sc, S0, c), k4)
        for j in range(S_ROTOR):
            x[j] += (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        if lagged:
            for i in range(4):
                x[S_ROTOR + i] = ncmd_out[i] + (x[S_ROTOR + i] - ncmd_out[i]) * decay_full
        orthonormalize_into(R)


@nb.njit(**_JIT)
def advance_vehicle(x, prm, cmd, mode, fe, te, wind, dt, substeps, scratch, wrench_out, sf_out,
                    ncmd_out, aero_out):
    """Advance one vehicle's packed state ``x`` (in place) by ``dt`` in ``substeps`` RK4 steps.

    Args:
        x: (STATE_DIM,) packed state, updated in place.
        prm: (PARAM_DIM,) packed parameters.
        cmd: (4,) command: wrench ``[f, tau_x, tau_y, tau_z]`` (modes 0, 2) or rotor speed
            commands in rad/s (mode 1).
        mode: MODE_WRENCH, MODE_ROTOR_SPEEDS or MODE_IDEAL_WRENCH.
        fe, te: (3,) external force (inertial, N) and torque (body, N m), held over ``dt``.
        wind: (3,) wind velocity (inertial NED, m/s), held over ``dt``; acts through the
            aerodynamic terms only.
        scratch: (6, STATE_DIM) work space.
        wrench_out: (4,) wrench produced at the end of the period.
        sf_out: (3,) specific force in body axes at the end of the period (m/s^2), what an
            ideal accelerometer reads: ``R^T (v_dot - g e3)``.
        ncmd_out: (4,) rotor speed commands after mixing and clipping (zeros in ideal mode).
        aero_out: (6,) aerodynamic force (N) and moment (N m), body axes, at the end of the
            period (not written without aerodynamics).

    Returns:
        True when the command was saturated (changed to fit the rotor limits).
    """
    ideal = mode == MODE_IDEAL_WRENCH
    saturated = False
    if mode == MODE_WRENCH:
        saturated = mix_wrench(prm, cmd[0], cmd[1], cmd[2], cmd[3], ncmd_out, scratch[5])
    elif mode == MODE_ROTOR_SPEEDS:
        lo = prm[P_NMIN]
        hi = prm[P_NMAX]
        for i in range(4):
            c = cmd[i]
            if c < lo:
                c = lo
                saturated = True
            elif c > hi:
                c = hi
                saturated = True
            ncmd_out[i] = c
    else:
        for i in range(4):
            ncmd_out[i] = 0.0
    # With static motors (or ideal actuators) the wrench is constant over the period: compute
    # it once and let the RHS skip the rotor model.
    const_wrench = ideal or prm[P_TAU] <= 0.0
    wrench = cmd
    if not ideal and prm[P_TAU] <= 0.0:
        for i in range(4):
            x[S_ROTOR + i] = ncmd_out[i]
        wrench = scratch[5, 8:12]
        _applied_wrench(x, prm, False, cmd, wrench)
    k1 = scratch[0]
    h = dt / substeps
    R = x[S_ROT : S_ROT + 9].reshape((3, 3))
    # The motor lag is linear with a constant command, so the rotor speeds are known exactly
    # over a substep, n(s) = n_cmd + (n0 - n_cmd) exp(-s / tau): the stages use those values
    # (stable and exact for any tau > 0, however short next to the physics step).
    lagged = not const_wrench
    decay_half = 1.0
    decay_full = 1.0
    if lagged:
        decay_half = math.exp(-0.5 * h / prm[P_TAU])
        decay_full = decay_half * decay_half
    aero = prm[P_AERO] != 0.0
    if aero:
        _substeps_aero(x, prm, ncmd_out, const_wrench, wrench, fe, te, wind, h, substeps,
                       lagged, decay_half, decay_full, scratch)
    else:
        k1 = scratch[0]
        k2 = scratch[1]
        k3 = scratch[2]
        k4 = scratch[3]
        yt = scratch[4]
        R = x[S_ROT : S_ROT + 9].reshape((3, 3))
        for _ in range(substeps):
            _rhs(x, prm, ncmd_out, const_wrench, wrench, fe, te, k1)
            for j in range(STATE_DIM):
                yt[j] = x[j] + 0.5 * h * k1[j]
            if lagged:
                for i in range(4):
                    yt[S_ROTOR + i] = ncmd_out[i] + (x[S_ROTOR + i] - ncmd_out[i]) * decay_half
            _rhs(yt, prm, ncmd_out, const_wrench, wrench, fe, te, k2)
            for j in range(STATE_DIM):
                yt[j] = x[j] + 0.5 * h * k2[j]
            if lagged:
                for i in range(4):
                    yt[S_ROTOR + i] = ncmd_out[i] + (x[S_ROTOR + i] - ncmd_out[i]) * decay_half
            _rhs(yt, prm, ncmd_out, const_wrench, wrench, fe, te, k3)
            for j in range(STATE_DIM):
                yt[j] = x[j] + h * k3[j]
            if lagged:
                for i in range(4):
                    yt[S_ROTOR + i] = ncmd_out[i] + (x[S_ROTOR + i] - ncmd_out[i]) * decay_full
            _rhs(yt, prm, ncmd_out, const_wrench, wrench, fe, te, k4)
            for j in range(S_ROTOR):
                x[j] += (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            if lagged:
                for i in range(4):
                    x[S_ROTOR + i] = ncmd_out[i] + (x[S_ROTOR + i] - ncmd_out[i]) * decay_full
            orthonormalize_into(R)
    _applied_wrench(x, prm, ideal, cmd, wrench_out)
    if aero:  # (left untouched without aerodynamics: the caller keeps it zero)
        A0, A1, A2, B0, B1, B2 = _aero_wrench(x, prm, wind)
        aero_out[0] = A0
        aero_out[1] = A1
        aero_out[2] = A2
        aero_out[3] = B0
        aero_out[4] = B1
        aero_out[5] = B2
    # specific force: R^T (v_dot - g e3) = -(f/m) e3 + R^T (f_ext + f_drag + f_aero) / m
    if aero:
        n = S_ROTOR
        _rhs_aero(x, prm, ncmd_out, const_wrench, wrench, fe, te, wind,
                  _rotor_sums(prm, x[n], x[n + 1], x[n + 2], x[n + 3]), k1)
    else:
        _rhs(x, prm, ncmd_out, const_wrench, wrench, fe, te, k1)
    a0 = k1[S_VEL]
    a1 = k1[S_VEL + 1]
    a2 = k1[S_VEL + 2] - prm[P_G]
    for i in range(3):
        sf_out[i] = R[0, i] * a0 + R[1, i] * a1 + R[2, i] * a2
    return saturated


@nb.njit(**_JIT)
def _wind_in_force(wind, counters, dt):
    """Advance the vehicle's wind row by one period (if it has wind) and its step counter;
    the wind of the period. ``counters`` = (key, control steps since the last reset); the wind's
    clock is the time since that reset."""
    if wind[_wind.W_ON] > 0.0:
        step = counters[1]
        _wind.wind_step(wind, counters[0], np.uint64(0), step, float(step) * dt)
    counters[1] += np.uint64(1)
    return wind[_wind.W_OUT:_wind.W_OUT + 3]


@nb.njit(parallel=True, **_JIT)
def _step_batch(state, prm, cmd, mode, fe, te, dt, substeps, wrench_out, sat_out, sf_out, ncmd_out, bad_out,
                wind, wind_counters, aero_out, scratch_blocks):
    # Work space comes in as an argument (one (6, STATE_DIM) block per thread block): numba
    # marks a parallel kernel's arguments no-alias, which local arrays would not be, and the
    # RK4 loops then vectorize (about 1.5x faster).
    n = state.shape[0]
    nblocks = scratch_blocks.shape[0]
    size = (n + nblocks - 1) // nblocks
    for b in nb.prange(nblocks):
        scratch = scratch_blocks[b]
        for i in range(b * size, min(n, (b + 1) * size)):
            ok = True
            for k in range(4):
                if not math.isfinite(cmd[i, k]):
                    ok = False
            bad_out[i] = not ok
            if not ok:
                sat_out[i] = False
                continue
            w = _wind_in_force(wind[i], wind_counters[i], dt)
            sat_out[i] = advance_vehicle(
                state[i], prm[i], cmd[i], mode, fe[i], te[i], w, dt, substeps, scratch,
                wrench_out[i], sf_out[i], ncmd_out[i], aero_out[i],
            )


@nb.njit(**_JIT)
def _step_serial(state, prm, cmd, mode, fe, te, dt, substeps, wrench_out, sat_out, sf_out, ncmd_out, bad_out,
                 wind, wind_counters, aero_out, scratch):
    for i in range(state.shape[0]):
        ok = True
        for k in range(4):
            if not math.isfinite(cmd[i, k]):
                ok = False
        bad_out[i] = not ok
        if not ok:
            sat_out[i] = False
            continue
        w = _wind_in_force(wind[i], wind_counters[i], dt)
        sat_out[i] = advance_vehicle(
            state[i], prm[i], cmd[i], mode, fe[i], te[i], w, dt, substeps, scratch,
            wrench_out[i], sf_out[i], ncmd_out[i], aero_out[i],
        )


@nb.njit(parallel=True, **_JIT)
def _step_batch_plain(state, prm, cmd, mode, fe, te, dt, substeps, wrench_out, sat_out, sf_out, ncmd_out,
                      bad_out, scratch_blocks):
    """``_step_batch`` for plants without aerodynamics and wind (fewer arrays to touch)."""
    n = state.shape[0]
    nblocks = scratch_blocks.shape[0]
    size = (n + nblocks - 1) // nblocks
    for b in nb.prange(nblocks):
        scratch = scratch_blocks[b]
        calm = np.zeros(9)  # zero wind (3) and an unused aerodynamic output (6)
        for i in range(b * size, min(n, (b + 1) * size)):
            ok = True
            for k in range(4):
                if not math.isfinite(cmd[i, k]):
                    ok = False
            bad_out[i] = not ok
            if not ok:
                sat_out[i] = False
                continue
            sat_out[i] = advance_vehicle(
                state[i], prm[i], cmd[i], mode, fe[i], te[i], calm[0:3], dt, substeps, scratch,
                wrench_out[i], sf_out[i], ncmd_out[i], calm[3:9],
            )


@nb.njit(**_JIT)
def _step_serial_plain(state, prm, cmd, mode, fe, te, dt, substeps, wrench_out, sat_out, sf_out, ncmd_out,
                       bad_out, scratch):
    calm = np.zeros(9)
    for i in range(state.shape[0]):
        ok = True
        for k in range(4):
            if not math.isfinite(cmd[i, k]):
                ok = False
        bad_out[i] = not ok
        if not ok:
            sat_out[i] = False
            continue
        sat_out[i] = advance_vehicle(
            state[i], prm[i], cmd[i], mode, fe[i], te[i], calm[0:3], dt, substeps, scratch,
            wrench_out[i], sf_out[i], ncmd_out[i], calm[3:9],
        )


@nb.njit(**_JIT)
def _wind_reset_rows(rows, counters, idx):
    for j in range(idx.shape[0]):
        i = idx[j]
        _wind.wind_reset(rows[i], counters[i, 0], np.uint64(0))


# Below this many vehicles the thread pool costs more than it saves.
PARALLEL_MIN_VEHICLES = _threads.PARALLEL_MIN_VEHICLES  # serial below (quad_env.threads)


class StepOutput(NamedTuple):
    """What one control period produced (arrays owned by the plant, overwritten next step)."""

    applied_wrench: np.ndarray  #: (N, 4) [f (N), tau (N m)] from the rotor speeds at the end
    saturated: np.ndarray  #: (N,) bool: the command was changed to fit the rotor limits
    specific_force: np.ndarray  #: (N, 3) body-frame specific force at the end (m/s^2)
    rotor_speed_cmd: np.ndarray  #: (N, 4) rotor speed commands after mixing and clipping


class Plant:
    """N quadrotors advanced together, one compiled call per control period.

    Args:
        params: one ``QuadrotorParams`` for every vehicle, or a sequence of N.
        num_vehicles: N (inferred from a sequence of params).
        ctrl_dt: control period (s); one ``step_*`` call advances this much.
        substeps: RK4 steps per control period (physics step ``ctrl_dt / substeps``).
        actuator: ``"rotors"`` (mixer, rotor limits and motor lag) or ``"ideal"``.

    State arrays (views into ``plant.state``, writable): ``position`` (N,3) m, ``velocity``
    (N,3) m/s, ``rotation`` (N,3,3), ``body_rates`` (N,3) rad/s, ``rotor_speeds`` (N,4) rad/s;
    ``time`` (N,) s. Per-vehicle parameters: ``param_array`` (N, PARAM_DIM), changed through
    ``set_params``.
    """

    def __init__(
        self,
        params: QuadrotorParams | Sequence[QuadrotorParams],
        num_vehicles: int | None = None,
        *,
        ctrl_dt: float = 0.005,
        substeps: int = 5,
        actuator: str = "rotors",
    ) -> None:
        if isinstance(params, QuadrotorParams):
            n = 1 if num_vehicles is None else int(num_vehicles)
            plist = [params] * n
        else:
            plist = list(params)
            n = len(plist) if num_vehicles is None else int(num_vehicles)
            if len(plist) != n:
                raise ValueError(f"params has {len(plist)} entries but num_vehicles is {n}")
            if not all(isinstance(p, QuadrotorParams) for p in plist):
                raise ValueError("params must be QuadrotorParams or a sequence of them")
        if n < 1:
            raise ValueError(f"num_vehicles must be >= 1, got {n}")
        if not (np.isfinite(ctrl_dt) and ctrl_dt > 0):
            raise ValueError(f"ctrl_dt must be > 0, got {ctrl_dt}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps}")
        if actuator not in ("rotors", "ideal"):
            raise ValueError(f"actuator must be 'rotors' or 'ideal', got {actuator!r}")
        self.num_vehicles = n
        self.ctrl_dt = float(ctrl_dt)
        self.substeps = int(substeps)
        self.actuator = actuator
        self.params: list[QuadrotorParams] = plist
        self.param_array = np.empty((n, PARAM_DIM))
        for i, p in enumerate(plist):
            pack_params(p, self.param_array[i])
        self.state = np.zeros((n, STATE_DIM))
        self.time = np.zeros(n)
        self.external_force = np.zeros((n, 3))
        self.external_torque = np.zeros((n, 3))
        self.disturbance: Callable | None = None
        self._wrench = np.zeros((n, 4))
        self._sat = np.zeros(n, dtype=np.bool_)
        self._sf = np.zeros((n, 3))
        self._ncmd = np.zeros((n, 4))
        self._bad = np.zeros(n, dtype=np.bool_)
        self._cmd = np.zeros((n, 4))
        self._scratch = np.empty((6, STATE_DIM))
        self._scratch_blocks = np.empty((min(n, 64), 6, STATE_DIM))
        # wind: one packed row per vehicle (quad_env.wind), keys of its counter-based draws,
        # control steps since the vehicle's last reset
        self.wind_rows = np.zeros((n, _wind.WIND_DIM))
        self.wind_rows[:, _wind.W_DT] = self.ctrl_dt
        self._wind_counters = np.zeros((n, 2), dtype=np.uint64)  # key, steps since reset
        self._wind_counters[:, 0] = np.arange(n, dtype=np.uint64)
        self.aero_wrench = np.zeros((n, 6))
        self._update_plain()
        self.reset()

    # ---- state views ---------------------------------------------------------------------
    @property
    def position(self) -> np.ndarray:
        return self.state[:, S_POS : S_POS + 3]

    @property
    def velocity(self) -> np.ndarray:
        return self.state[:, S_VEL : S_VEL + 3]

    @property
    def rotation(self) -> np.ndarray:
        return self.state[:, S_ROT : S_ROT + 9].reshape(self.num_vehicles, 3, 3)

    @property
    def body_rates(self) -> np.ndarray:
        return self.state[:, S_RATE : S_RATE + 3]

    @property
    def rotor_speeds(self) -> np.ndarray:
        return self.state[:, S_ROTOR : S_ROTOR + 4]

    @property
    def mass(self) -> np.ndarray:
        return self.param_array[:, P_MASS]

    @property
    def inertia(self) -> np.ndarray:
        return self.param_array[:, P_J : P_J + 9].reshape(self.num_vehicles, 3, 3)

    @property
    def hover_rotor_speed(self) -> np.ndarray:
        """(N,) rotor speed at which four equal rotors carry each vehicle's weight (rad/s)."""
        p = self.param_array
        return np.sqrt(p[:, P_MASS] * p[:, P_G] / (4.0 * p[:, P_KF]))

    # ---- reset and parameter changes -------------------------------------------------------
    def _mask(self, mask) -> np.ndarray:
        if mask is None:
            return np.arange(self.num_vehicles)
        m = np.asarray(mask)
        if m.dtype == np.bool_:
            if m.shape != (self.num_vehicles,):
                raise ValueError(f"mask must have shape ({self.num_vehicles},), got {m.shape}")
            return np.flatnonzero(m)
        return np.atleast_1d(m).astype(np.int64)

    def reset(
        self,
        mask=None,
        *,
        position=None,
        velocity=None,
        rotation=None,
        body_rates=None,
        rotor_speeds=None,
        time=0.0,
    ) -> None:
        """Reset the selected vehicles (all by default): at rest at the origin, level, rotors
        at hover speed unless given. Each value broadcasts to (k, ...) for the k selected."""
        idx = self._mask(mask)
        k = len(idx)
        s = self.state

        def put(value, default, shape, name):
            v = np.broadcast_to(np.asarray(default if value is None else value, dtype=np.float64), (k,) + shape)
            if not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be finite")
            return v

        s[idx, S_POS : S_POS + 3] = put(position, np.zeros(3), (3,), "position")
        s[idx, S_VEL : S_VEL + 3] = put(velocity, np.zeros(3), (3,), "velocity")
        R = put(rotation, np.eye(3), (3, 3), "rotation")
        err = np.abs(np.einsum("kji,kjl->kil", R, R) - np.eye(3)).max() if k else 0.0
        if err > 1e-6 or (k and np.any(np.linalg.det(R) < 0)):
            raise ValueError("rotation must be a rotation matrix (R^T R = I, det R = 1)")
        s[idx, S_ROT : S_ROT + 9] = R.reshape(k, 9)
        s[idx, S_RATE : S_RATE + 3] = put(body_rates, np.zeros(3), (3,), "body_rates")
        hover = self.hover_rotor_speed[idx][:, None] * np.ones(4)
        s[idx, S_ROTOR : S_ROTOR + 4] = put(rotor_speeds, hover, (4,), "rotor_speeds")
        self.time[idx] = time
        self._wind_counters[idx, 1] = 0
        _wind_reset_rows(self.wind_rows, self._wind_counters, idx.astype(np.int64))
        self.aero_wrench[idx] = 0.0

    def _update_plain(self) -> None:
        """Whether every vehicle flies without aerodynamics and wind (the lean kernels)."""
        self._plain = not (np.any(self.param_array[:, P_AERO] != 0.0)
                           or np.any(self.wind_rows[:, _wind.W_ON] != 0.0))
        self.aero_wrench[self.param_array[:, P_AERO] == 0.0] = 0.0

    # ---- wind -------------------------------------------------------------------------------
    def set_wind(self, wind, mask=None, seeds=None) -> None:
        """Give the selected vehicles (all by default) the wind ``wind`` (anything
        ``quad_env.wind.wind_from_any`` takes: a ``Wind``, a component, a preset name such as
        ``"gusty"``, None for none). ``seeds`` (one int, or one per selected vehicle; default
        the vehicle indices) key the counter-based turbulence: the same seed gives the same
        gusts in a batch of any size. Turbulence restarts from its stationary distribution."""
        idx = self._mask(mask)
        row = _wind.wind_from_any(wind).pack(self.ctrl_dt)
        self.wind_rows[idx] = row
        if seeds is not None:
            from quad_env.rng import seed_to_key

            seeds = np.broadcast_to(np.asarray(seeds, dtype=object), (len(idx),))
            self._wind_counters[idx, 0] = [seed_to_key(int(s)) for s in seeds]
        self._wind_counters[idx, 1] = 0
        _wind_reset_rows(self.wind_rows, self._wind_counters, idx.astype(np.int64))
        self._update_plain()

    @property
    def wind(self) -> np.ndarray:
        """(N, 3) wind velocity (inertial NED, m/s) of the last control period."""
        return self.wind_rows[:, _wind.W_OUT:_wind.W_OUT + 3]

    def set_params(
        self,
        mask=None,
        params: QuadrotorParams | None = None,
        *,
        mass=None,
        inertia=None,
        k_f=None,
        k_tau=None,
        motor_time_constant=None,
    ) -> None:
        """Change the parameters of the selected vehicles mid-flight; the state (body rates
        included) is untouched, as in the paper's simulator. Values broadcast over the
        selection; every new value is validated (``ValueError`` naming the field)."""
        idx = self._mask(mask)
        prm = self.param_array
        if params is not None:
            for i in idx:
                self.params[i] = params
                pack_params(params, prm[i])
            self._update_plain()
        if mass is not None:
            mass = np.broadcast_to(np.asarray(mass, dtype=np.float64), (len(idx),))
            if not np.all(np.isfinite(mass)) or np.any(mass <= 0):
                raise ValueError(f"mass must be finite and > 0, got {mass}")
            prm[idx, P_MASS] = mass
        if inertia is not None:
            J = np.broadcast_to(np.asarray(inertia, dtype=np.float64), (len(idx), 3, 3))
            for row, Ji in zip(idx, J):
                Ji = validate_inertia(Ji, "inertia")
                prm[row, P_J : P_J + 9] = Ji.ravel()
                prm[row, P_JINV : P_JINV + 9] = np.linalg.inv(Ji).ravel()
        if motor_time_constant is not None:
            tc = np.broadcast_to(np.asarray(motor_time_constant, dtype=np.float64), (len(idx),))
            if not np.all(np.isfinite(tc)) or np.any(tc < 0):
                raise ValueError(f"motor_time_constant must be finite and >= 0, got {tc}")
            prm[idx, P_TAU] = tc
        if k_f is not None or k_tau is not None:
            for j, row in enumerate(idx):
                base = self.params[row]
                new_kf = base.k_f if k_f is None else float(np.broadcast_to(k_f, (len(idx),))[j])
                new_kt = base.k_tau if k_tau is None else float(np.broadcast_to(k_tau, (len(idx),))[j])
                p = base.replace(k_f=new_kf, k_tau=new_kt)  # validates
                prm[row, P_KF] = p.k_f
                prm[row, P_KTAU] = p.k_tau
                allocation_into(prm[row], 0, np.asarray(p.rotor_spins, dtype=np.float64), 0,
                                np.empty(32))

    # ---- stepping -------------------------------------------------------------------------
    def _forces(self) -> tuple[np.ndarray, np.ndarray]:
        if self.disturbance is None:
            return self.external_force, self.external_torque
        f, t = self.disturbance(self.time, self)
        f = np.broadcast_to(np.asarray(f, dtype=np.float64), (self.num_vehicles, 3))
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), (self.num_vehicles, 3))
        return (
            np.ascontiguousarray(self.external_force + f),
            np.ascontiguousarray(self.external_torque + t),
        )

    def _step(self, cmd: np.ndarray, mode: int) -> StepOutput:
        fe, te = self._forces()
        args = (
            self.state, self.param_array, cmd, mode, fe, te, self.ctrl_dt, self.substeps,
            self._wrench, self._sat, self._sf, self._ncmd, self._bad,
        )
        parallel = self.num_vehicles >= PARALLEL_MIN_VEHICLES
        if self._plain:
            if parallel:
                _threads.run_parallel(self.num_vehicles, _step_batch_plain, *args, self._scratch_blocks)
            else:
                _step_serial_plain(*args, self._scratch)
        else:
            args += (self.wind_rows, self._wind_counters, self.aero_wrench)
            if parallel:
                _threads.run_parallel(self.num_vehicles, _step_batch, *args, self._scratch_blocks)
            else:
                _step_serial(*args, self._scratch)
        if self._bad.any():
            rows = np.flatnonzero(self._bad)
            raise ValueError(f"command has non-finite values in rows {rows.tolist()[:10]}")
        self.time += self.ctrl_dt
        return StepOutput(self._wrench, self._sat, self._sf, self._ncmd)

    def step_wrench(self, thrust, torque) -> StepOutput:
        """Advance one control period with collective thrust (N,) in N and body torque (N,3)
        in N m, mixed to rotor speeds with saturation (or applied exactly if ``ideal``)."""
        n = self.num_vehicles
        thrust = np.asarray(thrust, dtype=np.float64)
        torque = np.asarray(torque, dtype=np.float64)
        if thrust.shape not in ((n,), (n, 1)) and not (n == 1 and thrust.ndim == 0):
            raise ValueError(f"thrust must have shape ({n},), got {thrust.shape}")
        if torque.shape != (n, 3) and not (n == 1 and torque.shape == (3,)):
            raise ValueError(f"torque must have shape ({n}, 3), got {torque.shape}")
        cmd = self._cmd
        cmd[:, 0] = thrust.reshape(n)
        cmd[:, 1:] = torque.reshape(n, 3)
        return self._step(cmd, MODE_IDEAL_WRENCH if self.actuator == "ideal" else MODE_WRENCH)

    def step_rotor_speeds(self, rotor_speed_cmd) -> StepOutput:
        """Advance one control period with rotor speed commands (N, 4) in rad/s (clipped to the
        limits, then through the motor lag)."""
        if self.actuator == "ideal":
            raise ValueError("rotor speed commands need actuator='rotors'")
        n = self.num_vehicles
        c = np.asarray(rotor_speed_cmd, dtype=np.float64)
        if c.shape != (n, 4) and not (n == 1 and c.shape == (4,)):
            raise ValueError(f"rotor_speed_cmd must have shape ({n}, 4), got {c.shape}")
        self._cmd[:] = c.reshape(n, 4)
        return self._step(self._cmd, MODE_ROTOR_SPEEDS)

    # ---- diagnostics ------------------------------------------------------------------------
    def orthogonality_error(self) -> np.ndarray:
        """(N,) max-abs entry of ``R^T R - I``."""
        R = self.rotation
        return np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))

    def energy(self) -> np.ndarray:
        """(N,) kinetic + gravitational potential energy (J), potential zero at ``p_z = 0``."""
        v = self.velocity
        w = self.body_rates
        J = self.inertia
        m = self.mass
        g = self.param_array[:, P_G]
        rot = 0.5 * np.einsum("ni,nij,nj->n", w, J, w)
        return 0.5 * m * np.einsum("ni,ni->n", v, v) + rot - m * g * self.position[:, 2]
