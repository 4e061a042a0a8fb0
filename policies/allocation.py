"""Actuator-aware output stage: keep the commanded yaw torque inside what the rotors can add
at the commanded thrust, and a mixer with the priority roll/pitch > thrust > yaw.

Why: the plant's wrench mixer (``quad_env.dynamics.mix_wrench``) gives yaw torque priority over
collective thrust. A small quadrotor's yaw authority is tiny (the Mambo: 1.5e-3 N m, from rotor
drag), so a yaw demand beyond it makes the mixer move the collective thrust to mid-range to
maximize yaw authority, and the vehicle loses altitude control. With the paper's 51-fold inertia
jump the yaw loop saturates for seconds after the helix starts (yaw rate step of 0.3 rad/s
against 0.3 rad/s^2 of yaw acceleration) and the vehicle climbs away. Clipping the yaw torque to
the interval that fits at the commanded thrust and roll/pitch torque (what PX4's mixer does:
yaw is the first to give) leaves the thrust alone. The controller laws themselves are untouched;
this is the allocation step between the controller and the rotors, computed with the NOMINAL
airframe's rotor limits.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quad_env.params import QuadrotorParams

__all__ = ["AllocationModel", "limit_yaw_one", "limit_yaw_batch", "mix_priority_one", "mix_priority_batch"]

_JIT = dict(cache=True, nogil=True, error_model="numpy")


class AllocationModel:
    """Rotor model of an airframe for the output stage: ``ainv`` (16,) row-major ``A^-1``,
    rotor thrust limits ``fmin``, ``fmax`` (N) and ``k_f``."""

    def __init__(self, params: QuadrotorParams):
        self.params = params
        self.ainv = np.ascontiguousarray(params.allocation_inverse.ravel())
        self.fmin = float(params.rotor_thrust_min)
        self.fmax = float(params.rotor_thrust_max)
        self.k_f = float(params.k_f)
        self.n_min = float(params.rotor_speed_min)
        self.n_max = float(params.rotor_speed_max)


@nb.njit(**_JIT)
def _thrust_interval(ainv, tx, ty, tz, fmin, fmax):
    lo = -1e300
    hi = 1e300
    for i in range(4):
        c = ainv[4 * i]
        t = ainv[4 * i + 1] * tx + ainv[4 * i + 2] * ty + ainv[4 * i + 3] * tz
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
def limit_yaw_one(w, ainv, fmin, fmax):
    """Clip ``w[3]`` (yaw torque) of the wrench ``w`` (4,) in place to the range that fits the
    rotor limits at the thrust the mixer will use (``w[0]`` moved into the interval the roll
    and pitch torques allow). Zero yaw when roll/pitch alone do not fit. Returns True if
    changed."""
    lo, hi = _thrust_interval(ainv, w[1], w[2], 0.0, fmin, fmax)
    if lo > hi:
        changed = w[3] != 0.0
        w[3] = 0.0
        return changed
    f = min(max(w[0], lo), hi)
    ylo = -1e300
    yhi = 1e300
    for i in range(4):
        base = ainv[4 * i] * f + ainv[4 * i + 1] * w[1] + ainv[4 * i + 2] * w[2]
        c = ainv[4 * i + 3]
        if c > 0.0:
            ylo = max(ylo, (fmin - base) / c)
            yhi = min(yhi, (fmax - base) / c)
        elif c < 0.0:
            ylo = max(ylo, (fmax - base) / c)
            yhi = min(yhi, (fmin - base) / c)
    y = w[3]
    if y < ylo:
        w[3] = ylo
        return True
    if y > yhi:
        w[3] = yhi
        return True
    return False


@nb.njit(**_JIT)
def limit_yaw_batch(wrench, ainv, fmin, fmax):
    """``limit_yaw_one`` for every row of ``wrench`` (N, 4), in place."""
    for n in range(wrench.shape[0]):
        limit_yaw_one(wrench[n], ainv, fmin, fmax)


@nb.njit(**_JIT)
def mix_priority_one(wrench, ainv, fmin, fmax, k_f, n_out):
    """Rotor speed commands ``n_out`` (4,) (rad/s) for the wrench (4,) with the priority
    roll/pitch torque > collective thrust > yaw torque (roll/pitch scaled down only if they alone
    do not fit). ``wrench`` is not modified."""
    w0 = wrench[0]
    w1 = wrench[1]
    w2 = wrench[2]
    w3 = wrench[3]
    lo, hi = _thrust_interval(ainv, w1, w2, 0.0, fmin, fmax)
    if lo > hi:
        a = 0.0
        b = 1.0
        for _ in range(40):
            m = 0.5 * (a + b)
            l2, h2 = _thrust_interval(ainv, m * w1, m * w2, 0.0, fmin, fmax)
            if l2 <= h2:
                a = m
            else:
                b = m
        w1 *= a
        w2 *= a
        w3 = 0.0
        lo, hi = _thrust_interval(ainv, w1, w2, 0.0, fmin, fmax)
    w0 = min(max(w0, lo), hi)
    # yaw: the interval that fits at this thrust
    ylo = -1e300
    yhi = 1e300
    for i in range(4):
        base = ainv[4 * i] * w0 + ainv[4 * i + 1] * w1 + ainv[4 * i + 2] * w2
        c = ainv[4 * i + 3]
        if c > 0.0:
            ylo = max(ylo, (fmin - base) / c)
            yhi = min(yhi, (fmax - base) / c)
        elif c < 0.0:
            ylo = max(ylo, (fmax - base) / c)
            yhi = min(yhi, (fmin - base) / c)
    w3 = min(max(w3, ylo), yhi)
    for i in range(4):
        fi = ainv[4 * i] * w0 + ainv[4 * i + 1] * w1 + ainv[4 * i + 2] * w2 + ainv[4 * i + 3] * w3
        fi = min(max(fi, fmin), fmax)  # round-off only
        n_out[i] = math.sqrt(fi / k_f)


@nb.njit(**_JIT)
def mix_priority_batch(wrench, ainv, fmin, fmax, k_f, n_out):
    """``mix_priority_one`` for every row: wrenches (N, 4) -> rotor speeds ``n_out`` (N, 4)."""
    for n in range(wrench.shape[0]):
        mix_priority_one(wrench[n], ainv, fmin, fmax, k_f, n_out[n])
