"""The harmonic terms the families are sums of, each with its first four derivatives written
into the position rows of a reference sample (compiled)."""

from __future__ import annotations

import math

import numba as nb

from quad_env.trajectories.base import _ACC, _JIT, _JERK, _POS, _SNAP, _VEL


@nb.njit(**_JIT)
def _add_sin(out, axis, a, w, s):
    """Add ``a sin(w s)`` and its first four derivatives to position axis ``axis``."""
    sn = math.sin(w * s)
    cs = math.cos(w * s)
    w2 = w * w
    out[_POS + axis] += a * sn
    out[_VEL + axis] += a * w * cs
    out[_ACC + axis] -= a * w2 * sn
    out[_JERK + axis] -= a * w2 * w * cs
    out[_SNAP + axis] += a * w2 * w2 * sn


@nb.njit(**_JIT)
def _add_cos(out, axis, a, w, s):
    """Add ``a cos(w s)`` and its first four derivatives to position axis ``axis``."""
    sn = math.sin(w * s)
    cs = math.cos(w * s)
    w2 = w * w
    out[_POS + axis] += a * cs
    out[_VEL + axis] -= a * w * sn
    out[_ACC + axis] -= a * w2 * cs
    out[_JERK + axis] += a * w2 * w * sn
    out[_SNAP + axis] += a * w2 * w2 * cs


@nb.njit(**_JIT)
def _add_one_minus_cos(out, axis, a, w, s):
    """Add ``a (1 - cos(w s))`` and its first four derivatives to position axis ``axis``.

    Written as ``a (1 - cos)`` rather than ``a - a cos`` so the value is exactly 0 at s = 0.
    """
    sn = math.sin(w * s)
    cs = math.cos(w * s)
    w2 = w * w
    out[_POS + axis] += a * (1.0 - cs)
    out[_VEL + axis] += a * w * sn
    out[_ACC + axis] += a * w2 * cs
    out[_JERK + axis] -= a * w2 * w * sn
    out[_SNAP + axis] -= a * w2 * w2 * cs

