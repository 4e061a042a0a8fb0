"""Rotation-group tools on SO(3), batched and compiled.

Every public function takes a leading batch axis (any number of leading axes, or none) and
works on float64 arrays: ``hat`` / ``vee`` (paper eq. 5), ``exp`` / ``log`` (eqs. 9-11),
``left_jacobian`` / ``left_jacobian_inv`` (eqs. 12-15), ``project_to_so3`` and the Euler 3-2-1
conversions used for plots.

The ``*_into`` kernels at the bottom of the compiled section are the scalar building blocks
that the plant and the controllers call from inside their own compiled loops; they write into
caller-owned buffers so the hot paths allocate nothing.

Numerical care (``equations.md`` section 3):

- ``log`` takes the angle from ``atan2(|vee(R - R^T)|/2, (tr R - 1)/2)``, accurate at every
  angle, and the axis from ``vee(R - R^T)`` for angles below pi/2 but from the symmetric part
  ``((R + R^T)/2 - cos t I)/(1 - cos t) = a a^T`` above, where the skew part vanishes (0/0 at pi).
  The sign of that axis is taken from the skew part, so ``exp(log(R)) == R``.
- ``left_jacobian`` and ``left_jacobian_inv`` are written as ``I + A phi^ + B phi^2`` with the
  scalar coefficients replaced by their Taylor series below ``t = 1e-2`` (no division by t).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env.threads import row_kernels

__all__ = [
    "hat",
    "vee",
    "exp",
    "log",
    "left_jacobian",
    "left_jacobian_inv",
    "project_to_so3",
    "rotation_to_euler321",
    "euler321_to_rotation",
    "angle",
]

_SERIES_T = 1e-2
_JIT = dict(cache=True, nogil=True, error_model="numpy")


# --------------------------------------------------------------------------------------------
# Scalar kernels (one rotation), used by the plant and controllers inside their own loops.
# --------------------------------------------------------------------------------------------
@nb.njit(**_JIT)
def _off_diagonal_into(a, b, p0, p1, p2, out):
    """The off-diagonal entries of ``a hat(phi) + b phi phi^T`` into the 3x3 ``out`` (the form
    of ``exp`` and ``J_l``, eqs. 9 and 14)."""
    out[0, 1] = -a * p2 + b * p0 * p1
    out[1, 0] = a * p2 + b * p0 * p1
    out[0, 2] = a * p1 + b * p0 * p2
    out[2, 0] = -a * p1 + b * p0 * p2
    out[1, 2] = -a * p0 + b * p1 * p2
    out[2, 1] = a * p0 + b * p1 * p2


@nb.njit(**_JIT)
def mul_right_inplace(A, B):
    """``A <- A B`` for 3x3 ``A``, ``B`` (``B`` must not alias ``A``), row by row: row ``i``
    of the product needs only row ``i`` of ``A``."""
    for i in range(3):
        a0 = A[i, 0]
        a1 = A[i, 1]
        a2 = A[i, 2]
        for j in range(3):
            A[i, j] = a0 * B[0, j] + a1 * B[1, j] + a2 * B[2, j]


@nb.njit(**_JIT)
def exp_into(p0: float, p1: float, p2: float, out: np.ndarray) -> None:
    """Write ``exp(hat(phi))`` into the 3x3 ``out`` (Rodrigues, series near zero)."""
    t2 = p0 * p0 + p1 * p1 + p2 * p2
    t = math.sqrt(t2)
    if t < _SERIES_T:
        a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0  # sin t / t
        b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0  # (1 - cos t) / t^2
    else:
        a = math.sin(t) / t
        b = (1.0 - math.cos(t)) / t2
    out[0, 0] = 1.0 - b * (p1 * p1 + p2 * p2)
    out[1, 1] = 1.0 - b * (p0 * p0 + p2 * p2)
    out[2, 2] = 1.0 - b * (p0 * p0 + p1 * p1)
    _off_diagonal_into(a, b, p0, p1, p2, out)


@nb.njit(**_JIT)
def log_into(R: np.ndarray, out: np.ndarray) -> None:
    """Write ``vee(log(R))`` (rotation vector, angle in [0, pi]) into the 3-vector ``out``."""
    w0 = R[2, 1] - R[1, 2]
    w1 = R[0, 2] - R[2, 0]
    w2 = R[1, 0] - R[0, 1]
    s = 0.5 * math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)  # sin t
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)  # cos t
    t = math.atan2(s, c)
    if c >= 0.0:
        # skew part is well conditioned: phi = t / (2 sin t) * vee(R - R^T)
        if s > 0.0:
            k = 0.5 * t / s
        else:
            k = 0.5
        out[0] = k * w0
        out[1] = k * w1
        out[2] = k * w2
        return
    # Near pi: a a^T = (sym(R) - c I) / (1 - c); take the column with the largest diagonal.
    inv = 1.0 / (1.0 - c)
    d0 = (R[0, 0] - c) * inv
    d1 = (R[1, 1] - c) * inv
    d2 = (R[2, 2] - c) * inv
    if d0 >= d1 and d0 >= d2:
        a0 = d0
        a1 = 0.5 * (R[0, 1] + R[1, 0]) * inv
        a2 = 0.5 * (R[0, 2] + R[2, 0]) * inv
    elif d1 >= d2:
        a0 = 0.5 * (R[0, 1] + R[1, 0]) * inv
        a1 = d1
        a2 = 0.5 * (R[1, 2] + R[2, 1]) * inv
    else:
        a0 = 0.5 * (R[0, 2] + R[2, 0]) * inv
        a1 = 0.5 * (R[1, 2] + R[2, 1]) * inv
        a2 = d2
    # renormalize the column (it is a * a_k) to unit length
    m = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    if m == 0.0:  # cannot happen for a rotation; keep a defined value
        out[0] = 0.0
        out[1] = 0.0
        out[2] = 0.0
        return
    a0 /= m
    a1 /= m
    a2 /= m
    if a0 * w0 + a1 * w1 + a2 * w2 < 0.0:
        a0 = -a0
        a1 = -a1
        a2 = -a2
    out[0] = t * a0
    out[1] = t * a1
    out[2] = t * a2


@nb.njit(**_JIT)
def _jac_coeffs(t2: float, inverse: bool) -> tuple:
    """Coefficients (A, B) of ``I + A phi^ + B phi^2`` for J_l (or its inverse)."""
    t = math.sqrt(t2)
    if not inverse:
        if t < _SERIES_T:
            A = 0.5 - t2 / 24.0 + t2 * t2 / 720.0  # (1 - cos t)/t^2
            B = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0  # (t - sin t)/t^3
        else:
            A = (1.0 - math.cos(t)) / t2
            B = (t - math.sin(t)) / (t2 * t)
        return A, B
    if t < _SERIES_T:
        B = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0  # (1 - (t/2) cot(t/2)) / t^2
    else:
        h = 0.5 * t
        B = (1.0 - h * math.cos(h) / math.sin(h)) / t2
    return -0.5, B


@nb.njit(**_JIT)
def jacobian_into(p0: float, p1: float, p2: float, inverse: bool, out: np.ndarray) -> None:
    """Write ``J_l(phi)`` (``inverse=False``) or ``J_l(phi)^-1`` into the 3x3 ``out``."""
    t2 = p0 * p0 + p1 * p1 + p2 * p2
    A, B = _jac_coeffs(t2, inverse)
    # phi^2 = phi phi^T - t^2 I
    out[0, 0] = 1.0 + B * (p0 * p0 - t2)
    out[1, 1] = 1.0 + B * (p1 * p1 - t2)
    out[2, 2] = 1.0 + B * (p2 * p2 - t2)
    _off_diagonal_into(A, B, p0, p1, p2, out)


@nb.njit(inline="always", **_JIT)
def orthonormalize_into(R: np.ndarray) -> None:
    """One Newton step of the polar decomposition, ``R <- R (3 I - R^T R) / 2``, in place.

    Quadratically convergent: an input off SO(3) by ``e`` comes back off by ``O(e^2)``.
    Written with scalars so that hot loops allocate nothing.
    """
    s00 = 1.5 - 0.5 * (R[0, 0] * R[0, 0] + R[1, 0] * R[1, 0] + R[2, 0] * R[2, 0])
    s11 = 1.5 - 0.5 * (R[0, 1] * R[0, 1] + R[1, 1] * R[1, 1] + R[2, 1] * R[2, 1])
    s22 = 1.5 - 0.5 * (R[0, 2] * R[0, 2] + R[1, 2] * R[1, 2] + R[2, 2] * R[2, 2])
    s01 = -0.5 * (R[0, 0] * R[0, 1] + R[1, 0] * R[1, 1] + R[2, 0] * R[2, 1])
    s02 = -0.5 * (R[0, 0] * R[0, 2] + R[1, 0] * R[1, 2] + R[2, 0] * R[2, 2])
    s12 = -0.5 * (R[0, 1] * R[0, 2] + R[1, 1] * R[1, 2] + R[2, 1] * R[2, 2])
    for i in range(3):
        a0 = R[i, 0]
        a1 = R[i, 1]
        a2 = R[i, 2]
        R[i, 0] = a0 * s00 + a1 * s01 + a2 * s02
        R[i, 1] = a0 * s01 + a1 * s11 + a2 * s12
        R[i, 2] = a0 * s02 + a1 * s12 + a2 * s22


# --------------------------------------------------------------------------------------------
# Batched kernels
# --------------------------------------------------------------------------------------------
# Serial at every size (as before): a row costs tens of ns, a parallel launch microseconds, and
# the callers (plots, tests, Python-side controllers) pass small batches.
_exp_batch = row_kernels("exp_batch", "phi, out",
                         "exp_into(phi[i, 0], phi[i, 1], phi[i, 2], out[i])", globals())[0]
_log_batch = row_kernels("log_batch", "R, out", "log_into(R[i], out[i])", globals())[0]
_jac_batch = row_kernels("jac_batch", "phi, inverse, out",
                         "jacobian_into(phi[i, 0], phi[i, 1], phi[i, 2], inverse, out[i])",
                         globals())[0]


def _as_vectors(x: np.ndarray, name: str) -> tuple[np.ndarray, tuple]:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim < 1 or x.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got {x.shape}")
    lead = x.shape[:-1]
    return np.ascontiguousarray(x.reshape(-1, 3)), lead


def _as_matrices(x: np.ndarray, name: str) -> tuple[np.ndarray, tuple]:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim < 2 or x.shape[-2:] != (3, 3):
        raise ValueError(f"{name} must have shape (..., 3, 3), got {x.shape}")
    lead = x.shape[:-2]
    return np.ascontiguousarray(x.reshape(-1, 3, 3)), lead


def hat(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix of ``w`` (paper eq. 5): ``hat(w) @ x == cross(w, x)``."""
    v, lead = _as_vectors(w, "w")
    out = np.zeros((v.shape[0], 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -v[:, 2], v[:, 1]
    out[:, 1, 0], out[:, 1, 2] = v[:, 2], -v[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -v[:, 1], v[:, 0]
    return out.reshape(lead + (3, 3))


def vee(M: np.ndarray) -> np.ndarray:
    """Inverse of ``hat``; for a non-skew input returns ``vee`` of its skew part."""
    m, lead = _as_matrices(M, "M")
    out = 0.5 * np.stack(
        [m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], axis=-1
    )
    return out.reshape(lead + (3,))


def exp(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix ``exp(hat(phi))`` of rotation vectors ``phi`` (rad), shape (..., 3)."""
    v, lead = _as_vectors(phi, "phi")
    out = np.empty((v.shape[0], 3, 3))
    _exp_batch(v, out)
    return out.reshape(lead + (3, 3))


def log(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``vee(log(R))`` with angle in [0, pi], shape (..., 3)."""
    m, lead = _as_matrices(R, "R")
    out = np.empty((m.shape[0], 3))
    _log_batch(m, out)
    return out.reshape(lead + (3,))


def angle(R: np.ndarray) -> np.ndarray:
    """Rotation angle in [0, pi] of each rotation matrix (rad)."""
    return np.linalg.norm(log(R), axis=-1)


def left_jacobian(phi: np.ndarray) -> np.ndarray:
    """Left Jacobian ``J_l(phi)`` of SO(3) (paper eq. 14), shape (..., 3, 3)."""
    v, lead = _as_vectors(phi, "phi")
    out = np.empty((v.shape[0], 3, 3))
    _jac_batch(v, False, out)
    return out.reshape(lead + (3, 3))


def left_jacobian_inv(phi: np.ndarray) -> np.ndarray:
    """Inverse left Jacobian ``J_l(phi)^-1`` (paper eq. 15); unbounded as ``|phi| -> 2 pi``."""
    v, lead = _as_vectors(phi, "phi")
    out = np.empty((v.shape[0], 3, 3))
    _jac_batch(v, True, out)
    return out.reshape(lead + (3, 3))


def project_to_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius norm) to each 3x3 matrix, via SVD with ``det = +1``."""
    m, lead = _as_matrices(M, "M")
    U, _, Vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(U @ Vt))
    d[d == 0] = 1.0
    U[:, :, 2] *= d[:, None]
    return (U @ Vt).reshape(lead + (3, 3))


def rotation_to_euler321(R: np.ndarray) -> np.ndarray:
    """Euler 3-2-1 (yaw-pitch-roll) angles of body-to-inertial ``R``, returned as
    ``(roll, pitch, yaw)`` in rad, ``R = Rz(yaw) Ry(pitch) Rx(roll)``. For plots only: it is
    singular at pitch = +-90 degrees."""
    m, lead = _as_matrices(R, "R")
    roll = np.arctan2(m[:, 2, 1], m[:, 2, 2])
    pitch = -np.arcsin(np.clip(m[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(m[:, 1, 0], m[:, 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1).reshape(lead + (3,))


def euler321_to_rotation(rpy: np.ndarray) -> np.ndarray:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)`` from ``(roll, pitch, yaw)`` in rad, shape (..., 3)."""
    v, lead = _as_vectors(rpy, "rpy")
    cr, sr = np.cos(v[:, 0]), np.sin(v[:, 0])
    cp, sp = np.cos(v[:, 1]), np.sin(v[:, 1])
    cy, sy = np.cos(v[:, 2]), np.sin(v[:, 2])
    out = np.empty((v.shape[0], 3, 3))
    out[:, 0, 0] = cy * cp
    out[:, 0, 1] = cy * sp * sr - sy * cr
    out[:, 0, 2] = cy * sp * cr + sy * sr
    out[:, 1, 0] = sy * cp
    out[:, 1, 1] = sy * sp * sr + cy * cr
    out[:, 1, 2] = sy * sp * cr - cy * sr
    out[:, 2, 0] = -sp
    out[:, 2, 1] = cp * sr
    out[:, 2, 2] = cp * cr
    return out.reshape(lead + (3, 3))
