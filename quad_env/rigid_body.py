"""Right-hand side of the rigid-body and rotor equations (``quad_env.dynamics`` model), on the
packed state ``records.PLANT_STATE`` and airframe row ``records.PLANT_PARAMS``."""

from __future__ import annotations

import numba as nb

from quad_env.records import (
    P_A, P_DRAG, P_G, P_J, P_JINV, P_KF, P_MASS, P_TAU, S_POS, S_RATE, S_ROT, S_ROTOR, S_VEL,
)

_JIT = dict(cache=True, nogil=True, error_model="numpy")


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
