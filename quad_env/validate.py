"""Argument checks shared by the parameter, trajectory, sensor, wind, scenario and env records: a
bad value is a ``ValueError`` naming the argument, never a silent NaN. Imports nothing of the
project.

``number``   one finite (or, with ``allow_inf``, infinite) number, with bounds
``array``    an array of a given shape (a scalar broadcast with ``broadcast``), finite, with signs
``vector``   ``array`` of shape ``(n,)``
``interval`` a finite ``(low, high)`` pair with ``low <= high`` and a lower bound
``shaped``   a float64 C-contiguous array of a given shape (kernel input; values not checked)
``flag``     a bool (``numpy.bool_`` too), as 1.0 or 0.0 for a kernel's float record
``count``    an integer ``>= lo`` (``num_vehicles`` and the like)
``counters`` non-negative integers as a uint64 ``(n,)`` array (a scalar is broadcast)
``mask``     a bool ``(n,)`` array (all True for None)
``batch``    an (N, width) or (width,) array as 2-D, and whether it was 1-D
``spd``      a finite, symmetric, positive definite 3x3 matrix (symmetrized) and its eigenvalues
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["number", "flag", "array", "vector", "interval", "shaped", "count", "counters", "mask", "batch", "spd"]

_NUMBER_TYPES = (int, float, np.integer, np.floating)


def number(name: str, value, *, lo: float | None = None, hi: float | None = None,
           positive: bool = False, nonnegative: bool = False, allow_inf: bool = False) -> float:
    """``value`` as a float, checked: finite (``allow_inf``: NaN refused, +-inf allowed),
    ``lo <= value <= hi``, ``value > 0`` with ``positive``, ``value >= 0`` with ``nonnegative``;
    ``ValueError`` naming ``name`` otherwise (bools and non-numbers refused)."""
    if isinstance(value, bool) or not isinstance(value, _NUMBER_TYPES):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v) or (not allow_inf and math.isinf(v)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    if lo is not None and v < lo:
        raise ValueError(f"{name} must be >= {lo:g}, got {value!r}")
    if hi is not None and v > hi:
        raise ValueError(f"{name} must be <= {hi:g}, got {value!r}")
    return v


def flag(name: str, value) -> float:
    """``value``, a bool, as 1.0 or 0.0 (the float records of the kernels); ``ValueError``
    naming ``name`` for anything else (0 and 1 too: a number is not an on/off switch)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a bool, got {value!r}")
    return 1.0 if value else 0.0


def array(name: str, value, shape: tuple, *, broadcast: bool = False, positive: bool = False,
          nonnegative: bool = False, allow_inf: bool = False) -> np.ndarray:
    """``value`` as a new float64 array of ``shape`` (with ``broadcast``, a scalar or anything
    that broadcasts to it), checked: finite (``allow_inf``: no NaN), ``> 0`` with ``positive``,
    ``>= 0`` with ``nonnegative``; ``ValueError`` naming ``name`` otherwise."""
    shape = tuple(shape)
    what = (f"{'a number or ' if broadcast else ''}an array of shape {shape}" if len(shape) != 1
            else f"{'a number or ' if broadcast else ''}{shape[0]} numbers")
    try:
        a = np.array(value, dtype=np.float64, copy=True)
        if broadcast:
            a = np.array(np.broadcast_to(a, shape))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {what}, got {value!r}") from None
    if a.shape != shape:
        raise ValueError(f"{name} must be {what}, got shape {a.shape}")
    if np.any(np.isnan(a)) or (not allow_inf and not np.all(np.isfinite(a))):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and np.any(a <= 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and np.any(a < 0):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return a


def vector(name: str, value, n: int = 3, **checks) -> np.ndarray:
    """``array(name, value, (n,), **checks)``."""
    return array(name, value, (n,), **checks)


def interval(name: str, value, *, positive: bool = False, lo_bound: float = 0.0) -> tuple:
    """``value`` as a ``(low, high)`` pair of finite floats with ``low <= high``,
    ``low >= lo_bound`` and, with ``positive``, ``low > 0``."""
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (low, high) pair, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if lo > hi:
        raise ValueError(f"{name}: low {lo} exceeds high {hi}")
    if positive and lo <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if lo < lo_bound:
        raise ValueError(f"{name} must be >= {lo_bound}, got {value!r}")
    return (lo, hi)


def shaped(name: str, x, shape: tuple) -> np.ndarray:
    """``x`` as a float64 C-contiguous array (no copy when it is one) of exactly ``shape``."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {a.shape}")
    return a


def count(name: str, n, lo: int = 1) -> int:
    """``n`` as an int ``>= lo`` (bools refused)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {n!r}")
    return int(n)


def counters(name: str, x, n: int) -> np.ndarray:
    """``x`` (integers >= 0, a scalar broadcast) as a C-contiguous uint64 ``(n,)`` array."""
    a = np.asarray(x)
    if a.dtype != np.uint64:
        if a.dtype.kind not in "iu" or (a.size and a.min() < 0):
            raise ValueError(f"{name} must hold integers >= 0, got dtype {a.dtype}")
        a = a.astype(np.uint64)
    if a.ndim == 0:
        a = np.full(n, a, dtype=np.uint64)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    return np.ascontiguousarray(a)


def mask(value, n: int, name: str = "mask") -> np.ndarray:
    """``value`` as a bool ``(n,)`` array; None is all True."""
    if value is None:
        return np.ones(n, dtype=bool)
    m = np.asarray(value)
    if m.dtype != np.bool_ or m.shape != (n,):
        raise ValueError(f"{name} must be a bool array of shape ({n},), got {m.dtype} {m.shape}")
    return m


def spd(name: str, value, *, symmetry_tolerance: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """``value`` as a float64 (3, 3) matrix made exactly symmetric, and its eigenvalues (ascending);
    ``ValueError`` naming ``name`` unless it is finite, symmetric (to ``symmetry_tolerance`` of its
    largest entry) and positive definite."""
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (3, 3):
        raise ValueError(f"{name} must be a 3x3 matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a!r}")
    scale = np.abs(a).max()
    if scale == 0 or not np.allclose(a, a.T, rtol=0.0, atol=symmetry_tolerance * scale):
        raise ValueError(f"{name} must be symmetric positive definite, got {a!r}")
    a = 0.5 * (a + a.T)
    eig = np.linalg.eigvalsh(a)
    if eig[0] <= 0:
        raise ValueError(f"{name} must be positive definite, eigenvalues {eig}")
    return a, eig


def batch(name: str, value, width: int, dtype=None) -> tuple[np.ndarray, bool]:
    """``value`` as an (N, width) array (a (width,) one as N = 1) and whether it was 1-D;
    ``ValueError`` naming ``name`` for any other shape. Values are not checked."""
    a = np.asarray(value, dtype=dtype)
    single = a.ndim == 1
    if single:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (N, {width}) or ({width},), got {np.shape(value)}")
    return a, single
