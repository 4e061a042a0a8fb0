"""Small 3-vector and 3x3 helpers of the controller kernels (no allocation; njit).

Vectors are length-3 arrays (workspace rows); matrices (3, 3) arrays, or a row-major block of
a flat array at an offset (``mv``, ``load33``). The operation order of each is part of the
controller's bit-for-bit behaviour: do not reassociate.
"""

from __future__ import annotations

import math

import numba as nb

from quad_env.so3 import log_into

__all__ = ["JIT", "mv", "load33", "mvm", "mtm", "relative_log", "mtvm", "cross", "cross_rates", "dot", "norm",
           "unit_derivs"]

#: the numba options of every controller kernel
JIT = dict(cache=True, nogil=True, error_model="numpy")


@nb.njit(inline="always", **JIT)
def mv(g, off, x, out):
    """out = G x with G the 3x3 row-major block g[off:off+9]."""
    for i in range(3):
        out[i] = g[off + 3 * i] * x[0] + g[off + 3 * i + 1] * x[1] + g[off + 3 * i + 2] * x[2]


@nb.njit(inline="always", **JIT)
def load33(src, off, out):
    """out (3, 3) <- the row-major 3x3 block of the flat array ``src`` at ``off``."""
    for i in range(3):
        for j in range(3):
            out[i, j] = src[off + 3 * i + j]


@nb.njit(inline="always", **JIT)
def mvm(M, x, out):
    for i in range(3):
        out[i] = M[i, 0] * x[0] + M[i, 1] * x[1] + M[i, 2] * x[2]


@nb.njit(inline="always", **JIT)
def mtm(A, B, out):
    """``out = A^T B`` (3x3; ``out`` must not be ``A`` or ``B``)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[0, i] * B[0, j] + A[1, i] * B[1, j] + A[2, i] * B[2, j]


@nb.njit(inline="always", **JIT)
def relative_log(A, B, rel, r):
    """``rel = A^T B`` (the rotation from ``A`` to ``B``) and ``r = log(rel)`` (rad)."""
    mtm(A, B, rel)
    log_into(rel, r)


@nb.njit(inline="always", **JIT)
def mtvm(M, x, out):
    for i in range(3):
        out[i] = M[0, i] * x[0] + M[1, i] * x[1] + M[2, i] * x[2]


@nb.njit(inline="always", **JIT)
def cross(a, b, out):
    c0 = a[1] * b[2] - a[2] * b[1]
    c1 = a[2] * b[0] - a[0] * b[2]
    c2 = a[0] * b[1] - a[1] * b[0]
    out[0] = c0
    out[1] = c1
    out[2] = c2


@nb.njit(inline="always", **JIT)
def cross_rates(a, ad, add, b, bd, bdd, cd, cdd, t1, t2):
    """First and second time derivatives of ``c = a x b`` into ``cd``, ``cdd``
    (``t1``, ``t2``: 3-vector scratch)."""
    cross(ad, b, t1)
    cross(a, bd, t2)
    for i in range(3):
        cd[i] = t1[i] + t2[i]
    cross(add, b, t1)
    cross(ad, bd, t2)
    for i in range(3):
        cdd[i] = t1[i] + 2.0 * t2[i]
    cross(a, bdd, t1)
    for i in range(3):
        cdd[i] += t1[i]


@nb.njit(inline="always", **JIT)
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@nb.njit(inline="always", **JIT)
def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@nb.njit(**JIT)
def unit_derivs(v, vd, vdd, u, ud, udd):
    """u = v/|v| and its first two time derivatives from those of v."""
    n = norm(v)
    for i in range(3):
        u[i] = v[i] / n
    nd = dot(u, vd)
    for i in range(3):
        ud[i] = (vd[i] - u[i] * nd) / n
    ndd = dot(ud, vd) + dot(u, vdd)
    for i in range(3):
        udd[i] = (vdd[i] - 2.0 * ud[i] * nd - u[i] * ndd) / n

