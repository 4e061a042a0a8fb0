"""The harmonic terms the families are sums of, each with its first four derivatives written
into the position rows of a reference sample (compiled)."""

from __future__ import annotations

import math

import numba as nb

from quad_env.trajectories.base import _ACC, _JIT, _JERK, _POS, _SNAP, _VEL


@nb.njit(inline="always", **_JIT)
def _add_harmonic(out, axis, a, w, value, d0, d1):
    """Add ``a f(w s)`` and its first four derivatives to position axis ``axis``, where
    ``f(w s) = value`` and, with respect to ``s``, ``f^(1) = w d1``, ``f^(2) = -w^2 d0``,
    ``f^(3) = -w^3 d1``, ``f^(4) = w^4 d0`` (``(d0, d1)`` = ``(sin, cos)`` for a sine,
    ``(cos, -sin)`` for a cosine, ``(-cos, sin)`` for ``1 - cos``; negating a factor is exact,
    so each term is bit for bit the one written out per harmonic)."""
    w2 = w * w
    out[_POS + axis] += a * value
    out[_VEL + axis] += a * w * d1
    out[_ACC + axis] -= a * w2 * d0
    out[_JERK + axis] -= a * w2 * w * d1
    out[_SNAP + axis] += a * w2 * w2 * d0


@nb.njit(**_JIT)
def _add_sin(out, axis, a, w, s):
    """Add ``a sin(w s)`` and its first four derivatives to position axis ``axis``."""
    sn = math.sin(w * s)
    _add_harmonic(out, axis, a, w, sn, sn, math.cos(w * s))


@nb.njit(**_JIT)
def _add_cos(out, axis, a, w, s):
    """Add ``a cos(w s)`` and its first four derivatives to position axis ``axis``."""
    cs = math.cos(w * s)
    _add_harmonic(out, axis, a, w, cs, cs, -math.sin(w * s))


@nb.njit(**_JIT)
def _add_one_minus_cos(out, axis, a, w, s):
    """Add ``a (1 - cos(w s))`` and its first four derivatives to position axis ``axis``.

    Written as ``a (1 - cos)`` rather than ``a - a cos`` so the value is exactly 0 at s = 0.
    """
    cs = math.cos(w * s)
    _add_harmonic(out, axis, a, w, 1.0 - cs, -cs, math.sin(w * s))
